"""How sure a success rate is, and whether two methods differ on the same scenes.

An evaluation runs every method on the same scenes (object x yaw), so two methods are compared
scene by scene: a scene counts for the difference only when one method lifted and the other did
not. :func:`paired_comparison` gives those discordant counts and the exact McNemar test on them
(the two-sided binomial test of ``only_a`` successes in ``only_a + only_b`` trials at p = 1/2:
under "no difference" each discordant scene is equally likely to go either way; McNemar, 1947).
:func:`success_interval` gives a rate's Clopper-Pearson interval (the exact binomial interval;
Clopper & Pearson, 1934). Both come from ``scipy.stats.binomtest``.

Scenes pair by ``(object, yaw_deg)``. Rows are those of ``results.csv``
(:mod:`stages.evaluation.results`); a success is ``row["success"]`` true, and an episode that
could not be executed counts as a failure, as in the report's rates.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from stages.errors import InputError

CONFIDENCE = 0.95
"""Level of the intervals in reports."""


def success_interval(
    successes: int, trials: int, confidence: float = CONFIDENCE
) -> tuple[float, float]:
    """The Clopper-Pearson interval (lower, upper), fractions in [0, 1], of a success rate of
    ``successes`` in ``trials``; (nan, nan) for no trials."""
    if trials == 0:
        return (float("nan"), float("nan"))
    if not 0 <= successes <= trials:
        raise InputError(f"{successes} successes in {trials} trials")
    from scipy.stats import binomtest  # scipy.stats takes ~0.3 s to import: only when used

    ci = binomtest(successes, trials).proportion_ci(confidence_level=confidence, method="exact")
    return (float(ci.low), float(ci.high))


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """Two-sided p-value of the exact McNemar test on the discordant counts: scenes that only
    method a lifted (``only_a``) and only method b lifted (``only_b``); 1.0 when there are none."""
    discordant = only_a + only_b
    if discordant == 0:
        return 1.0
    from scipy.stats import binomtest

    return float(binomtest(only_a, discordant, 0.5).pvalue)


def format_interval(interval: tuple[float, float]) -> str:
    """``"16–42 %"`` for an interval of fractions; ``"–"`` for (nan, nan) (no trials)."""
    lo, hi = interval
    if math.isnan(lo) or math.isnan(hi):
        return "–"
    return f"{100 * lo:.0f}–{100 * hi:.0f} %"


def format_p(p_value: float) -> str:
    """A p-value for a table: two decimals, or one significant digit below 0.01."""
    return f"{p_value:.2f}" if p_value >= 0.01 else f"{p_value:.1g}"


@dataclass(frozen=True)
class PairedComparison:
    """Methods a and b on the scenes both ran (``scenes``): counts of scenes that both lifted,
    only a, only b, neither; ``difference`` = (a's successes - b's) / scenes, a fraction;
    ``p_value`` the exact McNemar test's."""

    scenes: int
    both: int
    only_a: int
    only_b: int
    neither: int
    p_value: float

    @property
    def difference(self) -> float:
        return (self.only_a - self.only_b) / self.scenes if self.scenes else float("nan")


def _by_scene(rows: Iterable[dict], what: str) -> dict[tuple, bool]:
    scenes: dict[tuple, bool] = {}
    for row in rows:
        key = (row["object"], float(row["yaw_deg"]))
        if key in scenes:
            raise InputError(f"{what}: two episodes of {key[0]} at yaw {key[1]:g}")
        scenes[key] = bool(row.get("success"))
    return scenes


def paired_comparison(
    rows_a: Iterable[dict], rows_b: Iterable[dict], names: tuple[str, str] = ("a", "b")
) -> PairedComparison:
    """Compare two methods' rows (one per scene each) on the scenes they share.

    InputError when a side has two episodes of one scene (``names`` say which side)."""
    a, b = _by_scene(rows_a, names[0]), _by_scene(rows_b, names[1])
    shared = [key for key in a if key in b]
    both = sum(a[k] and b[k] for k in shared)
    only_a = sum(a[k] and not b[k] for k in shared)
    only_b = sum(b[k] and not a[k] for k in shared)
    return PairedComparison(
        scenes=len(shared),
        both=both,
        only_a=only_a,
        only_b=only_b,
        neither=len(shared) - both - only_a - only_b,
        p_value=mcnemar_exact(only_a, only_b),
    )
