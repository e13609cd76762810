"""Measurements of a grasp in the simulated world: which links touch the object, where each
BioTac skin touches it, how hard, and the friction margin against the object's weight.

All from PyBullet's contact points of the last physics step (``getContactPoints``: position on
the robot link, world frame, m; normal force, N). Finger order: index, middle, ring, thumb.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

from stages.robot.description import SKIN_LINKS

GRAVITY = 9.81
"""m/s^2."""


@dataclass(frozen=True)
class SkinContacts:
    """Per finger: ``touching`` (4,) bool, ``points`` (4, 3) m world (force-weighted mean of the
    skin's contact points; NaN where it does not touch), ``normal_force`` (4,) N (sum over the
    skin's contact points)."""

    touching: np.ndarray
    points: np.ndarray
    normal_force: np.ndarray


def skin_contact_state(world, bodies) -> SkinContacts:
    """Where and how hard each BioTac skin touches any of ``bodies`` now."""
    touching = np.zeros(4, bool)
    points = np.full((4, 3), np.nan)
    force = np.zeros(4)
    for f, skin in enumerate(SKIN_LINKS):
        hits = [
            hit
            for body in bodies
            for hit in p.getContactPoints(
                world.robot, body, linkIndexA=world.link_index[skin], physicsClientId=world.client
            )
        ]
        if not hits:
            continue
        touching[f] = True
        weights = np.array([max(hit[9], 0.0) for hit in hits])
        where = np.array([hit[5] for hit in hits])
        total = weights.sum()
        points[f] = (weights[:, None] * where).sum(0) / total if total > 0 else where.mean(0)
        force[f] = float(weights.sum())
    return SkinContacts(touching, points, force)


def links_touching(world, bodies) -> list[str]:
    """Names of the robot links touching any of ``bodies`` now (sorted)."""
    names = {index: name for name, index in world.link_index.items()}
    hit = {
        names.get(c[3], str(c[3]))
        for body in bodies
        for c in p.getContactPoints(world.robot, body, physicsClientId=world.client)
    }
    return sorted(hit)


def object_mass(world, bodies) -> float:
    """kg, the summed mass of the object's bodies (every link)."""
    total = 0.0
    for body in bodies:
        for link in range(-1, p.getNumJoints(body, physicsClientId=world.client)):
            total += p.getDynamicsInfo(body, link, physicsClientId=world.client)[0]
    return total


def object_friction(world, bodies) -> float:
    """The object's lateral friction coefficient (its base link's; PyBullet multiplies it with
    the skin's for a contact pair)."""
    return float(p.getDynamicsInfo(bodies[0], -1, physicsClientId=world.client)[1])


def grip_margin(normal_force: np.ndarray, friction: float, mass: float) -> float:
    """``mu * sum(N) / (m g)``: the Coulomb friction the skins could give over the object's
    weight (>= 1 is necessary, not sufficient, to hold it against gravity)."""
    weight = mass * GRAVITY
    return float(friction * np.sum(normal_force) / weight) if weight > 0 else math.inf


def plan_error_mm(planned_points: np.ndarray | None, actual: SkinContacts) -> list[float | None]:
    """(4,) mm from each planned contact point (4, 3) m world to where that finger's skin
    touches (None where it does not, or without a plan)."""
    if planned_points is None:
        return [None] * 4
    planned = np.asarray(planned_points, float)
    return [
        float(1e3 * np.linalg.norm(actual.points[f] - planned[f])) if actual.touching[f] else None
        for f in range(4)
    ]
