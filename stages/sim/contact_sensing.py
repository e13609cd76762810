"""Where, and along which normal, each BioTac senses its contact: the simulator's contacts
seen through the sensor's contact-location error.

A BioTac has no taxels on its skin: it infers where it is touched from the impedance changes of
its 19 electrodes on the rigid core under the fluid and skin, and a contact's normal from where
that is on its curved pad. The simulator knows the true contact; this module gives the robot the
BioTac's estimate of it, as a noise model over the true contact of every touching skin:

- the point moves in the skin's tangent plane (a location error lies along the skin) by a
  Gaussian of ``position_sigma_mm`` per tangent axis;
- the unit inward normal tilts by a Gaussian tangent vector of ``normal_sigma_deg`` per axis.

The true contact per skin (:func:`simulated_contacts`) is the force-weighted mean of the skin's
contact points (as :func:`stages.episode.contacts.skin_contact_state`) and the normalised
force-weighted mean of their normals, negated to point into the object. Frames: world unless a
:class:`SensedContacts` is moved by :meth:`SensedContacts.in_frame`; units m. Finger order:
index, middle, ring, thumb.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stages.robot.description import SKIN_LINKS

if TYPE_CHECKING:
    from stages.sim.protocol import SimWorld

POSITION_SIGMA_MM = 2.0
"""mm per tangent axis, the BioTac's contact-location error. ESTIMATE of the order of the
electrode-based contact localisation reported for the BioTac: the analytical point-of-contact
estimate of Lin, Erickson, Fishel, Wettels & Loeb ("Signal processing and fabrication of a
biomimetic tactile sensor array with thermal, force and microvibration modalities", ROBIO 2009)
and Lin et al. ("Estimating point of contact, force and torque in a biomimetic tactile sensor
with deformable skin", ICRA 2013), and the learned one of Wettels & Loeb ("Haptic feature
extraction from a biomimetic tactile sensor: force, contact location and curvature", ROBIO
2011), report errors of a few millimetres on the ~14 mm wide pad. Their result tables could not
be read here (only the abstracts are reachable); the value is the millimetre scale remembered
from them, not a number read off a table."""
SKIN_RADIUS_M = 0.009
"""m, the radius of the simulated BioTac skin capsule (:mod:`stages.robot.description`)."""
NORMAL_SIGMA_DEG = math.degrees(POSITION_SIGMA_MM * 1e-3 / SKIN_RADIUS_M)
"""degrees per tangent axis (12.7), the error of the contact normal. Mechanics: the BioTac
reports a contact location, and the normal is its pad's surface normal there; a location error
``dx`` along a pad of radius of curvature ``r`` turns that normal by ``dx / r`` (2 mm over the
9 mm skin radius). For comparison, the force *direction* learned from the electrodes by
Sundaralingam et al. ("Robust learning of tactile force estimation through robot interaction",
ICRA 2019) is within 3.5 degrees (median) of an F/T sensor's; that is the force, not the
contact normal, and the normal is what the friction cones need."""


@dataclass(frozen=True)
class SensingConfig:
    """The noise of the BioTac's contact estimate (see the module docstring)."""

    position_sigma_mm: float = POSITION_SIGMA_MM
    """mm per tangent axis of the skin: the contact-location error."""
    normal_sigma_deg: float = NORMAL_SIGMA_DEG
    """degrees per tangent axis: the tilt of the estimated inward normal."""


@dataclass(frozen=True)
class SensedContacts:
    """Per finger: ``touching`` (4,) bool, ``points`` (4, 3) m and ``inward`` (4, 3) unit
    normals into the object, in the frame ``frame`` ("world" or "palm"); NaN rows where a skin
    does not touch."""

    touching: np.ndarray
    points: np.ndarray
    inward: np.ndarray
    frame: str = "world"

    def in_frame(self, T_frame_world: np.ndarray, frame: str) -> SensedContacts:
        """The same contacts in the frame ``frame`` whose pose ``T_frame_world`` (4, 4) maps
        world points into it (e.g. the inverse of the palm's world pose: ``"palm"``)."""
        T = np.asarray(T_frame_world, float)
        R, t = T[:3, :3], T[:3, 3]
        return SensedContacts(self.touching.copy(), self.points @ R.T + t, self.inward @ R.T, frame)


def simulated_contacts(world: SimWorld, bodies: Sequence[int]) -> SensedContacts:
    """The true contact of every BioTac skin with any of ``bodies`` now (world frame): the
    force-weighted mean of the skin's contact points (their mean when none presses) and the
    unit inward normal (the normalised force-weighted mean of the engine's contact normals,
    negated: :attr:`stages.sim.world.ContactPoint.normal` points towards the robot)."""
    touching = np.zeros(4, bool)
    points = np.full((4, 3), np.nan)
    inward = np.full((4, 3), np.nan)
    for f, skin in enumerate(SKIN_LINKS):
        hits = [hit for hit in world.contact_points(bodies, link=skin) if hit.normal is not None]
        if not hits:
            continue
        weights = np.array([max(hit.normal_force, 0.0) for hit in hits])
        if weights.sum() <= 0:
            weights = np.ones(len(hits))
        weights = weights / weights.sum()
        mean_normal = (weights[:, None] * np.array([hit.normal for hit in hits])).sum(0)
        length = np.linalg.norm(mean_normal)
        if length < 1e-9:  # normals that cancel: no direction to report
            continue
        touching[f] = True
        points[f] = (weights[:, None] * np.array([hit.position for hit in hits])).sum(0)
        inward[f] = -mean_normal / length
    return SensedContacts(touching, points, inward)


def sense_contacts(
    skins: SensedContacts, rng: np.random.Generator, config: SensingConfig | None = None
) -> SensedContacts:
    """What the BioTacs report of the true contacts ``skins`` (``touching`` (4,), ``points``
    (4, 3) m, ``inward`` (4, 3) unit normals; e.g. :func:`simulated_contacts`): each touching
    skin's point moved in its tangent plane and its normal tilted, by Gaussians of the
    ``config``'s sizes drawn from ``rng``; NaN rows where a skin does not touch. With zero
    sizes, the true contacts."""
    cfg = config or SensingConfig()
    touching = np.asarray(skins.touching, bool).copy()
    points = np.full((4, 3), np.nan)
    inward = np.full((4, 3), np.nan)
    position_sigma = cfg.position_sigma_mm * 1e-3
    normal_sigma = math.radians(cfg.normal_sigma_deg)
    for f in np.flatnonzero(touching):
        n = np.asarray(skins.inward[f], float)
        n = n / np.linalg.norm(n)
        t1, t2 = tangent_basis(n)
        shift = rng.normal(0.0, 1.0, 2) * position_sigma
        tilt = rng.normal(0.0, 1.0, 2) * normal_sigma
        points[f] = np.asarray(skins.points[f], float) + shift[0] * t1 + shift[1] * t2
        inward[f] = _tilted(n, tilt[0] * t1 + tilt[1] * t2)
    return SensedContacts(touching, points, inward)


def tangent_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,) that with the unit ``normal`` (3,) form a right-handed frame."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(normal, helper)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(normal, t1)


def _tilted(normal: np.ndarray, tilt: np.ndarray) -> np.ndarray:
    """The unit ``normal`` turned by the angle ``|tilt|`` rad towards the tangent ``tilt``."""
    angle = float(np.linalg.norm(tilt))
    if angle < 1e-15:
        return normal.copy()
    return math.cos(angle) * normal + math.sin(angle) * tilt / angle
