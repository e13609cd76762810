"""Equal-duration finger trajectories (paper §IV-C): time-optimal per finger, then stretched.

Each finger (four joints, Allegro order: index 0-3, middle 4-7, ring 8-11, thumb 12-15) moves on
the straight joint-space line from the preshape ``q_start`` to the contact plan ``q_goal``. Its
time-optimal parametrisation under joint velocity and acceleration bounds comes from TOPP-RA
(``toppra``; the paper uses Kunz & Stilman's method, which gives the same optimum on a straight
path: a trapezoidal or triangular speed profile). The faster fingers are then slowed by uniform
time scaling, ``q_f(t) = path_f(t * T_f / T)``, so that all four arrive together at
``T = max_f T_f`` (scaling by ``T_f / T <= 1`` keeps velocities and accelerations within their
bounds). The result is sampled at the control rate.

Limits: the URDF's 7 rad/s (reference S1) is a nominal value, not a motor specification, and no
acceleration limit is given anywhere. :class:`FingerLimits` therefore holds an ESTIMATE chosen
for tactile closing: the classifier needs 10 samples (0.1 s) plus the 50 ms sensor lag to fire,
so at 0.6 rad/s a finger runs on about 0.09 rad (a few mm at the tip) after touching.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.errors import InputError
from stages.robot.description import hand_joint_limits
from stages.robot.joints import JOINTS_PER_FINGER

MIN_MOTION = 1e-6
"""rad; a finger whose joints move less than this stands still (duration 0)."""


@dataclass(frozen=True)
class FingerLimits:
    """Joint velocity (rad/s) and acceleration (rad/s^2) bounds of the closing trajectories.

    ESTIMATES (see the module docstring): 0.6 rad/s, well under the URDF's 7 rad/s, and
    3 rad/s^2 (0.2 s to full speed).
    """

    velocity: float = 0.6
    """rad/s, the fastest a finger joint moves on a planned trajectory."""
    acceleration: float = 3.0
    """rad/s^2, the largest joint acceleration on a planned trajectory."""

    def validate(self) -> FingerLimits:
        if not (self.velocity > 0 and self.acceleration > 0):
            raise InputError(
                f"finger limits must be positive, got velocity {self.velocity}, "
                f"acceleration {self.acceleration}"
            )
        return self


@dataclass(frozen=True)
class FingerTrajectory:
    """The four fingers' equal-duration trajectories, sampled at ``rate_hz``.

    ``waypoints`` (K, 16) rad: row k is the commanded hand configuration at time
    ``k / rate_hz`` s (row 0 is ``q_start``, row K-1 is ``q_goal`` at ``duration``);
    ``duration`` s is the slowest finger's time-optimal duration rounded up to a whole control
    step; ``finger_durations`` (4,) s are each finger's own time-optimal durations.
    """

    waypoints: np.ndarray
    duration: float
    finger_durations: np.ndarray
    rate_hz: float

    @property
    def steps(self) -> int:
        """K - 1: control steps from start to goal."""
        return len(self.waypoints) - 1


def _time_optimal_line(
    q0: np.ndarray, q1: np.ndarray, limits: FingerLimits
) -> tuple[float, object | None]:
    """Time-optimal rest-to-rest motion along the line ``q0 -> q1`` (4,) rad.

    Returns ``(duration s, trajectory)`` with ``trajectory(t) -> (4,)`` (toppra's), or
    ``(0.0, None)`` when the finger does not move.
    """
    from stages.quiet import defer_pyplot

    defer_pyplot()  # toppra imports pyplot for its plots: not loaded unless something draws
    import toppra
    import toppra.algorithm
    import toppra.constraint

    if np.max(np.abs(q1 - q0)) < MIN_MOTION:
        return 0.0, None
    n = len(q0)
    path = toppra.SplineInterpolator([0.0, 1.0], np.stack([q0, q1]))
    v = np.tile([-limits.velocity, limits.velocity], (n, 1))
    a = np.tile([-limits.acceleration, limits.acceleration], (n, 1))
    instance = toppra.algorithm.TOPPRA(
        [
            toppra.constraint.JointVelocityConstraint(v),
            toppra.constraint.JointAccelerationConstraint(a),
        ],
        path,
        gridpoints=np.linspace(0.0, 1.0, 201),
        parametrizer="ParametrizeConstAccel",
    )
    trajectory = instance.compute_trajectory(0.0, 0.0)
    if trajectory is None:  # pragma: no cover - a straight line with box limits always solves
        raise RuntimeError("toppra found no parametrisation of a finger line")
    return float(trajectory.duration), trajectory


def _via_lines(
    q0: np.ndarray, q_via: np.ndarray, q1: np.ndarray, limits: FingerLimits
) -> tuple[float, object | None]:
    """Two time-optimal rest-to-rest lines ``q0 -> q_via -> q1`` (4,) rad, one after the other:
    ``(duration s, trajectory)`` with ``trajectory(t) -> (..., 4)`` (``(0.0, None)`` when the
    finger does not move)."""
    first, second = _time_optimal_line(q0, q_via, limits), _time_optimal_line(q_via, q1, limits)
    d1, d2 = first[0], second[0]
    if d1 + d2 == 0.0:
        return 0.0, None

    def trajectory(t):
        t = np.asarray(t, float)
        a = (
            np.broadcast_to(q_via, (*t.shape, 4))
            if first[1] is None
            else first[1](np.minimum(t, d1))
        )
        b = (
            np.broadcast_to(q1, (*t.shape, 4))
            if second[1] is None
            else second[1](np.clip(t - d1, 0.0, d2))
        )
        return np.where((t <= d1)[..., None], a, b)

    return d1 + d2, trajectory


def plan_finger_trajectories(
    q_start: np.ndarray,
    q_goal: np.ndarray,
    limits: FingerLimits | None = None,
    rate_hz: float = 100.0,
    via: dict[int, np.ndarray] | None = None,
) -> FingerTrajectory:
    """Equal-duration time-optimal trajectories from ``q_start`` to ``q_goal`` (16,) rad.

    Both are clipped onto the joint limits first. The returned waypoints (K, 16) start at
    ``q_start`` and end exactly at ``q_goal``; K >= 2 (a hand that does not move gets one step).
    ``via``: finger index -> (4,) rad, a via point that finger passes through, at rest (two
    straight, time-optimal rest-to-rest segments; :mod:`stages.control.table_clear_closing`
    uses it to keep a closing off the table).
    """
    limits = (limits or FingerLimits()).validate()
    q_start = np.asarray(q_start, dtype=float).reshape(-1)
    q_goal = np.asarray(q_goal, dtype=float).reshape(-1)
    if q_start.shape != (16,) or q_goal.shape != (16,):
        raise InputError(f"hand joints must have 16 values, got {q_start.shape}, {q_goal.shape}")
    if not (np.isfinite(q_start).all() and np.isfinite(q_goal).all()):
        raise InputError("hand joints for the finger trajectories must be finite")
    lower, upper = hand_joint_limits().T
    q_start, q_goal = np.clip(q_start, lower, upper), np.clip(q_goal, lower, upper)
    fingers = [slice(JOINTS_PER_FINGER * f, JOINTS_PER_FINGER * (f + 1)) for f in range(4)]
    via = via or {}
    solved = [
        _time_optimal_line(q_start[s], q_goal[s], limits)
        if f not in via
        else _via_lines(q_start[s], np.clip(via[f], lower[s], upper[s]), q_goal[s], limits)
        for f, s in enumerate(fingers)
    ]
    durations = np.array([d for d, _ in solved])
    dt = 1.0 / rate_hz
    steps = max(1, int(np.ceil(durations.max() / dt - 1e-9)))
    duration = steps * dt
    times = np.arange(steps + 1) * dt
    waypoints = np.empty((steps + 1, 16))
    for s, (d, trajectory) in zip(fingers, solved, strict=True):
        if trajectory is None:
            waypoints[:, s] = q_start[s]
            continue
        # uniform time scaling: the finger's own time runs at d / duration of the common clock
        local = np.clip(times * (d / duration), 0.0, d)
        waypoints[:, s] = trajectory(local)
        waypoints[-1, s] = q_goal[s]
    waypoints[0] = q_start
    return FingerTrajectory(np.clip(waypoints, lower, upper), duration, durations, rate_hz)
