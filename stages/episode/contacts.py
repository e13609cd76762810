"""Contact queries between the robot and the object's bodies: which links touch it, where each
BioTac skin touches it and how hard.

All from the world's contact points of the last physics step
(:meth:`stages.sim.protocol.SimWorld.contact_points`, either engine's: position, world frame, m;
normal force, N; friction force vector, N). Finger order: index, middle, ring, thumb.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stages.robot.description import SKIN_LINKS

if TYPE_CHECKING:
    from stages.sim.protocol import SimWorld


@dataclass(frozen=True)
class SkinContacts:
    """Per finger: ``touching`` (4,) bool, ``points`` (4, 3) m world (force-weighted mean of the
    skin's contact points; NaN where it does not touch), ``normal_force`` (4,) N (sum over the
    skin's contact points), ``friction_force`` (4,) N (the length of the summed friction force
    vectors of the skin's contact points: Bullet's two lateral friction impulses per point along
    its two friction directions)."""

    touching: np.ndarray
    points: np.ndarray
    normal_force: np.ndarray
    friction_force: np.ndarray

    def friction_use(self, friction: float) -> list[float | None]:
        """(4,) per touching finger: friction force / (``friction`` x normal force), the share
        of its Coulomb cone the contact uses (1: at the cone's edge, about to slide); None
        where it does not touch or presses with no force."""
        return [
            float(self.friction_force[f] / (friction * self.normal_force[f]))
            if self.touching[f] and self.normal_force[f] > 0 and friction > 0
            else None
            for f in range(4)
        ]


def skin_contact_state(world: SimWorld, bodies: Sequence[int]) -> SkinContacts:
    """Where and how hard each BioTac skin touches any of ``bodies`` now."""
    touching = np.zeros(4, bool)
    points = np.full((4, 3), np.nan)
    force = np.zeros(4)
    tangential = np.zeros(4)
    for f, skin in enumerate(SKIN_LINKS):
        hits = world.contact_points(bodies, link=skin)
        if not hits:
            continue
        touching[f] = True
        weights = np.array([max(hit.normal_force, 0.0) for hit in hits])
        where = np.array([hit.position for hit in hits])
        total = weights.sum()
        points[f] = (weights[:, None] * where).sum(0) / total if total > 0 else where.mean(0)
        force[f] = float(weights.sum())
        tangential[f] = float(np.linalg.norm(sum(hit.friction for hit in hits)))
    return SkinContacts(touching, points, force, tangential)


def links_touching(world: SimWorld, bodies: Sequence[int]) -> list[str]:
    """Names of the robot links touching any of ``bodies`` now (sorted)."""
    return sorted({hit.link for hit in world.contact_points(bodies)})


def skin_contacts(world: SimWorld, bodies: Sequence[int]) -> list[bool]:
    """(4,) per finger: its BioTac skin link touches any of ``bodies`` now."""
    flags: list[bool] = skin_contact_state(world, bodies).touching.tolist()
    return flags


def touching(world: SimWorld, bodies: Sequence[int]) -> bool:
    """Any robot link touches any of ``bodies`` now."""
    return bool(world.contact_points(bodies))
