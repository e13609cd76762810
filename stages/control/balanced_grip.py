"""The balanced grip (beyond the paper, ``--squeeze balanced``): grasp forces chosen inside the
contacts' friction cones, as torques on the Allegro's joint PD.

The centroid grip (:mod:`stages.control.centroid_grip`) pulls each tip towards the tips'
centroid, which is seldom along the surface normal there: the skins then start the lift at the
edge of their friction cones (measured on the true-mesh plans of the grasping evaluation). This grip
keeps the centroid grip's drive (the joint PD holding the switch pose, stiff across each
force's direction, the torques ``sum_i J_i^T f_i`` ramped in from the servos' and kept through
the lift and the hold) and changes only the forces: once, at the switch, it solves

    minimise sum_i N_i   s.t.   sum_i f_i = 0,   sum_i (p_i - c) x f_i = 0,
                                f_i in the pyramid of friction ``GRIP_FRICTION`` about n_i,
                                N_i >= 1 for every gripping digit,

a linear programme (scipy's HiGHS) over the fingertip points ``p_i`` (palm frame, ``c`` their
centroid) and the inward contact normals ``n_i``: SDF^'s gradient at the fingertip point when
the episode has an SDF^, else the fingertip's own pad normal. The forces sum to zero and so do
their moments (internal forces: the grasp-force optimisation of Kerr & Roth 1986, Buss,
Hashimoto & Moore 1996), and each sits inside a cone half as wide as the planning friction's,
so the lift's load has the other half. They stay fixed in the palm frame from the switch on
(the object moves with the hand) and are scaled as the centroid grip's (mean ``force`` N,
within ``cap_margin`` of the caps). When no such forces exist (the contacts cannot squeeze the
object without sliding), the centroid grip's forces are used instead (``balanced`` False).
"""

from __future__ import annotations

import numpy as np

from stages.control.centroid_grip import CentroidGrip
from stages.geometry.friction_cone import FRICTION_EDGES, pyramid_wrenches
from stages.robot.joints import N_FINGERS

GRIP_FRICTION = 0.8
"""The friction the grip's forces may use at most (dimensionless): the BioTac skin's
FE-calibrated 0.78 (``shared/reference/biotac_ycb_contact_facts.md`` [S5]) rounded, as the
physics config's ``skin_lateral_friction`` and the planners' ``PLANNING_FRICTION``."""
BISECTIONS = 6
"""Halvings of the friction interval in :func:`least_friction_forces` (0.8 / 2^6 = 0.0125)."""


def least_friction_forces(
    points: np.ndarray, inward: np.ndarray, digits: np.ndarray, mu: float = GRIP_FRICTION
) -> tuple[np.ndarray, float] | None:
    """:func:`balanced_forces` in the narrowest friction pyramid (found by bisection on its
    friction within ``mu``) that admits them, and that friction: the internal forces that
    leave each cone the most room for the lift's load. None when even ``mu`` admits none."""
    best = balanced_forces(points, inward, digits, mu)
    if best is None:
        return None
    low, high = 0.0, mu
    for _ in range(BISECTIONS):
        middle = 0.5 * (low + high)
        forces = balanced_forces(points, inward, digits, middle)
        if forces is None:
            low = middle
        else:
            high, best = middle, forces
    return best, high


def balanced_forces(
    points: np.ndarray, inward: np.ndarray, digits: np.ndarray, mu: float = GRIP_FRICTION
) -> np.ndarray | None:
    """(4, 3) internal fingertip forces (any frame; zero rows for digits that do not grip, each
    gripping digit's normal component >= 1) inside the friction pyramids ``mu`` about the unit
    ``inward`` (4, 3) normals at ``points`` (4, 3) m, with the least total normal force; None
    when there are none."""
    from scipy.optimize import linprog

    gripping = np.flatnonzero(digits)
    if len(gripping) < 2:
        return None
    centre = points[gripping].mean(axis=0)
    edges = FRICTION_EDGES
    columns = [pyramid_wrenches(points[f], inward[f], mu, centre, edges) for f in gripping]
    pyramids = [pyramid for pyramid, _ in columns]
    A_eq = np.concatenate([wrenches for _, wrenches in columns], axis=1)  # (6, n)
    n = A_eq.shape[1]
    A_ub = np.zeros((len(gripping), n))  # -N_i <= -1
    for i in range(len(gripping)):
        A_ub[i, i * edges : (i + 1) * edges] = -1.0
    result = linprog(
        np.ones(n),
        A_ub=A_ub,
        b_ub=-np.ones(len(gripping)),
        A_eq=A_eq,
        b_eq=np.zeros(6),
        method="highs",
    )
    if not result.success:
        return None
    forces = np.zeros((N_FINGERS, 3))
    for i, (f, pyramid) in enumerate(zip(gripping, pyramids, strict=True)):
        forces[f] = result.x[i * edges : (i + 1) * edges] @ pyramid
    return forces


class BalancedGrip(CentroidGrip):
    """The balanced grip's command at every control step: :class:`CentroidGrip`'s (the same
    arguments), with the forces of :func:`least_friction_forces` for the ``inward`` (4, 3) unit
    contact normals (palm frame) fixed at the switch."""

    def __init__(self, *args, inward, **kwargs):
        inward = np.asarray(inward, float)
        self.inward = inward / np.maximum(np.linalg.norm(inward, axis=1, keepdims=True), 1e-12)
        """(4, 3) unit inward contact normals, palm frame."""
        self._fixed: np.ndarray | None = None
        self.friction_used: float | None = None
        """The friction the forces need (None: none within the planning friction)."""
        super().__init__(*args, **kwargs)

    def _at_switch(self, points: np.ndarray) -> None:
        found = least_friction_forces(points, self.inward, self.gripping)
        if found is not None:
            self._fixed, self.friction_used = found

    @property
    def balanced(self) -> bool:
        """Whether the forces are the programme's (False: the centroid grip's fallback)."""
        return self._fixed is not None

    def unit_forces(self, points: np.ndarray) -> np.ndarray:
        if self._fixed is None:
            return super().unit_forces(points)
        return self._fixed * self.gripping[:, None]
