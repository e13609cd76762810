"""Real mesh folders: the PyBullet model.urdf layout (shared/ycb) and the YCB google_16k layout."""

from __future__ import annotations

import logging

import numpy as np
import pybullet as p
import pytest
import trimesh

from stages.errors import InputError
from stages.objects import get_object, load_object_set, mesh_folder
from stages.objects.mesh_folder import DEFAULT_DENSITY, MeshFolderSet

URDF_MASSES = {  # model.urdf <mass> values of the four shared objects, kg
    "YcbCrackerBox": 0.411,
    "YcbGelatinBox": 0.097,
    "YcbMasterChefCan": 0.404,
    "YcbMustardBottle": 0.603,
}
# the matching ycb-like entries via the aliases in data/objects/ycb_like.yaml (their category
# and list mass are used; the name shown stays the folder's)
PAPER = {
    "YcbCrackerBox": ("cheezeit", "tall"),
    "YcbGelatinBox": ("jello_red", "low_profile"),
    "YcbMasterChefCan": ("master_chef", "tall"),
    "YcbMustardBottle": ("mustard", "tall"),
}


def test_reads_the_four_shared_objects(ycb_dir):
    assert load_object_set(ycb_dir) == sorted(URDF_MASSES)
    for name, mass in URDF_MASSES.items():
        model = get_object(ycb_dir, name)
        assert model.mass == pytest.approx(mass)
        assert model.display_name == name  # the user's name, never the built-in one
        assert (model.meta["ycb_like_name"], model.category) == PAPER[name]
        assert model.meta["mass_source"] == "URDF <mass>"


def test_real_sizes(ycb_dir, caplog, monkeypatch):
    monkeypatch.setattr(mesh_folder, "_WARNED", set())  # the warning is logged once per file
    with caplog.at_level(logging.WARNING):
        can = get_object(ycb_dir, "YcbMasterChefCan")
        extents_mm = can.extents * 1e3
    # YCB 002: D 102 x H 139 mm; the pack's 0.7 URDF scale is a resize and is ignored, with a log
    np.testing.assert_allclose(extents_mm, [102, 102, 139], atol=3.0)
    assert any("ignoring URDF mesh scale" in r.message for r in caplog.records)
    shrunk = MeshFolderSet(ycb_dir, apply_urdf_scale=True).get("YcbMasterChefCan")
    np.testing.assert_allclose(shrunk.extents, 0.7 * can.extents, rtol=1e-6)
    # the other scans, in their oriented boxes, against the YCB list (mm; scans carry flaps and
    # caps the list leaves out, so a looser tolerance)
    listed = {
        "YcbCrackerBox": (60, 158, 210),
        "YcbGelatinBox": (28, 73, 85),
        "YcbMustardBottle": (50, 85, 175),
    }
    for name, dims in listed.items():
        mesh = get_object(ycb_dir, name).surface_mesh()
        _, obb = trimesh.bounds.oriented_bounds(mesh)
        np.testing.assert_allclose(np.sort(obb) * 1e3, np.sort(dims), rtol=0.2)


@pytest.mark.parametrize("name", sorted(URDF_MASSES))
def test_open_scan_spawns_and_settles(ycb_dir, name, world, simulate):
    model = get_object(ycb_dir, name)
    scan = model.surface_mesh()
    assert not scan.is_watertight and len(scan.faces) > 10_000  # a real, open scan
    spawned = model.spawn(world, model.resting_position((0.0, 0.0)), yaw=0.5)
    info = p.getDynamicsInfo(spawned.body_id, -1, physicsClientId=world)
    assert info[0] == pytest.approx(model.mass)
    assert np.all(np.asarray(info[2]) < 5e-3) and np.all(np.asarray(info[2]) > 1e-5)
    assert not np.allclose(info[2], 1e-3)  # not the URDF's placeholder inertia
    start = spawned.pose_world_obj()
    simulate(world, 1.5)
    end = spawned.pose_world_obj()
    assert np.linalg.norm(end[:3, 3] - start[:3, 3]) < 5e-3
    assert spawned.bounds_world()[0, 2] > -2e-3 and spawned.speed() < 5e-3
    # the scan sits on the collision hulls: their boxes agree to a few mm (V-HACD is looser)
    assert np.abs(scan.bounds - model.collision_bounds).max() < 1.2e-2


def test_empty_or_unusable_folders_raise_input_error(tmp_path):
    with pytest.raises(InputError, match="no usable meshes") as err:
        load_object_set(tmp_path)
    assert "\n" not in str(err.value)
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "readme.txt").write_text("not a mesh")
    with pytest.raises(InputError, match="no usable meshes"):
        get_object(tmp_path, "junk")
    with pytest.raises(InputError, match="not found"):
        load_object_set(tmp_path / "missing" / "dir")


def test_unknown_object_in_folder(ycb_dir):
    with pytest.raises(InputError, match="unknown object 'YcbTeapot'"):
        get_object(ycb_dir, "YcbTeapot")
    assert get_object(ycb_dir, "ycbmasterchefcan").name == "YcbMasterChefCan"


def _write_scan(folder, mesh: trimesh.Trimesh, ply: bool) -> None:
    target = folder / "google_16k"
    target.mkdir(parents=True)
    if ply:
        mesh.export(target / "nontextured.ply")
    else:
        mesh.export(target / "textured.obj")


def test_google_16k_layout(tmp_path, world, simulate):
    # a known YCB id takes its mass from the YCB list; an unknown one from the default density
    can = trimesh.creation.cylinder(radius=0.051, height=0.139, sections=48)
    can.apply_translation([0.01, 0.0, 0.0695])
    _write_scan(tmp_path / "002_master_chef_can", can, ply=True)
    box = trimesh.creation.box(extents=(0.05, 0.06, 0.07))
    _write_scan(tmp_path / "my_box", box, ply=False)
    assert load_object_set(tmp_path) == ["002_master_chef_can", "my_box"]

    chef = get_object(tmp_path, "002_master_chef_can")
    assert chef.mass == pytest.approx(0.414) and chef.category == "tall"
    np.testing.assert_allclose(chef.mass_properties.com_obj, [0.01, 0.0, 0.0695], atol=1e-4)
    mine = get_object(tmp_path, "my_box")
    assert mine.category is None
    assert mine.mass == pytest.approx(DEFAULT_DENSITY * 0.05 * 0.06 * 0.07, rel=1e-6)

    for x, model in ((0.0, chef), (0.4, mine)):  # collision: the convex hull of the scan
        position = model.resting_position((x, 0.0))
        spawned = model.spawn(world, position)
        assert np.abs(spawned.bounds_world() - position - model.bounds).max() < 1e-6
        simulate(world, 0.5)
        assert np.linalg.norm(spawned.pose_world_obj()[:3, 3] - position) < 3e-3


def test_urdf_without_mass_or_collision(tmp_path):
    folder = tmp_path / "thing"
    folder.mkdir()
    trimesh.creation.box(extents=(0.04, 0.04, 0.1)).export(folder / "scan.obj")
    (folder / "model.urdf").write_text(
        '<robot name="t"><link name="base"><visual><origin xyz="0 0 0.05" rpy="0 0 0"/>'
        '<geometry><mesh filename="scan.obj"/></geometry></visual></link></robot>'
    )
    model = get_object(tmp_path, "thing")
    np.testing.assert_allclose(model.bounds, [[-0.02, -0.02, 0.0], [0.02, 0.02, 0.1]], atol=1e-9)
    assert model.mass == pytest.approx(DEFAULT_DENSITY * 0.04 * 0.04 * 0.1, rel=1e-6)
    (folder / "model.urdf").write_text(
        '<robot name="t"><link name="base"><visual><geometry><mesh filename="gone.obj"/>'
        "</geometry></visual></link></robot>"
    )
    with pytest.raises(InputError, match="gone.obj not found"):
        get_object(tmp_path, "thing")


def test_a_mesh_folder_object_says_where_its_mass_and_category_came_from(tmp_path):
    from stages.objects.ycb_like import ycb_like_object

    can = trimesh.creation.cylinder(radius=0.051, height=0.139, sections=48)
    can.apply_translation([0.0, 0.0, 0.0695])
    _write_scan(tmp_path / "002_master_chef_can", can, ply=True)
    _write_scan(tmp_path / "my_box", trimesh.creation.box(extents=(0.05, 0.06, 0.07)), ply=False)
    chef = mesh_folder.provenance(get_object(tmp_path, "002_master_chef_can"))
    assert chef.startswith("002_master_chef_can: mass 0.414 kg from YCB list (002_master_chef_can)")
    assert chef.endswith("category tall from the YCB list")
    mine = mesh_folder.provenance(get_object(tmp_path, "my_box"))
    assert "from default density 500 kg/m^3 x hull volume (set <mass> in the folder's " in mine
    assert "category low_profile from its height 7.0 cm (not a YCB object" in mine
    assert mesh_folder.provenance(ycb_like_object("mustard")) is None  # a built-in set's


def test_a_scene_of_an_own_object_records_where_its_mass_came_from(tmp_path):
    """``scene.json``'s truth keeps the line the command prints; a built-in object has none."""
    import json

    from stages import scene

    _write_scan(
        tmp_path / "objs" / "my_box", trimesh.creation.box(extents=(0.05, 0.06, 0.07)), ply=False
    )
    result = scene.run(
        scene.SceneConfig(object="my_box", objects=str(tmp_path / "objs"), run=tmp_path / "run")
    )
    truth = json.loads((tmp_path / "run" / "scene.json").read_text())["truth"]
    assert truth["provenance"] == result.provenance
    assert "default density" in truth["provenance"]
