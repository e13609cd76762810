"""BioTac P_DC model and the contact classifier t(.)."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest
import torch

from stages.robot.kinematics import HandKinematics
from stages.sim.tactile import BioTacArray, BioTacConfig, ContactClassifier
from stages.sim.world import World

TAU_CAP = 0.05  # N*m: effort cap of the pressing joint; at rest against the wall it is the torque


def _press(link: str, point_in_link, joint: int, half_z: float = 0.03, steps: int = 300):
    """Hand fixed in the air, gravity off; a frictionless fixed wall 0.5 mm in front of
    ``point_in_link`` (normal = the link's +x, the pad side); ``joint`` ramps into it with its
    effort capped at TAU_CAP. Returns (world, wall, samples (steps, 4), tared (steps, 4))."""
    T = np.eye(4)
    T[:3, 3] = [0.0, 0.0, 0.5]
    world = World(robot="hand", T_world_palm=T)
    c = world.client
    p.setGravity(0, 0, 0, physicsClientId=c)
    q = np.zeros(16)
    q[12] = 0.363
    world.reset_joints(q)
    L = HandKinematics().link_poses(torch.as_tensor(q))[link][0].numpy()
    point = L[:3, :3] @ np.asarray(point_in_link) + L[:3, 3] + T[:3, 3]
    normal = L[:3, 0]
    half = [0.025, 0.03, half_z]
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
    wall = p.createMultiBody(
        0, shape, -1, (point + normal * (0.0005 + half[0])).tolist(), physicsClientId=c
    )
    p.changeDynamics(wall, -1, lateralFriction=0.0, physicsClientId=c)
    world.hand_efforts[joint] = TAU_CAP
    tare = np.array([world.control_step() for _ in range(20)])
    world.tactile.set_tare(tare)
    raw = []
    for k in range(steps):
        target = q.copy()
        target[joint] = min(1.0, 0.003 * k)  # a slow ramp: the motor saturates against the wall
        world.command_positions(target)
        raw.append(world.control_step())
    raw = np.array(raw)
    return world, wall, raw, np.array([world.tactile.tared(r) for r in raw])


def test_fingertip_press_gives_the_predicted_pdc():
    world, wall, raw, tared = _press("index_link_3", [0.0147, 0.0008, 0.055], joint=3)
    c = world.client
    contacts = p.getContactPoints(world.robot, wall, physicsClientId=c)
    assert contacts and all(ct[3] == world.link_index["index_biotac_skin"] for ct in contacts)
    # the known force: static balance of the capped joint torque about joint 3 (no friction)
    state = p.getLinkState(
        world.robot, world.hand_joints[3], computeForwardKinematics=True, physicsClientId=c
    )
    origin = np.asarray(state[4])
    axis = np.asarray(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)[:, 1]
    forces = np.array([ct[9] for ct in contacts])
    levers = np.array([np.cross(np.asarray(ct[5]) - origin, ct[7]) @ axis for ct in contacts])
    lever = abs((forces * levers).sum() / forces.sum())
    known_force = TAU_CAP / lever  # N
    cfg = BioTacConfig()
    predicted_counts = cfg.gain_pa_per_newton * known_force / cfg.pascal_per_count
    measured_counts = tared[-50:, 0].mean()  # settled: the last 0.5 s
    assert abs(measured_counts - predicted_counts) <= 0.1 * predicted_counts
    assert 0.3 < known_force < 3.0  # a gentle fingertip press, as intended
    assert np.abs(tared[-50:, 1:]).max() <= 3  # the other fingers read only noise
    world.close()


def test_press_on_a_proximal_link_is_invisible():
    world, wall, raw, tared = _press("index_link_1", [0.0098, 0.0, 0.03], joint=1, half_z=0.008)
    contacts = p.getContactPoints(world.robot, wall, physicsClientId=world.client)
    assert sum(ct[9] for ct in contacts) > 0.3  # it really is pressed
    assert {ct[3] for ct in contacts} == {world.link_index["index_link_1"]}
    classifier = ContactClassifier()
    flags = np.array([classifier.update(t) for t in tared])
    assert not flags.any()
    assert np.abs(tared[:, 0]).max() <= 3  # noise only (sigma 0.5 count)
    world.close()


def test_classifier_fires_after_exactly_ten_samples_over_threshold():
    classifier = ContactClassifier()
    over, under = np.full(4, 11.0), np.zeros(4)
    for _ in range(9):
        assert not classifier.update(over).any()
    assert not classifier.update(under).any()  # the run is broken: start again
    for k in range(10):
        flags = classifier.update(np.array([11.0, 11.0, 10.0, 0.0]))
        assert flags[0] == (k == 9)  # fires on the 10th consecutive sample
    assert list(flags) == [True, True, False, False]  # exactly 10 counts is not "over"
    assert classifier.update(under)[0]  # latched


def test_lag_and_quantisation():
    cfg = BioTacConfig(noise_counts=0.0)
    array = BioTacArray(client=-1, robot=-1, skin_links=[0, 1, 2, 3], time_step=1 / 300, config=cfg)
    force = np.array([1.0, 0.0, 0.0, 0.0])
    steps = round(cfg.time_constant * 300)  # one time constant
    for _ in range(steps):
        array.physics_step(force)
    expected = cfg.gain_pa_per_newton * (1 - math.exp(-1.0))
    assert array.pressure[0] == pytest.approx(expected, rel=1e-9)
    counts = array.sample()
    assert counts[0] - cfg.baseline_counts[0] == round(expected / cfg.pascal_per_count)
    assert counts.dtype.kind == "i"
