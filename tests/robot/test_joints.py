"""Joint-vector validation: one clear message per kind of bad input."""

from __future__ import annotations

import numpy as np
import pytest

from stages.errors import InputError
from stages.robot.joints import (
    ARM_HOME,
    HAND_OPEN,
    check_arm_joints,
    check_hand_joints,
)


def test_defaults_are_valid():
    assert check_hand_joints(HAND_OPEN).shape == (16,)
    assert check_arm_joints(ARM_HOME).shape == (7,)


@pytest.mark.parametrize(
    ("values", "message"),
    [
        (np.zeros(15), "expected 16 joint values, got 15"),
        (np.full(16, np.nan), "must be finite"),
        (np.r_[HAND_OPEN[:15], 2.5], "joint 15 = 2.5 rad is outside its limits"),
    ],
)
def test_bad_hand_vectors(values, message):
    with pytest.raises(InputError, match=message):
        check_hand_joints(values)
