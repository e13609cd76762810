"""Smooth time profiles and joint-space paths sampled at the control rate.

Every ramp of the episode (the arm along its path, the squeeze, the lift) starts and stops at
zero speed with the cubic smoothstep ``3 s^2 - 2 s^3`` of the normalised time ``s`` in [0, 1].
Joint vectors are rad; rows are control steps (10 ms at 100 Hz).
"""

from __future__ import annotations

import numpy as np


def smoothstep(s, scale: float = 1.0):
    """``scale s^2 (3 - 2 s)`` of ``s`` (scalar or array) in [0, 1]: 0 -> 0, 1 -> ``scale``,
    zero slope at both ends. (``scale`` multiplies first, so the result rounds the same
    whatever the scale's role: a length along a path or a fraction.)"""
    return scale * s * s * (3 - 2 * s)


def step_times(steps: int) -> np.ndarray:
    """(steps,) normalised times ``k / steps`` of control steps k = 1 .. steps."""
    return np.arange(1, steps + 1) / steps


def ramp(q_from: np.ndarray, q_to: np.ndarray, steps: int) -> np.ndarray:
    """(steps, J) commands on the straight line from ``q_from`` (J,) to ``q_to`` (J,), smoothstep
    timed; the last row is ``q_to`` (up to rounding)."""
    q_from = np.asarray(q_from, dtype=float)
    s = smoothstep(step_times(max(1, steps)))
    return q_from + s[:, None] * (np.asarray(q_to, dtype=float) - q_from)


def along_waypoints(path: np.ndarray, steps: int) -> np.ndarray:
    """(steps, J) commands through waypoints ``path`` (N, J), N >= 2, in ``steps`` control
    steps: row k - 1 sits at ``smoothstep(k / steps)`` of the waypoint parameter, linear between
    waypoints (zero speed at both ends; the last row is ``path[-1]``)."""
    path = np.asarray(path, dtype=float)
    n = len(path) - 1
    rows = []
    for k in range(1, steps + 1):
        u = smoothstep(k / steps) * n
        j = min(int(u), n - 1)
        rows.append(path[j] + (u - j) * (path[j + 1] - path[j]))
    return np.asarray(rows)


def along_arc_length(path: np.ndarray, speed: float, rate_hz: float) -> np.ndarray:
    """(S, J) commands along the piecewise-linear ``path`` (K, J): smoothstep in the path's arc
    length (max-joint metric, rad), mean speed ``speed`` rad/s at ``rate_hz``; a path of no
    length gives its last row only."""
    path = np.asarray(path, dtype=float)
    seg = np.abs(np.diff(path, axis=0)).max(axis=1) if len(path) > 1 else np.zeros(0)
    total = float(seg.sum())
    if total < 1e-9:
        return path[-1:].copy()
    steps = max(2, round(total / speed * rate_hz))
    s = smoothstep(step_times(steps), total)
    knots = np.concatenate([[0.0], np.cumsum(seg)])
    return np.stack([np.interp(s, knots, path[:, j]) for j in range(path.shape[1])], axis=1)
