"""Minimal PyBullet table-top scenes with ground-truth meshes, for the perception tests.

A floor at z = 0, a 1.0 x 1.2 m table whose top is z = 0.75 and one object resting on it at
(0.6, 0.0), seen by the default camera (1.2 m away, 45 deg down, from across the table).
Ground truth: the object's mesh (trimesh) in the world frame and, from a noiseless render, the
segmentation mask of what the camera sees of it.
"""

from __future__ import annotations

import dataclasses
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import igl
import numpy as np
import pybullet as p
import pytest
import trimesh

from stages.geometry.rigid import transform_points
from stages.sim.camera import CameraConfig, CameraFrame, render

TABLE_TOP = 0.75
OBJECT_XY = (0.6, 0.0)
# the shared test scans next to the checkout (../shared/ycb); VTGRASP_YCB_DIR overrides
YCB_ROOT = Path(
    os.environ.get("VTGRASP_YCB_DIR", Path(__file__).resolve().parents[3] / "shared" / "ycb")
)
YCB_OBJECTS = ("YcbCrackerBox", "YcbGelatinBox", "YcbMasterChefCan", "YcbMustardBottle")


@dataclass
class Scene:
    """One object on the table. ``mesh_world``: its true surface (m, world frame);
    ``naive_mesh_world`` (scans only): the mesh placed at PyBullet's reported base pose as if it
    were the URDF link frame, the mistake the inertial-frame quirk invites."""

    client: int
    body: int
    mesh_world: trimesh.Trimesh
    table_point: np.ndarray
    naive_mesh_world: trimesh.Trimesh | None = None

    def observe(self, seed: int = 0) -> tuple[CameraFrame, CameraFrame]:
        """(clean, noisy) frames from the default camera; the clean one is the ground truth."""
        cfg = CameraConfig.looking_at(self.table_point, seed=seed)
        return render(self.client, dataclasses.replace(cfg, noise=False)), render(self.client, cfg)

    def surface_distance(
        self, points_world: np.ndarray, mesh: trimesh.Trimesh | None = None
    ) -> np.ndarray:
        """Distance (N,) m of world points (N, 3) to the object's true surface (or ``mesh``)."""
        mesh = self.mesh_world if mesh is None else mesh
        sq, _, _ = igl.point_mesh_squared_distance(
            np.ascontiguousarray(points_world, dtype=float),
            np.ascontiguousarray(mesh.vertices, dtype=float),
            np.ascontiguousarray(mesh.faces, dtype=np.int64),
        )
        return np.sqrt(sq)


def pose(position, quaternion) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(p.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
    T[:3, 3] = position
    return T


def _urdf_origin(element: ET.Element | None) -> np.ndarray:
    origin = element.find("origin") if element is not None else None
    if origin is None:
        return np.eye(4)
    xyz = [float(v) for v in origin.get("xyz", "0 0 0").split()]
    rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()]
    return pose(xyz, p.getQuaternionFromEuler(rpy))


class SceneKit:
    """Builds scenes in fresh DIRECT clients and disconnects them at teardown."""

    def __init__(self) -> None:
        self.clients: list[int] = []

    def _table(self) -> int:
        cid = p.connect(p.DIRECT)
        self.clients.append(cid)
        for half, centre in (
            ((3.0, 3.0, 0.01), (0.0, 0.0, -0.01)),  # floor
            ((0.5, 0.6, 0.02), (0.7, 0.0, TABLE_TOP - 0.02)),  # table top slab
        ):
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
            p.createMultiBody(0, shape, -1, centre, physicsClientId=cid)
        return cid

    def primitive(self, kind: str, dims: tuple[float, ...], yaw: float = 0.0) -> Scene:
        """A PyBullet primitive standing on the table: box (extents x, y, z), cylinder
        (radius, height) or sphere (radius); ground truth from a finely tessellated trimesh."""
        cid = self._table()
        if kind == "box":
            shape = p.createCollisionShape(
                p.GEOM_BOX, halfExtents=[d / 2 for d in dims], physicsClientId=cid
            )
            mesh, height = trimesh.creation.box(extents=dims), dims[2]
        elif kind == "cylinder":
            radius, height = dims
            shape = p.createCollisionShape(
                p.GEOM_CYLINDER, radius=radius, height=height, physicsClientId=cid
            )
            mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=256)
        elif kind == "sphere":
            (radius,) = dims
            shape = p.createCollisionShape(p.GEOM_SPHERE, radius=radius, physicsClientId=cid)
            mesh, height = trimesh.creation.icosphere(subdivisions=5, radius=radius), 2 * radius
        else:
            raise ValueError(kind)
        position = [OBJECT_XY[0], OBJECT_XY[1], TABLE_TOP + height / 2]
        orientation = p.getQuaternionFromEuler([0.0, 0.0, yaw])
        body = p.createMultiBody(0, shape, -1, position, orientation, physicsClientId=cid)
        mesh.apply_transform(pose(position, orientation))
        return Scene(cid, body, mesh, np.array([*OBJECT_XY, TABLE_TOP]))

    def ycb(self, name: str, yaw: float = 0.0) -> Scene:
        """A YCB scan from ../shared/ycb loaded from its model.urdf, resting on the table.

        PyBullet places the URDF link frame at the given base pose but reports the inertial
        frame (``getBasePositionAndOrientation``); the visual mesh sits at the URDF visual
        origin in the link frame, scaled by the mesh scale. So
        T_world_mesh = T_world_inertial @ inv(T_link_inertial) @ T_link_visual.
        """
        folder = YCB_ROOT / name
        if not (folder / "model.urdf").is_file():
            pytest.skip(f"YCB scan {folder} not available")
        link = ET.parse(folder / "model.urdf").getroot().find("link")
        visual = link.find("visual")
        T_link_inertial = _urdf_origin(link.find("inertial"))
        T_link_visual = _urdf_origin(visual)
        mesh_el = visual.find("geometry/mesh")
        scale = np.array([float(v) for v in mesh_el.get("scale", "1 1 1").split()])
        raw = trimesh.load(folder / mesh_el.get("filename"), force="mesh", process=False)
        v_link = transform_points(T_link_visual, np.asarray(raw.vertices) * scale)

        cid = self._table()
        orientation = p.getQuaternionFromEuler([0.0, 0.0, yaw])
        R = pose([0, 0, 0], orientation)[:3, :3]
        lift = TABLE_TOP - (v_link @ R.T)[:, 2].min() + 1e-4  # lowest vertex on the table
        body = p.loadURDF(
            str(folder / "model.urdf"),
            [OBJECT_XY[0], OBJECT_XY[1], lift],
            orientation,
            useFixedBase=True,
            physicsClientId=cid,
        )
        T_world_inertial = pose(*p.getBasePositionAndOrientation(body, physicsClientId=cid))
        T_world_link = T_world_inertial @ np.linalg.inv(T_link_inertial)
        faces = np.asarray(raw.faces)
        mesh = trimesh.Trimesh(transform_points(T_world_link, v_link), faces, process=False)
        naive = trimesh.Trimesh(transform_points(T_world_inertial, v_link), faces, process=False)
        return Scene(cid, body, mesh, np.array([*OBJECT_XY, TABLE_TOP]), naive)

    def close(self) -> None:
        for cid in self.clients:
            p.disconnect(cid)
        self.clients.clear()


@pytest.fixture(scope="module")
def module_kit():
    """A :class:`SceneKit` shared by the tests of one module (scenes are built once)."""
    k = SceneKit()
    yield k
    k.close()
