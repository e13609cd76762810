"""Occupancy grids: point binning, and the solid of a (possibly open) mesh."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from stages.errors import InputError
from stages.geometry.rigid import transform_points
from stages.perception.voxels import VoxelGrid, occupancy_from_mesh, occupancy_from_points


def frame(yaw: float = 0.4, centre=(0.6, -0.1, 0.81)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", yaw).as_matrix()
    T[:3, 3] = centre
    return T


def test_points_fall_in_the_voxels_around_the_frame_origin():
    T = frame()
    grid = VoxelGrid.for_object(T, (0.06, 0.06, 0.13))
    s = grid.voxel_size
    assert s == pytest.approx(0.005)
    p_obj = np.array(
        [
            [0.0, 0.0, 0.0],  # the corner shared by the 8 central voxels -> (16, 16, 16)
            [-0.5 * s, -0.5 * s, -0.5 * s],  # -> (15, 15, 15)
            [0.031, -0.031, 0.065],  # z on the top face of the central block -> kept in it
            [0.0, 0.0, -0.065],
            [0.0, 0.0, 0.2],  # outside the grid: ignored
        ]
    )
    occ = occupancy_from_points(transform_points(T, p_obj), grid)
    assert sorted(map(tuple, np.argwhere(occ))) == [
        (15, 15, 15),
        (16, 16, 3),
        (16, 16, 16),
        (22, 9, 28),
    ]


def test_grid_extent_of_a_cloud_matches_its_size():
    T = frame()
    rng = np.random.default_rng(0)
    size = np.array([0.047, 0.083, 0.031])
    p_obj = rng.uniform(-size / 2, size / 2, (4000, 3))
    p_obj[:6] = np.vstack([np.diag(size / 2), -np.diag(size / 2)])  # the six extremes
    grid = VoxelGrid.for_object(T, size)
    occ = occupancy_from_points(transform_points(T, p_obj), grid)
    idx = np.argwhere(occ)
    span = (idx.max(axis=0) - idx.min(axis=0)) * grid.voxel_size
    assert np.all(np.abs(span - size) <= grid.voxel_size * (1 + 1e-9))
    assert idx.min() >= 3 and idx.max() <= 28


def box_grid_truth(extents, grid: VoxelGrid) -> tuple[np.ndarray, np.ndarray]:
    """(surely inside, surely outside) voxel masks of a box centred on the grid frame."""
    half = np.asarray(extents) / 2
    c = np.abs(grid.centres_object())
    inside = np.all(c < half - 1e-9, axis=-1)
    outside = np.any(c > half + grid.voxel_size / 2 + 1e-9, axis=-1)  # cube misses the box
    return inside, outside


@pytest.mark.parametrize("mesh_frame", ["world", "object"])
def test_full_grid_of_a_box_fills_its_interior(mesh_frame):
    extents, T = (0.062, 0.057, 0.12), frame()  # no voxel centre on a face
    grid = VoxelGrid.for_object(T, extents)
    box = trimesh.creation.box(extents=extents)
    if mesh_frame == "world":
        box.apply_transform(T)
    occ = occupancy_from_mesh(box, grid, mesh_frame=mesh_frame)
    inside, outside = box_grid_truth(extents, grid)
    assert inside.sum() > 3000
    assert occ[inside].all()
    assert not occ[outside].any()
    solid_only = occupancy_from_mesh(box, grid, mesh_frame=mesh_frame, surface=False)
    assert np.array_equal(solid_only, inside)  # winding number: exactly the centres inside


def test_open_mesh_is_filled_by_winding_numbers():
    extents = (0.06, 0.06, 0.12)
    grid = VoxelGrid.for_object(np.eye(4), extents)
    box = trimesh.creation.box(extents=extents)
    top = np.flatnonzero(box.face_normals[:, 2] > 0.5)
    open_box = trimesh.Trimesh(box.vertices, np.delete(box.faces, top, axis=0), process=False)
    assert not open_box.is_watertight
    occ = occupancy_from_mesh(open_box, grid, surface=False)
    inside, outside = box_grid_truth(extents, grid)
    below_opening = inside & (grid.centres_object()[..., 2] < 0.06 - grid.voxel_size)
    assert occ[below_opening].all()
    assert not occ[outside].any()


def test_full_grid_of_a_real_scan_has_its_volume():
    path = Path(__file__).resolve().parents[3] / "shared/ycb/YcbMasterChefCan"
    path = path / "textured_simple_reoriented.obj"
    if not path.is_file():
        pytest.skip("YCB scan not available")
    mesh = trimesh.load(path, force="mesh", process=False)
    mesh.apply_scale(0.7)  # the model.urdf scale
    assert not mesh.is_watertight
    lo, hi = mesh.bounds
    T = np.eye(4)
    T[:3, 3] = (lo + hi) / 2
    grid = VoxelGrid.for_object(T, hi - lo)
    solid = occupancy_from_mesh(mesh, grid, surface=False)
    # the scan is open but nearly closed, so its signed volume is a fair reference
    volume = solid.sum() * grid.voxel_size**3
    assert volume == pytest.approx(mesh.volume, rel=0.03)
    with_surface = occupancy_from_mesh(mesh, grid)
    assert (with_surface & solid).sum() == solid.sum() and with_surface.sum() > solid.sum()


def test_bad_meshes_and_grids_are_rejected():
    grid = VoxelGrid.for_object(np.eye(4), (0.1, 0.1, 0.1))
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    bad = trimesh.Trimesh(
        np.where(box.vertices > 0, np.nan, box.vertices), box.faces, process=False
    )
    with pytest.raises(InputError, match="NaN"):
        occupancy_from_mesh(bad, grid)
    with pytest.raises(InputError, match="trimesh"):
        occupancy_from_mesh(np.zeros((3, 3)), grid)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="NaN"):
        occupancy_from_points(np.array([[0.0, np.nan, 0.0]]), grid)
    with pytest.raises(InputError, match="size"):
        VoxelGrid.for_object(np.eye(4), (0.0, 0.0, 0.0))
    with pytest.raises(InputError, match="rotation"):
        VoxelGrid.for_object(np.diag([1.0, 1.0, -1.0, 1.0]), (0.1, 0.1, 0.1))
