"""Baseline B4's signed distance: a mesh of the visible surface only (paper §V-B).

B4 runs our pipeline with ``SDF^`` taken from a mesh of the partial view instead of PointSDF:
marching cubes over the visible points, then the signed distance of that mesh. This module builds
that :class:`~stages.geometry.sdf.SignedDistance` from the perceived object cloud (world frame).

How the mesh is made (:meth:`VisibleMeshSDF.from_cloud`):

1. Every cloud point gets a local plane (centroid and normal of its ``neighbours`` nearest points,
   by PCA). The normals are not oriented: no camera pose is needed.
2. On a fine grid (step ``h = max(voxel_size / upsample, min_step)``, default voxel size = the
   cloud's largest extent / 26 as :mod:`stages.perception.voxels`), the field

       f(x) = max( sum_i w_i |n_i . (x - c_i)| / sum_i w_i ,  d(x) - cover )

   is evaluated near the cloud: the first term is a smoothed *unsigned* distance to the local
   planes (Gaussian weights over the 8 nearest points), ``d(x)`` is the distance to the nearest
   point and ``cover`` (1.5 x the median point spacing) bounds how far the surface reaches past
   the points (it bridges the gaps between neighbouring pixels and rounds off the silhouette).
3. Marching cubes (``skimage.measure.marching_cubes``) at level ``shell`` (default ``h``) gives a
   closed, watertight *thin shell*: the visible sheet thickened by ``shell`` to either side.

Why this field and not the occupancy of the points: the iso-surface of a point occupancy (or of
the plain distance to the points) sits half a voxel or half a point spacing (about 2-4 mm for the
simulated Kinect's ~2.8 mm pixel spacing) off the surface and is beaded, and the depth noise
(about 1 mm) would make it rough. The plane term is unsigned, so it needs no normal orientation,
averages the noise out along the normals and puts the shell a fixed ``shell`` from the fitted
surface, independent of the pixel spacing; marching cubes on it gives a closed mesh, so the sign
is well defined.

What the planner gets, which is the point of the baseline: the object *is* that shell. The region
behind the visible surface (the real object's hidden back and its interior, further than
``shell`` behind the sheet) reads *positive*, as free space, and its gradient points away from the
sheet, backwards; a finger planned "behind" the object touches the back face of the sheet, inside
the real object. In front of the visible side the values are the true distance to the surface
less ``shell`` (a point 2 cm in front reads about 2 cm - 1 mm).

Signed distances (``backend``): ``"igl"`` (default) is :class:`~stages.geometry.sdf.MeshSDF` on
the marching-cubes mesh (libigl AABB tree, winding-number sign; exact on this watertight mesh);
``"trimesh"`` is what the paper's baseline used: ``trimesh.proximity.ProximityQuery.on_surface``
for the closest point and ``mesh.contains`` (ray tests) for the sign, i.e. the computation inside
``trimesh.proximity.signed_distance``. Both give the same signs; trimesh is unusable for
planning here: without embree its ray tests take 10-20 s per 1000 queries on the ~100k-face shell
of a YCB view (libigl: 30-50 ms), and its closest point on these sub-millimetre triangles is off
by up to ~0.05 mm (tolerances scaled for larger triangles; libigl matches a brute-force check).
Gradients are analytic in both: the unit vector from the closest surface
point to the query, times the sign (the closest face's normal on the surface itself); no finite
differences.
"""

from __future__ import annotations

import logging
import time
from typing import Literal

import numpy as np
import trimesh
from scipy import ndimage
from scipy.spatial import cKDTree
from skimage import measure

from stages.errors import InputError
from stages.geometry.sdf import ON_SURFACE, DistanceQuery, MeshSDF, as_query_points
from stages.perception.voxels import INNER_DIM

log = logging.getLogger(__name__)

MIN_POINTS = 20
"""Fewest cloud points a visible mesh is built from."""
MAX_GRID_CELLS = 64_000_000
"""Largest fine grid (cells) :meth:`VisibleMeshSDF.from_cloud` builds (about 256 MB float32)."""
FIELD_NEIGHBOURS = 8
"""Nearest points whose planes are averaged in the field's plane term."""


def _local_planes(points: np.ndarray, tree: cKDTree, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Centroids (N, 3) m and unit normals (N, 3) (unoriented) of each point's k neighbours."""
    _, idx = tree.query(points, k=k)
    nbrs = points[idx]  # (N, k, 3)
    centroids = nbrs.mean(axis=1)
    centred = nbrs - centroids[:, None, :]
    cov = np.einsum("nki,nkj->nij", centred, centred)
    _, vecs = np.linalg.eigh(cov)  # ascending eigenvalues: column 0 is the normal
    return centroids, vecs[:, :, 0]


def _checked_cloud(cloud_world, upsample, neighbours: int) -> np.ndarray:
    """The cloud (N, 3) as float64, or :class:`InputError` for a wrong shape, NaN/inf, fewer
    than :data:`MIN_POINTS` points, a bad ``upsample`` or ``neighbours``, or points that are
    all on a line or at one spot."""
    pts = np.asarray(cloud_world, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"visible-mesh cloud must have shape (N, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InputError("visible-mesh cloud has NaN/inf points")
    if len(pts) < MIN_POINTS:
        raise InputError(f"visible-mesh cloud has {len(pts)} points, needs {MIN_POINTS}")
    if not isinstance(upsample, int | np.integer) or upsample < 1:
        raise InputError(f"upsample must be a positive integer, got {upsample!r}")
    if not 3 <= neighbours <= len(pts):
        raise InputError(f"neighbours must be in [3, {len(pts)}], got {neighbours}")
    centred = pts - pts.mean(axis=0)
    spread = np.linalg.svd(centred, compute_uv=False) / np.sqrt(len(pts))  # std per axis
    if spread[1] < 1e-4:
        raise InputError("visible-mesh cloud is degenerate (all points on a line or one spot)")
    return pts


def _grid_step(pts, voxel_size, upsample: int, min_step, shell) -> tuple[float, float]:
    """``(h, shell)`` m: the fine grid's step ``max(voxel_size / upsample, min_step)`` (the
    perception's voxel size of ``pts`` when ``voxel_size`` is None) and the shell's half
    thickness (``h`` when None; it must exceed ``h / 2``). :class:`InputError` for values
    out of range."""
    if voxel_size is None:
        voxel_size = float(np.ptp(pts, axis=0).max()) / INNER_DIM
    if not np.isfinite(voxel_size) or voxel_size <= 0:
        raise InputError(f"voxel size must be positive and finite, got {voxel_size}")
    if not np.isfinite(min_step) or min_step < 0:
        raise InputError(f"min_step must be finite and >= 0, got {min_step}")
    h = max(float(voxel_size) / int(upsample), float(min_step))
    shell = h if shell is None else float(shell)
    if not np.isfinite(shell) or shell <= 0.5 * h:
        raise InputError(f"shell must exceed half the grid step {0.5 * h:.3g} m, got {shell}")
    return h, shell


def _shell_field(pts, tree: cKDTree, spacing: float, h: float, shell: float, neighbours: int):
    """``(field, origin, dims)``: the unsigned distance field of the visible surface on a fine
    grid of step ``h`` (cell centres ``origin + h * index``, ``dims`` cells, padded so the
    shell closes inside it), float32.

    In the narrow band (cells near a point, by a Euclidean distance transform of the splatted
    cloud) a cell holds the Gaussian-weighted distance to its nearest points' local planes
    (``neighbours`` points per PCA plane), but at least its distance to the nearest point less
    the cover radius (1.5 point ``spacing``s); every other cell holds ``reach``, beyond the
    shell. :class:`InputError` when the grid is too large (far outliers)."""
    cover = 1.5 * max(spacing, 1e-9)
    sigma = max(1.5 * spacing, h)
    reach = cover + shell + h  # f >= d - cover > shell beyond this: cells there are "far"

    # fine grid: cell centres origin + h * index, padded so the shell closes inside it
    pad = int(np.ceil(reach / h)) + 2
    origin = pts.min(axis=0) - pad * h
    dims = np.ceil((pts.max(axis=0) - pts.min(axis=0)) / h).astype(np.int64) + 2 * pad + 1
    if int(np.prod(dims)) > MAX_GRID_CELLS:
        raise InputError(
            f"visible-mesh grid {dims.tolist()} is too large: raise voxel_size or remove "
            "far outliers from the cloud"
        )
    # narrow band: cells near a point by a Euclidean distance transform of the splatted cloud
    occupied = np.ones(tuple(dims), dtype=bool)
    idx = np.rint((pts - origin) / h).astype(np.int64)
    occupied[idx[:, 0], idx[:, 1], idx[:, 2]] = False
    near = ndimage.distance_transform_edt(occupied) * h < reach + h
    band = np.argwhere(near)
    x = origin + band * h  # (B, 3) world

    centroids, normals = _local_planes(pts, tree, neighbours)
    k = min(FIELD_NEIGHBOURS, len(pts))
    dist, nn = tree.query(x, k=k)
    w = np.exp(-((dist / sigma) ** 2))
    w[:, 0] = np.maximum(w[:, 0], 1e-12)  # never an all-zero weight row
    offsets = np.abs(np.einsum("bkj,bkj->bk", x[:, None, :] - centroids[nn], normals[nn]))
    plane = (w * offsets).sum(axis=1) / w.sum(axis=1)
    field = np.full(tuple(dims), reach, dtype=np.float32)
    field[band[:, 0], band[:, 1], band[:, 2]] = np.maximum(plane, dist[:, 0] - cover)
    return field, origin, dims


class VisibleMeshSDF:
    """Signed distance to the marching-cubes mesh of a partial view (baseline B4's ``SDF^``).

    Build it with :meth:`from_cloud`; :meth:`query` follows the
    :class:`~stages.geometry.sdf.SignedDistance` protocol (world frame, m, positive outside the
    shell). See the module docstring for the mesh and for what the hidden back reads.

    Attributes:
        mesh: the visible-surface shell, vertices in the world frame (m), watertight, outward
            face normals.
        grid_step: fine grid step h (m) the mesh was extracted at.
        shell: half thickness of the shell (m): visible points read about ``-shell``.
        backend: ``"igl"`` or ``"trimesh"``, which library answers the queries.
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        grid_step: float,
        shell: float,
        backend: Literal["igl", "trimesh"] = "igl",
    ):
        if backend not in ("igl", "trimesh"):
            raise InputError(f"unknown VisibleMeshSDF backend {backend!r} (igl or trimesh)")
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            raise InputError("VisibleMeshSDF needs a non-empty trimesh.Trimesh")
        self.mesh = mesh
        self.grid_step = float(grid_step)
        self.shell = float(shell)
        self.backend = backend
        self._igl = MeshSDF(mesh) if backend == "igl" else None
        self._proximity = trimesh.proximity.ProximityQuery(mesh) if backend == "trimesh" else None

    @classmethod
    def from_cloud(
        cls,
        cloud_world: np.ndarray,
        voxel_size: float | None = None,
        upsample: int = 6,
        min_step: float = 0.001,
        shell: float | None = None,
        neighbours: int = 16,
        backend: Literal["igl", "trimesh"] = "igl",
    ) -> VisibleMeshSDF:
        """Mesh the visible surface of a partial view and return its signed distance.

        Args:
            cloud_world: (N, 3) perceived object points, world frame, m (N >= 20, finite).
            voxel_size: the view's voxel size (m), e.g. ``Perception.voxel_size``; None = the
                cloud's largest axis-aligned extent / 26 (the perception rule, in world axes).
            upsample: fine grid steps per voxel: ``h = max(voxel_size / upsample, min_step)``
                (default 6: about 1.2 mm for a 19 cm bottle).
            min_step: floor of h (m); a finer grid only adds faces, as the field is smooth over
                the ~3 mm pixel spacing (1 mm: a 10 cm can gets h = 1 mm, not 0.64 mm).
            shell: half thickness (m) of the meshed shell, the iso-level of the field; None = h.
                Must exceed h / 2, or marching cubes leaves holes.
            neighbours: points per local plane fit (PCA normal).
            backend: ``"igl"`` (MeshSDF, fast) or ``"trimesh"`` (the paper's library, slow).

        Raises:
            InputError: a cloud of the wrong shape, with NaN/inf, of fewer than 20 points or
                collinear / coincident points, a bad parameter, a grid too large (outliers far
                from the object), or no surface found.
        """
        start = time.perf_counter()
        pts = _checked_cloud(cloud_world, upsample, neighbours)
        h, shell = _grid_step(pts, voxel_size, upsample, min_step, shell)
        tree = cKDTree(pts)
        spacing = float(np.median(tree.query(pts, k=2)[0][:, 1]))
        field, origin, dims = _shell_field(pts, tree, spacing, h, shell, neighbours)
        if not field.min() < shell:
            raise InputError("visible-mesh field has no surface (cloud too sparse for the grid)")
        # the field is low inside the shell; skimage's default 'descent' then orients the faces
        # outwards (checked: positive volume, winding number +1 inside)
        verts, faces, _, _ = measure.marching_cubes(
            field, level=shell, spacing=(h, h, h), gradient_direction="descent"
        )
        mesh = trimesh.Trimesh(verts + origin, faces, process=True)
        if len(mesh.faces) == 0:
            raise InputError("marching cubes found no visible surface")
        log.debug(
            "visible mesh: %d points (spacing %.2f mm) -> grid %s at %.2f mm, %d faces, "
            "watertight=%s, %.2f s",
            len(pts),
            spacing * 1e3,
            dims.tolist(),
            h * 1e3,
            len(mesh.faces),
            mesh.is_watertight,
            time.perf_counter() - start,
        )
        return cls(mesh, grid_step=h, shell=shell, backend=backend)

    def query(self, points: np.ndarray) -> DistanceQuery:
        """Signed distances (N,) m and unit gradients (N, 3) at ``points`` (N, 3) world, m.

        Positive outside the shell (including the hidden back of the real object), negative in
        the shell; gradient = sign * (q - closest) / |q - closest|, the closest face's normal on
        the surface.
        """
        if self._igl is not None:
            return self._igl.query(points)
        q = as_query_points(points)
        if len(q) == 0:
            return DistanceQuery(np.zeros(0), np.zeros((0, 3)))
        closest, dist, face = self._proximity.on_surface(q)
        inside = self.mesh.contains(q)
        sign = np.where(inside, -1.0, 1.0)
        on_surface = dist < ON_SURFACE
        safe = np.where(on_surface, 1.0, dist)
        grad = (q - closest) / safe[:, None] * sign[:, None]
        grad[on_surface] = self.mesh.face_normals[face[on_surface]]
        return DistanceQuery(sign * dist, grad)
