"""How heavy an object a set of fingertip contacts can lift: the gravity wrench they resist.

Lifting straight up loads a grasp with one wrench, the object's weight at its centre of mass.
Given contact points ``p_i`` with inward normals ``n_i`` on the object, Coulomb friction ``mu``
(linearised by a pyramid of ``edges`` sides, :mod:`stages.geometry.friction_cone`), a
soft-finger torsional limit ``|m_i| <= torsion N_i`` and every normal force ``N_i <= 1``, the
largest weight ``W`` (in units of that normal force bound) for which contact forces exist that
balance it,

    maximise W  s.t.  sum_i f_i = W z,   sum_i (p_i - c) x f_i + m_i n_i = 0,
                      f_i in its friction cone, N_i <= 1, |m_i| <= torsion N_i,

is a linear programme (the task-oriented grasp quality of Li & Sastry 1988 for the gravity
task; solved by :func:`scipy.optimize.linprog`). ``W`` = 2 mu for two opposed contacts pinching
through the centre of mass, less for contacts that do not oppose or whose pinch axis passes
beside it (the weight then turns the object about the pinch), 0 when no forces balance it.
Frames: any one frame with gravity along ``-z`` (world in the planners); units m.
"""

from __future__ import annotations

import numpy as np

from stages.geometry.friction_cone import FRICTION_EDGES, pyramid_wrenches

PLANNING_TORSION = 0.003
"""m, the torsional friction the planner assumes per unit normal force: the BioTac skin's
soft-finger value of the physics config (``skin_spinning_friction``; facts §3: 0.001-0.005)."""
HIDDEN_MARGIN = 0.05
"""m by which the box searched for the object's solid widens the cloud's bounds: the cloud
shows the front only, PointSDF completes the back (the sets' objects are at most ~0.2 m)."""


def liftable_weight(
    points: np.ndarray,
    inward_normals: np.ndarray,
    centre_of_mass: np.ndarray,
    mu: float,
    torsion: float = 0.0,
    edges: int = FRICTION_EDGES,
) -> float:
    """The largest weight (units of the per-contact normal force bound) that the contacts
    ``points`` (K, 3) m with ``inward_normals`` (K, 3) (into the object; need not be unit) can
    hold against gravity along -z at ``centre_of_mass`` (3,) m, with friction ``mu`` and a
    torsional limit ``torsion`` m (moment per unit normal force). 0 when none (or when an
    input is not finite)."""
    from scipy.optimize import linprog

    points = np.asarray(points, float)
    normals = np.asarray(inward_normals, float)
    if not (np.isfinite(points).all() and np.isfinite(normals).all()):
        return 0.0
    if not np.isfinite(centre_of_mass).all():
        return 0.0
    normals = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    K = len(points)
    if K == 0:
        return 0.0
    # variables: per contact `edges` pyramid weights, then 2 torsion weights; then W
    per = edges + 2
    n_var = K * per + 1
    A_eq = np.zeros((6, n_var))
    A_ub, b_ub = [], []
    for i in range(K):
        base = i * per
        _, A_eq[:, base : base + edges] = pyramid_wrenches(
            points[i], normals[i], mu, centre_of_mass, edges
        )
        A_eq[3:, base + edges] = normals[i]  # torsion about the normal, + and -
        A_eq[3:, base + edges + 1] = -normals[i]
        row = np.zeros(n_var)  # normal force N_i = sum of pyramid weights <= 1
        row[base : base + edges] = 1.0
        A_ub.append(row)
        b_ub.append(1.0)
        row = np.zeros(n_var)  # |m_i| <= torsion N_i
        row[base + edges : base + edges + 2] = 1.0
        row[base : base + edges] = -torsion
        A_ub.append(row)
        b_ub.append(0.0)
    A_eq[2, -1] = -1.0  # sum f_z - W = 0
    cost = np.zeros(n_var)
    cost[-1] = -1.0
    result = linprog(
        cost, A_ub=np.array(A_ub), b_ub=np.array(b_ub), A_eq=A_eq, b_eq=np.zeros(6), method="highs"
    )
    if not result.success:
        return 0.0
    return max(0.0, float(result.x[-1]))


def solid_centroid(sdf, lower: np.ndarray, upper: np.ndarray, spacing: float = 0.006) -> np.ndarray:
    """(3,) m, the centroid of the region where ``sdf`` (a
    :class:`stages.geometry.sdf.SignedDistance`) is negative inside the box ``lower``-``upper``
    (3,) m, sampled on a grid of ``spacing`` m. An object whose walls are thinner than the grid
    (a cup) has no sample inside: then the centroid of the band within ``spacing`` of its
    surface, where a thin shell's mass is. NaNs when the box holds neither."""
    axes = [np.arange(lo + spacing / 2, hi, spacing) for lo, hi in zip(lower, upper, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    values = sdf.query(grid).values
    for region in (values < 0.0, values < spacing):
        if region.any():
            return grid[region].mean(axis=0)
    return np.full(3, np.nan)
