"""The drives' setpoint between control steps (stages/sim/setpoint.py) and what it does to a
lift measured at every physics step."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from stages.geometry.interpolation import along_waypoints
from stages.sim.setpoint import JointSetpoint

N, DT = 3, 1.0 / 300.0


def _follow(setpoint: JointSetpoint, rows: np.ndarray, lookahead: bool) -> np.ndarray:
    out = []
    for k, row in enumerate(rows):
        nxt = rows[min(k + 1, len(rows) - 1)] if lookahead else None
        setpoint.command(row, nxt)
        out += [setpoint.advance()[0].copy() for _ in range(N)]
    return np.asarray(out)


def test_each_command_is_reached_at_the_end_of_its_period():
    rows = along_waypoints(np.array([[0.0, 1.0], [0.3, -0.2]]), 40)
    for lookahead in (False, True):
        sp = JointSetpoint(N, DT)
        sp.reset(np.array([0.0, 1.0]))
        x = _follow(sp, rows, lookahead)
        np.testing.assert_allclose(x[N - 1 :: N], rows, atol=1e-12)


def test_linear_segments_saw_and_lookahead_segments_keep_the_path_acceleration():
    """A 0.15 m smoothstep lift in 1.5 s has a peak acceleration of 6 h / T^2 = 0.4 m/s^2. A
    straight setpoint changes velocity once a period (the acceleration seen per physics step is
    n times the mean); the C1 one keeps the path's."""
    rows = along_waypoints(np.array([[0.0], [0.15]]), 150)
    peaks = {}
    for lookahead in (False, True):
        sp = JointSetpoint(N, DT)
        sp.reset(np.zeros(1))
        x = np.concatenate([[[0.0]], _follow(sp, rows, lookahead)])[:, 0]
        peaks[lookahead] = np.abs(np.diff(x, 2)).max() / DT**2
    assert peaks[False] > 1.0  # ~ 3 x 0.4
    assert peaks[True] < 0.5  # the path's 0.4, its first period starting from rest


def test_the_stepped_drive_holds_each_command_with_zero_velocity():
    sp = JointSetpoint(N, DT, smooth=False)
    sp.reset(np.zeros(2))
    sp.command(np.ones(2))
    q, dq = sp.advance()
    np.testing.assert_array_equal(q, np.ones(2))
    np.testing.assert_array_equal(dq, np.zeros(2))


def test_velocity_is_continuous_across_periods_with_lookahead():
    rows = along_waypoints(np.array([[0.0], [0.5]]), 60)
    sp = JointSetpoint(N, DT)
    sp.reset(np.zeros(1))
    v = []
    for k, row in enumerate(rows):
        sp.command(row, rows[min(k + 1, len(rows) - 1)])
        v += [sp.advance()[1][0] for _ in range(N)]
    path_peak = 6 * 0.5 / 0.6**2  # rad/s^2, smoothstep of 0.5 rad in 0.6 s
    assert np.abs(np.diff(v)).max() < 1.5 * path_peak * DT  # no jump at the period boundaries


@pytest.mark.parametrize("smooth", [True, False])
def test_a_planned_lift_measured_per_physics_step(smooth):
    """The whole robot lifts its palm 15 cm in 1.5 s (the episode's lift): with the smooth
    drive the palm's acceleration, sampled at every physics step, stays under 1 m/s^2; the
    stepped drive (a new target every 10 ms, zero target velocity) saws well above it."""
    from stages.episode.engine import with_next
    from stages.episode.substep_probe import LiftProbe
    from stages.robot.kinematics import shared_robot_kinematics
    from stages.robot.lift import plan_lift
    from stages.sim.config import SimConfig
    from stages.sim.world import World

    config = SimConfig()
    config = replace(config, drive=replace(config.drive, smooth_targets=smooth))
    q_arm = np.array([0.0, 0.6, 0.0, -1.2, 0.0, 0.9, 0.0])
    kin = shared_robot_kinematics()
    lift = plan_lift(q_arm, 0.15, kin)
    assert lift.reachable[0]
    with World(config, robot="full") as world:
        q_hand = world.hand_joint_positions()
        world.reset_joints(q_hand, q_arm)
        for _ in range(30):
            world.command_positions(q_hand, q_arm, arm_next=q_arm)
            world.control_step()
        probe = LiftProbe(world, [world.table])
        world.add_substep_hook(probe)
        for row, nxt in with_next(along_waypoints(lift.q_arm[0], 150)):
            world.command_positions(q_hand, row, arm_next=nxt)
            world.control_step()
        world.remove_substep_hook(probe)
    peak = probe.record()["palm_peak_acceleration_mps2"]
    if smooth:
        assert peak < 1.0
    else:
        assert peak > 2.0
