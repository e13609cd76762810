"""Signed distance sources: one interface, ``SDF(p)`` of the paper and its gradient.

Every source answers :meth:`SignedDistance.query` for points in the world frame (m) with signed
distances (m; positive outside the object, negative inside, zero on its surface) and their
gradients with respect to the query point (unit vectors for an exact SDF, pointing away from the
surface on the outside and towards it, i.e. outwards, on the inside). Arrays are numpy float64.

Implemented here: :class:`MeshSDF`, the exact distance to a triangle mesh (the true object mesh
used for data collection, paper §V-A), and :class:`AboveTableSDF`, any source cut at a height above
the table. The learned PointSDF (paper §IV-D, :mod:`stages.models.pointsdf`) and the visible-surface
mesh of baseline B4 (:mod:`stages.planning.visible_mesh`) plug into the planner through the same
:class:`SignedDistance` protocol.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Literal, NamedTuple, Protocol, runtime_checkable

import numpy as np

# the exception tree sits below every floor (it imports nothing); see stages.geometry.rigid
from stages.errors import InputError
from stages.geometry.rigid import as_rigid_transform

if TYPE_CHECKING:  # libigl and trimesh load with the first MeshSDF (PointSDF needs neither)
    import igl
    import trimesh

__all__ = [
    "ON_SURFACE",
    "WINDING_INSIDE",
    "AboveTableSDF",
    "DistanceQuery",
    "MeshSDF",
    "SignedDistance",
    "as_query_points",
]

log = logging.getLogger(__name__)

WINDING_INSIDE = 0.5
"""A query point is inside when its (generalised) winding number exceeds this."""
ON_SURFACE = 1e-12
"""m; below this unsigned distance the gradient is the closest face's normal."""


class DistanceQuery(NamedTuple):
    """Answer of a signed distance source: ``values`` (N,) m and ``gradients`` (N, 3), world."""

    values: np.ndarray
    gradients: np.ndarray


@runtime_checkable
class SignedDistance(Protocol):
    """A signed distance field of one object, queried in the world frame."""

    def query(self, points: np.ndarray) -> DistanceQuery:
        """Signed distances and gradients at ``points`` (N, 3) world, m.

        Returns :class:`DistanceQuery` with ``values`` (N,) m (positive outside) and
        ``gradients`` (N, 3) d(value)/d(point), world frame.
        """
        ...


def as_query_points(points) -> np.ndarray:
    """Validate query points: a finite (N, 3) (or (3,)) array, returned as (N, 3) float64.

    Raises :class:`InputError` for a wrong shape or non-finite values.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim == 1 and points.shape == (3,):
        points = points[None]
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"SDF query points must have shape (N, 3), got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise InputError("SDF query points must be finite")
    return np.ascontiguousarray(points)


class MeshSDF:
    """Exact signed distance to a triangle mesh, with signs that hold on open scans too.

    The unsigned distance and closest point come from a libigl AABB tree; the sign from the
    generalised winding number (fast Barnes-Hut approximation by default, or exact), which is
    about 1 inside and 0 outside even when the mesh has holes (real YCB scans are not watertight).
    The gradient is ``sign * (q - c) / |q - c|`` with ``c`` the closest surface point; on the
    surface itself it is the closest face's normal (outward for a consistently oriented mesh).

    Args:
        mesh: the object surface, vertices in the mesh frame (m).
        T_world_mesh: (4, 4) pose of the mesh frame in the world; identity when None.
        sign: ``"fast_winding_number"`` (default) or ``"winding_number"`` (exact, slower).
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        T_world_mesh: np.ndarray | None = None,
        sign: Literal["fast_winding_number", "winding_number"] = "fast_winding_number",
    ):
        import igl
        import trimesh

        if not isinstance(mesh, trimesh.Trimesh):
            raise InputError(f"MeshSDF needs a trimesh.Trimesh, got {type(mesh).__name__}")
        if len(mesh.faces) == 0:
            raise InputError("MeshSDF needs a mesh with at least one face")
        if sign not in ("fast_winding_number", "winding_number"):
            raise InputError(f"unknown sign method {sign!r}")
        self.vertices = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
        if not np.all(np.isfinite(self.vertices)):
            raise InputError("MeshSDF mesh vertices must be finite")
        self.sign = sign
        self.T_world_mesh = (
            np.eye(4) if T_world_mesh is None else as_rigid_transform(T_world_mesh, "T_world_mesh")
        )
        self._R = self.T_world_mesh[:3, :3].copy()
        self._t = self.T_world_mesh[:3, 3].copy()
        self._tree = igl.AABB()
        self._tree.init(self.vertices, self.faces)
        self._face_normals = igl.per_face_normals(
            self.vertices, self.faces, np.array([0.0, 0.0, 1.0])
        )
        self._fwn: igl.FastWindingNumberBVH | None = None
        if sign == "fast_winding_number":
            self._fwn = igl.FastWindingNumberBVH()
            self._fwn.init(self.vertices, self.faces)
        log.debug(
            "MeshSDF on %d faces (watertight=%s), sign by %s",
            len(self.faces),
            mesh.is_watertight,
            sign,
        )

    def _to_mesh(self, points_world: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray((points_world - self._t) @ self._R)

    def closest_points(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closest surface points of ``points`` (N, 3) world.

        Returns ``(closest (N, 3) world m, face index (N,), unsigned distance (N,) m)``.
        """
        q = self._to_mesh(as_query_points(points))
        sq, face, closest = self._tree.squared_distance(self.vertices, self.faces, q)
        return closest @ self._R.T + self._t, face, np.sqrt(np.maximum(sq, 0.0))

    def winding_numbers(self, points: np.ndarray) -> np.ndarray:
        """Generalised winding numbers (N,) of ``points`` (N, 3) world (about 1 inside)."""
        return self._winding(self._to_mesh(as_query_points(points)))

    def _winding(self, q_mesh: np.ndarray) -> np.ndarray:
        if self._fwn is not None:
            return self._fwn.winding_number(q_mesh)
        import igl

        return igl.winding_number(self.vertices, self.faces, q_mesh)

    def query(self, points: np.ndarray) -> DistanceQuery:
        """Signed distances (N,) m and unit gradients (N, 3) at ``points`` (N, 3) world."""
        q = self._to_mesh(as_query_points(points))
        if len(q) == 0:
            return DistanceQuery(np.zeros(0), np.zeros((0, 3)))
        sq, face, closest = self._tree.squared_distance(self.vertices, self.faces, q)
        dist = np.sqrt(np.maximum(sq, 0.0))
        sign = np.where(self._winding(q) > WINDING_INSIDE, -1.0, 1.0)
        on_surface = dist < ON_SURFACE
        safe = np.where(on_surface, 1.0, dist)
        grad = (q - closest) / safe[:, None] * sign[:, None]
        grad[on_surface] = self._face_normals[face[on_surface]]
        return DistanceQuery(sign * dist, grad @ self._R.T)


class AboveTableSDF:
    """The part of an object's SDF^ that lies at least ``clearance`` above the table top.

    The intersection of the object with the half-space ``z >= table_z + clearance``, as the
    usual max-composition of signed distances: ``max(d(p), table_z + clearance - p_z)``, with the
    gradient of whichever term is larger (``(0, 0, -1)`` for the plane). Its zero level is the
    object's surface above that height (plus the cut face inside the object, which a fingertip
    coming from outside does not reach first). Used so that Eq. 5 does not plan fingertips onto
    the object's bottom edge, where the BioTac skin (a 9 mm capsule) presses on the table
    instead: with PointSDF, 9 low-profile grasps of the first full evaluation had the tactile
    stop fire on the table with no fingertip on the object.

    Args:
        sdf: the object's signed distance source (world frame).
        table_z: m, world height of the table top.
        clearance: m above ``table_z``; 0 keeps only the part above the table.
    """

    def __init__(self, sdf: SignedDistance, table_z: float, clearance: float):
        if not (np.isfinite(table_z) and np.isfinite(clearance) and clearance >= 0.0):
            raise InputError(f"table clearance must be finite and >= 0, got {clearance}")
        self.sdf = sdf
        self.floor = float(table_z) + float(clearance)

    def query(self, points: np.ndarray) -> DistanceQuery:
        points = as_query_points(points)
        inner = self.sdf.query(points)
        below = self.floor - points[:, 2]
        plane = below > inner.values
        gradients = np.where(plane[:, None], np.array([0.0, 0.0, -1.0]), inner.gradients)
        return DistanceQuery(np.where(plane, below, inner.values), gradients)
