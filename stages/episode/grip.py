"""Measurements of a grasp in the simulated world: the object's mass and friction, the friction
margin against its weight, how hard the table pushes on the object (the table load), and how far
the skins touch from the planned contact points (the contacts themselves:
:mod:`stages.episode.contacts`). Finger order: index, middle, ring, thumb.
"""

from __future__ import annotations

import math

import numpy as np

from stages.episode.contacts import SkinContacts

GRAVITY = 9.81
"""m/s^2."""


def object_mass(world, bodies) -> float:
    """kg, the summed mass of the object's bodies (every link)."""
    return world.object_mass(bodies)


def object_friction(world, bodies) -> float:
    """The object's lateral friction coefficient (the pair's is the skin's times this)."""
    return world.object_friction(bodies)


def grip_margin(normal_force: np.ndarray, friction: float, mass: float) -> float:
    """``mu * sum(N) / (m g)``: the Coulomb friction the skins could give over the object's
    weight (>= 1 is necessary, not sufficient, to hold it against gravity)."""
    weight = mass * GRAVITY
    return float(friction * np.sum(normal_force) / weight) if weight > 0 else math.inf


def table_load(world, bodies, mass: float) -> float:
    """The table's push on the object now over its weight: the summed normal force (N) of the
    table's contact points on ``bodies`` / (``mass`` kg * g). 1 for an object resting on the
    table alone; above 1 when the hand presses it into the table, whose extra push then vanishes
    at lift-off, so the grip's net force acts on the object alone; 0 once it is off the table."""
    force = world.table_force(bodies)
    weight = mass * GRAVITY
    return float(force / weight) if weight > 0 else math.nan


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
