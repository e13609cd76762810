"""Occupancy grids: point binning, and the solid of a (possibly open) mesh."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from stages.errors import InputError
from stages.geometry.rigid import transform_points
from stages.perception.voxels import (
    VoxelGrid,
    column_winding_numbers,
    is_closed,
    occupancy_from_mesh,
    occupancy_from_points,
)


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


# ------------------------------------------------------------------- the exact column count


def reference_occupancy(mesh, grid: VoxelGrid, mesh_frame="world", surface=True, seed=0):
    """The straightforward computation the column count replaces: libigl's fast winding number
    at every voxel centre, > 0.5, plus the surface samples."""
    import igl

    v = np.asarray(mesh.vertices, float)
    if mesh_frame == "world":
        v = transform_points(np.linalg.inv(grid.T_world_object), v)
    f = np.asarray(mesh.faces, np.int64)
    w = igl.fast_winding_number(np.ascontiguousarray(v), f, grid.centres_object().reshape(-1, 3))
    occ = (w > 0.5).reshape((grid.dim,) * 3)
    if surface:
        m = trimesh.Trimesh(v, f, process=False)
        count = int(np.clip(4.0 * m.area / grid.voxel_size**2, 1000, 500_000))
        samples, _ = trimesh.sample.sample_surface(m, count, seed=seed)
        idx, inside = grid.indices(samples)
        occ[tuple(idx[inside].T)] = True
    return occ


def closed_meshes():
    two_boxes = trimesh.util.concatenate(  # two overlapping shells: winding 2 where they meet
        [
            trimesh.creation.box(extents=(0.06, 0.03, 0.1)),
            trimesh.creation.box(extents=(0.03, 0.07, 0.05)),
        ]
    )
    return {
        "box": trimesh.creation.box(extents=(0.062, 0.057, 0.12)),
        "cylinder": trimesh.creation.cylinder(radius=0.03, height=0.1, sections=48),
        "sphere": trimesh.creation.icosphere(subdivisions=3, radius=0.04),
        "capsule": trimesh.creation.capsule(height=0.06, radius=0.02),
        "two_boxes": two_boxes,
    }


@pytest.mark.parametrize("name", sorted(closed_meshes()))
def test_closed_mesh_grid_equals_the_fast_winding_number_grid(name):
    mesh = closed_meshes()[name]
    assert is_closed(np.asarray(mesh.faces))  # so the column count is what is tested
    rng = np.random.default_rng(len(name))
    for trial in range(4):
        T = frame(yaw=rng.uniform(-np.pi, np.pi))
        if trial == 3:  # tilted: no face is vertical in the grid
            T[:3, :3] = Rotation.from_rotvec(rng.normal(0, 0.5, 3)).as_matrix()
        world = mesh.copy().apply_transform(T)
        T_grid = T.copy()
        T_grid[:3, 3] += rng.normal(0, 0.002, 3)
        grid = VoxelGrid.for_object(T_grid, mesh.extents * rng.uniform(0.95, 1.1))
        for surface in (False, True):
            got = occupancy_from_mesh(world, grid, surface=surface, seed=trial)
            want = reference_occupancy(world, grid, surface=surface, seed=trial)
            assert np.array_equal(got, want), (name, trial, surface, int((got != want).sum()))


def test_columns_on_an_edge_are_left_to_the_fast_winding_number():
    # a cube centred on the grid: the columns i = j lie on its top and bottom diagonals
    cube = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    grid = VoxelGrid.for_object(np.eye(4), (0.05, 0.05, 0.05))
    v = np.ascontiguousarray(cube.vertices, float)
    f = np.asarray(cube.faces, np.int64)
    winding, ambiguous = column_winding_numbers(v, f, grid)
    diagonal = np.eye(grid.dim, dtype=bool) | np.fliplr(np.eye(grid.dim, dtype=bool))
    inner = np.zeros_like(diagonal)
    inner[3:29, 3:29] = True
    assert ambiguous[diagonal & inner].any()
    assert not ambiguous[~diagonal].any()
    inside, outside = box_grid_truth((0.05, 0.05, 0.05), grid)
    trusted = ~np.repeat(ambiguous[:, :, None], grid.dim, axis=2)
    assert np.all(winding[inside & trusted] == 1.0) and np.all(winding[outside & trusted] == 0.0)
    got = occupancy_from_mesh(cube, grid, mesh_frame="object", surface=False)
    assert np.array_equal(got, reference_occupancy(cube, grid, "object", surface=False))


def test_closedness_of_meshes():
    box = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    assert is_closed(np.asarray(box.faces))
    assert is_closed(np.asarray(closed_meshes()["two_boxes"].faces))
    assert not is_closed(np.asarray(box.faces[1:]))  # a hole
    flipped = np.asarray(box.faces).copy()
    flipped[0] = flipped[0, ::-1]  # one face wound the other way
    assert not is_closed(flipped)
