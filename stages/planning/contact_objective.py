"""The objective of in-contact grasp synthesis (paper §IV-B, Eq. 5): residuals and Jacobians.

With the palm fixed at ``T_world_palm``, Eq. 5 is a function of the hand joints ``q`` (16,) rad
and one auxiliary point ``p_i`` (3,) m per finger (index, middle, ring, thumb)

    f(q, p) = sum_i SDF(p_i)^2 + |phi_p^i(q) - p_i|^2 + alpha (1 - cos theta_i)^2

where ``phi_p^i(q)`` is the BioTac central surface point and ``theta_i`` the angle between the
fingertip's outward normal ``n_i(q)`` and the approach vector ``v_i = p_i - phi_p^i(q)``.
Distances are in metres, so alpha carries units of m^2.

As a least-squares problem, f = |r|^2 with the stacked residual r (20,) = [SDF(p_i) (4),
phi_p^i(q) - p_i (4 x 3), sqrt(alpha) (1 - cos theta_i) (4)] over x = [q (16), p (4 x 3)] (28,)
(:data:`N_RESIDUALS`, :data:`N_VARS`). f is a sum of per-finger terms, each in that finger's
four joints and its point only (:func:`finger_columns`, :func:`finger_objectives`).

Because ``cos theta`` is undefined at zero gap (``v_i = 0``, which is where a converged solution
sits), the alignment residual is faded out over the last ``angle_fade`` metres of the gap by the
smooth factor ``|v|^2 / (|v|^2 + angle_fade^2)``; beyond a few ``angle_fade`` it is Eq. 5 as
written. ``angle_fade = 0`` gives the bare term.

Beyond the paper, :class:`LinkClearance` keeps the rest of the fingertip off SDF^: points
sampled on the distal links' collision shapes (:func:`distal_link_points`) must satisfy
``SDF^(x_k(q)) >= c_k``, which the solver linearises per iteration through the points'
Jacobians (``A dq >= b`` rows of the step).

The solver that minimises f is :mod:`stages.planning.contact`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from scipy.spatial.transform import Rotation

from stages.geometry.rigid import as_rigid_transform
from stages.geometry.sdf import SignedDistance
from stages.robot.description import FINGERS, Shape, hand_links_and_joints
from stages.robot.joints import N_FINGERS
from stages.robot.kinematics import HandKinematics, LinkPointSet

N_JOINTS = 16
N_VARS = N_JOINTS + 3 * N_FINGERS
"""Decision variables: 16 hand joints (rad) and 4 auxiliary points (m)."""
N_RESIDUALS = 5 * N_FINGERS
"""Residuals: 4 SDF values, 4 x 3 gap components, 4 alignment terms."""
SDF_ROWS = slice(0, N_FINGERS)
"""Rows of r (20,) holding SDF(p_i), m."""
GAP_ROWS = slice(N_FINGERS, 4 * N_FINGERS)
"""Rows of r (20,) holding phi_p^i(q) - p_i, finger-major (4 x 3), m."""
ANGLE_ROWS = slice(4 * N_FINGERS, 5 * N_FINGERS)
"""Rows of r (20,) holding the alignment terms sqrt(alpha) g (1 - cos theta_i)."""
CONTACT_ROWS = slice(0, 4 * N_FINGERS)
"""Rows of r (20,) of the alpha-free part of Eq. 5 (SDF and gap rows)."""
DEFAULT_ANGLE_FADE = 2e-3
"""m; gap over which the alignment residual fades out (see the module docstring)."""
_ZERO_GAP = 1e-12
"""m; below this gap the alignment residual and its Jacobian are zero."""


@dataclass(frozen=True)
class Iterate:
    """One point x = [q, p] (28,) with what the residual needs, all in the palm frame:
    fingertip points ``tips`` (4, 3) m and outward normals ``normals`` (4, 3), SDF values
    ``sdf`` (4,) m and gradients ``sdf_grad`` (4, 3) at the auxiliary points."""

    x: np.ndarray
    tips: np.ndarray
    normals: np.ndarray
    sdf: np.ndarray
    sdf_grad: np.ndarray

    @property
    def q(self) -> np.ndarray:
        """(16,) rad, hand joints (a view into ``x``)."""
        return self.x[:N_JOINTS]

    @property
    def p(self) -> np.ndarray:
        """(4, 3) m, auxiliary points, palm frame (a view into ``x``)."""
        return self.x[N_JOINTS:].reshape(N_FINGERS, 3)


def pack(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """x (28,) from joints ``q`` (16,) rad and auxiliary points ``p`` (4, 3) m."""
    return np.concatenate([np.asarray(q, float).reshape(N_JOINTS), np.asarray(p).reshape(-1)])


def finger_columns(i: int) -> np.ndarray:
    """Indices (7,) into x (28,) of finger i's four joints and its auxiliary point."""
    return np.r_[4 * i : 4 * i + 4, N_JOINTS + 3 * i : N_JOINTS + 3 * i + 3]


def finger_objectives(r: np.ndarray) -> np.ndarray:
    """Per-finger share (4,) of |r|^2 for a residual vector r (20,)."""
    gap = r[GAP_ROWS].reshape(N_FINGERS, 3)
    return r[SDF_ROWS] ** 2 + np.sum(gap * gap, axis=1) + r[ANGLE_ROWS] ** 2


def finger_sums(v: np.ndarray) -> np.ndarray:
    """Per-finger sums (4,) of a per-variable vector v (28,): 4 joints + 3 point coordinates."""
    q = v[:N_JOINTS].reshape(N_FINGERS, 4).sum(axis=1)
    return q + v[N_JOINTS:].reshape(N_FINGERS, 3).sum(axis=1)


def expand_per_finger(t: np.ndarray) -> np.ndarray:
    """Per-variable vector (28,) from per-finger values t (4,)."""
    return np.concatenate([np.repeat(t, 4), np.repeat(t, 3)])


def _fade(gap: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """Fade factor g(|v|) = |v|^2 / (|v|^2 + eps^2) and its derivative, per finger (4,)."""
    if eps == 0.0:
        return np.ones_like(gap), np.zeros_like(gap)
    s = gap * gap + eps * eps
    return gap * gap / s, 2.0 * gap * eps * eps / (s * s)


class ContactObjective:
    """Residuals and Jacobian of Eq. 5 for one palm pose and one SDF source.

    The decision variables x = [q (16,) rad, p (4 x 3) m] hold the auxiliary points in the palm
    frame, so that the solver's damping, step caps and tolerances do not depend on where the
    palm is in the world (the SDF is queried at ``T_world_palm p``; Eq. 5 is unchanged, as
    distances and angles are frame-invariant). Evaluated iterates carry palm-frame fingertip
    points and normals, SDF values and palm-frame SDF gradients.

    Args:
        kinematics: hand FK and Jacobians (palm frame).
        sdf: signed distance source, world frame.
        T_world_palm: (4, 4) palm pose, fixed during the solve.
        angle_fade: m, see the module docstring.
    """

    def __init__(
        self,
        kinematics: HandKinematics,
        sdf: SignedDistance,
        T_world_palm: np.ndarray,
        angle_fade: float = DEFAULT_ANGLE_FADE,
    ):
        self.kinematics = kinematics
        self.sdf = sdf
        self.T_world_palm = as_rigid_transform(T_world_palm, "T_world_palm")
        self._R = self.T_world_palm[:3, :3]
        self._t = self.T_world_palm[:3, 3]
        self.angle_fade = float(angle_fade)

    def to_world(self, points_palm: np.ndarray) -> np.ndarray:
        """Points (..., 3) from the palm frame to the world frame."""
        return points_palm @ self._R.T + self._t

    def directions_to_world(self, vectors_palm: np.ndarray) -> np.ndarray:
        """Directions (..., 3) from the palm frame to the world frame (rotation only)."""
        return vectors_palm @ self._R.T

    def to_palm(self, points_world: np.ndarray) -> np.ndarray:
        """Points (..., 3) from the world frame to the palm frame."""
        return (points_world - self._t) @ self._R

    def _torch(self, q: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(q, dtype=self.kinematics.dtype).reshape(-1, N_JOINTS)

    def fingertips(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fingertip points (4, 3) m and outward normals (4, 3), palm frame, for ``q`` (16,)."""
        tips = self.kinematics.fingertips(self._torch(q))
        return tips.points[0].numpy(), tips.normals[0].numpy()

    def query_sdf(self, points_palm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """SDF values (N,) m and palm-frame gradients (N, 3) at palm-frame points (N, 3)."""
        values, grads = self.sdf.query(self.to_world(np.asarray(points_palm, float)))
        return np.asarray(values, float), np.asarray(grads, float) @ self._R

    def fingertip_jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """d(points)/dq and d(normals)/dq, each (4, 3, 16), palm frame, at ``q`` (16,)."""
        J_points, J_normals = self.kinematics.fingertip_jacobians(self._torch(q))
        return J_points[0].numpy(), J_normals[0].numpy()

    def iterate(self, x: np.ndarray) -> Iterate:
        """Evaluate FK and the SDF at x (28,)."""
        return self.iterates(np.asarray(x, dtype=np.float64).reshape(1, N_VARS))[0]

    def iterates(self, X: np.ndarray) -> list[Iterate]:
        """Evaluate FK and the SDF at the rows of X (K, 28), in one batched call each."""
        X = np.array(X, dtype=np.float64).reshape(-1, N_VARS)
        K = len(X)
        tips = self.kinematics.fingertips(self._torch(X[:, :N_JOINTS]))
        points, normals = tips.points.numpy(), tips.normals.numpy()
        values, grads = self.query_sdf(X[:, N_JOINTS:].reshape(K * N_FINGERS, 3))
        values = values.reshape(K, N_FINGERS)
        grads = grads.reshape(K, N_FINGERS, 3)
        return [Iterate(X[k], points[k], normals[k], values[k], grads[k]) for k in range(K)]

    def _angle_terms(self, it: Iterate):
        v = it.p - it.tips
        gap = np.linalg.norm(v, axis=1)
        live = gap > _ZERO_GAP
        u = np.where(live[:, None], v / np.where(live, gap, 1.0)[:, None], 0.0)
        cos = np.sum(it.normals * u, axis=1)
        g, dg = _fade(gap, self.angle_fade)
        return v, gap, live, u, cos, g, dg

    def residual_of(self, it: Iterate, alpha: float) -> np.ndarray:
        """Residual vector (20,) at an evaluated iterate, alignment weight ``alpha`` (m^2)."""
        r = np.empty(N_RESIDUALS)
        r[SDF_ROWS] = it.sdf
        r[GAP_ROWS] = (it.tips - it.p).reshape(-1)
        _, _, live, _, cos, g, _ = self._angle_terms(it)
        r[ANGLE_ROWS] = np.where(live, math.sqrt(alpha) * g * (1.0 - cos), 0.0)
        return r

    def finger_objectives_of(self, trials: list[Iterate], alpha: float) -> np.ndarray:
        """Per-finger shares (K, 4) of |r|^2 at K evaluated iterates, alignment weight
        ``alpha``: :func:`finger_objectives` of :meth:`residual_of` for every trial at once
        (the same arithmetic, element by element)."""
        tips = np.stack([t.tips for t in trials])  # (K, 4, 3)
        p = np.stack([t.p for t in trials])
        normals = np.stack([t.normals for t in trials])
        sdf = np.stack([t.sdf for t in trials])  # (K, 4)
        v = p - tips
        gap = np.linalg.norm(v, axis=2)
        live = gap > _ZERO_GAP
        u = np.where(live[..., None], v / np.where(live, gap, 1.0)[..., None], 0.0)
        cos = np.sum(normals * u, axis=2)
        g, _ = _fade(gap, self.angle_fade)
        angle = np.where(live, math.sqrt(alpha) * g * (1.0 - cos), 0.0)
        d = tips - p
        return sdf**2 + np.sum(d * d, axis=2) + angle**2

    def jacobian_of(self, it: Iterate, alpha: float) -> np.ndarray:
        """Jacobian (20, 28) of the residual at an evaluated iterate, w.r.t. x = [q, p]."""
        J_points, J_normals = self.fingertip_jacobians(it.q)
        J = np.zeros((N_RESIDUALS, N_VARS))
        _, gap, live, u, cos, g, dg = self._angle_terms(it)
        w = math.sqrt(alpha)
        for i in range(N_FINGERS):
            cols_p = slice(N_JOINTS + 3 * i, N_JOINTS + 3 * i + 3)
            rows_gap = slice(N_FINGERS + 3 * i, N_FINGERS + 3 * i + 3)
            J[i, cols_p] = it.sdf_grad[i]
            J[rows_gap, :N_JOINTS] = J_points[i]
            J[rows_gap, cols_p] = -np.eye(3)
            if not live[i] or w == 0.0:
                continue
            # h = g(|v|) (1 - n.u), v = p - phi(q), u = v/|v|; d(n.u)/dv = (n - (n.u) u)/|v|
            dcos_dv = (it.normals[i] - cos[i] * u[i]) / gap[i]
            dh_dv = (1.0 - cos[i]) * dg[i] * u[i] - g[i] * dcos_dv
            dh_dn = -g[i] * u[i]
            row = 4 * N_FINGERS + i
            J[row, :N_JOINTS] = w * (-dh_dv @ J_points[i] + dh_dn @ J_normals[i])
            J[row, cols_p] = w * dh_dv
        return J

    def residual(self, x: np.ndarray, alpha: float) -> np.ndarray:
        """Residual vector (20,) at x (28,) = [q (16,) rad, p (4 x 3) m]."""
        return self.residual_of(self.iterate(x), alpha)

    def jacobian(self, x: np.ndarray, alpha: float) -> np.ndarray:
        """Jacobian (20, 28) of :meth:`residual` at x (28,)."""
        return self.jacobian_of(self.iterate(x), alpha)


# --------------------------------------------------------------------------------------------
# keeping the distal links off SDF^ (beyond the paper)

LINK_CLEARANCE = 2e-3
"""m; default clearance of the points on the boxes of ``link_2``, ``link_3`` and the BioTac
base."""
SKIN_CLEARANCE = 1e-3
"""m; default clearance of the skin-capsule points outside the pad (:func:`skin_pad_mask`)."""
PAD_RADIUS = 10e-3
"""m; skin points closer than this to the fingertip point phi_p are not constrained, nor are
those on the palmar half of the skin beyond phi_p towards the tip (see :func:`skin_pad_mask`)."""
LINK_POINT_SPACING = 7e-3
"""m; largest spacing of the sampled points on a shape (see :data:`EDGE_SPACING`)."""
EDGE_SPACING = 2.5
"""Points on a shape with clearance c are spaced at most this times c apart (and at most
:data:`LINK_POINT_SPACING`): a 90-degree object edge that reaches depth p into a face between
two rows of points spaced h apart is ``(h/2 - p)/sqrt(2)`` from them, so with ``h < 2 sqrt(2) c``
no such edge gets in while the points keep their clearance (2.5 leaves room for the sag of
the skin capsule between its points, 0.1 mm at its 2.5 mm spacing)."""
INSIDE_TOLERANCE = 5e-4
"""m; a sampled point deeper than this inside another shape of the same link is dropped
(it cannot touch the object first)."""


def _grid(extent: float, spacing: float) -> np.ndarray:
    n = int(math.ceil(extent / spacing - 1e-9)) + 1
    return np.linspace(-extent / 2, extent / 2, max(n, 2))


def _box_surface(size, spacing: float) -> np.ndarray:
    """Points (N, 3) on the surface of a box of full extents ``size`` centred at the origin:
    a lattice no coarser than ``spacing`` per axis, corners, edges and faces included."""
    axes = [_grid(e, spacing) for e in size]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    on_face = np.zeros(len(X), dtype=bool)
    for k, a in enumerate(axes):
        on_face |= np.isclose(X[:, k], a[0]) | np.isclose(X[:, k], a[-1])
    return X[on_face]


def _capsule_surface(radius: float, length: float, spacing: float) -> np.ndarray:
    """Points (N, 3) on a capsule along z (sphere centres at z = +-length/2): rings on the
    cylinder and on both caps (with their poles), arcs no longer than ``spacing``."""
    n_around = max(int(math.ceil(2 * math.pi * radius / spacing)), 6)
    theta = np.linspace(0.0, 2 * math.pi, n_around, endpoint=False)
    ring = np.stack([np.cos(theta), np.sin(theta)], axis=1) * radius
    points = [np.c_[ring, np.full(n_around, z)] for z in _grid(length, spacing)]
    n_polar = max(int(math.ceil(0.5 * math.pi * radius / spacing)), 1)
    for end in (-1.0, 1.0):
        for phi in np.linspace(0.0, 0.5 * math.pi, n_polar + 1)[1:-1]:
            z = end * (length / 2 + radius * math.sin(phi))
            points.append(np.c_[ring * math.cos(phi), np.full(n_around, z)])
        points.append(np.array([[0.0, 0.0, end * (length / 2 + radius)]]))
    return np.concatenate(points)


def _cylinder_surface(radius: float, length: float, spacing: float) -> np.ndarray:
    """Points (N, 3) on a cylinder along z (end faces at z = +-length/2): rings on its side,
    its two rims, and rings and centres on both end faces, arcs no longer than ``spacing``."""
    n_around = max(int(math.ceil(2 * math.pi * radius / spacing)), 6)
    theta = np.linspace(0.0, 2 * math.pi, n_around, endpoint=False)
    ring = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    points = [np.c_[ring * radius, np.full(n_around, z)] for z in _grid(length, spacing)]
    for z in (-length / 2, length / 2):
        for r in np.linspace(0.0, radius, max(int(math.ceil(radius / spacing)), 1) + 1)[1:-1]:
            points.append(np.c_[ring * r, np.full(n_around, z)])
        points.append(np.array([[0.0, 0.0, z]]))
    return np.concatenate(points)


def _spacing(spacing: float, clearance: float) -> float:
    """Point spacing (m) on a shape with ``clearance`` m (see :data:`EDGE_SPACING`)."""
    return min(spacing, EDGE_SPACING * clearance) if clearance > 0 else spacing


def _pose(shape: Shape) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", shape.rpy).as_matrix()
    T[:3, 3] = shape.xyz
    return T


def _shape_surface(shape: Shape, spacing: float) -> np.ndarray:
    """Surface points (N, 3) of a box, capsule or cylinder in its link's frame."""
    if shape.kind == "box":
        local = _box_surface(shape.dims, spacing)
    elif shape.kind == "capsule":
        local = _capsule_surface(shape.dims[0], shape.dims[1], spacing)
    elif shape.kind == "cylinder":
        local = _cylinder_surface(shape.dims[0], shape.dims[1], spacing)
    else:
        raise ValueError(f"no point sampling for a {shape.kind}")
    T = _pose(shape)
    return local @ T[:3, :3].T + T[:3, 3]


def _depth_inside(shape: Shape, points: np.ndarray) -> np.ndarray:
    """How deep (N,) m points (link frame) are inside a box, capsule or cylinder (negative
    outside)."""
    T = _pose(shape)
    local = (points - T[:3, 3]) @ T[:3, :3]
    if shape.kind == "box":
        return np.min(np.asarray(shape.dims) / 2 - np.abs(local), axis=1)
    radius, length = shape.dims
    if shape.kind == "cylinder":
        radial = radius - np.linalg.norm(local[:, :2], axis=1)
        return np.minimum(radial, length / 2 - np.abs(local[:, 2]))
    z = np.clip(local[:, 2], -length / 2, length / 2)
    axis_point = np.c_[np.zeros((len(local), 2)), z]
    return radius - np.linalg.norm(local - axis_point, axis=1)


def skin_pad_mask(
    points: np.ndarray, capsule: Shape, T_capsule: np.ndarray, pad: np.ndarray, radius: float
) -> np.ndarray:
    """(N,) bool: which of ``points`` (N, 3) on a skin capsule (posed at ``T_capsule`` (4, 4)
    in the distal link's frame, like ``pad``) belong to the pad around the fingertip point
    ``pad`` (3,), and so carry no clearance.

    The pad is the skin within ``radius`` of phi_p, plus the palmar half of the skin beyond
    phi_p towards the tip (axial coordinate past phi_p's, on phi_p's side of the axis).
    Why: phi_p lies 0.7 mm inside the capsule, so with phi_p on SDF^'s zero level the skin
    around it is a little inside; and the capsule's axis is tilted 15 degrees towards the pad
    from the distal link's, whose boxes stand 2.9 mm behind phi_p in the link's palmar
    direction, so on a flat face (any pitch that keeps those boxes off it) the skin first
    touches at its distal end, 5-12 mm from phi_p. What stays constrained is the proximal
    skin (beyond ``radius``), its proximal cap, its sides and back.
    """
    T = np.asarray(T_capsule, float)
    _, length = capsule.dims
    to_local = lambda x: (np.asarray(x, float) - T[:3, 3]) @ T[:3, :3]  # noqa: E731
    local, p = to_local(points), to_local(pad)
    # phi_p's side of the axis, perpendicular to it
    side = np.array([p[0], p[1], 0.0])
    side /= max(np.linalg.norm(side), 1e-12)
    z_pad = float(np.clip(p[2], -length / 2, length / 2))
    beyond = (local[:, 2] >= z_pad) & (local[:, :2] @ side[:2] > 0.0)
    return (np.linalg.norm(local - p, axis=1) < radius) | beyond


def distal_link_points(
    kinematics: HandKinematics,
    link_clearance: float = LINK_CLEARANCE,
    skin_clearance: float = SKIN_CLEARANCE,
    pad_radius: float = PAD_RADIUS,
    spacing: float = LINK_POINT_SPACING,
) -> tuple[LinkPointSet, np.ndarray]:
    """The constrained points of :class:`LinkClearance` and their clearances (K,) m.

    Per finger (thumb included): the surface lattices of the shapes of ``link_2`` and
    ``link_3`` (the distal link box and the BioTac base cylinder on it), clearance
    ``link_clearance``; and points on the skin capsule of ``<finger>_biotac_skin`` outside
    the pad (:func:`skin_pad_mask` with ``pad_radius``), clearance ``skin_clearance``. On each
    shape the points are spaced at most ``spacing`` and :data:`EDGE_SPACING` times its
    clearance apart. Points deeper than :data:`INSIDE_TOLERANCE` inside another shape of
    the same link are left out. Shapes are those of :mod:`stages.robot.description`.
    """
    links = {link.name: link for link in hand_links_and_joints()[0]}
    names: list[str] = []
    local: list[np.ndarray] = []
    clearance: list[np.ndarray] = []
    for finger in FINGERS:
        distal = f"{finger}_link_3"
        skin = f"{finger}_biotac_skin"
        # every shape in the distal link's frame (the skin link is fixed to it)
        T_skin = kinematics.chain.find_frame(skin).joint.offset.get_matrix()[0].cpu().numpy()
        pad = kinematics.point_set([f"{finger}_biotac_surface"], np.zeros((1, 3))).local[0]
        pad = pad.cpu().numpy()
        distal_shapes = [(s, np.eye(4)) for s in links[distal].shapes]
        distal_shapes += [(s, T_skin) for s in links[skin].shapes]
        for k, (shape, T) in enumerate(distal_shapes):
            is_skin = shape.kind == "capsule"
            c = skin_clearance if is_skin else link_clearance
            points = _shape_surface(shape, _spacing(spacing, c)) @ T[:3, :3].T + T[:3, 3]
            keep = np.ones(len(points), dtype=bool)
            for m, (other, T_other) in enumerate(distal_shapes):
                if m != k:
                    moved = (points - T_other[:3, 3]) @ T_other[:3, :3]
                    keep &= _depth_inside(other, moved) <= INSIDE_TOLERANCE
            if is_skin:
                T_capsule = T_skin @ _pose(shape)
                keep &= ~skin_pad_mask(points, shape, T_capsule, pad, pad_radius)
            points = points[keep]
            names += [distal] * len(points)
            local.append(points)
            clearance.append(np.full(len(points), c))
        middle = f"{finger}_link_2"
        h = _spacing(spacing, link_clearance)
        points = np.concatenate([_shape_surface(s, h) for s in links[middle].shapes])
        names += [middle] * len(points)
        local.append(points)
        clearance.append(np.full(len(points), link_clearance))
    return kinematics.point_set(names, np.concatenate(local)), np.concatenate(clearance)


@dataclass(frozen=True)
class LinkState:
    """The link clearance at one hand configuration ``q`` (16,): ``points`` (K, 3) palm frame;
    ``g`` (K,) m, exact where ``exact`` (K,) bool and a lower bound elsewhere (see
    :meth:`LinkClearance.state`); ``grads`` (K, 3), palm-frame SDF^ gradients where exact
    (zero elsewhere); ``frames`` the link poses."""

    q: np.ndarray
    points: np.ndarray
    g: np.ndarray
    exact: np.ndarray
    grads: np.ndarray
    frames: np.ndarray
    """(4, 4, 4, 4) poses of every finger's link_0 .. link_3, palm frame."""


class LinkClearance:
    """Inequality constraints ``g_k(q) = SDF^(x_k(q)) - c_k >= 0`` on points ``x_k`` fixed on
    the hand's links (palm frame), for one palm pose and SDF source (those of ``objective``).

    A solve starts with :meth:`start`: a point that starts within its clearance need only
    keep the room it has (``g_k >= floor_k = min(0, g_k(q_0))``), and a finger that starts
    with a link point inside SDF^ is not constrained at all (no motion can be asked not to
    take any of its points deeper: a finger through a thin wall could not move).

    SDF^ is assumed 1-Lipschitz (exact for a mesh distance and its table cut; a learned SDF is
    only about so): a point that moved by ``d`` lost at most ``d`` of its ``g``, which lets
    :meth:`state` and :meth:`feasible` query SDF^ only for the points that could be near
    their bound.

    Args:
        objective: Eq. 5 for this palm pose and SDF (its frames and SDF queries are used).
        point_set: the points (:func:`distal_link_points`).
        clearance: (K,) m, ``c_k``.
    """

    def __init__(self, objective: ContactObjective, point_set: LinkPointSet, clearance: np.ndarray):
        self.objective = objective
        self.kinematics = objective.kinematics
        self.point_set = point_set
        self.clearance = np.asarray(clearance, dtype=float).reshape(len(point_set))
        self.finger = point_set.finger.cpu().numpy()
        self.link = point_set.link.cpu().numpy()
        self._local = point_set.local.cpu().numpy()
        self._radius = np.linalg.norm(self._local, axis=1)
        body = self.finger * 4 + self.link
        self._links = [body == b for b in np.unique(body)]
        self.floor = np.zeros(len(point_set))
        """(K,) m, the least ``g`` each point may take (see :meth:`start`)."""
        self.active = np.ones(len(point_set), dtype=bool)
        """(K,) the points that are constrained (see :meth:`start`)."""

    def __len__(self) -> int:
        return len(self.point_set)

    def _joints(self, Q: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(Q, float), dtype=self.kinematics.dtype).reshape(-1, 16)

    def points(self, Q: np.ndarray) -> np.ndarray:
        """Palm-frame points (B, K, 3) m at the joint rows of ``Q`` (B, 16)."""
        return self.kinematics.link_points(self._joints(Q), self.point_set, False).points.numpy()

    def values(self, q: np.ndarray) -> np.ndarray:
        """Exact ``g`` (K,) m at joints ``q`` (16,)."""
        return self.objective.query_sdf(self.points(q)[0])[0] - self.clearance

    def start(self, q: np.ndarray, near: float = 0.0) -> LinkState:
        """Set :attr:`floor` and :attr:`active` from the start joints ``q`` (16,) and return
        the state there (every point that could be within ``near`` m of its clearance
        queried)."""
        self.floor = np.zeros(len(self))
        self.active = np.ones(len(self), dtype=bool)
        at = self.state(q, near=near)
        self.floor = np.minimum(at.g, 0.0)
        inside = at.g + self.clearance < 0.0
        self.active = ~np.isin(self.finger, np.unique(self.finger[inside]))
        return at

    @property
    def inactive_fingers(self) -> list[int]:
        """Fingers (0-3) left unconstrained by :meth:`start`."""
        return sorted(set(self.finger[~self.active].tolist()))

    def state(
        self, q: np.ndarray, previous: LinkState | None = None, near: float = 0.0
    ) -> LinkState:
        """The constraints at joints ``q`` (16,): only the points whose lower bound on the
        room ``g - floor`` is below ``near`` (m) are queried, the others keep that bound. The
        bound on ``g`` is ``g_previous - |moved|`` from ``previous``, or without it
        ``SDF^(centre) - |x_k - centre| - c_k`` from one query at the centre of each link's
        points."""
        frames = self.kinematics.link_frames(self._joints(q))
        points = self.kinematics.link_points(self._joints(q), self.point_set, False)
        frames, points = frames[0].numpy(), points.points[0].numpy()
        if previous is None:
            # one query per link: SDF^ at the centre of its points bounds them all
            centres = np.stack([points[m].mean(axis=0) for m in self._links])
            at_centre = self.objective.query_sdf(centres)[0]
            bound = np.empty(len(self))
            for m, c, d in zip(self._links, centres, at_centre, strict=True):
                bound[m] = d - np.linalg.norm(points[m] - c, axis=1) - self.clearance[m]
        else:
            bound = previous.g - np.linalg.norm(points - previous.points, axis=1)
        exact = (bound - self.floor < near) & self.active
        g, grads = bound.copy(), np.zeros_like(points)
        if np.any(exact):
            values, grads[exact] = self.objective.query_sdf(points[exact])
            g[exact] = values - self.clearance[exact]
        return LinkState(np.array(q, dtype=float), points, g, exact, grads, frames)

    def rows(self, state: LinkState, near: float, per_finger: int, margin: float):
        """The linearised constraints at ``state`` as ``G dq >= b``: the active points with
        less room ``h = g - floor`` than ``near`` m (at most ``per_finger`` per finger, least
        room first) each keep ``min(margin, h)`` of it, ``h + G_k dq >= min(margin, h)`` (so
        ``b <= 0``: the zero step is feasible). Returns ``(index (R,), G (R, 16) m/rad,
        b (R,) m)``: the points' indices, ``G`` the SDF^ gradient times each point's
        Jacobian."""
        room = state.g - self.floor
        candidates = np.flatnonzero(self.active & state.exact & (room < near))
        chosen = []
        for i in range(N_FINGERS):
            mine = candidates[self.finger[candidates] == i]
            chosen.append(mine[np.argsort(room[mine], kind="stable")[:per_finger]])
        index = np.sort(np.concatenate(chosen))
        if len(index) == 0:
            return index, np.zeros((0, 16)), np.zeros(0)
        subset = self.point_set.subset(index)
        J = self.kinematics.link_points(self._joints(state.q), subset).jacobians[0].numpy()
        h = room[index]
        G = np.einsum("ki,kij->kj", state.grads[index], J)
        return index, G, np.minimum(margin, h) - h

    def feasible(self, Q: np.ndarray, state: LinkState) -> np.ndarray:
        """Per finger (B, 4) bool: at each joint row of ``Q`` (B, 16) every active point keeps
        ``g >= floor`` (``state`` is the current point). SDF^ is queried only where the move
        of a point from ``state`` could have taken it that far; the move of a point ``p``
        (link frame) on a link that moved from ``(R, t)`` to ``(R', t')`` is at most
        ``|t' - t| + |R' - R|_F |p|``, so only those points are placed."""
        frames = self.kinematics.link_frames(self._joints(Q)).numpy()  # (B, 4, 4, 4, 4)
        dt = np.linalg.norm(frames[..., :3, 3] - state.frames[..., :3, 3], axis=-1)
        dR = np.linalg.norm(frames[..., :3, :3] - state.frames[..., :3, :3], axis=(-2, -1))
        moved = dt[:, self.finger, self.link] + dR[:, self.finger, self.link] * self._radius
        ask = (state.g - moved < self.floor) & self.active  # (B, K)
        ok = np.ones(ask.shape, dtype=bool)
        if np.any(ask):
            b, k = np.nonzero(ask)
            T = frames[b, self.finger[k], self.link[k]]  # (N, 4, 4)
            points = np.einsum("nij,nj->ni", T[:, :3, :3], self._local[k]) + T[:, :3, 3]
            g = self.objective.query_sdf(points)[0] - self.clearance[k]
            ok[b, k] = g >= self.floor[k]
        per_finger = np.ones((len(Q), N_FINGERS), dtype=bool)
        for i in range(N_FINGERS):
            per_finger[:, i] = ok[:, self.finger == i].all(axis=1)
        return per_finger
