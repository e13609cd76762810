"""The hand's joint-PD drive (``drive.hand_joint_pd``) against answers known on paper: it holds
a pose under gravity, settles a step, and a finger stopped by a rigid, frictionless stop
presses with the PD's torque ``kp (q_target - q)`` (the contact's moment about the joint axis),
a spring, where the stiff servo presses with its whole cap."""

from dataclasses import replace

import numpy as np
import pybullet as p
import pytest

from stages.sim.config import SimConfig
from stages.sim.world import World

# a collision-free grasp preshape (rad) and the arm pose that holds it over the table
Q_POSE = np.array(
    [-0.238, 0.349, 0.15, 0.15, -0.026, 0.293, 0.15, 0.15, -0.002, 0.139, 0.15, 0.15]
    + [1.36, 0.446, 0.15, 0.15]
)
Q_ARM = np.array([2.012, 1.257, 0.966, -1.78, -1.918, -0.724, 0.461])
INDEX_FLEXOR = 1  # hand joint index 1: the index finger's proximal flexion


def _pd_config(**drive) -> SimConfig:
    cfg = SimConfig()
    return replace(cfg, drive=replace(cfg.drive, hand_joint_pd=True, **drive))


def _hand_world(config: SimConfig) -> World:
    """The robot holding the hand at ``Q_POSE`` over the table (no object)."""
    world = World(config, robot="full")
    world.reset_joints(Q_POSE, Q_ARM)
    return world


def test_joint_pd_holds_its_pose_under_gravity():
    with _hand_world(_pd_config()) as world:
        for _ in range(150):
            world.control_step()
        assert np.abs(world.hand_joint_positions() - Q_POSE).max() < 5e-3


def test_without_gravity_compensation_the_pd_sags_by_gravity_over_kp():
    with _hand_world(_pd_config(hand_gravity_compensation=False)) as world:
        for _ in range(150):
            world.control_step()
        sag = np.abs(world.hand_joint_positions() - Q_POSE).max()
    assert 0.01 < sag < 0.3  # ~0.07 N*m of finger weight on a 0.5 N*m/rad spring


def test_joint_pd_settles_a_step_with_little_overshoot():
    with _hand_world(_pd_config()) as world:
        target = Q_POSE.copy()
        target[[1, 2, 3, 13, 14]] += 0.3
        world.command_positions(target)
        track = []
        for _ in range(100):
            world.control_step()
            track.append(world.hand_joint_positions() - Q_POSE)
    track = np.asarray(track)[:, [1, 2, 3, 13, 14]]
    assert np.abs(track[-1] - 0.3).max() < 0.01
    assert track.max() < 0.3 * 1.2
    assert (track[4] < 0.2).all()  # not a jump: the PD is soft (50 ms in, still on its way)


def _stopped_index_finger(config: SimConfig, push: float, feedforward: float | None = None):
    """The index finger flexed ``push`` rad past a rigid, frictionless sphere that stops its
    fingertip; returns (the flexor's PD torque at rest (N*m), the contacts' moment about the
    flexor's axis (N*m), the total normal force (N)). With ``feedforward`` (N*m), the hand is
    switched to the joint PD mid-run and the flexor is driven by that torque alone (its PD
    stiffness zeroed through full gain matrices), the other joints held."""
    world = _hand_world(config)
    c, robot = world.client, world.robot
    with world:
        flexor = world.hand_joints[INDEX_FLEXOR]
        tip = world.link_index["index_biotac_skin"]
        before = np.array(p.getLinkState(robot, tip, physicsClientId=c)[0])
        bent = Q_POSE.copy()
        bent[INDEX_FLEXOR] += 0.4
        world.reset_joints(bent)
        after = np.array(p.getLinkState(robot, tip, physicsClientId=c)[0])
        world.reset_joints(Q_POSE)
        radius = 0.6 * np.linalg.norm(after - before)  # in the fingertip's way
        shape = p.createCollisionShape(p.GEOM_SPHERE, radius=radius, physicsClientId=c)
        stop = p.createMultiBody(0.0, shape, basePosition=after.tolist(), physicsClientId=c)
        p.changeDynamics(stop, -1, lateralFriction=0.0, spinningFriction=0.0, physicsClientId=c)
        for link in range(p.getNumJoints(robot, physicsClientId=c)):
            p.changeDynamics(
                robot, link, lateralFriction=0.0, spinningFriction=0.0, physicsClientId=c
            )
        target = Q_POSE.copy()
        target[INDEX_FLEXOR] += push
        if feedforward is None:
            world.command_positions(target)
        else:
            world.use_hand_joint_pd()
            kp, kd = world.hand_pd_gains()
            kp[INDEX_FLEXOR] = 0.0
            torque = np.zeros(16)
            torque[INDEX_FLEXOR] = feedforward
            world.command_torques(Q_POSE, torque, (np.diag(kp), np.diag(kd)))
        for _ in range(150):
            world.control_step()
        q = world.hand_joint_positions()
        joint_info = p.getJointInfo(robot, flexor, physicsClientId=c)
        state = p.getLinkState(robot, flexor, physicsClientId=c)
        origin = np.array(state[4])
        R = np.array(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        axis = R @ np.array(joint_info[13])
        moment, normal = 0.0, 0.0
        for contact in p.getContactPoints(robot, stop, physicsClientId=c):
            force = contact[9] * np.array(contact[7])  # on the robot: along the normal on B
            moment += float(np.cross(np.array(contact[5]) - origin, force) @ axis)
            normal += contact[9]
    if feedforward is not None:
        return feedforward, moment, normal
    kp = config.drive.hand_pd_kp_finger[INDEX_FLEXOR]
    return kp * (target[INDEX_FLEXOR] - q[INDEX_FLEXOR]), moment, normal


def test_a_stopped_finger_presses_with_the_pd_torque():
    torque, moment, normal = _stopped_index_finger(_pd_config(), push=0.4)
    assert normal > 0.1  # it touches
    assert torque > 0.02
    assert abs(moment) == pytest.approx(torque, rel=0.15)


def test_a_stopped_finger_presses_in_proportion_to_its_angle_error():
    _, _, weak = _stopped_index_finger(_pd_config(), push=0.3)
    _, _, strong = _stopped_index_finger(_pd_config(), push=0.6)
    assert weak > 0.05
    assert strong / weak > 1.6  # a spring: twice the push past contact, about twice the force


def test_the_stiff_servo_presses_with_its_cap_whatever_the_push():
    cfg = SimConfig()
    _, _, weak = _stopped_index_finger(cfg, push=0.3)
    _, _, strong = _stopped_index_finger(cfg, push=0.6)
    assert strong == pytest.approx(weak, rel=0.1)


def test_a_feedforward_torque_presses_with_exactly_that_torque():
    """Switched from the stiff servo to the joint PD mid-run, a flexor driven by a feedforward
    torque alone presses the stop with that torque (the contacts' moment about its axis)."""
    for feedforward in (0.1, 0.3):
        torque, moment, normal = _stopped_index_finger(SimConfig(), 0.0, feedforward)
        assert normal > 0.3
        assert abs(moment) == pytest.approx(torque, rel=0.1)


def test_torques_and_gains_need_the_joint_pd():
    with _hand_world(SimConfig()) as world:
        assert not world.hand_joint_pd
        with pytest.raises(ValueError, match="joint PD"):
            world.command_torques(Q_POSE, np.zeros(16))
        for _ in range(20):
            world.control_step()
        world.use_hand_joint_pd()  # the switch holds the joints measured now
        assert world.hand_joint_pd
        held = world.hand_joint_positions()
        for _ in range(150):
            world.control_step()
        assert np.abs(world.hand_joint_positions() - held).max() < 5e-3
