"""``vtgrasp show``: one PNG for a run folder at each stage; bad folders are one-line errors."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from PIL import Image

from stages import show
from stages.episode.pictures import png_bytes
from stages.errors import InputError
from stages.execute import OUTCOME_SCHEMA
from stages.io.atomic import write_bytes
from stages.io.episode import EpisodeLog, write_episode
from stages.io.run_files import CONTACT_SCHEMA, PRESHAPE_SCHEMA, read_cloud, write_json_file
from tests.conftest import mid_hand_joints
from vtgrasp_cli import app as app_module
from vtgrasp_cli.show_cmd import show_command

MIN_WIDTH_PX = 1400
MID_HAND = mid_hand_joints()


@pytest.fixture(scope="module")
def scene_run(tmp_path_factory):
    """A real ``vtgrasp scene`` folder (tuna can, no depth noise; about 2 s)."""
    from stages import scene

    run = tmp_path_factory.mktemp("show") / "scene"
    scene.run(scene.SceneConfig(object="tuna_can", run=run, noise=False))
    return run


@pytest.fixture(scope="module")
def planned_run(scene_run):
    """The scene plus a preshape and a contact plan whose points lie on the cloud."""
    run = scene_run.parent / "planned"
    shutil.copytree(scene_run, run)
    cloud = read_cloud(run)
    points = cloud[np.linspace(0, len(cloud) - 1, 4).astype(int)]
    T_world_palm = np.eye(4)
    T_world_palm[:3, 3] = points.mean(axis=0) + [0.0, 0.0, 0.1]
    preshape = {
        "status": "ok",
        "method": "ours",
        "q_hand": MID_HAND,
        "q_arm": [0.0] * 7,
        "arm_path": [[0.0] * 7],
        "T_world_palm": T_world_palm.tolist(),
    }
    write_json_file(run / "preshape.json", PRESHAPE_SCHEMA, preshape)
    contact = {
        "status": "converged",
        "sdf": "true-mesh",
        "q_preshape": MID_HAND,
        "q_target": MID_HAND,
        "contact_points": points.tolist(),
        "fingertip_points": (points + 0.001).tolist(),
        "sdf_at_fingertips": [0.001, 0.0, -0.0005, 0.0],
        "residual": 2e-4,
        "iterations": 7,
    }
    write_json_file(run / "contact.json", CONTACT_SCHEMA, contact)
    return run


def _episode_arrays() -> tuple[dict, np.ndarray]:
    """A 3 s synthetic episode through every phase: the object rises 15 cm in the lift."""
    log = EpisodeLog()
    tare = np.full(4, 2000)
    phases = ["approach"] * 50 + ["tare"] * 20 + ["close"] * 100 + ["squeeze"] * 50
    phases += ["lift"] * 50 + ["hold"] * 30
    z = 0.0
    for k, phase in enumerate(phases):
        pressed = phase in ("close", "squeeze", "lift", "hold") and k > 120
        if phase == "lift":
            z += 0.003
        raw = tare + (np.array([40, 60, 30, 80]) if pressed else 0)
        log.append(
            k * 0.01,
            phase,
            np.zeros(16),
            np.zeros(16),
            np.zeros(7),
            raw,
            [pressed] * 4,
            [0.62, 0.0, z, 0.0, 0.0, 0.0, 1.0],
        )
    return log.arrays(tare), tare


@pytest.fixture(scope="module")
def executed_run(planned_run):
    """The plan plus an episode, an outcome (as ``vtgrasp execute`` writes them) and a snapshot."""
    run = planned_run.parent / "executed"
    shutil.copytree(planned_run, run)
    arrays, tare = _episode_arrays()
    attrs = {
        "controller": "ours",
        "seed": 0,
        "tare_counts": tare,
        "threshold_counts": 10,
        "pascal_per_count": 36.5,
        "control_rate_hz": 100.0,
    }
    write_episode(run / "episode.h5", arrays, attrs)
    grip = {
        "after_closing": {
            "skins": 3,
            "normal_force_n": [1.0, 2.0, 0.5, 0.0],
            "links_touching": ["index_biotac_skin", "middle_biotac_skin", "ring_biotac_skin"],
            "plan_error_mm": [3.0, 4.5, 2.0, None],
        },
        "after_squeeze": {"skins": 3, "normal_force_n": [2, 3, 1, 0], "margin": 1.5},
        "after_lift": {"skins": 3},
        "after_hold": {"skins": 3},
    }
    outcome = {
        "status": "lifted",
        "success": True,
        "controller": "ours",
        "seed": 0,
        "config": {"episode": {"controller": "ours"}},
        "lost_in": None,
        "grip": grip,
        "object_tilt_deg": 1.2,
        "object_displacement_m": 0.004,
        "fingertips_in_contact": {"tactile_fingers": [True, True, True, False]},
    }
    write_json_file(run / "outcome.json", OUTCOME_SCHEMA, outcome)
    write_bytes(run / "grasp.png", png_bytes(np.full((240, 640, 3), 200, np.uint8)))
    return run


def _width(path) -> int:
    with Image.open(path) as image:
        return image.size[0]


def test_scene_only(scene_run, tmp_path):
    out = show.run(show.ShowConfig(run=scene_run, out=tmp_path / "scene.png"))
    assert out == tmp_path / "scene.png" and _width(out) >= MIN_WIDTH_PX
    title, _ = show.title_of(show.read_run(scene_run))
    assert "scene only" in title and "tuna can" in title


def test_planned(planned_run):
    out = show.run(show.ShowConfig(run=planned_run))
    assert out == planned_run / show.SHOW_FILE and _width(out) >= MIN_WIDTH_PX
    assert "planned, not executed" in show.title_of(show.read_run(planned_run))[0]


def test_executed(executed_run, tmp_path):
    out = show.run(show.ShowConfig(run=executed_run, out=tmp_path / "sub" / "episode.png"))
    assert _width(out) >= MIN_WIDTH_PX
    files = show.read_run(executed_run)
    assert "LIFTED" in show.title_of(files)[0]
    text = "\n".join(show.outcome_lines(files.outcome))
    assert "closed 3/4" in text and "i 3.0  m 4.5  r 2.0  t -" in text
    assert not list((tmp_path / "sub").glob(".*.tmp"))  # the atomic write left nothing behind


def test_not_a_run_folder_is_refused(tmp_path):
    with pytest.raises(InputError, match="no scene.json in .*vtgrasp scene --run"):
        show.run(show.ShowConfig(run=tmp_path))
    with pytest.raises(InputError, match="not a run folder"):
        show.run(show.ShowConfig(run=tmp_path / "missing"))


def test_corrupt_json_is_refused(planned_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(planned_run, run)
    (run / "contact.json").write_text("{not json")
    with pytest.raises(InputError, match="contact.json: not JSON"):
        show.run(show.ShowConfig(run=run))


@pytest.fixture
def cli_main():
    """``vtgrasp_cli.app.main`` with ``show`` registered (until app.py registers it itself)."""
    commands = app_module.app.registered_commands
    registered = any(c.name == "show" for c in commands)
    if not registered:
        app_module.app.command("show")(show_command)
    yield app_module.main
    if not registered:
        commands[:] = [c for c in commands if c.name != "show"]


def test_cli_writes_and_refuses(cli_main, scene_run, tmp_path, capsys):
    out = tmp_path / "cli.png"
    assert cli_main(["show", "--run", str(scene_run), "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == str(out) and _width(out) >= MIN_WIDTH_PX
    assert cli_main(["show", "--run", str(tmp_path)]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and "no scene.json" in err[0] and "Traceback" not in captured.err
    assert not (tmp_path / "episode.png").exists()


def test_actual_skin_points_are_read_where_the_skin_touched():
    from stages.show import _actual_skin_points

    outcome = {"grip": {"after_closing": {"skin_contact_points": [[0.6, 0.0, 0.1], None]}}}
    points = _actual_skin_points(outcome)
    assert len(points) == 4 and points[1] is None and points[3] is None
    assert points[0].tolist() == [0.6, 0.0, 0.1]
    assert _actual_skin_points(None) == [None] * 4
