"""Geometry checked at the door (issue 33, items 3, 5 and 9): bad meshes and URDFs in a mesh
folder are refused when the object is loaded, one line naming the file and the real cause, and
``vtgrasp scene`` turns that into exit code 2, one line on stderr and nothing written."""

from __future__ import annotations

import logging
import re
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh

from stages.errors import InputError
from stages.objects import checks, get_object, load_object_set
from stages.objects.mesh_folder import DEFAULT_DENSITY
from stages.sim.config import SimConfig, load_sim_config
from vtgrasp_cli.app import main

REPO = Path(__file__).resolve().parents[2]


def _box(extents=(0.06, 0.06, 0.12), offset=(0.0, 0.0)) -> trimesh.Trimesh:
    """A box standing on z = 0, its x-y centre at ``offset`` from the origin."""
    box = trimesh.creation.box(extents=extents)
    box.apply_translation([offset[0], offset[1], extents[2] / 2])
    return box


def _obj_text(mesh: trimesh.Trimesh) -> str:
    return trimesh.exchange.obj.export_obj(mesh)


def _scan(root: Path, name: str, text: str) -> str:
    """A google_16k object ``name`` whose textured.obj is ``text``."""
    folder = root / name / "google_16k"
    folder.mkdir(parents=True)
    (folder / "textured.obj").write_text(text)
    return name


def _urdf(
    root: Path,
    name: str,
    mass: str | None = "0.2",
    scale: str = "1 1 1",
    mesh: str = "scan.obj",
    inertia: str = "",
    origin: str = "",
    collision: str | None = None,
    scan: trimesh.Trimesh | None = None,
) -> str:
    """An object ``name`` in the model.urdf layout: visual ``scan.obj`` (a 6 x 6 x 12 cm box
    unless ``scan`` is given), an optional collision OBJ (its text), the given numbers."""
    folder = root / name
    folder.mkdir(parents=True)
    (folder / "scan.obj").write_text(_obj_text(scan if scan is not None else _box()))
    inertial = ""
    if mass is not None or inertia:
        mass_tag = "" if mass is None else f'<mass value="{mass}"/>' if mass else "<mass/>"
        inertial = f"<inertial>{mass_tag}{inertia}</inertial>"
    geometry = f'<geometry><mesh filename="{mesh}" scale="{scale}"/></geometry>'
    body = f"<visual>{origin}{geometry}</visual>"
    if collision is not None:
        (folder / "hulls.obj").write_text(collision)
        body += '<collision><geometry><mesh filename="hulls.obj"/></geometry></collision>'
    (folder / "model.urdf").write_text(
        f'<robot name="t"><link name="base">{inertial}{body}</link></robot>'
    )
    return name


def _nan_vertex(root: Path) -> str:
    """Issue 33 item 4: the 6 x 6 x 12 cm box with one NaN vertex."""
    box = _box()
    vertices = box.vertices.copy()
    vertices[0, 0] = np.nan
    mesh = trimesh.Trimesh(vertices, box.faces, process=False)
    return _scan(root, "nan_vertex", _obj_text(mesh))


def _inf_ply(root: Path) -> str:
    box = _box()
    vertices = box.vertices.copy()
    vertices[2, 1] = np.inf
    folder = root / "inf_ply" / "google_16k"
    folder.mkdir(parents=True)
    trimesh.Trimesh(vertices, box.faces, process=False).export(folder / "nontextured.ply")
    return "inf_ply"


def _inf_collision(root: Path) -> str:
    lines = _obj_text(_box()).splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("v "))
    lines[first] = "v 1e400 0 0"  # parses to inf
    return _urdf(root, "inf_collision", collision="\n".join(lines) + "\n")


def _flat_collision(root: Path) -> str:
    flat = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0.1 0.1 0\nf 1 2 3\nf 2 4 3\n"
    return _urdf(root, "flat_collision", mass=None, collision=flat)


def _inertia(ixx: str) -> str:
    return f'<inertia ixx="{ixx}" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/>'


CASES: dict[str, tuple[Callable[[Path], str], str]] = {
    # meshes
    "nan vertex": (_nan_vertex, r"textured\.obj: 1 of its 8 vertices are not finite"),
    "inf vertex in a PLY scan": (_inf_ply, r"nontextured\.ply: 1 of its 8 vertices .*vertex 3"),
    "inf vertex in a collision mesh": (_inf_collision, r"hulls\.obj: 1 of its 8 vertices"),
    "three collinear vertices": (
        lambda r: _scan(r, "collinear", "v 0 0 0\nv 0.05 0 0\nv 0.1 0 0\nf 1 2 3\n"),
        r"textured\.obj has no volume: only 3 vertices",
    ),
    "flat sheet": (
        lambda r: _scan(
            r, "sheet", "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0.1 0.1 0\nf 1 2 3\nf 2 4 3\n"
        ),
        r"textured\.obj has no volume: its 4 vertices are collinear or coplanar",
    ),
    "flat collision hull": (_flat_collision, r"model\.urdf: the collision hulls enclose no volume"),
    "vertex line without numbers": (
        lambda r: _scan(r, "words", "v 0 0 zero\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
        r"textured\.obj: 'v 0 0 zero' is not a vertex",
    ),
    # URDF numbers
    "mass NaN": (lambda r: _urdf(r, "mass_nan", mass="nan"), r"<mass value=nan> must be"),
    "mass inf": (lambda r: _urdf(r, "mass_inf", mass="inf"), r"<mass value=inf> must be"),
    "mass negative": (lambda r: _urdf(r, "mass_neg", mass="-0.2"), r"<mass value=-0.2> must"),
    "mass without value": (
        lambda r: _urdf(r, "mass_empty", mass=""),
        r"model\.urdf: <mass> has no value",
    ),
    "inertia NaN": (
        lambda r: _urdf(r, "inertia_nan", inertia=_inertia("nan")),
        r"<inertia ixx=nan> must be finite",
    ),
    "inertia not positive": (
        lambda r: _urdf(r, "inertia_neg", inertia=_inertia("-1e-3")),
        r"<inertia ixx=-0\.001> must be positive for a body of mass 0\.2 kg",
    ),
    "missing mesh": (
        lambda r: _urdf(r, "missing", mesh="gone.obj"),
        r"^[^()]*model\.urdf: mesh file \S*gone\.obj not found$",  # not "malformed number"
    ),
    "scale NaN": (
        lambda r: _urdf(r, "scale_nan", scale="nan nan nan"),
        r"mesh scan\.obj has scale \(nan, nan, nan\); a scale must be finite and positive",
    ),
    "scale inf": (lambda r: _urdf(r, "scale_inf", scale="inf 1 1"), r"scale \(inf, 1, 1\)"),
    "scale zero": (lambda r: _urdf(r, "scale_zero", scale="0"), r"scale \(0, 0, 0\)"),
    "scale negative": (lambda r: _urdf(r, "scale_neg", scale="-1 1 1"), r"scale \(-1, 1, 1\)"),
    "origin NaN": (
        lambda r: _urdf(r, "origin_nan", origin='<origin xyz="0 nan 0" rpy="0 0 0"/>'),
        r"<origin xyz=\(0, nan, 0\) rpy=\(0, 0, 0\)> must be finite",
    ),
    # sizes
    "10 m mesh": (
        lambda r: _scan(r, "ten_metres", _obj_text(_box((5.0, 5.0, 10.0)))),
        r"textured\.obj: object too large: 5 x 5 x 10 m \(height 10 m, 3\.54 m from its origin "
        r"in x-y\); accepted: height 0\.005-0\.6 m, at most 0\.35 m from the mesh origin in x-y, "
        r"and at least 30 depth pixels in view \(from Workspace\.around[^;]*\)$",
    ),
    "mesh in millimetres": (
        lambda r: _scan(r, "millimetres", _obj_text(_box((60.0, 60.0, 120.0)))),
        r"too large: 60 x 60 x 120 m .*; it looks like millimetres: scaled by 0\.001 it is "
        r"0\.06 x 0\.06 x 0\.12 m, which fits \(convert the file to metres\); accepted",
    ),
    "URDF mesh in millimetres": (
        lambda r: _urdf(r, "urdf_millimetres", scan=_box((60.0, 60.0, 120.0))),
        r"model\.urdf \(mesh scan\.obj\): object too large: .*looks like millimetres.*"
        r'give the mesh scale="0\.001 0\.001 0\.001" in the URDF',
    ),
    "too wide for the workspace": (
        lambda r: _scan(r, "wide", _obj_text(_box((0.5, 0.5, 0.1)))),
        r"too large: 0\.5 x 0\.5 x 0\.1 m \(height 0\.1 m, 0\.354 m from its origin",
    ),
    "too tall for the workspace": (
        lambda r: _scan(r, "tall", _obj_text(_box((0.1, 0.1, 0.61)))),
        r"too large: 0\.1 x 0\.1 x 0\.61 m",
    ),
    "far from its origin": (
        lambda r: _scan(r, "off_centre", _obj_text(_box((0.1, 0.1, 0.1), offset=(0.5, 0.0)))),
        r"lies too far from its mesh origin \(which is placed at object_xy\): .*its x-y centre "
        r"is 0\.5 m from the origin",
    ),
    "too flat to see": (
        lambda r: _scan(r, "wafer", _obj_text(_box((0.1, 0.1, 0.004)))),
        r"too small: 0\.1 x 0\.1 x 0\.004 m .*accepted: height 0\.005-0\.6 m",
    ),
    "too small to see": (
        lambda r: _scan(r, "crumb", _obj_text(_box((0.008, 0.008, 0.008)))),
        r"too small: 0\.008 x 0\.008 x 0\.008 m .*; the camera sees at most \d+ pixels of it",
    ),
}


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_a_bad_object_is_refused_at_load_in_one_line(case, tmp_path):
    build, pattern = CASES[case]
    name = build(tmp_path)
    with pytest.raises(InputError) as err:
        get_object(tmp_path, name)
    message = str(err.value)
    assert "\n" not in message
    assert str(tmp_path / name) in message  # names the file
    assert re.search(pattern, message), message


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_vtgrasp_scene_refuses_it_exit_2_one_line(case, tmp_path, capsys, caplog):
    build, pattern = CASES[case]
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    name = build(meshes)
    before = _snapshot(tmp_path)
    run = tmp_path / "run"
    capsys.readouterr()
    with caplog.at_level(logging.WARNING):
        code = main(["scene", "--object", name, "--objects", str(meshes), "--run", str(run)])
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in out + err
    assert re.search(pattern, lines[0]), lines[0]
    assert [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING] == []
    assert not run.exists()  # no partial output
    assert _snapshot(tmp_path) == before


def _snapshot(root: Path) -> dict[str, tuple[int, bytes]]:
    return {
        str(p.relative_to(root)): (p.stat().st_mtime_ns, p.read_bytes())
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


# ------------------------------------------------------------------------- valid objects


def test_valid_objects_still_load(tmp_path):
    _scan(tmp_path, "box", _obj_text(_box()))
    _urdf(tmp_path, "weighed", inertia=_inertia("1e-3"))
    _urdf(tmp_path, "static", mass="0")  # PyBullet's static body: read as no mass given
    _scan(tmp_path, "biggest", _obj_text(_box((0.49, 0.49, 0.59))))
    _scan(tmp_path, "smallest", _obj_text(_box((0.012, 0.012, 0.012))))
    assert load_object_set(tmp_path) == ["biggest", "box", "smallest", "static", "weighed"]
    volume = 0.06 * 0.06 * 0.12
    assert get_object(tmp_path, "box").mass == pytest.approx(DEFAULT_DENSITY * volume)
    assert get_object(tmp_path, "weighed").mass == pytest.approx(0.2)
    assert get_object(tmp_path, "static").mass == pytest.approx(DEFAULT_DENSITY * volume)
    np.testing.assert_allclose(get_object(tmp_path, "biggest").extents, [0.49, 0.49, 0.59])
    np.testing.assert_allclose(get_object(tmp_path, "smallest").extents, [0.012] * 3)


def test_the_shared_scans_pass(ycb_dir):
    for name in load_object_set(ycb_dir):
        get_object(ycb_dir, name)  # checked on load


def test_every_ycb_like_object_fits_the_scene():
    for name in load_object_set("ycb-like"):
        checks.check_placement(get_object("ycb-like", name), SimConfig())


# ------------------------------------------------------------------------- the limits' sources


def test_limits_are_derived_from_the_scene_configs():
    from stages.perception.cloud import Workspace
    from stages.perception.segmentation import SegmentationConfig

    limits = checks.fit_limits()
    box = Workspace.around((0.62, 0.0, 0.0))
    assert limits.max_height == pytest.approx(2 * (0.0 - box.min_xyz[2]))  # 0.6 m
    assert limits.max_reach == pytest.approx(box.max_xyz[0] - 0.62)  # 0.35 m
    assert limits.min_height == SegmentationConfig().min_height
    assert limits.min_pixels == SegmentationConfig().min_object_points
    assert limits.table_edge == pytest.approx(0.55 + 0.6 - 0.62)  # the table's far edge
    # a narrower table binds instead of the workspace
    sim = SimConfig()
    narrow = replace(sim, table=replace(sim.table, size=(1.2, 0.4, 0.05)))
    assert checks.fit_limits(narrow).max_reach == pytest.approx(0.2)


def test_an_object_placed_off_the_table_is_refused(tmp_path):
    physics = tmp_path / "physics.toml"
    physics.write_text("object_xy = [2.0, 0.0]\n")
    off = load_sim_config(physics)
    with pytest.raises(InputError) as err:
        checks.check_physics(off, "ycb-like", physics)
    assert str(err.value) == (
        f"{physics}: object placed off the table: object_xy (2, 0) m lies outside the table top "
        "x -0.05 to 1.15, y -0.7 to 0.7 m (the physics config's object_xy, table.center_xy and "
        "table.size)"
    )
    model = get_object("ycb-like", "mustard")
    sim = SimConfig()
    checks.check_physics(sim, "ycb-like", None, model)
    with pytest.raises(InputError, match=r"object placed off the table"):
        checks.check_placement(model, off)
    near_edge = replace(sim, object_xy=(1.14, 0.0))  # 1 cm from the table's far edge
    with pytest.raises(InputError, match=r"^ycb-like/mustard: object too large: .*at most 0\.01 m"):
        checks.check_physics(near_edge, "ycb-like", None, model)


# ------------------------------------------------------------------------- physics overrides


def test_a_physics_override_for_an_unknown_object_is_an_error(tmp_path):
    physics = tmp_path / "physics.toml"
    physics.write_text("[object_contact.overrides.mustrad]\nlateral_friction = 0.7\n")
    with pytest.raises(InputError) as err:
        checks.check_physics(load_sim_config(physics), "ycb-like", physics)
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith(f"{physics}: object_contact.overrides names unknown object 'mustrad'")
    assert "known in ycb-like: pitcher, " in message and "mustard" in message
    # a folder's objects are known with that folder, and the ycb-like names are listed too
    meshes = tmp_path / "meshes"
    for name in ("YcbCrackerBox", "YcbMustardBottle"):
        _scan(meshes, name, _obj_text(_box()))
    folder = {"YcbMustardBottle": None}
    checks.check_contact_overrides(folder, meshes)
    with pytest.raises(InputError, match=r"known in .*meshes: YcbCrackerBox, YcbMustardBottle; in"):
        checks.check_contact_overrides({"YcbTeapot": None}, meshes)
    with pytest.raises(InputError, match="'YcbMustardBottle'"):
        checks.check_contact_overrides(folder, "ycb-like")
    with pytest.raises(InputError, match=r"known in train: blob_000, .*\(3000 in all\)"):
        checks.check_contact_overrides({"blob_9999": None}, "train")


def test_overrides_of_known_objects_pass_with_every_set():
    # the shipped physics file (the foam brick's override) serves the train set too
    default = load_sim_config(REPO / "data" / "physics" / "default.toml")
    for object_set in ("ycb-like", "train"):
        checks.check_physics(default, object_set)
        checks.check_physics(SimConfig(), object_set)
        checks.check_contact_overrides({"blob_001": None, "mustard": None}, object_set)
