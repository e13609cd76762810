"""The shipped URDFs: up to date with the generator, loadable, physically sane; geometry,
inertia and limits only (damping and effort caps are the physics config's)."""

from __future__ import annotations

import numpy as np
import pybullet as p

from stages.resources import data_path
from stages.robot import description as d
from stages.robot import urdf_writer as w


def test_shipped_urdfs_match_the_generator():
    assert data_path("robots", d.HAND_URDF).read_text() == w.hand_urdf(), "run `make urdf`"
    assert data_path("robots", d.ROBOT_URDF).read_text() == w.robot_urdf(), "run `make urdf`"


def test_urdfs_carry_no_damping_and_no_effort_caps(bullet_robot):
    text = data_path("robots", d.ROBOT_URDF).read_text()
    assert "<dynamics" not in text and text.count('effort="0"') == 23
    for i in bullet_robot.joint.values():
        info = p.getJointInfo(bullet_robot.body, i, physicsClientId=bullet_robot.client)
        assert info[6] == 0.0 and info[7] == 0.0 and info[10] == 0.0  # damping, friction, cap


def test_robot_has_the_expected_joints_in_order(bullet_robot):
    revolute = [
        name
        for name, i in sorted(bullet_robot.joint.items(), key=lambda kv: kv[1])
        if p.getJointInfo(bullet_robot.body, i, physicsClientId=bullet_robot.client)[2]
        == p.JOINT_REVOLUTE
    ]
    assert revolute == list(d.ARM_JOINTS + d.HAND_JOINTS)
    for finger in d.FINGERS:
        assert f"{finger}_biotac_surface" in bullet_robot.link
        assert f"{finger}_biotac_skin" in bullet_robot.link


def test_raw_limits_from_the_reference():
    limits = d.hand_joint_limits()
    assert limits.shape == (16, 2)
    np.testing.assert_allclose(limits[0], [-0.57, 0.57])  # index yaw, raw (S1 xacro)
    np.testing.assert_allclose(limits[12], [0.363, 1.496])  # thumb rotation, raw
    np.testing.assert_allclose(limits[15], [-0.262, 1.819])
    np.testing.assert_allclose(d.arm_joint_limits()[:, 1], [2.879, 2.007] * 3 + [2.879])


def test_every_link_has_positive_mass_and_a_valid_inertia():
    arm_links, _ = d.arm_links_and_joints()
    hand_links, _ = d.hand_links_and_joints()
    total_hand = 0.0
    for link in arm_links + hand_links:
        assert link.mass > 0
        _, inertia = w.mass_properties(link)
        eig = np.linalg.eigvalsh(inertia)
        assert np.all(eig > 0), link.name
        # triangle inequality of principal moments (a physical rigid body)
        assert eig[0] + eig[1] >= eig[2] * (1 - 1e-6), link.name
        if link in hand_links:
            total_hand += link.mass
    # palm 0.415 + 3 fingers x 0.1220 + thumb 0.1063 + 4 BioTacs x 0.021 (reference YAML masses)
    assert (
        abs(total_hand - (0.415 + 3 * 0.1220 + 0.1063 + 4 * 0.021)) < 1e-5
    )  # + 4 frame links of 1 mg


def test_biotac_surface_frame_is_the_reference_point_with_outward_normal(bullet_hand):
    """Zero-pose surface points in the palm frame: allegro_right_kinematics.yaml
    zero_pose_biotac_surface_in_palm (M, FK of S3a)."""
    bullet_hand.set(d.HAND_JOINTS, np.zeros(16))
    expected = {
        "index": [0.0127, 0.0592, 0.1552],
        "middle": [0.0127, 0.002, 0.1582],
        "ring": [0.0127, -0.0552, 0.1556],
        "thumb": [-0.0372, 0.1919, -0.0752],
    }
    for finger, point in expected.items():
        T = bullet_hand.link_pose(f"{finger}_biotac_surface")
        np.testing.assert_allclose(T[:3, 3], point, atol=6e-4)
    # fingers: normal points palmar (+x) and slightly back towards the palm (-z)
    normal = bullet_hand.link_pose("index_biotac_surface")[:3, 2]
    assert normal[0] > 0.9 and normal[2] < -0.3
