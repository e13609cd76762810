"""``docs/config-reference.md`` is what the config dataclasses and the commands say now, and
every key in it has a description."""

from __future__ import annotations

import dataclasses
import difflib
from pathlib import Path

from vtgrasp_cli import config_reference

REFERENCE = Path(__file__).resolve().parents[2] / "docs" / "config-reference.md"


def test_the_committed_reference_is_up_to_date():
    fresh = config_reference.render()
    committed = REFERENCE.read_text(encoding="utf-8") if REFERENCE.exists() else ""
    if fresh != committed:
        diff = difflib.unified_diff(
            committed.splitlines(), fresh.splitlines(), "committed", "generated", lineterm="", n=1
        )
        shown = "\n".join(list(diff)[:40])
        raise AssertionError(
            f"{REFERENCE.name} is out of date with the config dataclasses: run `make docs` "
            f"and commit it.\n{shown}"
        )


def test_every_config_field_has_a_description():
    missing = config_reference.missing_descriptions()
    assert not missing, (
        f"{len(missing)} config field(s) without an attribute docstring (a string right under "
        "the field): " + ", ".join(missing)
    )


def test_every_stage_command_and_every_key_is_in_the_reference():
    """The reference has a section per stage command and a row per field path (nested
    dataclasses dotted), each naming the option the command maps to it."""
    text = config_reference.render()
    stages = config_reference.stage_commands()
    assert {s.name for s in stages} >= {"scene", "collect", "plan-preshape", "execute", "evaluate"}
    for stage in stages:
        assert f"## `vtgrasp {stage.name}`" in text
        rows = {r.key.strip("`"): r for r in config_reference.config_rows(stage)}
        top = [f.name for f in dataclasses.fields(stage.spec.config_class) if f.init]
        assert set(top) <= set(rows), set(top) - set(rows)
        params = {p.name: p for p in stage.command.params}
        for param, path in stage.spec.fields.items():
            assert params[param].opts[0] in rows[path].extra, (stage.name, param, path)


def test_nested_keys_show_the_templates_default():
    """evaluate's execute template gates at h_c 0, ExecuteConfig's own default is 0.5: each
    table shows its own."""
    stages = {s.name: s for s in config_reference.stage_commands()}
    evaluate = {r.key: r for r in config_reference.config_rows(stages["evaluate"])}
    execute = {r.key: r for r in config_reference.config_rows(stages["execute"])}
    assert evaluate["`execute.episode.hc_threshold`"].default == "`0.0`"
    assert execute["`episode.hc_threshold`"].default == "`0.5`"


def test_every_physics_key_is_in_a_group():
    from stages.sim.config import ContactOverride, SimConfig

    groups = {g.name: {r.key.strip("`") for r in g.rows} for g in config_reference.physics_groups()}
    config = SimConfig()
    for f in dataclasses.fields(SimConfig):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value) and f.name != "object_contact":
            assert groups[f.name] == {g.name for g in dataclasses.fields(value)}, f.name
    assert groups["object_contact.overrides.<name>"] == {
        g.name for g in dataclasses.fields(ContactOverride)
    }
    assert {"control_rate_hz", "object_xy", "engine"} <= groups[""]


def test_toml_values():
    tv = config_reference.toml_value
    assert tv(True) == "true" and tv(3) == "3" and tv(0.5) == "0.5" and tv(1e-4) == "0.0001"
    assert tv('a"b') == '"a\\"b"' and tv((1.0, 2)) == "[1.0, 2]" and tv({}) == "{}"
    assert tv({"x y": 1, "z": None}) == '{ "x y" = 1 }'
    assert tv(config_reference.REPO / "data" / "x.toml") == '"data/x.toml"'
    assert config_reference.default_cell(None) == config_reference.UNSET
