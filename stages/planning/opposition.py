"""Whether planned fingertip contacts oppose each other: the thumb against a virtual finger.

A precision grasp of the Allegro squeezes the object between the thumb and the fingers. Treat
the fingers in contact as one *virtual finger* (Arbib, Iberall & Lyons 1985) at the centroid of
their contact points, pushing along the mean of their inward surface normals. Two contacts with
Coulomb friction mu hold the object against any disturbance (force closure) when the segment
that joins them lies inside both friction cones (Nguyen 1988): the angle between each contact's
inward normal and the direction to the other contact is below ``atan(mu)``.

:func:`opposition_angle` gives the larger of those two angles (deg); a plan is *opposed* when it
is below :func:`friction_cone_deg` of the pair's friction. Frames: any one frame for points and
normals (world in the planners); units m and deg.
"""

from __future__ import annotations

import math

import numpy as np

PLANNING_FRICTION = 0.8
"""The skin-object friction coefficient the planner assumes: the BioTac skin's FE-calibrated
0.78 (``shared/reference/biotac_ycb_contact_facts.md`` [S5]) rounded as the physics config's
``skin_lateral_friction`` (the objects' own coefficient, 1.0, multiplies it)."""


def friction_cone_deg(mu: float = PLANNING_FRICTION) -> float:
    """deg; the half-angle ``atan(mu)`` of a Coulomb friction cone."""
    return math.degrees(math.atan(mu))


def opposition_angle(
    points: np.ndarray, outward_normals: np.ndarray, thumb: int = 3, fingers=(0, 1, 2)
) -> float:
    """deg; the larger of the angles between the thumb's inward normal and the direction to the
    virtual finger, and between the virtual finger's inward normal and the direction to the
    thumb. ``points`` (4, 3) m contact points; ``outward_normals`` (4, 3) the object's outward
    surface normals there (e.g. SDF^'s gradient; need not be unit). 180 when the thumb and the
    virtual finger coincide."""
    points = np.asarray(points, dtype=float)
    inward = -np.asarray(outward_normals, dtype=float)
    inward = inward / np.maximum(np.linalg.norm(inward, axis=1, keepdims=True), 1e-12)
    fingers = list(fingers)
    centre = points[fingers].mean(axis=0)
    virtual = inward[fingers].mean(axis=0)
    span = centre - points[thumb]
    length = float(np.linalg.norm(span))
    norm = float(np.linalg.norm(virtual))
    if length < 1e-9 or norm < 1e-9:
        return 180.0
    span, virtual = span / length, virtual / norm

    def angle(a: np.ndarray, b: np.ndarray) -> float:
        return math.degrees(math.acos(float(np.clip(a @ b, -1.0, 1.0))))

    return max(angle(inward[thumb], span), angle(virtual, -span))
