"""Measurements of a grasp in the simulated world: the object's mass and friction, the friction
margin against its weight, how hard the table pushes on the object (the table load), the weight
the contacts could hold (:func:`holdable_weight_mg`, :func:`strength_bound_mg`: diagnostics,
never inputs to the robot), and how far the skins touch from the planned contact points (the
contacts themselves: :mod:`stages.episode.contacts`). Finger order: index, middle, ring, thumb.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from stages.episode.contacts import SkinContacts

if TYPE_CHECKING:
    from stages.geometry.sdf import SignedDistance
    from stages.objects.model import SpawnedObject
    from stages.robot.kinematics import HandKinematics
    from stages.sim.protocol import SimWorld

GRAVITY = 9.81
"""m/s^2."""


def object_mass(world: SimWorld, bodies: Sequence[int]) -> float:
    """kg, the summed mass of the object's bodies (every link)."""
    return world.object_mass(bodies)


def object_friction(world: SimWorld, bodies: Sequence[int]) -> float:
    """The object's lateral friction coefficient (the pair's is the skin's times this)."""
    return world.object_friction(bodies)


def grip_margin(normal_force: np.ndarray, friction: float, mass: float) -> float:
    """``mu * sum(N) / (m g)``: the Coulomb friction the skins could give over the object's
    weight (>= 1 is necessary, not sufficient, to hold it against gravity)."""
    weight = mass * GRAVITY
    return float(friction * np.sum(normal_force) / weight) if weight > 0 else math.inf


def table_load(world: SimWorld, bodies: Sequence[int], mass: float) -> float:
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


def _centre_of_mass(world: SimWorld, spawned: SpawnedObject) -> np.ndarray:
    """(3,) m world, the object's true centre of mass (mass-weighted over its bodies)."""
    centres = np.array([spawned.T_world_com(i)[:3, 3] for i in range(len(spawned.body_ids))])
    if len(centres) == 1:
        only: np.ndarray = centres[0]
        return only
    masses = np.array([world.object_mass([b]) for b in spawned.body_ids])
    centre: np.ndarray = (masses[:, None] * centres).sum(axis=0) / masses.sum()
    return centre


def holdable_weight_mg(
    world: SimWorld, spawned: SpawnedObject, friction: float, mass: float
) -> float | None:
    """The weight, in units of the object's m g, that the simulator's robot-object contacts now
    could hold against gravity without the table: the LP of
    :func:`stages.geometry.gravity_hold.holdable_weight` over every contact point with its
    engine normal, friction ``friction`` (the pair's), each normal force at most the one
    measured, torsion the skins' spinning friction. A diagnostic for the report, never an input
    to the robot; None where the engine reports no normals."""
    from stages.geometry.gravity_hold import holdable_weight

    contacts = [c for c in world.contact_points(list(spawned.body_ids)) if c.normal_force > 0]
    if not contacts:
        return 0.0
    if any(c.normal is None for c in contacts):
        return None
    weight = mass * GRAVITY
    held = holdable_weight(
        np.array([c.position for c in contacts]),
        -np.array([c.normal for c in contacts]),
        _centre_of_mass(world, spawned),
        friction,
        np.array([c.normal_force for c in contacts]),
        torsion=world.config.robot_contact.skin_spinning_friction,
    )
    return float(held / weight) if weight > 0 else None


def strength_bound_mg(
    plan: Any,
    T_world_palm: np.ndarray,
    hand_kinematics: HandKinematics,
    world: SimWorld,
    spawned: SpawnedObject,
    friction: float,
    mass: float,
    sdf: SignedDistance | None,
) -> float | None:
    """The weight, in units of m g, that the planned contacts could hold with the hand at full
    strength: the LP of :func:`stages.geometry.gravity_hold.holdable_weight` at the planned
    fingertip points of ``q_target`` (world, measured palm pose), along the inward normals of
    the SDF^ the plan was made on (``sdf``, world; the pad normals without one), each normal
    force at most the largest the finger's joint caps push along the pad normal there
    (``min_j cap / |(J^T n)_j|``). Below 1 the grasp is strength-limited whatever the
    execution. ``plan``: the episode's plan (its ``q_target`` (16,) rad is read)."""
    import torch

    from stages.geometry.gravity_hold import holdable_weight

    q = torch.as_tensor(np.asarray(plan.q_target, float), dtype=hand_kinematics.dtype)
    tips = hand_kinematics.fingertips(q)
    points = tips.points[0].numpy()  # (4, 3) palm
    normals = tips.normals[0].numpy()  # outward pad normals = into the object
    J = hand_kinematics.fingertip_jacobians(q)[0][0].numpy()  # (4, 3, 16)
    cap = world.config.drive.hand_effort
    bounds = np.zeros(4)
    for f in range(4):
        lever = np.abs(J[f].T @ normals[f])[4 * f : 4 * f + 4]
        bounds[f] = cap / max(float(lever.max()), 1e-9)
    R, t = T_world_palm[:3, :3], T_world_palm[:3, 3]
    points_world, inward = points @ R.T + t, normals @ R.T
    if sdf is not None:
        gradients = sdf.query(points_world).gradients
        lengths = np.linalg.norm(gradients, axis=1)
        if np.isfinite(gradients).all() and (lengths > 1e-9).all():
            inward = -gradients / lengths[:, None]
    weight = mass * GRAVITY
    held = holdable_weight(
        points_world,
        inward,
        _centre_of_mass(world, spawned),
        friction,
        bounds,
        torsion=world.config.robot_contact.skin_spinning_friction,
    )
    return float(held / weight) if weight > 0 else None
