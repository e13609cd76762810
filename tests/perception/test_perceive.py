"""The whole chain on rendered scenes: depth -> object cloud -> frame, size, voxels.

Ground truth: each object's true mesh, and the segmentation mask of a noiseless render as the
truth of what the camera sees. The chain itself runs on the noisy render (default noise model).
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest
from scipy import ndimage

from stages.errors import InputError
from stages.geometry.rigid import transform_points
from stages.perception.perceive import PerceptionConfig, perceive

log = logging.getLogger(__name__)

PRIMITIVES = {
    # name: (kind, dims (m), yaw (rad))
    "box_6x6x12": ("box", (0.06, 0.06, 0.12), 0.3),
    "cylinder_d75_h250": ("cylinder", (0.0375, 0.25), 0.0),
    "flat_box_85x73x28": ("box", (0.085, 0.073, 0.028), 0.5),  # lying flat, 2.8 cm high
    "sphere_d60": ("sphere", (0.03,), 0.0),
}
# real scans in ../shared/ycb (skipped when absent)
YCB_OBJECTS = ("YcbCrackerBox", "YcbGelatinBox", "YcbMasterChefCan", "YcbMustardBottle")
SCENES = [*PRIMITIVES, *YCB_OBJECTS]


@pytest.fixture(scope="module")
def observed(module_kit):
    """Scene name -> (scene, clean frame, noisy frame, perception), built once per module."""
    kit = module_kit
    cache: dict[str, tuple] = {}

    def get(name: str):
        if name not in cache:
            if name in PRIMITIVES:
                kind, dims, yaw = PRIMITIVES[name]
                scene = kit.primitive(kind, dims, yaw)
            else:
                scene = kit.ycb(name, yaw=0.4)
            clean, noisy = scene.observe(seed=1)
            per = perceive(
                noisy.depth,
                noisy.intrinsics,
                noisy.T_world_camera,
                expected_object_xyz=scene.table_point,
            )
            cache[name] = (scene, clean, noisy, per)
        return cache[name]

    return get


@pytest.mark.parametrize("name", SCENES)
def test_ground_truth_mesh_matches_the_render(observed, name):
    """The ground truth itself: noiseless object pixels back-projected onto the true mesh.
    Scans: the URDF frames are handled right (PyBullet reports the inertial frame as the base
    pose); primitives: PyBullet renders spheres and cylinders as tessellations."""
    scene, clean, _, _ = observed(name)
    visible = (clean.segmentation == scene.body) & (clean.depth > 0)
    p_cam = clean.intrinsics.backproject(clean.depth)[visible]
    d = scene.surface_distance(transform_points(clean.T_world_camera, p_cam))
    log.info(
        "%s: noiseless points to true mesh: median %.3f mm, max %.3f mm",
        name,
        np.median(d) * 1e3,
        d.max() * 1e3,
    )
    limit = {"sphere_d60": 0.0025, "cylinder_d75_h250": 0.0012}.get(name, 1e-4)
    assert d.max() < limit
    if scene.naive_mesh_world is not None:
        # the base pose is the inertial frame: taking it for the link frame misplaces the scan
        naive = scene.surface_distance(
            transform_points(clean.T_world_camera, p_cam), scene.naive_mesh_world
        )
        assert np.median(naive) > 0.003  # vs ~0.001 mm for the right pose


@pytest.mark.parametrize("name", SCENES)
def test_object_points_are_on_the_object_and_the_visible_object_is_kept(observed, name):
    scene, clean, noisy, per = observed(name)
    visible = clean.segmentation == scene.body
    measured = visible & (noisy.depth > 0)  # visible and returned by the sensor
    on_surface = scene.surface_distance(per.object_cloud_world) < 0.005
    kept = (per.object_mask & measured).sum() / measured.sum()
    kept_of_visible = (per.object_mask & visible).sum() / visible.sum()
    log.info(
        "%s: %d visible px, %d object points, within 5 mm %.4f, kept %.4f of measured "
        "(%.4f of visible)",
        name,
        visible.sum(),
        len(on_surface),
        on_surface.mean(),
        kept,
        kept_of_visible,
    )
    assert visible.sum() > 300
    assert on_surface.mean() >= 0.95
    assert kept >= 0.90
    assert kept_of_visible >= 0.80  # the rest is the sensor's grazing-angle dropout


def _visible_height_span(scene, clean, per) -> tuple[float, float]:
    """(m, m): the height range of the object's visible pixels (noiseless render) and of the
    segmented cloud."""
    visible = (clean.segmentation == scene.body) & (clean.depth > 0)
    points = transform_points(
        clean.T_world_camera, clean.intrinsics.backproject(clean.depth)[visible]
    )
    z_seen, z_kept = points[:, 2], per.object_cloud_world[:, 2]
    return float(z_seen.max() - z_seen.min()), float(z_kept.max() - z_kept.min())


@pytest.mark.parametrize("name", SCENES)
def test_the_cloud_spans_the_visible_height(observed, name):
    """Issue 'files you can trust': the segmented cloud covers >= 90 % of the height the camera
    sees of the object (a real drill scan once came out as its top 5.7 cm)."""
    scene, clean, _, per = observed(name)
    seen, kept = _visible_height_span(scene, clean, per)
    log.info("%s: visible height %.1f mm, cloud %.1f mm", name, seen * 1e3, kept * 1e3)
    assert kept >= 0.9 * seen


def test_a_tall_thin_rod_is_seen_over_its_height(module_kit):
    scene = module_kit.primitive("cylinder", (0.01, 0.25), 0.0)
    clean, noisy = scene.observe(seed=1)
    per = perceive(
        noisy.depth, noisy.intrinsics, noisy.T_world_camera, expected_object_xyz=scene.table_point
    )
    seen, kept = _visible_height_span(scene, clean, per)
    assert kept >= 0.9 * seen


@pytest.mark.parametrize("name", SCENES)
def test_voxel_grid_spans_the_object_size_in_the_central_block(observed, name):
    _, _, _, per = observed(name)
    assert per.voxels.shape == (32, 32, 32) and per.voxels.dtype == bool
    assert per.voxel_size == pytest.approx(per.size.max() / 26)
    occupied = np.argwhere(per.voxels)
    lo, hi = occupied.min(axis=0), occupied.max(axis=0)
    assert lo.min() >= 3 and hi.max() <= 28  # the object fills the central 26^3 only
    # distance between the centres of the outermost occupied voxels, per object axis (the
    # longest axis spans 26 voxels: 25 voxel sizes between centres, one less than its size)
    span = (hi - lo) * per.voxel_size
    assert np.all(np.abs(span - per.size) <= per.voxel_size * (1 + 1e-9)), (span, per.size)
    assert hi[np.argmax(per.size)] - lo[np.argmax(per.size)] == 25  # longest axis: 26 voxels


@pytest.mark.parametrize("name", SCENES)
def test_object_frame_is_upright_right_handed_and_centred(observed, name):
    scene, _, _, per = observed(name)
    R, origin = per.T_world_object[:3, :3], per.T_world_object[:3, 3]
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0
    assert np.allclose(R[:, 2], [0.0, 0.0, 1.0])  # upright: z is world up
    assert R[0, 0] >= 0  # x points towards world +x
    p_obj = per.object_cloud_object
    assert np.allclose((p_obj.min(axis=0) + p_obj.max(axis=0)) / 2, 0.0, atol=1e-9)
    assert np.allclose(p_obj.max(axis=0) - p_obj.min(axis=0), per.size)
    if name == "sphere_d60":
        return  # a sphere's underside is out of sight from above
    # the height is the object's height less the strip removed with the table
    true_height = np.ptp(scene.mesh_world.vertices[:, 2])
    assert true_height - 0.009 <= per.size[2] <= true_height + 0.003
    assert abs(origin[2] - (0.75 + true_height / 2)) < 0.006


@pytest.mark.parametrize(
    ("name", "true_footprint", "mode", "tolerance"),
    [
        ("box_6x6x12", (0.06, 0.06), "box_upright", 0.007),
        ("box_6x6x12", (0.06, 0.06), "pca_upright", 0.015),
        ("flat_box_85x73x28", (0.085, 0.073), "box_upright", 0.007),
        ("flat_box_85x73x28", (0.085, 0.073), "pca_upright", 0.012),
    ],
)
def test_footprint_of_boxes(observed, name, true_footprint, mode, tolerance):
    """The object frame's horizontal extents of a box against its true sides. Both exceed the
    truth by the depth noise at the cloud's extreme points (a few mm per side); the footprint
    PCA also by its yaw error."""
    scene, _, noisy, _ = observed(name)
    per = perceive(
        noisy.depth,
        noisy.intrinsics,
        noisy.T_world_camera,
        config=PerceptionConfig(frame_mode=mode),
        expected_object_xyz=scene.table_point,
    )
    footprint = np.sort(per.size[:2])[::-1]
    log.info("%s (%s): footprint %s mm", name, mode, np.round(footprint * 1000, 1))
    assert np.all(np.abs(footprint - np.sort(true_footprint)[::-1]) <= tolerance)


def test_lu_pca_mode_tilts_on_a_partial_view_but_stays_consistent(observed):
    """Lu's 3-D PCA frame: still right-handed and z the most vertical axis; its tilt on this
    partial view of an upright box is what the upright default avoids."""
    scene, _, noisy, _ = observed("box_6x6x12")
    per = perceive(
        noisy.depth,
        noisy.intrinsics,
        noisy.T_world_camera,
        config=PerceptionConfig(frame_mode="pca"),
        expected_object_xyz=scene.table_point,
    )
    R = per.T_world_object[:3, :3]
    tilt = math.degrees(math.acos(R[2, 2]))
    log.info("box_6x6x12 (pca): z tilted %.1f deg from world up", tilt)
    assert np.linalg.det(R) > 0 and abs(R[2, 2]) == np.abs(R[2]).max()
    assert 0.0 < tilt < 30.0
    occupied = np.argwhere(per.voxels)
    span = (occupied.max(axis=0) - occupied.min(axis=0)) * per.voxel_size
    assert np.all(np.abs(span - per.size) <= per.voxel_size)


def test_full_object_grid_of_a_scan_contains_the_partial_grid(observed):
    """The autoencoder's target (true mesh, same grid) covers what the camera saw."""
    scene, _, _, per = observed("YcbMasterChefCan")
    full = per.full_voxels(scene.mesh_world)
    assert full.sum() > 2 * per.voxels.sum()
    # depth noise (~2 mm) moves some surface points into the voxel next to the true surface
    near_full = ndimage.binary_dilation(full, structure=np.ones((3, 3, 3), bool))
    assert (near_full & per.voxels).sum() >= 0.99 * per.voxels.sum()
    assert (full & per.voxels).sum() >= 0.75 * per.voxels.sum()


def test_expected_location_may_be_the_object_centre(observed):
    """Callers may give the object's centre instead of the table point under it: the default
    workspace still holds the table, so the result is the same."""
    scene, _, noisy, per = observed("cylinder_d75_h250")
    centre = scene.table_point + [0.0, 0.0, 0.125]
    again = perceive(
        noisy.depth, noisy.intrinsics, noisy.T_world_camera, expected_object_xyz=centre
    )
    assert np.array_equal(per.object_indices, again.object_indices)
    assert np.allclose(per.table_plane, again.table_plane, atol=1e-9)


def test_chain_is_deterministic(observed):
    scene, _, noisy, per = observed("box_6x6x12")
    again = perceive(
        noisy.depth,
        noisy.intrinsics,
        noisy.T_world_camera,
        expected_object_xyz=scene.table_point,
    )
    assert np.array_equal(per.object_indices, again.object_indices)
    assert np.array_equal(per.T_world_object, again.T_world_object)
    assert np.array_equal(per.voxels, again.voxels)
    a = per.resampled_object_cloud(1000, seed=4)
    assert a.shape == (1000, 3) and np.array_equal(a, again.resampled_object_cloud(1000, seed=4))


def test_bad_depth_images_are_rejected(observed):
    _, _, noisy, _ = observed("box_6x6x12")
    depth = noisy.depth.copy()
    depth[10, 10] = np.nan
    with pytest.raises(InputError, match="NaN"):
        perceive(depth, noisy.intrinsics, noisy.T_world_camera)
    with pytest.raises(InputError, match="no valid pixels"):
        perceive(np.zeros_like(noisy.depth), noisy.intrinsics, noisy.T_world_camera)
    with pytest.raises(InputError, match="shape"):
        perceive(noisy.depth[:-1], noisy.intrinsics, noisy.T_world_camera)
    with pytest.raises(InputError, match="no object"):  # nothing there
        perceive(
            noisy.depth,
            noisy.intrinsics,
            noisy.T_world_camera,
            expected_object_xyz=(0.6, 0.5, 0.75),
        )
