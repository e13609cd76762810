"""Every stage command's options are its config's fields, with the fields' defaults; a TOML
``--config`` and a manifest's ``--from`` set the same fields, the options given winning."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import typer

from stages.config import config_from_record, field_default
from vtgrasp_cli.app import app, main
from vtgrasp_cli.stage_config import FILE_OPTIONS


def _specs():
    from vtgrasp_cli import (
        collect_cmd,
        demo_cmd,
        evaluate_cmd,
        execute_cmd,
        plan_cmd,
        robot_cmd,
        scene_cmd,
        train_cmd,
        train_sdf_cmd,
    )

    return {
        "scene": scene_cmd.SCENE,
        "collect": collect_cmd.COLLECT,
        "train-autoencoder": train_cmd.TRAIN_AUTOENCODER,
        "train-classifiers": train_cmd.TRAIN_CLASSIFIERS,
        "train-sdf": train_sdf_cmd.TRAIN_SDF,
        "eval-sdf": train_sdf_cmd.EVAL_SDF,
        "plan-preshape": plan_cmd.PLAN_PRESHAPE,
        "plan-contact": plan_cmd.PLAN_CONTACT,
        "execute": execute_cmd.EXECUTE,
        "evaluate": evaluate_cmd.EVALUATE,
        "demo": demo_cmd.DEMO,
        "robot show": robot_cmd.ROBOT_SHOW,
    }


def _command(name):
    command = typer.main.get_command(app)
    for word in name.split():
        command = command.commands[word]
    return command


@pytest.mark.parametrize("name", list(_specs()))
def test_every_option_is_a_config_field_with_the_fields_default(name):
    spec = _specs()[name]
    command = _command(name)
    params = {p.name: p for p in command.params}
    for param in params.values():
        if param.name in FILE_OPTIONS or param.name in spec.not_fields:
            continue
        assert param.name in spec.fields, f"{name} {param.opts}: no config field"
        path = spec.fields[param.name]
        try:
            expected = field_default(spec.config_class, path)
        except KeyError:  # a required field: the option must not invent a default
            assert param.default is None, f"{name} {param.opts}"
            continue
        convert = spec.convert.get(param.name)
        if param.default is None and convert is not None:
            continue  # None: not given (the field's default)
        value = convert(param.default) if convert is not None else param.default
        assert value == expected, f"{name} {param.opts}: {value!r} != {expected!r}"
    # and every mapped option exists
    assert set(spec.fields) <= set(params), set(spec.fields) - set(params)


@pytest.fixture
def captured(monkeypatch):
    """plan-preshape's stage replaced by one that records its config."""
    from stages import plan_preshape

    seen = []

    def fake_run(config):
        seen.append(config)
        return {"status": "no_preshape", "timing": {"total": 0.0}}

    monkeypatch.setattr(plan_preshape, "run", fake_run)
    return seen


def test_a_config_file_sets_fields_and_the_command_line_wins(tmp_path, captured):
    toml = tmp_path / "plan.toml"
    toml.write_text('samples = 7\nmethod = "b3"\nclearance = 0\nseed = 5\n')
    code = main(["plan-preshape", "--run", str(tmp_path), "--config", str(toml), "--seed", "9"])
    assert code == 0
    (config,) = captured
    assert (config.samples, config.method, config.seed) == (7, "b3", 9)
    assert config.clearance == 0.0 and isinstance(config.clearance, float)
    assert config.run == tmp_path
    # an option left at its default does not override the file
    assert config.prefer_opposed == 4


def test_an_unknown_key_is_one_line_and_exit_2(tmp_path, captured, capsys):
    toml = tmp_path / "plan.toml"
    toml.write_text("sampels = 7\n")
    code = main(["plan-preshape", "--run", str(tmp_path), "--config", str(toml)])
    err = capsys.readouterr().err
    assert code == 2 and not captured
    assert len(err.strip().splitlines()) == 1 and "unknown key(s) 'sampels'" in err


@pytest.mark.parametrize(
    "text, message",
    [("samples = 'many'\n", "samples: expected an integer"), ("samples = [\n", "not TOML")],
)
def test_a_bad_config_file_is_one_line_and_exit_2(tmp_path, captured, capsys, text, message):
    toml = tmp_path / "plan.toml"
    toml.write_text(text)
    code = main(["plan-preshape", "--run", str(tmp_path), "--config", str(toml)])
    err = capsys.readouterr().err
    assert code == 2 and not captured
    assert len(err.strip().splitlines()) == 1 and message in err


def test_nested_fields_from_a_file_and_options(tmp_path, monkeypatch):
    from stages import execute

    seen = []
    monkeypatch.setattr(execute, "run", lambda c: seen.append(c) or {"status": "lifted"})
    toml = tmp_path / "execute.toml"
    toml.write_text(
        'seed = 3\nobject_offset = [0, 0.01, 0]\n[episode]\ncontroller = "b1"\n'
        'hold_time = 2\n[episode.squeeze]\nmode = "joints"\nfinger = 0.5\n'
    )
    args = ["execute", "--run", str(tmp_path), "--config", str(toml), "--squeeze", "balanced"]
    assert main(args) == 0
    (config,) = seen
    assert config.seed == 3 and config.object_offset == (0.0, 0.01, 0.0)
    assert config.episode.controller == "b1" and config.episode.hold_time == 2.0
    assert config.episode.squeeze.mode == "balanced" and config.episode.squeeze.finger == 0.5
    assert config.episode.squeeze.thumb == 0.5  # the default kept


def test_from_a_manifest_reads_its_config_and_writes_next_to_it(tmp_path, captured):
    from stages.io.manifest import jsonable
    from stages.plan_preshape import PlanPreshapeConfig

    original = PlanPreshapeConfig(run=Path("/elsewhere/run"), samples=7, approach_sdf=True)
    copy = tmp_path / "copy"
    copy.mkdir()
    manifest = {"stage": "plan-preshape", "config": jsonable(original)}
    (copy / "preshape.json.manifest.json").write_text(json.dumps(manifest))
    assert main(["plan-preshape", "--from", str(copy / "preshape.json.manifest.json")]) == 0
    assert (
        main(
            ["plan-preshape", "--from", str(copy / "preshape.json.manifest.json"), "--samples", "3"]
        )
        == 0
    )
    first, second = captured
    assert first == PlanPreshapeConfig(run=copy, samples=7, approach_sdf=True)
    assert second.samples == 3 and second.approach_sdf


def test_from_another_stages_manifest_is_refused(tmp_path, captured, capsys):
    path = tmp_path / "contact.json.manifest.json"
    path.write_text(json.dumps({"stage": "plan-contact", "config": {"run": "x"}}))
    assert main(["plan-preshape", "--from", str(path)]) == 2
    assert "written by 'plan-contact'" in capsys.readouterr().err and not captured


def test_records_round_trip_through_json():
    """A config's manifest record rebuilds the same config (nested, tuples, paths, None)."""
    from stages.execute import EpisodeConfig, ExecuteConfig, SqueezeConfig
    from stages.io.manifest import jsonable

    config = ExecuteConfig(
        run=Path("r"),
        episode=EpisodeConfig(controller="b2", squeeze=SqueezeConfig(mode="joints", depth=0.03)),
        object_offset=(0.0, 0.01, 0.0),
        physics=Path("p.toml"),
        hc=True,
    )
    record = json.loads(json.dumps(jsonable(config)))
    assert config_from_record(ExecuteConfig, record) == config


def test_a_nested_config_whose_hint_only_type_checkers_resolve():
    """TrainSDFConfig.network's type is imported for type checkers only: the default's type
    rebuilds it (and a TOML table sets one of its fields)."""
    from stages.io.manifest import jsonable
    from stages.train_sdf import TrainSDFConfig, network_sizes

    config = TrainSDFConfig(data=Path("d"), out=Path("o"), network=network_sizes(decoder_width=64))
    assert config_from_record(TrainSDFConfig, json.loads(json.dumps(jsonable(config)))) == config
    record = {"data": "d", "out": "o", "network": {"decoder_layers": 6}}
    rebuilt = config_from_record(TrainSDFConfig, record)
    assert rebuilt.network == network_sizes(decoder_layers=6)


def test_an_unknown_key_in_a_nested_table_names_its_table(tmp_path, capsys):
    toml = tmp_path / "execute.toml"
    toml.write_text("[episode.squeeze]\ndeep = 0.03\n")
    assert main(["execute", "--run", str(tmp_path), "--config", str(toml)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "episode: squeeze: unknown key(s) 'deep' for SqueezeConfig" in err


def test_a_nested_default_is_the_templates_not_its_class():
    """evaluate's execute template gates at h_c 0 (the paper's experiments record h_c): the
    option's default reads the template's value, not ExecuteConfig's own 0.5."""
    from stages.evaluate import EvaluateConfig

    value = field_default(EvaluateConfig, "execute.episode.hc_threshold")
    assert value == EvaluateConfig(out=Path("x")).execute.episode.hc_threshold == 0.0


def _checkpoint_manifest(folder: Path, data: Path, autoencoder: Path) -> Path:
    """A train-classifiers manifest as the trainers write it: its inputs recorded with their
    sha256 (the autoencoder under another folder, as the shipped one is)."""
    from stages.io.manifest import sha256_file

    folder.mkdir(exist_ok=True)
    path = folder / "classifiers.pt.manifest.json"
    record = {
        "stage": "train-classifiers",
        "config": {"epochs": 3, "val_fraction": 0.2},
        "inputs": {
            "data": {"path": str(data), "sha256": sha256_file(data)},
            "autoencoder": {
                "path": str(Path("elsewhere") / autoencoder.name),
                "sha256": sha256_file(autoencoder),
            },
        },
    }
    path.write_text(json.dumps(record))
    return path


def _checkpoint_run(tmp_path: Path) -> tuple[Path, Path, Path]:
    """A data file, a checkpoints folder with an autoencoder, and a classifiers manifest that
    records both (its autoencoder under a folder that is not here): (data, folder, manifest)."""
    data, ckpt = tmp_path / "grasps.h5", tmp_path / "ckpt"
    data.write_bytes(b"grasps")
    ckpt.mkdir()
    (ckpt / "autoencoder.pt").write_bytes(b"weights")
    return data, ckpt, _checkpoint_manifest(ckpt, data, ckpt / "autoencoder.pt")


@pytest.fixture
def trained(monkeypatch):
    """train-classifiers' stage replaced by one that records its config."""
    from stages import train_classifiers

    seen = []
    monkeypatch.setattr(train_classifiers, "run", lambda c, **kw: seen.append(c) or c.out)
    return seen


def test_from_a_checkpoints_manifest_trains_on_the_inputs_it_records(tmp_path, trained):
    """Without ``--data``: the recorded data file, and the autoencoder found next to the
    manifest (its recorded folder is not here), both checked by sha256."""
    data, ckpt, manifest = _checkpoint_run(tmp_path)
    assert main(["train-classifiers", "--from", str(manifest)]) == 0
    (config,) = trained
    assert (config.data, config.autoencoder) == (data, ckpt / "autoencoder.pt")
    assert (config.epochs, config.out) == (3, ckpt / "classifiers.pt")


def test_from_an_older_manifest_reruns_with_the_defaults_it_ran_with(tmp_path, trained):
    """A checkpoint's manifest written before the von Mises g and the object-branch dropout
    became defaults has neither key: ``--from`` reruns it with Lu's Euler g and no dropout,
    not with today's defaults; a manifest that records them keeps its values."""
    data, ckpt, manifest = _checkpoint_run(tmp_path)
    assert main(["train-classifiers", "--from", str(manifest)]) == 0
    record = json.loads(manifest.read_text())
    record["config"].update(g_orientation="von_mises", object_dropout=0.3)
    manifest.write_text(json.dumps(record))
    assert main(["train-classifiers", "--from", str(manifest)]) == 0
    older, newer = trained
    assert (older.g_orientation, older.object_dropout) == ("euler", 0.0)
    assert (newer.g_orientation, newer.object_dropout) == ("von_mises", 0.3)


def test_from_a_manifest_whose_data_changed_or_went_is_one_line(tmp_path, trained, capsys):
    data, ckpt, manifest = _checkpoint_run(tmp_path)
    data.write_bytes(b"more grasps")  # recollected since
    assert main(["train-classifiers", "--from", str(manifest)]) == 2
    err = capsys.readouterr().err
    assert "has changed since" in err and "--data" in err and len(err.strip().splitlines()) == 1
    # the file as it is, named on the command line: no check
    assert main(["train-classifiers", "--from", str(manifest), "--data", str(data)]) == 0
    data.unlink()
    other = tmp_path / "other.h5"
    other.write_bytes(b"x")
    assert main(["train-classifiers", "--from", str(manifest)]) == 2
    assert "is not here; pass --data FILE" in capsys.readouterr().err
    assert [c.data for c in trained] == [data]
