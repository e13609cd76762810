"""Success intervals and paired comparisons against answers known on paper."""

from __future__ import annotations

import math

import pytest

from stages.errors import InputError
from stages.evaluation.statistics import (
    format_p,
    mcnemar_exact,
    paired_comparison,
    success_interval,
)


def _rows(successes: list[bool], yaws=None) -> list[dict]:
    yaws = yaws if yaws is not None else [0.0] * len(successes)
    return [
        {"object": f"obj{i}", "yaw_deg": yaw, "success": s}
        for i, (s, yaw) in enumerate(zip(successes, yaws, strict=True))
    ]


@pytest.mark.parametrize("n", [5, 10, 54])
def test_clopper_pearson_at_the_ends_has_a_closed_form(n):
    # 0 of n: the upper end solves (1 - p)^n = alpha / 2; n of n: the lower end p^n = alpha / 2
    lo, hi = success_interval(0, n)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-9)
    lo, hi = success_interval(n, n)
    assert hi == 1.0 and lo == pytest.approx(0.025 ** (1 / n), rel=1e-9)


def test_clopper_pearson_brackets_the_rate_and_narrows_with_trials():
    from scipy.stats import beta

    lo, hi = success_interval(15, 54)
    assert lo < 15 / 54 < hi
    # the definition: the beta quantiles of Clopper and Pearson
    assert lo == pytest.approx(beta.ppf(0.025, 15, 40), rel=1e-6)
    assert hi == pytest.approx(beta.ppf(0.975, 16, 39), rel=1e-6)
    lo4, hi4 = success_interval(60, 216)
    assert hi4 - lo4 < hi - lo
    assert all(math.isnan(v) for v in success_interval(0, 0))
    with pytest.raises(InputError):
        success_interval(6, 5)


def test_exact_mcnemar_is_the_binomial_tail_on_the_discordant_scenes():
    assert mcnemar_exact(7, 0) == pytest.approx(2 * 0.5**7)
    assert mcnemar_exact(0, 7) == pytest.approx(2 * 0.5**7)
    # 8 against 2: 2 * P(X <= 2 | 10, 1/2) = 2 * (1 + 10 + 45) / 1024
    assert mcnemar_exact(8, 2) == pytest.approx(2 * 56 / 1024)
    assert mcnemar_exact(3, 3) == 1.0 and mcnemar_exact(0, 0) == 1.0


def test_pairs_by_scene_and_counts_only_the_discordant_ones():
    a = _rows([True, True, False, False, True])
    b = _rows([True, False, True, False, False])
    pair = paired_comparison(a, b)
    assert (pair.scenes, pair.both, pair.only_a, pair.only_b, pair.neither) == (5, 1, 2, 1, 1)
    assert pair.difference == pytest.approx(1 / 5)
    assert pair.p_value == pytest.approx(1.0)
    # scenes only one side ran are left out
    pair = paired_comparison(a, b[:2])
    assert (pair.scenes, pair.only_a) == (2, 1)


def test_the_same_rates_on_other_scenes_are_not_a_paired_difference():
    # both lift 3 of 6, on different scenes: 6 discordant scenes, 3 each way
    a = _rows([True, True, True, False, False, False])
    b = _rows([False, False, False, True, True, True])
    pair = paired_comparison(a, b)
    assert (pair.only_a, pair.only_b, pair.difference, pair.p_value) == (3, 3, 0.0, 1.0)


def test_two_episodes_of_one_scene_are_refused():
    rows = _rows([True, False], yaws=[0.0, 0.0])
    rows[1]["object"] = rows[0]["object"]
    with pytest.raises(InputError, match="two episodes of obj0"):
        paired_comparison(rows, _rows([True]), ("mine", "theirs"))


def test_p_values_keep_a_significant_digit_below_one_percent():
    assert [format_p(p) for p in (1.0, 0.4512, 0.0204, 0.00645, 0.000472)] == [
        "1.00",
        "0.45",
        "0.02",
        "0.006",
        "0.0005",
    ]
