"""Heuristic bounding-box preshapes for data collection (Lu et al.)."""

from __future__ import annotations

import numpy as np

from stages.planning.heuristic_preshape import (
    GRASP_CENTRE_Z,
    PALM_FACE_X,
    SIDE_STANDOFF,
    TOP_STANDOFF,
    HeuristicConfig,
    backed_off,
    sample_preshape,
)
from stages.robot.description import hand_joint_limits


def _box():
    T = np.eye(4)
    c, s = np.cos(0.4), np.sin(0.4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = [0.62, 0.0, 0.0875]
    return T, np.array([0.089, 0.038, 0.175])


def test_palm_faces_the_box_at_the_standoff():
    T_box, size = _box()
    rng = np.random.default_rng(0)
    cfg = HeuristicConfig(standoff_jitter=0.0)
    seen = set()
    for _ in range(200):
        pre = sample_preshape(T_box, size, rng, cfg)
        seen.add(pre.approach)
        R = pre.T_world_palm[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) > 0.999
        # the grasp centre on the palm face, in the box frame
        centre = pre.T_world_palm @ np.array([PALM_FACE_X, 0.0, GRASP_CENTRE_Z, 1.0])
        local = np.linalg.inv(T_box) @ centre
        palm_x_local = T_box[:3, :3].T @ R[:, 0]
        if pre.approach == "top":
            assert abs(local[2] - (size[2] / 2 + TOP_STANDOFF)) < 1e-9
            np.testing.assert_allclose(palm_x_local, [0, 0, -1], atol=1e-9)  # palm faces down
        else:
            k = pre.face // 2
            assert abs(abs(local[k]) - (size[k] / 2 + SIDE_STANDOFF)) < 1e-9
            assert palm_x_local[k] * np.sign(local[k]) < -0.999  # palm faces the box
        lower, upper = hand_joint_limits().T
        assert np.all(pre.q_hand >= lower) and np.all(pre.q_hand <= upper)
    assert seen == {"top", "side"}


def test_deterministic_for_a_seed():
    T_box, size = _box()
    a = sample_preshape(T_box, size, np.random.default_rng(5))
    b = sample_preshape(T_box, size, np.random.default_rng(5))
    np.testing.assert_array_equal(a.T_world_palm, b.T_world_palm)
    np.testing.assert_array_equal(a.q_hand, b.q_hand)


def test_a_backed_off_preshape_stands_further_back_along_its_approach():
    T_box, size = _box()
    pre = sample_preshape(T_box, size, np.random.default_rng(3))
    assert backed_off(pre, 0.0) is pre
    back = backed_off(pre, 0.03)
    np.testing.assert_array_equal(back.T_world_palm[:3, :3], pre.T_world_palm[:3, :3])
    step = back.T_world_palm[:3, 3] - pre.T_world_palm[:3, 3]
    np.testing.assert_allclose(step, -0.03 * pre.T_world_palm[:3, 0], atol=1e-12)  # palm -x
    np.testing.assert_array_equal(back.q_hand, pre.q_hand)
    assert (back.approach, back.face) == (pre.approach, pre.face)
