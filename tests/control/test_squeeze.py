"""The squeeze: open-loop modes are fixed ramps; the force mode pushes each touching finger with
its flexor only, under a torque cap set from its force target, balanced against the thumb."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stages.control.squeeze import (
    FLEXOR_CANDIDATES,
    ForceSqueeze,
    PositionSqueeze,
    SqueezeConfig,
    joint_increment_target,
    normal_push_target,
)
from stages.geometry.interpolation import ramp as smooth_ramp
from stages.geometry.interpolation import smoothstep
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


@pytest.fixture(scope="module")
def kinematics():
    from stages.robot.kinematics import HandKinematics

    torch.set_num_threads(1)
    return HandKinematics()


def test_force_mode_pushes_one_flexor_per_touching_finger_under_a_cap(kinematics):
    cfg = SqueezeConfig(mode="force")
    touching = np.array([True, True, False, True])
    squeeze = ForceSqueeze(HAND_OPEN, HAND_OPEN, touching, RATE, cfg, kinematics, effort_cap=0.7)
    for f in range(4):
        if touching[f]:
            assert squeeze.flexor[f] in FLEXOR_CANDIDATES[f] and squeeze.lever[f] > 0
        else:
            assert squeeze.flexor[f] == -1 and squeeze.target_force[f] == 0
    # torque targets fit the cap's margin, and the fingers never ask more than the target
    torque = squeeze.target_force * squeeze.lever
    assert np.all(torque <= cfg.cap_margin * 0.7 + 1e-12)
    assert np.all(squeeze.target_force[:3] <= cfg.force + 1e-12)
    q, efforts = squeeze.command(squeeze.ramp_steps, np.zeros(4))
    for f in np.flatnonzero(touching):
        j = squeeze.flexor[f]
        assert 0 < abs(q[j] - HAND_OPEN[j]) <= cfg.push + 1e-9  # push past contact (limits)
        others = [i for i in range(4 * f, 4 * f + 4) if i != j]
        np.testing.assert_allclose(q[others], HAND_OPEN[others])  # held at the contact angles
        assert np.isfinite(efforts[j]) and efforts[j] > 0
    assert np.all(np.isinf(efforts[8:12]))  # the untouched ring finger keeps its normal caps


def test_the_force_loop_raises_the_cap_when_the_biotac_reads_too_little(kinematics):
    cfg = SqueezeConfig(mode="force", force_gain=4.0)
    squeeze = ForceSqueeze(HAND_OPEN, HAND_OPEN, np.ones(4, bool), RATE, cfg, kinematics)
    little = np.full(4, 0.2)  # felt, but far below the target
    low = [squeeze.command(k, little)[1] for k in range(1, squeeze.ramp_steps + 1)]
    again = ForceSqueeze(HAND_OPEN, HAND_OPEN, np.ones(4, bool), RATE, cfg, kinematics)
    on_target = [again.command(k, again.target_force) for k in range(1, again.ramp_steps + 1)]
    j = squeeze.flexor[0]
    assert low[-1][j] > on_target[-1][1][j]  # reading too little force: it pushes harder
    assert squeeze.force_command[0] > squeeze.target_force[0]


def test_the_force_squeeze_takes_over_from_the_force_the_skins_feel(kinematics):
    """Closing leaves fingers pressing: the first command keeps that force (ramping from zero
    released them, and the object with them)."""
    squeeze = ForceSqueeze(
        HAND_OPEN, HAND_OPEN, np.ones(4, bool), RATE, SqueezeConfig(mode="force"), kinematics
    )
    felt = np.array([3.0, 2.0, 4.0, 6.0])
    squeeze.command(1, felt)
    active = squeeze.flexor >= 0
    np.testing.assert_allclose(squeeze.force_command[active], felt[active], rtol=0.05)
    for k in range(2, squeeze.ramp_steps + 1):  # the skins feel what is asked: no correction
        s = smoothstep(k / squeeze.ramp_steps)
        squeeze.command(k, felt + s * (squeeze.target_force - felt))
    np.testing.assert_allclose(squeeze.force_command, squeeze.target_force, atol=1e-3)


def test_the_force_integral_stands_still_while_a_skin_feels_nothing(kinematics):
    squeeze = ForceSqueeze(
        HAND_OPEN, HAND_OPEN, np.ones(4, bool), RATE, SqueezeConfig(mode="force"), kinematics
    )
    for k in range(1, squeeze.steps + 200):
        squeeze.command(k, np.zeros(4))  # the object is gone
    np.testing.assert_array_equal(squeeze.integral, np.zeros(4))
    np.testing.assert_allclose(squeeze.force_command, squeeze.target_force)
