"""The position squeezes are fixed ramps to their targets, then held."""

from __future__ import annotations

import numpy as np

from stages.control.squeeze import (
    PositionSqueeze,
    SqueezeConfig,
    joint_increment_target,
    normal_push_target,
)
from stages.geometry.interpolation import ramp as smooth_ramp
from stages.robot.joints import HAND_OPEN

RATE = 100.0


def test_open_loop_modes_follow_their_ramp_then_hold():
    for mode, target in (("normal", normal_push_target), ("joints", joint_increment_target)):
        cfg = SqueezeConfig(mode=mode)
        squeeze = PositionSqueeze(HAND_OPEN, target, RATE, cfg)
        ramp = smooth_ramp(HAND_OPEN, target(HAND_OPEN, cfg), round(cfg.duration * RATE))
        rows = [squeeze.command(k) for k in range(1, squeeze.steps + 20)]
        np.testing.assert_array_equal(np.stack(rows[: len(ramp)]), ramp)
        np.testing.assert_array_equal(rows[-1], ramp[-1])  # held through lift and hold
