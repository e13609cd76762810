"""A joint command followed between control steps: the drive's setpoint at every physics step.

A controller commands joint targets once per control period (10 ms at 100 Hz); the simulator
steps several times inside it (3 at 1/300 s). Holding each command for the whole period with
zero target velocity turns a smooth trajectory into a staircase that a stiff servo chases at
the control rate (``shared/reference/execution_forensics.md`` section 2). :class:`JointSetpoint`
instead moves the setpoint linearly from the previous command to the new one over the period,
``q_ref(i) = q_from + (q_to - q_from) i / n`` at physics step i = 1 .. n, and gives the
segment's joint velocity ``(q_to - q_from) / (n dt)`` as the velocity target: a piecewise-linear
position (continuous) with a piecewise-constant velocity. After the period, until the next
command, the setpoint stands at ``q_to`` with zero velocity.

A piecewise-linear setpoint still changes its velocity in steps at the control rate, and a
stiff servo follows a velocity step within one physics step: on a 0.4 m/s^2 lift the palm's
acceleration then peaks at three times that, once per period. When the caller knows the next
command too (a planned path: the arm's approach and lift), :meth:`JointSetpoint.command` takes
it, and the segment becomes a cubic Hermite curve from the current setpoint and velocity to
the new command with the central-difference velocity ``(q_next - q_from) / (2 T)`` there: the
setpoint's velocity is continuous across periods, its acceleration bounded by the path's.

With ``smooth`` False the setpoint is the held command with zero velocity (the stepped drive).
Units: rad, rad/s, s.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


class JointSetpoint:
    """The setpoint of a group of joints between control steps.

    Args:
        substeps: physics steps per control period (n).
        time_step: s, one physics step (dt).
        smooth: interpolate (True) or hold each command (False).
    """

    def __init__(self, substeps: int, time_step: float, smooth: bool = True):
        self.substeps = int(substeps)
        self.time_step = float(time_step)
        self.period = self.substeps * self.time_step
        self.smooth = bool(smooth)
        self._from: np.ndarray | None = None
        self._to: np.ndarray | None = None
        self._v_from: np.ndarray | None = None
        self._v_to: np.ndarray | None = None
        self._k = 0

    @property
    def target(self) -> np.ndarray | None:
        """(J,) rad, the last command (None before the first)."""
        return self._to

    def reset(self, q: ArrayLike) -> None:
        """Stand still at ``q`` (J,) rad (a teleport: no motion from the previous setpoint)."""
        self._from = self._to = np.asarray(q, float).copy()
        self._v_from = self._v_to = np.zeros_like(self._to)
        self._k = self.substeps + 1

    def command(self, q: ArrayLike, q_next: ArrayLike | None = None) -> None:
        """A new command ``q`` (J,) rad, reached at the end of the next control period; the
        motion starts from where the setpoint is now, at its current velocity. ``q_next`` (J,)
        rad, the command after this one when it is known (a planned path): the segment is a
        cubic Hermite curve ending at the central-difference velocity; None: a straight
        segment at constant velocity."""
        q = np.asarray(q, float).copy()
        if self._to is None:
            self._from, self._v_from = q, np.zeros_like(q)
        else:
            self._from, self._v_from = self.position(), self.velocity()
        self._to = q
        if q_next is None:
            self._v_to = None  # straight: the segment's own velocity throughout
        else:
            self._v_to = (np.asarray(q_next, float) - self._from) / (2.0 * self.period)
        self._k = 0

    def _s(self) -> float:
        return min(self._k, self.substeps) / self.substeps

    def position(self) -> np.ndarray:
        """(J,) rad, the setpoint after the physics steps taken since the last command."""
        assert self._to is not None and self._from is not None and self._v_from is not None
        if not self.smooth or self._k >= self.substeps:
            return self._to
        s, T = self._s(), self.period
        if self._v_to is None:
            q: np.ndarray = self._from + (self._to - self._from) * s
            return q
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        return h00 * self._from + h10 * T * self._v_from + h01 * self._to + h11 * T * self._v_to

    def velocity(self) -> np.ndarray:
        """(J,) rad/s, the setpoint's velocity now (zero once a period passed without a
        command, or for the stepped drive)."""
        assert self._to is not None and self._from is not None and self._v_from is not None
        if not self.smooth or self._k > self.substeps:
            return np.zeros_like(self._to)
        if self._v_to is None:
            dq: np.ndarray = (self._to - self._from) / self.period
            return dq
        s, T = self._s(), self.period
        d00, d10 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1
        d01, d11 = -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
        return (d00 * self._from + d01 * self._to) / T + d10 * self._v_from + d11 * self._v_to

    def advance(self) -> tuple[np.ndarray, np.ndarray]:
        """The setpoint ``(q_ref (J,) rad, dq_ref (J,) rad/s)`` for the next physics step."""
        self._k += 1
        assert self._to is not None
        if not self.smooth:
            return self._to, np.zeros_like(self._to)
        return self.position(), self.velocity()
