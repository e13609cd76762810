"""The centroid grip: fingertip forces towards the touching tips' centroid are internal (they
sum to zero and so do their moments), sized to the force target within the torque caps, ramped
in from the servo torques, with a joint stiffness that is stiff across each grip direction."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stages.control.centroid_grip import TANGENT_STIFFNESS, CentroidGrip
from stages.control.squeeze import SqueezeConfig
from stages.robot.joints import HAND_OPEN, finger_slice

RATE = 100.0
CAP = 0.7
KP, KD = np.full(16, 0.5), np.full(16, 0.0125)


@pytest.fixture(scope="module")
def kinematics():
    from stages.robot.kinematics import HandKinematics

    torch.set_num_threads(1)
    return HandKinematics()


def _grip(kinematics, q=HAND_OPEN, digits=(True, True, True, True), start=None, **cfg):
    config = SqueezeConfig(mode="balanced", **cfg)
    start = np.zeros(16) if start is None else start
    return CentroidGrip(
        q, np.array(digits), start, RATE, config, kinematics, CAP, joint_gains=(KP, KD)
    )


def _points(kinematics, q):
    return kinematics.fingertips(torch.as_tensor(q, dtype=kinematics.dtype)).points[0].numpy()


def test_the_grip_forces_are_internal(kinematics):
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = HAND_OPEN + rng.uniform(-0.2, 0.2, 16)
        grip = _grip(kinematics, q)
        forces, points = grip.forces(q), _points(kinematics, q)
        assert np.abs(forces.sum(axis=0)).max() < 1e-9  # no net force ...
        assert np.abs(np.cross(points, forces).sum(axis=0)).max() < 1e-9  # ... nor moment
        centre = points.mean(axis=0)
        for f in range(4):  # every tip pulled towards the centroid
            assert forces[f] @ (centre - points[f]) > 0


def test_the_grip_is_sized_to_its_target_within_the_caps(kinematics):
    weak = _grip(kinematics, force=0.5)
    forces = weak.forces(HAND_OPEN)
    assert np.linalg.norm(forces, axis=1).mean() == pytest.approx(0.5)
    strong = _grip(kinematics, force=50.0)  # far beyond what the motors give
    _, torque, _ = strong.command(strong.ramp_steps, HAND_OPEN)
    assert np.abs(torque).max() == pytest.approx(strong.config.cap_margin * CAP)


def test_only_gripping_digits_pull_and_one_digit_alone_does_not(kinematics):
    grip = _grip(kinematics, digits=(True, False, False, True))
    forces = grip.forces(HAND_OPEN)
    assert np.all(forces[[1, 2]] == 0) and np.all(np.linalg.norm(forces[[0, 3]], axis=1) > 0)
    np.testing.assert_allclose(forces[0], -forces[3])  # a pinch: equal and opposite
    alone = _grip(kinematics, digits=(False, False, False, True))
    _, torque, _ = alone.command(alone.ramp_steps, HAND_OPEN)
    assert np.all(torque == 0)


def test_the_torques_ramp_in_from_the_servos_and_the_pd_holds_the_switch_pose(kinematics):
    start = np.linspace(-0.3, 0.3, 16)
    grip = _grip(kinematics, start=start)
    q0, first, _ = grip.command(1, HAND_OPEN)
    _, last, _ = grip.command(grip.ramp_steps, HAND_OPEN)
    _, later, _ = grip.command(grip.steps + 50, HAND_OPEN)
    np.testing.assert_allclose(first, start, atol=0.01)  # smoothstep: barely moved at step 1
    _, wanted, _ = grip._forces(HAND_OPEN, grip.stiffness)
    np.testing.assert_allclose(last, wanted)
    np.testing.assert_allclose(later, wanted)  # kept through the lift and the hold
    np.testing.assert_array_equal(q0, HAND_OPEN)


def test_the_joint_stiffness_is_stiff_across_the_grip_and_soft_along_it(kinematics):
    grip = _grip(kinematics)
    _, _, (K, D) = grip.command(1, HAND_OPEN)
    assert np.allclose(K, K.T) and np.allclose(D, D.T)
    assert np.linalg.eigvalsh(K).min() > 0
    K = K - np.diag(KP)  # the Allegro's own PD under the grip's task-space stiffness
    q_t = torch.as_tensor(HAND_OPEN, dtype=kinematics.dtype)
    J = kinematics.fingertip_jacobians(q_t)[0][0].numpy()
    forces = grip.forces(HAND_OPEN)
    for f in range(4):
        s = finger_slice(f)
        Jf = J[f, :, s]
        along = forces[f] / np.linalg.norm(forces[f])
        across = np.cross(along, [0.0, 0.0, 1.0])
        across /= np.linalg.norm(across)
        # the joint motion that moves the tip by dx stores dx^T K_task dx
        for direction, expected in ((across, TANGENT_STIFFNESS), (along, 0.0)):
            dq = np.linalg.lstsq(Jf, 1e-3 * direction, rcond=None)[0]
            dx = Jf @ dq
            stiffness = float(dq @ K[s, s] @ dq) / float(dx @ dx)
            assert stiffness == pytest.approx(expected, abs=1e-6 * TANGENT_STIFFNESS)
