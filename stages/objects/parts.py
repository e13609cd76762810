"""Convex collision pieces (and visual pieces) of an object, posed in the object frame.

A body's collision geometry is a tuple of :class:`Part`. It reaches PyBullet through a generated
URDF (``stages.objects.urdf``), because ``createCollisionShapeArray`` silently keeps only the first
16 children of a compound and a cup wall alone has 24.

PyBullet behaviour that matters here (pybullet 3.2.7, measured):

- a ``mesh`` file on a *dynamic* body becomes one convex hull per ``o``/``g`` object of the OBJ:
  a V-HACD file or a pre-decomposed ``random_urdfs`` blob is a compound of hulls, a one-object OBJ
  (a raw scan) is its single convex hull;
- convex hulls keep Bullet's 1 mm collision margin: they rest about 1 mm above a support;
  boxes, spheres, capsules and (with ``URDF_USE_IMPLICIT_CYLINDER``) cylinders are exact;
- cylinders and capsules are along the local z axis; a capsule's ``length`` is the distance
  between its two sphere centres (the straight part), as in URDF.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from stages.geometry.rigid import Quaternion, Vector3, to_matrix

KINDS = ("box", "cylinder", "capsule", "sphere", "mesh")


@dataclass(frozen=True)
class Part:
    """One collision or visual piece, posed in the object frame.

    ``size`` by kind (metres): box (sx, sy, sz) full extents; cylinder and capsule
    (radius, length) along local z; sphere (radius,); unused for mesh. ``mesh``: an OBJ ``file``
    (absolute path) and a per-axis ``scale``. ``position`` (3,) m and ``orientation``
    (x, y, z, w) place the part frame in the object frame.
    """

    kind: str
    size: tuple[float, ...] = ()
    position: Vector3 = (0.0, 0.0, 0.0)
    orientation: Quaternion = (0.0, 0.0, 0.0, 1.0)
    file: Path | None = None
    scale: Vector3 = (1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown part kind {self.kind!r}; expected one of {KINDS}")
        if self.kind == "mesh" and self.file is None:
            raise ValueError("a mesh part needs a file")

    def T_obj_part(self) -> np.ndarray:
        """(4, 4) pose of the part frame in the object frame."""
        return to_matrix(self.position, self.orientation)

    def hulls(self) -> list[trimesh.Trimesh]:
        """The convex pieces PyBullet collides with, closed, in the object frame: the piece
        itself for a primitive; one convex hull per ``o``/``g`` object for a mesh file."""
        if self.kind != "mesh":
            return [self.mesh()]
        T = self.T_obj_part()
        if Path(self.file).suffix.lower() != ".obj":  # STL and others: one hull, as PyBullet
            return [self.mesh().convex_hull]
        hulls = []
        for points in obj_object_vertices(Path(self.file)):
            if len(points) < 4:
                continue
            hull = trimesh.convex.convex_hull(points * np.asarray(self.scale, float))
            hulls.append(hull.apply_transform(T))
        return hulls

    def mesh(self, sections: int = 64) -> trimesh.Trimesh:
        """Closed triangle mesh of this piece in the object frame (round shapes as polyhedra of
        ``sections`` segments; a mesh file as stored, its convex pieces not merged)."""
        if self.kind == "box":
            mesh = trimesh.creation.box(extents=self.size)
        elif self.kind == "cylinder":
            mesh = trimesh.creation.cylinder(
                radius=self.size[0], height=self.size[1], sections=sections
            )
        elif self.kind == "capsule":
            mesh = trimesh.creation.capsule(
                height=self.size[1], radius=self.size[0], count=(sections, sections)
            )
        elif self.kind == "sphere":
            mesh = trimesh.creation.uv_sphere(radius=self.size[0], count=(sections, sections))
        else:
            mesh = trimesh.load(self.file, force="mesh", process=False)
            mesh.apply_scale(self.scale)
        mesh.apply_transform(self.T_obj_part())
        return mesh


def obj_object_vertices(path: Path) -> list[np.ndarray]:
    """Vertices (N_i, 3) used by the faces of each object of an OBJ file, split at ``o`` and
    ``g`` lines as PyBullet's loader (tinyobjloader) does, unscaled."""
    vertices: list[list[float]] = []
    groups: list[set[int]] = [set()]
    with open(path, encoding="utf-8", errors="replace") as handle:
        for line in handle:
            if line.startswith("v "):
                vertices.append([float(v) for v in line.split()[1:4]])
            elif line.startswith(("o ", "g ")):
                if groups[-1]:
                    groups.append(set())
            elif line.startswith("f "):
                for token in line.split()[1:]:
                    index = int(token.split("/")[0])
                    groups[-1].add(index - 1 if index > 0 else len(vertices) + index)
    points = np.asarray(vertices, float).reshape(-1, 3)
    return [points[sorted(group)] for group in groups if group]


def parts_bounds(parts: Sequence[Part]) -> np.ndarray:
    """(2, 3) axis-aligned bounds of the pieces in the object frame, m."""
    lo = np.min([part.mesh().bounds[0] for part in parts], axis=0)
    hi = np.max([part.mesh().bounds[1] for part in parts], axis=0)
    return np.stack([lo, hi])
