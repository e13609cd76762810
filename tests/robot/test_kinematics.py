"""FK and Jacobians against PyBullet and finite differences."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stages.robot.description import ARM_JOINTS, FINGERS, HAND_JOINTS, PALM_LINK
from stages.robot.kinematics import HandKinematics, RobotKinematics


@pytest.fixture(scope="module")
def hand():
    return HandKinematics()


@pytest.fixture(scope="module")
def robot():
    return RobotKinematics()


def _random_hand(hand, n, seed):
    g = torch.Generator().manual_seed(seed)
    return hand.lower + (hand.upper - hand.lower) * torch.rand(n, 16, generator=g, dtype=hand.dtype)


def test_fingertips_match_pybullet_for_200_random_joint_vectors(hand, bullet_hand):
    q = _random_hand(hand, 200, seed=1)
    tips = hand.fingertips(q)
    assert tips.points.shape == (200, 4, 3) and tips.frame == "palm"
    worst_point = worst_normal = 0.0
    for b in range(200):
        bullet_hand.set(HAND_JOINTS, q[b].numpy())
        for f, finger in enumerate(FINGERS):
            T = bullet_hand.link_pose(f"{finger}_biotac_surface")
            worst_point = max(worst_point, np.abs(T[:3, 3] - tips.points[b, f].numpy()).max())
            worst_normal = max(worst_normal, np.abs(T[:3, 2] - tips.normals[b, f].numpy()).max())
    assert worst_point < 1e-6
    assert worst_normal < 1e-6
    np.testing.assert_allclose(tips.normals.norm(dim=-1).numpy(), 1.0, atol=1e-9)


def test_world_frame_fingertips_follow_the_palm_pose(hand):
    q = _random_hand(hand, 5, seed=2)
    T = torch.eye(4, dtype=hand.dtype).repeat(5, 1, 1)
    angle = torch.tensor(0.7, dtype=hand.dtype)
    T[:, :2, :2] = torch.stack(
        [torch.stack([angle.cos(), -angle.sin()]), torch.stack([angle.sin(), angle.cos()])]
    )
    T[:, :3, 3] = torch.tensor([0.4, -0.2, 0.9], dtype=hand.dtype)
    palm, world = hand.fingertips(q), hand.fingertips(q, T)
    expected = palm.points @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]
    torch.testing.assert_close(world.points, expected)
    assert world.frame == "world"


def test_jacobians_match_finite_differences(hand):
    q = _random_hand(hand, 20, seed=3)
    J_points, J_normals = hand.fingertip_jacobians(q)
    assert J_points.shape == (20, 4, 3, 16)
    h = 1e-6
    worst = 0.0
    for j in range(16):
        dq = torch.zeros(16, dtype=hand.dtype)
        dq[j] = h
        plus, minus = hand.fingertips(q + dq), hand.fingertips(q - dq)
        fd_points = (plus.points - minus.points) / (2 * h)
        fd_normals = (plus.normals - minus.normals) / (2 * h)
        worst = max(
            worst,
            (fd_points - J_points[..., j]).abs().max().item(),
            (fd_normals - J_normals[..., j]).abs().max().item(),
        )
    assert worst < 1e-4
    # a fingertip depends only on its own finger's joints
    for f in range(4):
        others = [j for j in range(16) if j // 4 != f]
        assert J_points[:, f, :, others].abs().max() == 0


def test_fk_is_differentiable(hand):
    q = _random_hand(hand, 3, seed=4).requires_grad_(True)
    hand.fingertips(q).points.sum().backward()
    assert q.grad is not None and torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0


def test_robot_palm_and_fingertips_match_pybullet(robot, bullet_robot):
    g = torch.Generator().manual_seed(5)
    q_arm = robot.arm_lower + (robot.arm_upper - robot.arm_lower) * torch.rand(
        50, 7, generator=g, dtype=robot.dtype
    )
    q_hand = _random_hand(robot.hand, 50, seed=6)
    T_palm = robot.palm_pose(q_arm)
    tips = robot.fingertips(q_arm, q_hand)
    for b in range(50):
        bullet_robot.set(ARM_JOINTS + HAND_JOINTS, torch.cat([q_arm[b], q_hand[b]]).numpy())
        np.testing.assert_allclose(bullet_robot.link_pose(PALM_LINK), T_palm[b].numpy(), atol=1e-6)
        for f, finger in enumerate(FINGERS):
            T = bullet_robot.link_pose(f"{finger}_biotac_surface")
            np.testing.assert_allclose(T[:3, 3], tips.points[b, f].numpy(), atol=1e-6)


def test_zero_pose_palm_matches_the_reference(robot):
    """kuka_arm_kinematics.yaml: zero_pose_palm_in_lbr4_base_link (M, K1b at q = 0)."""
    T = robot.palm_pose(torch.zeros(7), world=False)[0]
    np.testing.assert_allclose(T[:3, 3].numpy(), [-0.00641, -0.0015, 1.36201], atol=1e-4)
    # palm z = flange z = base z at q = 0: fingers point up
    np.testing.assert_allclose(T[:3, 2].numpy(), [0, 0, 1], atol=1e-6)


def test_wrong_shape_is_rejected(hand):
    with pytest.raises(ValueError, match=r"\(B, 16\)"):
        hand.fingertips(torch.zeros(15))


# --------------------------------------------------------------------------------------------
# points on links (link_frames, point_set, link_points)


def test_link_frames_match_pybullet(hand, bullet_hand):
    q = _random_hand(hand, 50, seed=7)
    frames = hand.link_frames(q)
    assert frames.shape == (50, 4, 4, 4, 4)
    worst = 0.0
    for b in range(50):
        bullet_hand.set(HAND_JOINTS, q[b].numpy())
        for f, finger in enumerate(FINGERS):
            for k in range(4):
                T = bullet_hand.link_pose(f"{finger}_link_{k}")
                worst = max(worst, np.abs(T - frames[b, f, k].numpy()).max())
    assert worst < 1e-6


def test_link_points_on_fixed_children_match_the_fingertips(hand):
    """A point at the origin of ``<finger>_biotac_surface`` is the fingertip point: same
    position and Jacobian as :meth:`fingertips` / :meth:`fingertip_jacobians`."""
    q = _random_hand(hand, 10, seed=8)
    surfaces = [f"{finger}_biotac_surface" for finger in FINGERS]
    points = hand.point_set(surfaces, np.zeros((4, 3)))
    assert points.link.tolist() == [3, 3, 3, 3] and points.finger.tolist() == [0, 1, 2, 3]
    at = hand.link_points(q, points)
    J_tips, _ = hand.fingertip_jacobians(q)
    torch.testing.assert_close(at.points, hand.fingertips(q).points, atol=1e-12, rtol=0)
    torch.testing.assert_close(at.jacobians, J_tips, atol=1e-12, rtol=0)


def test_link_point_jacobians_match_finite_differences(hand):
    q = _random_hand(hand, 10, seed=9)
    g = np.random.default_rng(9)
    names = [f"{finger}_{link}" for finger in FINGERS for link in ("link_1", "link_2", "link_3")]
    names += [f"{finger}_biotac_skin" for finger in FINGERS]
    points = hand.point_set(names, g.uniform(-0.02, 0.05, (len(names), 3)))
    at = hand.link_points(q, points)
    assert at.points.shape == (10, len(names), 3)
    assert at.jacobians.shape == (10, len(names), 3, 16)
    h, worst = 1e-6, 0.0
    for j in range(16):
        dq = torch.zeros(16, dtype=hand.dtype)
        dq[j] = h
        plus = hand.link_points(q + dq, points, jacobians=False).points
        minus = hand.link_points(q - dq, points, jacobians=False).points
        worst = max(worst, ((plus - minus) / (2 * h) - at.jacobians[..., j]).abs().max().item())
    assert worst < 1e-8
    # a point moves only with its own finger's joints up to its link
    for k in range(len(names)):
        f, link = int(points.finger[k]), int(points.link[k])
        moving = set(range(4 * f, 4 * f + link + 1))
        still = [j for j in range(16) if j not in moving]
        assert at.jacobians[:, k, :, still].abs().max() == 0


def test_point_set_subset_and_bad_links(hand):
    points = hand.point_set(["index_link_2", "thumb_biotac_skin"], [[0, 0, 0.01], [0, 0, 0.03]])
    one = points.subset([1])
    assert len(one) == 1 and one.names == ("thumb_biotac_skin",) and int(one.finger[0]) == 3
    torch.testing.assert_close(one.local, points.local[1:])
    with pytest.raises(ValueError, match="finger joint"):
        hand.point_set([PALM_LINK], np.zeros((1, 3)))
    with pytest.raises(ValueError, match="no link"):
        hand.point_set(["index_link_9"], np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"\(K, 3\)"):
        hand.point_set(["index_link_2"], np.zeros((2, 3)))


def test_one_pass_fingertips_match_the_serial_chains():
    """The vectorised FK (one pass over the four fingers) and its closed-form Jacobians equal
    pytorch-kinematics' per-finger serial chains to rounding, at any batch size."""
    hand = HandKinematics()
    generator = torch.Generator().manual_seed(3)
    for batch in (1, 7):
        u = torch.rand(batch, 16, dtype=hand.dtype, generator=generator)
        q = hand.lower + (hand.upper - hand.lower) * u
        torch.testing.assert_close(
            hand.fingertip_frames(q), hand.fingertip_frames_reference(q), atol=1e-13, rtol=0
        )
        for new, old in zip(
            hand.fingertip_jacobians(q), hand.fingertip_jacobians_reference(q), strict=True
        ):
            torch.testing.assert_close(new, old, atol=1e-13, rtol=0)


def test_one_pass_link_poses_match_the_tree_fk():
    hand = HandKinematics()
    u = torch.rand(5, 16, dtype=hand.dtype, generator=torch.Generator().manual_seed(4))
    q = hand.lower + (hand.upper - hand.lower) * u
    fast, reference = hand.link_poses(q), hand.link_poses_reference(q)
    assert list(fast) == list(reference)
    for name in fast:
        torch.testing.assert_close(fast[name], reference[name], atol=1e-13, rtol=0)
