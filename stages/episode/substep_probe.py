"""What the simulator does between control steps during the lift, sampled at every physics step.

A quantity read once per control step hides what the drives do inside it (a servo chasing a
held target saws at the control rate: ``shared/reference/execution_forensics.md`` section 2).
:class:`LiftProbe` is a substep hook (:meth:`stages.sim.world.World.add_substep_hook`) that
samples, after every physics step of the lift,

- the palm's world position, whose second differences give its acceleration (m/s^2); the
  position is exact, so nothing depends on how an engine reports link velocities;
- for the first ``force_window`` s, the summed normal force of every robot-object contact (N)
  and, where the engine reports contact normals, the contacts' net vertical force on the
  object (N, up positive): the force that holds the object up.

Units m, s, N; frame world (z up).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from stages.robot.description import PALM_LINK

if TYPE_CHECKING:
    from stages.sim.protocol import SimWorld

FORCE_WINDOW = 0.3
"""s of the lift over which the contact forces are sampled (the issue's: the grip takes up the
object's weight there)."""


class LiftProbe:
    """A substep hook sampling the palm and the robot-object contact forces.

    Args:
        world: the world (both engines).
        bodies: the object's body ids.
        force_window: s over which contact forces are sampled.
    """

    def __init__(
        self, world: SimWorld, bodies: Sequence[int], force_window: float = FORCE_WINDOW
    ) -> None:
        self.world = world
        self.bodies = list(bodies)
        self.dt = world.config.physics.time_step
        self.force_samples = max(1, round(force_window / self.dt))
        self.palm: list[np.ndarray] = []
        self.normal_force: list[float] = []
        self.vertical_force: list[float] = []

    def __call__(self) -> None:
        self.palm.append(np.asarray(self.world.link_pose(PALM_LINK).position, float))
        if len(self.normal_force) < self.force_samples:
            contacts = self.world.contact_points(self.bodies)
            self.normal_force.append(float(sum(max(c.normal_force, 0.0) for c in contacts)))
            vertical = 0.0
            for c in contacts:
                normal = c.normal
                if normal is None:
                    vertical = float("nan")
                    break
                # the normal points into the object (robot pushes object along it)
                vertical += c.normal_force * float(normal[2]) + float(c.friction[2])
            self.vertical_force.append(vertical)

    def palm_acceleration(self) -> np.ndarray:
        """(N - 2, 3) m/s^2, the palm's acceleration at every interior physics step."""
        x = np.asarray(self.palm, float)
        if len(x) < 3:
            return np.zeros((0, 3))
        acceleration: np.ndarray = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / self.dt**2
        return acceleration

    def record(self) -> dict[str, Any]:
        """JSON-ready summary: the palm's peak acceleration (norm and vertical, m/s^2), the
        swing (max - min) of the summed normal force and of the vertical holding force over the
        window (N), and the samples taken."""
        a = self.palm_acceleration()
        normal = np.asarray(self.normal_force, float)
        vertical = np.asarray(self.vertical_force, float)

        def swing(x: np.ndarray) -> float | None:
            return float(x.max() - x.min()) if len(x) and np.isfinite(x).all() else None

        return {
            "substeps": len(self.palm),
            "palm_peak_acceleration_mps2": float(np.linalg.norm(a, axis=1).max())
            if len(a)
            else None,
            "palm_peak_vertical_acceleration_mps2": float(np.abs(a[:, 2]).max())
            if len(a)
            else None,
            "normal_force_window_s": len(normal) * self.dt,
            "normal_force_swing_n": swing(normal),
            "normal_force_range_n": [float(normal.min()), float(normal.max())]
            if len(normal)
            else None,
            "vertical_force_swing_n": swing(vertical),
            "vertical_force_range_n": (
                [float(vertical.min()), float(vertical.max())]
                if len(vertical) and np.isfinite(vertical).all()
                else None
            ),
        }
