"""The hand's collision geometry as spheres: batched, differentiable clearances.

The idea is cuRobo's (Sundaralingam et al., "cuRobo: Parallelized Collision-Free Robot Motion
Generation", ICRA 2023): approximate every link by a set of spheres fixed in its frame, so that
the distance of the robot to anything is a min over sphere centres -- points, whose positions and
Jacobians come from batched forward kinematics. This module is our own implementation for the
Allegro + BioTac hand.

Geometry. The spheres are fitted to the collision primitives of ``allegro_biotac_hand.urdf`` as
PyBullet sees them (:class:`Primitive`): Bullet rounds boxes by its URDF collision margin
(``BULLET_MARGIN``, 1 mm) inside their extents, builds a cylinder as a 32-gon prism grown
outwards by that margin, and keeps capsules exact. Every primitive is ``core (+) ball(m)``, a box
or a segment or a disc swept by a ball, with an exact closed-form signed distance.

Fit (:func:`fit_link`, deterministic). Per link, the targets are points 1 mm apart on the level
set ``sdf = -COVER_TOLERANCE`` of each primitive plus an interior grid; the candidates are grid
points inside the link with radius ``-sdf(centre) + PROTRUSION``, so every candidate lies inside
the link grown by ``PROTRUSION``; a greedy set cover picks candidates until every target lies
0.2 mm inside a chosen sphere (so that the surface between targets is covered too), and a last
pass drops spheres made redundant. Hence the union of a link's spheres lies within the link grown
by ``PROTRUSION`` and covers the link shrunk by ``COVER_TOLERANCE`` (up to holes below 0.15 mm at
the 0.4 mm-radius rounded box edges, as measured by the tests). 1905 spheres, 739 of them on the
palm (used only against the environment).

Self-collision. The clearance of a checked link pair (A, B) -- the pairs of
:class:`stages.robot.self_collision.HandSelfCollision`, same order -- is
``min over spheres s of A of sdf_B(c_s) - r_s``: the spheres of one link against the exact
primitives of the other, as cuRobo checks robot spheres against world cuboids. That is the exact
signed distance between the union of A's spheres and B, so the model clearance lies within
``[d - PROTRUSION, d + COVER_TOLERANCE]`` of the primitive distance ``d`` while apart, and it is
negative whenever the primitives penetrate by more than ``COVER_TOLERANCE`` (for these convex,
ball-swept primitives the penetration depth of ``A`` shrunk by t is the depth less t). Compared
with sphere-sphere distances this halves the error band (sphere-sphere errors add up on both
links: with 3 mm protrusion, 966 spheres, the palm / finger-base pairs, edge against edge 2-5 mm
apart, agreed with Bullet in only 67 % of configurations) and costs one primitive distance per
sphere instead of one per sphere pair. :func:`plan_tests` decided once, by sampling joint space,
which link of each pair carries the spheres and which sphere-primitive tests can ever come within
``PRUNE_DISTANCE`` (+ ``PRUNE_SAFETY``); the plan is stored with the spheres (6012 tests). At
run time the tests are grouped in clusters of up to eight with a bounding sphere, and only the
clusters whose bound comes within the query distance are evaluated. Clearances are exact (for
the model) below ``max_distance`` (at most ``PRUNE_DISTANCE``) and reported as ``max_distance``
above it, as Bullet's query radius caps :class:`HandSelfCollision`'s distances.

Environment. Clearance to the table plane (world ``z = height``) and to a signed distance field
(:class:`stages.geometry.sdf.SignedDistance`) is ``min over all spheres of sdf(c_s) - r_s``.

Gradients: closed-form Jacobians d(clearance)/dq (B, ..., 16) m/rad are returned by every query;
the values are also differentiable by torch autograd (the SDF through its reported gradients).

Frames and units: hand joints ``q`` (B, 16) rad in Allegro order; sphere centres and the palm
frame of :class:`stages.robot.kinematics.HandKinematics`; metres. The data file
``data/robots/hand_spheres.json`` is written by ``python -m stages.robot.hand_spheres``.
"""

from __future__ import annotations

import hashlib
import heapq
import json
import logging
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from stages.errors import InputError
from stages.resources import data_path, data_root
from stages.robot.description import FINGERS, HAND_URDF, PALM_LINK
from stages.robot.kinematics import HandKinematics

log = logging.getLogger(__name__)

SPHERES_FILE = "hand_spheres.json"
BULLET_MARGIN = 0.001
"""m; PyBullet's URDF collision margin: boxes are rounded by it (inside), cylinders grown by it."""
PROTRUSION = 0.0015
"""m; a link's spheres stay within the link grown by this."""
COVER_TOLERANCE = 0.0006
"""m; a link's spheres cover the link shrunk by this (up to holes below 0.15 mm)."""
PRUNE_DISTANCE = 0.02
"""m; self-collision clearances are exact below this and capped at it (Bullet's query radius)."""
PRUNE_SAFETY = 0.005
"""m; a sphere is kept for a pair if it came within PRUNE_DISTANCE + this in the samples."""
PRUNE_SAMPLES = 20_000
"""Joint vectors sampled to decide which spheres can come close to which links."""
SEED = 0

_TARGET_SPACING = 0.001  # m, target points on the shrunk surface
_INTERIOR_SPACING = 0.003  # m, target points inside
_CANDIDATE_SPACING = 0.0012  # m, candidate sphere centres
_COVER_MARGIN = 0.0002  # m; a target counts as covered this far inside a sphere, so that the
# surface between targets (holes of about spacing^2 / 4 r) is covered too
_FINGER_LINKS = 4  # moving links per finger
_CLUSTER = 8  # tests per culling cluster


# --------------------------------------------------------------------------------------------
# the primitives as Bullet sees them


@dataclass(frozen=True)
class Primitive:
    """A collision primitive of a hand link, as ``core (+) ball(rounding)``.

    ``link`` the URDF link; ``kind`` box|cylinder|capsule|sphere; ``T_link_shape`` (4, 4) its pose
    in the link frame; ``half`` (3,) m the core's half extents in the shape frame (a box's less
    the rounding; a capsule's segment (0, 0, l/2); a cylinder's (radius, 0, l/2) with ``radial``
    set, i.e. a disc swept along z); ``rounding`` m the ball radius.
    """

    link: str
    kind: str
    T_link_shape: np.ndarray
    half: np.ndarray
    rounding: float
    radial: bool

    def sdf(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (N,) m of ``points`` (N, 3) given in the link frame."""
        x = (points - self.T_link_shape[:3, 3]) @ self.T_link_shape[:3, :3]
        return _rounded_sdf_np(x, self.half, self.rounding, self.radial)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds (lower (3,), upper (3,)) m of the primitive in the link frame."""
        extent = self.half.copy()
        if self.radial:
            extent[1] = extent[0]
        extent = extent + self.rounding
        corners = np.array(np.meshgrid(*[[-e, e] for e in extent], indexing="ij")).reshape(3, -1).T
        corners = corners @ self.T_link_shape[:3, :3].T + self.T_link_shape[:3, 3]
        return corners.min(0), corners.max(0)


def _rounded_sdf_np(x: np.ndarray, half: np.ndarray, rounding: float, radial: bool) -> np.ndarray:
    a = np.abs(x)
    if radial:
        a = np.stack([np.hypot(x[:, 0], x[:, 1]), np.full(len(x), -1.0), a[:, 2]], axis=1)
    q = a - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0) - rounding


def _core_distance(x: torch.Tensor, half: torch.Tensor, radial: torch.Tensor) -> torch.Tensor:
    """Signed distance (...) m of points ``x`` (..., 3) in a primitive's frame to its core: the
    box of half extents ``half`` (..., 3), or where ``radial`` (...) the disc of radius
    ``half[0]`` swept along z over +-``half[2]``. The primitive's own distance is this less its
    rounding (torch twin of :meth:`Primitive.sdf`)."""
    a = x.abs()
    rho = torch.linalg.vector_norm(x[..., :2], dim=-1)  # its gradient at 0 is 0, not NaN
    a = torch.where(
        radial[..., None], torch.stack([rho, torch.full_like(rho, -1.0), a[..., 2]], -1), a
    )
    q = a - half
    return torch.linalg.vector_norm(q.clamp(min=0.0), dim=-1) + q.amax(dim=-1).clamp(max=0.0)


def hand_primitives(urdf: str | None = None) -> list[Primitive]:
    """The collision primitives of the hand URDF (``urdf`` text; the shipped file when None), in
    file order, as PyBullet models them (see the module docstring)."""
    root = ET.fromstring(data_path("robots", HAND_URDF).read_text() if urdf is None else urdf)
    out = []
    for link in root.findall("link"):
        for collision in link.findall("collision"):
            origin = collision.find("origin")
            xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()]
            rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()]
            T = np.eye(4)
            T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()
            T[:3, 3] = xyz
            geometry = collision.find("geometry")[0]
            kind = geometry.tag
            if kind == "box":
                size = np.array([float(v) for v in geometry.get("size").split()])
                half, rounding, radial = size / 2 - BULLET_MARGIN, BULLET_MARGIN, False
            elif kind in ("cylinder", "capsule"):
                r, length = float(geometry.get("radius")), float(geometry.get("length"))
                if kind == "cylinder":
                    half, rounding, radial = np.array([r, 0.0, length / 2]), BULLET_MARGIN, True
                else:
                    half, rounding, radial = np.array([0.0, 0.0, length / 2]), r, False
            elif kind == "sphere":
                half, rounding, radial = np.zeros(3), float(geometry.get("radius")), False
            else:
                raise InputError(f"hand link {link.get('name')!r}: unsupported geometry {kind!r}")
            out.append(Primitive(link.get("name"), kind, T, half, rounding, radial))
    return out


def collision_digest(urdf: str | None = None) -> str:
    """sha256 of the hand URDF's collision elements (what the spheres were fitted to)."""
    root = ET.fromstring(data_path("robots", HAND_URDF).read_text() if urdf is None else urdf)
    text = "".join(
        link.get("name") + ET.tostring(c, encoding="unicode")
        for link in root.findall("link")
        for c in link.findall("collision")
    )
    return hashlib.sha256(text.encode()).hexdigest()


# --------------------------------------------------------------------------------------------
# fitting


def _grid(lower: np.ndarray, upper: np.ndarray, spacing: float) -> np.ndarray:
    """Points (N, 3) of a grid of about ``spacing`` over a box, symmetric about its centre."""
    axes = []
    for lo, hi in zip(lower, upper, strict=True):
        n = max(int(np.ceil((hi - lo) / spacing)), 1)
        axes.append((lo + hi) / 2 + (np.arange(n + 1) - n / 2) * (hi - lo) / n)
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def _level_set_points(prim: Primitive, level: float, spacing: float) -> np.ndarray:
    """Points (N, 3) in the link frame on ``prim.sdf == level`` (< 0), about ``spacing`` apart:
    grid points near the level set, projected onto it along the distance gradient."""
    lower, upper = prim.bounds()
    grid = _grid(lower - spacing, upper + spacing, spacing)
    points = grid[np.abs(prim.sdf(grid) - level) < spacing]
    h = 1e-7
    for _ in range(3):  # exact distances: one step lands on it; repeat against round-off
        grad = np.stack(
            [(prim.sdf(points + h * e) - prim.sdf(points - h * e)) / (2 * h) for e in np.eye(3)],
            axis=1,
        )
        grad /= np.maximum(np.linalg.norm(grad, axis=1, keepdims=True), 1e-12)
        points = points - (prim.sdf(points) - level)[:, None] * grad
    return points


def fit_link(
    prims: list[Primitive],
    protrusion: float = PROTRUSION,
    cover_tolerance: float = COVER_TOLERANCE,
) -> tuple[np.ndarray, np.ndarray]:
    """Spheres for one link made of ``prims``: centres (n, 3) m in the link frame, radii (n,) m.

    Greedy set cover (see the module docstring): the union lies within the link grown by
    ``protrusion`` and covers the targets on the link shrunk by ``cover_tolerance``.
    """

    def sdf_link(points):
        return np.min([p.sdf(points) for p in prims], axis=0)

    shell = np.concatenate([_level_set_points(p, -cover_tolerance, _TARGET_SPACING) for p in prims])
    shell = shell[sdf_link(shell) > -cover_tolerance - 1e-4]  # not deep inside another primitive
    lower = np.min([p.bounds()[0] for p in prims], axis=0)
    upper = np.max([p.bounds()[1] for p in prims], axis=0)
    inner = _grid(lower, upper, _INTERIOR_SPACING)
    inner = inner[sdf_link(inner) < -cover_tolerance]
    targets = np.concatenate([shell, inner])

    candidates = np.concatenate(
        [_grid(*p.bounds(), _CANDIDATE_SPACING) for p in prims]
        + [np.array([p.T_link_shape[:3, 3]]) for p in prims]
    )
    depth = -sdf_link(candidates)
    candidates, radii = candidates[depth > 0], depth[depth > 0] + protrusion
    tree = cKDTree(targets)
    covers = [
        np.asarray(tree.query_ball_point(c, r - _COVER_MARGIN), dtype=np.int64)
        for c, r in zip(candidates, radii, strict=True)
    ]
    # lazy greedy: a candidate's gain only falls as targets get covered
    count = np.zeros(len(targets), dtype=np.int64)
    heap = [(-len(c), i) for i, c in enumerate(covers)]
    heapq.heapify(heap)
    chosen: list[int] = []
    uncovered = len(targets)
    while heap and uncovered:
        negative_gain, i = heapq.heappop(heap)
        gain = int((count[covers[i]] == 0).sum())
        if gain == -negative_gain and gain > 0:
            chosen.append(i)
            count[covers[i]] += 1
            uncovered -= gain
        elif gain > 0:
            heapq.heappush(heap, (-gain, i))
    if uncovered:
        raise RuntimeError(f"sphere fit of {prims[0].link!r} left targets uncovered")
    keep = []
    for i in reversed(chosen):  # the last picks are the smallest: drop those others cover
        if (count[covers[i]] >= 2).all():
            count[covers[i]] -= 1
        else:
            keep.append(i)
    keep = sorted(keep, key=chosen.index)
    return candidates[keep], radii[keep]


# --------------------------------------------------------------------------------------------
# the data file


@dataclass(frozen=True)
class SphereModel:
    """The fitted spheres and the self-collision plan: the content of the data file.

    ``links`` (S,) the URDF link each sphere was fitted on; ``centres`` (S, 3) m in that link's
    frame; ``radii`` (S,) m. ``pairs`` (P,) the checked link pairs, in :class:`HandSelfCollision`
    order. ``tests`` (P,): for each pair, the sphere-primitive distances that make its clearance,
    as ``(spheres, primitives)``: sphere indices, all on one link of the pair, and for each the
    index of a primitive of the other link (among its collision elements, URDF order); only tests
    that came within the prune distance are listed. ``parameters``: fit settings, URDF digest.
    """

    links: tuple[str, ...]
    centres: np.ndarray
    radii: np.ndarray
    pairs: tuple[tuple[str, str], ...]
    tests: tuple[tuple[tuple[int, ...], tuple[int, ...]], ...]
    parameters: dict

    def to_json(self) -> str:
        """The data file's text: one line per sphere and per pair."""
        head = {
            "description": "sphere model of the Allegro + BioTac hand's collision geometry "
            "(stages.robot.hand_spheres): sphere centres m in the frame of their link, radii m; "
            "per self-collision pair, the sphere-primitive distance tests",
            "regenerate": "python -m stages.robot.hand_spheres",
            "parameters": self.parameters,
        }
        spheres = [
            json.dumps(
                {
                    "link": link,
                    "centre": [round(float(v), 7) for v in c],
                    "radius": round(float(r), 7),
                }
            )
            for link, c, r in zip(self.links, self.centres, self.radii, strict=True)
        ]
        pairs = [
            json.dumps({"pair": list(pair), "spheres": list(index), "primitives": list(prims)})
            for pair, (index, prims) in zip(self.pairs, self.tests, strict=True)
        ]
        text = json.dumps(head, indent=1)[:-2]
        text += ',\n "spheres": [\n  ' + ",\n  ".join(spheres) + "\n ],"
        text += '\n "self_collision": [\n  ' + ",\n  ".join(pairs) + "\n ]\n}\n"
        return text

    @classmethod
    def from_json(cls, text: str) -> SphereModel:
        doc = json.loads(text)
        spheres = doc["spheres"]
        return cls(
            tuple(s["link"] for s in spheres),
            np.array([s["centre"] for s in spheres], dtype=float).reshape(-1, 3),
            np.array([s["radius"] for s in spheres], dtype=float),
            tuple(tuple(p["pair"]) for p in doc["self_collision"]),
            tuple((tuple(p["spheres"]), tuple(p["primitives"])) for p in doc["self_collision"]),
            doc["parameters"],
        )


def load_sphere_model(path: Path | None = None) -> SphereModel:
    """The shipped sphere model (``data/robots/hand_spheres.json``) or the one at ``path``."""
    path = data_path("robots", SPHERES_FILE) if path is None else Path(path)
    return SphereModel.from_json(path.read_text())


# --------------------------------------------------------------------------------------------
# results


@dataclass(frozen=True)
class SelfClearance:
    """Self-collision of a batch of hand configurations under the sphere model.

    ``pair_clearance`` (B, P) m: signed clearance of every checked link pair (negative = in
    collision; capped at ``max_distance``), pairs in :attr:`HandSpheres.pairs` order;
    ``min_clearance`` (B,) m and ``min_pair`` (B,) the index of the closest pair; ``colliding``
    (B, P) bool (clearance < 0); ``in_collision`` (B,) bool; ``n_links`` (B,) the number of links
    in colliding pairs (``self_coll(q)`` of the paper). ``pair_jacobians`` (B, P, 16) and
    ``min_jacobian`` (B, 16) m/rad: d(clearance)/dq, zero where a clearance is capped; None when
    not asked for.
    """

    pair_clearance: torch.Tensor
    min_clearance: torch.Tensor
    min_pair: torch.Tensor
    colliding: torch.Tensor
    in_collision: torch.Tensor
    n_links: torch.Tensor
    pair_jacobians: torch.Tensor | None
    min_jacobian: torch.Tensor | None


@dataclass(frozen=True)
class Clearance:
    """Clearance of the hand's spheres to an obstacle: ``values`` (B,) m, the min over spheres of
    distance(centre) - radius; ``sphere`` (B,) the index of the closest sphere; ``jacobians``
    (B, 16) m/rad d(values)/dq, None when not asked for."""

    values: torch.Tensor
    sphere: torch.Tensor
    jacobians: torch.Tensor | None


class _SDFQuery(torch.autograd.Function):
    """A numpy signed distance source at torch points (..., 3): returns values (...) and
    gradients (..., 3), world frame; autograd runs through the values by the gradients."""

    @staticmethod
    def forward(ctx, points: torch.Tensor, sdf):
        answer = sdf.query(points.detach().reshape(-1, 3).cpu().numpy())
        values = torch.as_tensor(np.asarray(answer.values), dtype=points.dtype)
        gradients = torch.as_tensor(np.asarray(answer.gradients), dtype=points.dtype)
        values = values.reshape(points.shape[:-1]).to(points.device)
        gradients = gradients.reshape(points.shape).to(points.device)
        ctx.save_for_backward(gradients)
        ctx.mark_non_differentiable(gradients)
        return values, gradients

    @staticmethod
    def backward(ctx, grad_values, grad_gradients):
        (gradients,) = ctx.saved_tensors
        return grad_values[..., None] * gradients, None


# --------------------------------------------------------------------------------------------
# the model


class HandSpheres:
    """Batched, differentiable clearances of the hand's sphere model (see the module docstring).

    Args:
        kinematics: the hand FK (its dtype and device are used); a new float64 CPU one if None.
        model: the sphere model; the shipped ``data/robots/hand_spheres.json`` if None.
    """

    def __init__(self, kinematics: HandKinematics | None = None, model: SphereModel | None = None):
        self.kinematics = HandKinematics() if kinematics is None else kinematics
        self.model = load_sphere_model() if model is None else model
        kin = self.kinematics
        dtype, device = kin.dtype, kin.device
        self.dtype, self.device = dtype, device
        self.pairs: tuple[tuple[str, str], ...] = self.model.pairs
        """The checked link pairs (P,), :class:`HandSelfCollision` order."""
        self.links: tuple[str, ...] = self.model.links
        """(S,) the link of every sphere."""
        self.radii = torch.as_tensor(self.model.radii, dtype=dtype, device=device)
        """(S,) m sphere radii."""

        def tensor(values, kind=dtype):
            return torch.as_tensor(np.asarray(values), dtype=kind, device=device)

        # bodies: palm 0, finger f link k 1 + 4 f + k; every link rides on one of them
        q0 = torch.zeros(1, 16, dtype=dtype, device=device)
        poses = {name: T[0].cpu().double().numpy() for name, T in kin.link_poses(q0).items()}
        prims = hand_primitives()
        names = {*self.links, *(p.link for p in prims), *(n for pair in self.pairs for n in pair)}
        body_of: dict[str, int] = {}
        T_body_link: dict[str, np.ndarray] = {}
        for name in sorted(names):
            if name == PALM_LINK:
                body_of[name], T_body_link[name] = 0, np.eye(4)
                continue
            point = kin.point_set([name], np.zeros((1, 3)))
            f, k = int(point.finger[0]), int(point.link[0])
            body_of[name] = 1 + _FINGER_LINKS * f + k
            body = poses[f"{FINGERS[f]}_link_{k}"]
            T_body_link[name] = np.linalg.inv(body) @ poses[name]
        chain = np.zeros((1 + 16, 16))  # joints that move each body
        for f in range(len(FINGERS)):
            for k in range(_FINGER_LINKS):
                chain[1 + _FINGER_LINKS * f + k, _FINGER_LINKS * f : _FINGER_LINKS * f + k + 1] = 1

        # spheres in their body's frame
        s_body = np.array([body_of[name] for name in self.links], dtype=np.int64)
        centres = self.model.centres.reshape(-1, 3)
        s_local = np.array(
            [
                T_body_link[n][:3, :3] @ c + T_body_link[n][:3, 3]
                for n, c in zip(self.links, centres, strict=True)
            ]
        ).reshape(-1, 3)
        self._s_body = tensor(s_body, torch.long)
        self._s_local = tensor(s_local)
        self._s_local4 = tensor(np.concatenate([s_local, np.ones((len(s_local), 1))], axis=1))
        self._s_chain = tensor(chain[s_body])  # (S, 16)

        # primitives in their body's frame
        p_body = np.array([body_of[p.link] for p in prims], dtype=np.int64)
        self._p_body = tensor(p_body, torch.long)
        self._T_body_prim = tensor(np.stack([T_body_link[p.link] @ p.T_link_shape for p in prims]))

        # self-collision tests (Q,): sphere, primitive, pair; grouped by (body, primitive) combo
        by_link: dict[str, list[int]] = {}
        for i, prim in enumerate(prims):
            by_link.setdefault(prim.link, []).append(i)
        t_sphere, t_prim, t_pair = [], [], []
        for index, ((a, b), (spheres, primitives)) in enumerate(
            zip(self.pairs, self.model.tests, strict=True)
        ):
            for s, k in zip(spheres, primitives, strict=True):
                other = b if self.links[s] == a else a
                t_sphere.append(s)
                t_prim.append(by_link[other][k])
                t_pair.append(index)
        t_sphere = np.asarray(t_sphere, dtype=np.int64)
        t_prim = np.asarray(t_prim, dtype=np.int64)
        combos, t_combo = np.unique(
            np.stack([s_body[t_sphere], t_prim], 1).reshape(-1, 2), axis=0, return_inverse=True
        )
        self._c_body = tensor(combos[:, 0], torch.long)
        self._c_prim = tensor(combos[:, 1], torch.long)
        self._t_combo = tensor(t_combo.reshape(-1), torch.long)
        self._t_sphere = tensor(t_sphere, torch.long)
        self._t_prim = tensor(t_prim, torch.long)
        self._t_pair = tensor(t_pair, torch.long)
        self._t_local = self._s_local[self._t_sphere]
        self._t_half = tensor(np.stack([p.half for p in prims]))[self._t_prim]
        self._t_offset = (
            tensor([p.rounding for p in prims])[self._t_prim] + self.radii[self._t_sphere]
        )
        self._t_radial = tensor([p.radial for p in prims], torch.bool)[self._t_prim]
        self._t_chain = tensor(chain[s_body[t_sphere]] - chain[p_body[t_prim]])  # (Q, 16)

        # clusters of up to _CLUSTER tests of one pair against one primitive, spheres close
        # together, with a bounding sphere: the tests of a cluster that cannot come within the
        # query distance are never evaluated
        groups: dict[tuple[int, int], list[int]] = {}
        for i, key in enumerate(zip(t_pair, t_prim, strict=True)):
            groups.setdefault(key, []).append(i)
        radii = self.model.radii
        u_tests, u_centre, u_radius, u_pair, u_prim, u_combo = [], [], [], [], [], []
        for (pair_index, prim_index), members in groups.items():
            members = np.asarray(members, dtype=np.int64)
            points = s_local[t_sphere[members]]
            members = members[np.argsort(points[:, np.ptp(points, axis=0).argmax()], kind="stable")]
            for chunk in np.array_split(members, -(-len(members) // _CLUSTER)):
                c, r = s_local[t_sphere[chunk]], radii[t_sphere[chunk]]
                centre = ((c - r[:, None]).min(0) + (c + r[:, None]).max(0)) / 2
                u_tests.append(np.pad(chunk, (0, _CLUSTER - len(chunk)), constant_values=-1))
                u_centre.append(centre)
                u_radius.append(float((np.linalg.norm(c - centre, axis=1) + r).max()))
                u_pair.append(pair_index)
                u_prim.append(prim_index)
                u_combo.append(int(t_combo.reshape(-1)[chunk[0]]))
        u_prim = np.asarray(u_prim, dtype=np.int64)
        u_tests = np.asarray(u_tests, dtype=np.int64).reshape(-1, _CLUSTER)
        rounding = np.array([p.rounding for p in prims])
        pad = u_tests < 0
        # per cluster: its tests (-1 pad), the homogeneous sphere centres in the sphere body's
        # frame (U, K, 4), and rounding + sphere radius (U, K) (-inf pad: an infinite distance)
        self._u_tests = tensor(u_tests, torch.long)
        local = s_local[t_sphere[np.where(pad, 0, u_tests)]]
        self._u_local = tensor(np.concatenate([local, np.ones((*local.shape[:2], 1))], axis=2))
        offset = rounding[u_prim][:, None] + radii[t_sphere[np.where(pad, 0, u_tests)]]
        self._u_offsets = tensor(np.where(pad, -np.inf, offset))
        centre = np.asarray(u_centre).reshape(-1, 3)
        self._u_centre = tensor(np.concatenate([centre, np.ones((len(centre), 1))], axis=1))
        self._u_offset = tensor(rounding[u_prim] + np.asarray(u_radius))
        self._u_pair = tensor(u_pair, torch.long)
        self._u_combo = tensor(u_combo, torch.long)
        self._u_half = tensor(np.stack([p.half for p in prims]))[u_prim]
        self._u_radial = tensor([p.radial for p in prims], torch.bool)[u_prim]

        # joint axes in their link's frame (16, 3)
        axes = []
        for f in range(len(FINGERS)):
            for j in range(_FINGER_LINKS):
                axis = kin.chain.find_frame(f"{FINGERS[f]}_link_{j}").joint.axis.reshape(3)
                axes.append((axis / axis.norm()).to(dtype=dtype, device=device))
        self._axes_local = torch.stack(axes)

        # links of every pair, for n_links
        pair_links = sorted({n for pair in self.pairs for n in pair})
        incidence = np.zeros((len(self.pairs), len(pair_links)))
        for index, (a, b) in enumerate(self.pairs):
            incidence[index, [pair_links.index(a), pair_links.index(b)]] = 1.0
        self._pair_links = tensor(incidence)

    @property
    def n_spheres(self) -> int:
        return len(self.links)

    @property
    def n_tests(self) -> int:
        """Sphere-primitive distances evaluated per configuration by :meth:`self_collision`."""
        return int(self._t_sphere.numel())

    # ---------------------------------------------------------------------------------------
    # kinematics

    def _q(self, q) -> torch.Tensor:
        q = torch.as_tensor(q, dtype=self.dtype, device=self.device)
        q = q.unsqueeze(0) if q.ndim == 1 else q
        if q.ndim != 2 or q.shape[1] != 16:
            raise InputError(f"expected hand joints of shape (B, 16), got {tuple(q.shape)}")
        return q

    def _bodies(self, q: torch.Tensor) -> torch.Tensor:
        """Palm-frame poses (B, 17, 4, 4) of the hand's rigid bodies: the palm, then link k of
        finger f at 1 + 4 f + k."""
        frames = self.kinematics.link_frames(q).reshape(q.shape[0], 16, 4, 4)
        eye = torch.eye(4, dtype=frames.dtype, device=frames.device).expand(q.shape[0], 1, 4, 4)
        return torch.cat([eye, frames], dim=1)

    def _plucker(self, T: torch.Tensor) -> torch.Tensor:
        """Joint lines (B, 6, 16) from body poses ``T`` (B, 17, 4, 4): per joint its axis a and
        moment o x a (o a point on the axis), so that the velocity of a point x moved by joint
        j, dotted with n, is ``[x x n, n] . [a, o x a]``."""
        frames = T[:, 1:].detach()
        axes = (frames[..., :3, :3] @ self._axes_local[..., None])[..., 0]  # (B, 16, 3)
        moments = torch.cross(frames[..., :3, 3], axes, dim=-1)
        return torch.cat([axes, moments], dim=-1).transpose(1, 2)

    @staticmethod
    def _columns(lines: torch.Tensor, points: torch.Tensor, normals: torch.Tensor):
        """``n . (a_j x (x - o_j))`` (N, 16) for ``points`` and unit ``normals`` (N, 3), palm
        frame, and the joint lines (N, 6, 16) of their batch entries."""
        wrench = torch.cat([torch.cross(points, normals, dim=-1), normals], dim=-1)
        return (wrench[:, None, :] @ lines)[:, 0]

    def sphere_centres(self, q) -> torch.Tensor:
        """Palm-frame centres (B, S, 3) m of all spheres at hand joints ``q`` (B, 16) rad."""
        return self._centres(self._bodies(self._q(q)))

    def _centres(self, T: torch.Tensor) -> torch.Tensor:
        T = T[:, :, :3].index_select(1, self._s_body)  # (B, S, 3, 4)
        return (T @ self._s_local4[..., None])[..., 0]

    # ---------------------------------------------------------------------------------------
    # self-collision

    def _combo_transforms(self, bodies: torch.Tensor):
        """Per (sphere body, primitive) combo, the transform (B, C, 3, 4) from the body frame to
        the primitive frame; and the palm-frame primitive poses (B, n_prims, 4, 4)."""
        T_prim = bodies.index_select(1, self._p_body) @ self._T_body_prim
        T_p = T_prim.index_select(1, self._c_prim)
        R_c = T_p[..., :3, :3].transpose(-1, -2)
        T_b = bodies.index_select(1, self._c_body)
        t = R_c @ (T_b[..., :3, 3] - T_p[..., :3, 3])[..., None]
        return torch.cat([R_c @ T_b[..., :3, :3], t], dim=-1), T_prim

    def _test_values(self, bodies: torch.Tensor) -> torch.Tensor:
        """All sphere-primitive tests (B, Q), m, without culling (for planning and checks)."""
        T_comb, _ = self._combo_transforms(bodies)
        T_t = T_comb.index_select(1, self._t_combo)
        x = (T_t[..., :3] @ self._t_local[..., None])[..., 0] + T_t[..., 3]
        return _core_distance(x, self._t_half, self._t_radial) - self._t_offset

    def self_collision(
        self, q, jacobians: bool = True, max_distance: float = PRUNE_DISTANCE
    ) -> SelfClearance:
        """Self-collision clearances at hand joints ``q`` (B, 16) or (16,) rad, capped at
        ``max_distance`` m (at most ``PRUNE_DISTANCE``, below which they are exact).

        Differentiable by autograd in ``q``; with ``jacobians`` also returns closed-form
        d(clearance)/dq. See :class:`SelfClearance`.
        """
        if max_distance > PRUNE_DISTANCE:
            raise InputError(f"max_distance {max_distance} m exceeds {PRUNE_DISTANCE} m")
        q = self._q(q)
        B, P, U = q.shape[0], len(self.pairs), len(self._u_pair)
        bodies = self._bodies(q)
        T_comb, T_prim = self._combo_transforms(bodies)
        # clusters whose bounding sphere comes within max_distance: (A,) batch and cluster
        T_u = T_comb.index_select(1, self._u_combo)  # (B, U, 3, 4)
        x_u = (T_u @ self._u_centre[..., None])[..., 0]
        bound = _core_distance(x_u, self._u_half, self._u_radial) - self._u_offset
        (flat,) = torch.nonzero(bound.detach().reshape(-1) < max_distance, as_tuple=True)
        b_a, u_a = flat // U, flat % U
        # their tests (A, K)
        T_a = T_u.reshape(B * U, 3, 4).index_select(0, flat)
        x = torch.bmm(self._u_local.index_select(0, u_a), T_a.transpose(1, 2))  # homogeneous
        half = self._u_half.index_select(0, u_a)[:, None]
        core = _core_distance(x, half, self._u_radial.index_select(0, u_a)[:, None])
        v = core - self._u_offsets.index_select(0, u_a)
        v_min, k_min = v.min(dim=1)  # (A,)
        slot = b_a * P + self._u_pair.index_select(0, u_a)
        clearance = v_min.new_full((B * P,), max_distance)
        clearance = clearance.scatter_reduce(0, slot, v_min, reduce="amin", include_self=True)
        clearance = clearance.view(B, P)
        min_clearance, min_pair = clearance.min(dim=1)
        colliding = clearance < 0
        n_links = ((colliding.to(self.dtype) @ self._pair_links) > 0).sum(dim=1)
        pair_J = min_J = None
        if jacobians:
            pair_J = clearance.new_zeros(B * P, 16)
            if len(u_a):
                # the active entry that gives each pair's clearance (-1: none, capped)
                flat = clearance.detach().reshape(-1)
                hit = (v_min.detach() == flat[slot]) & (v_min.detach() < max_distance)
                entry = torch.where(hit, torch.arange(len(u_a), device=self.device), -1)
                winner = torch.full((B * P,), -1, dtype=torch.long, device=self.device)
                winner = winner.scatter_reduce(0, slot, entry, reduce="amax", include_self=True)
                (e,) = torch.nonzero(winner >= 0, as_tuple=True)
                w = winner[e]
                k = k_min[w]
                test, x_e = self._u_tests[u_a[w], k], x.detach()[w, k]
                pair_J[e] = self._test_jacobians(bodies, e // P, test, x_e, T_prim.detach())
            pair_J = pair_J.view(B, P, 16)
            min_J = pair_J[torch.arange(B, device=self.device), min_pair]
        return SelfClearance(
            clearance,
            min_clearance,
            min_pair,
            colliding,
            colliding.any(dim=1),
            n_links,
            pair_J,
            min_J,
        )

    def _test_jacobians(self, bodies, batch, test, x, T_prim) -> torch.Tensor:
        """d(value)/dq (N, 16) of tests ``test`` (N,) of batch entries ``batch`` (N,) at
        primitive-frame points ``x`` (N, 3): the primitive's outward normal n at the sphere
        centre c, dotted with the velocity of c on the sphere's body less that on the
        primitive's body, i.e. ``n . (a_j x (c - o_j))`` signed by which body joint j moves."""
        with torch.enable_grad():
            x = x.detach().requires_grad_(True)
            distance = _core_distance(x, self._t_half[test], self._t_radial[test])
            (g,) = torch.autograd.grad(distance.sum(), x)
        x = x.detach()
        T = T_prim[batch, self._t_prim[test]]
        n = (T[:, :3, :3] @ g[..., None])[..., 0]
        c = (T[:, :3, :3] @ x[..., None])[..., 0] + T[:, :3, 3]
        lines = self._plucker(bodies)[batch]
        return self._columns(lines, c, n) * self._t_chain[test]

    # ---------------------------------------------------------------------------------------
    # environment

    def _world(self, q, T_world_palm):
        q = self._q(q)
        bodies = self._bodies(q)
        T = torch.as_tensor(T_world_palm, dtype=self.dtype, device=self.device)
        T = T.expand(q.shape[0], 4, 4) if T.ndim == 2 else T
        if T.shape != (q.shape[0], 4, 4):
            raise InputError(f"T_world_palm must be (4, 4) or (B, 4, 4), got {tuple(T.shape)}")
        centres = self._centres(bodies)
        world = centres @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]
        return bodies, T, centres, world

    def _clearance(self, bodies, T, centres, per_sphere, gradients_world, jacobians) -> Clearance:
        values, sphere = per_sphere.min(dim=1)
        J = None
        if jacobians:
            batch = torch.arange(per_sphere.shape[0], device=self.device)
            n = (gradients_world[batch, sphere][:, None, :] @ T[:, :3, :3].detach())[:, 0]
            c = centres.detach()[batch, sphere]
            J = self._columns(self._plucker(bodies), c, n) * self._s_chain[sphere]
        return Clearance(values, sphere, J)

    def plane_clearance(self, q, T_world_palm, height: float = 0.0, jacobians: bool = True):
        """Clearance (B,) m of the spheres above the plane world ``z = height`` (the table), the
        palm at ``T_world_palm`` (4, 4) or (B, 4, 4), hand joints ``q`` (B, 16) rad. Returns
        :class:`Clearance`; differentiable by autograd in ``q`` and ``T_world_palm``."""
        bodies, T, centres, world = self._world(q, T_world_palm)
        per_sphere = world[..., 2] - height - self.radii
        up = torch.zeros_like(world.detach())
        up[..., 2] = 1.0
        return self._clearance(bodies, T, centres, per_sphere, up, jacobians)

    def sdf_clearance(self, q, T_world_palm, sdf, jacobians: bool = True) -> Clearance:
        """Clearance (B,) m of the spheres to the signed distance source ``sdf`` (world frame,
        :class:`stages.geometry.sdf.SignedDistance`): min over spheres of sdf(centre) - radius,
        the palm at ``T_world_palm`` (4, 4) or (B, 4, 4), hand joints ``q`` (B, 16) rad. Returns
        :class:`Clearance`; differentiable by autograd through the SDF's gradients."""
        bodies, T, centres, world = self._world(q, T_world_palm)
        values, gradients = _SDFQuery.apply(world, sdf)
        return self._clearance(bodies, T, centres, values - self.radii, gradients, jacobians)


# --------------------------------------------------------------------------------------------
# sampling, pruning, generation


def sample_joints(
    n: int, rng: np.random.Generator, lower: np.ndarray, upper: np.ndarray
) -> np.ndarray:
    """``n`` hand joint vectors (n, 16) rad within [lower, upper] (16,), biased towards curled
    hands so that self-collisions are common: a third uniform, a third with every joint drawn
    from Beta(3, 1) towards its upper (flexed) limit, a third with every joint at one of its
    limits or uniform in between (one chance in three each). The finger splay joints (index,
    middle and ring joint 0) are always uniform."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    u = rng.uniform(size=(n, 16))
    kind = rng.integers(0, 3, size=(n, 1))
    curled = rng.beta(3.0, 1.0, size=(n, 16))
    extreme = rng.choice(np.array([0.0, 1.0, np.nan]), size=(n, 16))
    extreme = np.where(np.isnan(extreme), rng.uniform(size=(n, 16)), extreme)
    u = np.where(kind == 1, curled, np.where(kind == 2, extreme, u))
    splay = [_FINGER_LINKS * f for f in range(3)]
    u[:, splay] = rng.uniform(size=(n, 3))
    return lower + (upper - lower) * u


def plan_tests(
    links: tuple[str, ...],
    centres: np.ndarray,
    radii: np.ndarray,
    pairs: tuple[tuple[str, str], ...],
    kinematics: HandKinematics,
    n_samples: int = PRUNE_SAMPLES,
    seed: int = SEED,
    keep_below: float = PRUNE_DISTANCE + PRUNE_SAFETY,
    chunk: int = 200,
) -> tuple[tuple[tuple[int, ...], tuple[int, ...]], ...]:
    """The self-collision tests of every pair: over ``n_samples`` joint vectors of
    :func:`sample_joints` (seeded) plus both limit vectors, the sphere-primitive tests that came
    within ``keep_below`` m, on the link of the pair with fewer of them (never the palm)."""
    rng = np.random.default_rng(seed)
    lower, upper = kinematics.lower.cpu().numpy(), kinematics.upper.cpu().numpy()
    samples = np.concatenate(
        [sample_joints(n_samples, rng, lower, upper), lower[None], upper[None]]
    )
    n_prims: dict[str, int] = {}
    for prim in hand_primitives():
        n_prims[prim.link] = n_prims.get(prim.link, 0) + 1
    by_link: dict[str, list[int]] = {}
    for i, link in enumerate(links):
        by_link.setdefault(link, []).append(i)
    kept = []
    for side in (0, 1):
        tests = []
        for pair in pairs:
            mine, other = pair[side], pair[1 - side]
            spheres = by_link[mine] if mine != PALM_LINK else []
            tests.append(
                (
                    tuple(s for s in spheres for _ in range(n_prims[other])),
                    tuple(k for _ in spheres for k in range(n_prims[other])),
                )
            )
        model = SphereModel(links, centres, radii, pairs, tuple(tests), {})
        hand = HandSpheres(kinematics, model)
        closest = torch.full((hand.n_tests,), float("inf"), dtype=hand.dtype)
        with torch.no_grad():
            for start in range(0, len(samples), chunk):
                q = torch.as_tensor(samples[start : start + chunk], dtype=hand.dtype)
                values = hand._test_values(hand._bodies(q))
                closest = torch.minimum(closest, values.min(dim=0).values)
        near = (closest < keep_below).tolist()
        chosen, start = [], 0
        for spheres, primitives in tests:
            keep = [i for i in range(len(spheres)) if near[start + i]]
            chosen.append((tuple(spheres[i] for i in keep), tuple(primitives[i] for i in keep)))
            start += len(spheres)
        kept.append(chosen)
        log.info("side %d: %d of %d tests kept", side, sum(near), len(near))
    plan = []
    for first, second, pair in zip(kept[0], kept[1], pairs, strict=True):
        if pair[0] == PALM_LINK:
            plan.append(second)
        elif pair[1] == PALM_LINK:
            plan.append(first)
        else:
            plan.append(first if len(first[0]) <= len(second[0]) else second)
    return tuple(plan)


def checked_pairs() -> tuple[tuple[str, str], ...]:
    """The link pairs :class:`HandSelfCollision` checks, in its order (needs PyBullet)."""
    from stages.robot.self_collision import HandSelfCollision

    with HandSelfCollision() as checker:
        return tuple((checker.link_names[a], checker.link_names[b]) for a, b in checker.pairs)


def fit_spheres() -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """Spheres of every link of the shipped hand URDF: links (S,), centres (S, 3) m in the link
    frames, radii (S,) m (rounded to 0.1 um, as stored)."""
    prims = hand_primitives()
    links: list[str] = []
    centres, radii = [], []
    for link in dict.fromkeys(p.link for p in prims):
        c, r = fit_link([p for p in prims if p.link == link])
        log.info("%s: %d spheres", link, len(r))
        links += [link] * len(r)
        centres.append(c)
        radii.append(r)
    return tuple(links), np.round(np.concatenate(centres), 7), np.round(np.concatenate(radii), 7)


def fit_hand(kinematics: HandKinematics | None = None) -> SphereModel:
    """Fit the sphere model of the shipped hand URDF and plan its self-collision tests."""
    kinematics = HandKinematics() if kinematics is None else kinematics
    links, centres, radii = fit_spheres()
    pairs = checked_pairs()
    tests = plan_tests(links, centres, radii, pairs, kinematics)
    parameters = {
        "urdf": HAND_URDF,
        "urdf_collision_sha256": collision_digest(),
        "bullet_margin": BULLET_MARGIN,
        "protrusion": PROTRUSION,
        "cover_tolerance": COVER_TOLERANCE,
        "cover_margin": _COVER_MARGIN,
        "target_spacing": _TARGET_SPACING,
        "prune_distance": PRUNE_DISTANCE,
        "prune_safety": PRUNE_SAFETY,
        "prune_samples": PRUNE_SAMPLES,
        "seed": SEED,
    }
    return SphereModel(links, centres, radii, pairs, tests, parameters)


def main(argv: list[str] | None = None) -> None:
    """``python -m stages.robot.hand_spheres [OUT]``: refit and write the sphere model
    (default ``data/robots/hand_spheres.json``)."""
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else data_root() / "robots" / SPHERES_FILE
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    model = fit_hand()
    tmp = out.with_suffix(".tmp")
    tmp.write_text(model.to_json())
    tmp.replace(out)
    n_tests = sum(len(spheres) for spheres, _ in model.tests)
    print(f"{out}: {len(model.radii)} spheres, {n_tests} self-collision tests")


if __name__ == "__main__":
    main()
