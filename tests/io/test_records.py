"""The run-folder records are validated where they are read: real records pass; each kind of
damage (a dropped key, a wrong type, NaN/inf, an out-of-range value, a truncated file) is
refused with one line naming the file and the field, never a traceback, never accepted.

The property tests mutate the four records (``scene.json``, ``preshape.json``,
``contact.json``, ``outcome.json``) at the fields the stages read; 60 examples per schema in the
default run, 500 in the ``slow`` one.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stages.errors import InputError
from stages.io import run_files
from stages.io.records import record_problem

READERS = {
    "scene.json": run_files.read_scene,
    "preshape.json": run_files.read_preshape,
    "contact.json": run_files.read_contact,
    "outcome.json": run_files.read_outcome,
}


@pytest.fixture(scope="module")
def records(pringles_oracle_run) -> dict[str, dict]:
    """The four records of a real run folder: scene, oracle plans, and an outcome in the form
    ``execute`` writes (its keys that matter to the readers)."""
    found = {
        name: json.loads((pringles_oracle_run / name).read_text())
        for name in ("scene.json", "preshape.json", "contact.json")
    }
    found["outcome.json"] = {
        "schema": "vtgrasp.outcome/1",
        "status": "lifted",
        "success": True,
        "reason": None,
        "controller": "ours",
        "seed": 0,
        "object": found["scene.json"]["object"],
        "config": {"episode": {"controller": "ours"}},
        "lift": {"reachable": True, "lowest_point_m": 0.11, "touching": True},
    }
    return found


CHECKED = {
    "scene.json": [
        ("object", "name"),
        ("object", "yaw_deg"),
        ("seed",),
        ("camera", "width"),
        ("camera", "fx"),
        ("camera", "T_world_camera", 0, 1),
        ("perception", "T_world_object", 1, 1),
        ("perception", "size", 1),
        ("perception", "voxel_size"),
        ("perception", "table_plane", 2),
        ("truth", "mass"),
        ("truth", "extents", 0),
    ],
    "preshape.json": [
        ("status",),
        ("method",),
        ("T_world_palm", 2, 2),
        ("T_object_palm", 3, 0),
        ("q_hand", 5),
        ("q_arm", 3),
        ("arm_path", 0, 1),
    ],
    "contact.json": [
        ("status",),
        ("sdf",),
        ("q_preshape", 0),
        ("q_target", 7),
        ("contact_points", 2, 1),
    ],
    "outcome.json": [("status",), ("success",), ("controller",), ("seed",), ("config",)],
}
"""Per record, paths to values the stages read (every mutation below makes one invalid)."""

BAD_NUMBERS = (math.nan, math.inf, -math.inf, "1.0", None, [1.0], {"x": 1}, True)
BAD_STRINGS = (None, 3, 2.5, [], {}, True)
OUT_OF_RANGE = {
    "q_hand": 50.0,
    "q_target": -50.0,
    "q_preshape": 9.0,
    "q_arm": 7.0,
    "arm_path": 12.0,
    "size": -0.06,
    "extents": 0.0,
    "mass": -1.0,
    "voxel_size": 0.0,
    "width": 0,
    "fx": -400.0,
    "seed": -1,
    "T_world_palm": 3.0,  # a rotation entry of 3: not rigid
    "T_object_palm": 1e6,  # in the last row: not rigid
    "T_world_camera": 2.0,
    "T_world_object": 5.0,
}


def _get(record, path):
    for key in path:
        record = record[key]
    return record


def _set(record, path, value):
    for key in path[:-1]:
        record = record[key]
    record[path[-1]] = value


def _drop(record, path):
    for key in path[:-1]:
        record = record[key]
    if isinstance(record, list):
        record.pop(path[-1])  # a vector one short
    else:
        del record[path[-1]]


def _write(run: Path, name: str, record_or_text) -> Path:
    text = record_or_text if isinstance(record_or_text, str) else json.dumps(record_or_text)
    (run / name).write_text(text)
    return run


# ----------------------------------------------------------------------------- cases


def test_real_records_are_valid(records, tmp_path):
    for name, record in records.items():
        assert record_problem(record, record["schema"]) is None, name
        assert READERS[name](_write(tmp_path, name, record)) == record


@pytest.mark.parametrize(
    ("name", "path", "value", "field"),
    [
        ("scene.json", ("perception", "size", 0), -0.06, "perception.size"),
        ("scene.json", ("truth", "mass"), math.nan, "truth.mass"),
        ("scene.json", ("camera", "T_world_camera", 3, 3), 2.0, "camera.T_world_camera"),
        ("preshape.json", ("status",), "maybe", "status"),
        ("preshape.json", ("q_hand", 0), 50.0, "q_hand"),
        ("preshape.json", ("arm_path", 1, 0), "0.1", "arm_path.1.0"),
        ("contact.json", ("q_target", 2), 50.0, "q_target"),
        ("contact.json", ("status",), None, "status"),
        ("outcome.json", ("success",), "yes", "success"),
        ("outcome.json", ("status",), "dropped", "success"),  # lifted's success, dropped status
        ("outcome.json", ("seed",), 99999999999999999999999, "seed"),
    ],
)
def test_each_damage_is_refused_naming_file_and_field(records, tmp_path, name, path, value, field):
    record = copy.deepcopy(records[name])
    _set(record, path, value)
    with pytest.raises(InputError) as err:
        READERS[name](_write(tmp_path, name, record))
    message = str(err.value)
    assert "\n" not in message and str(tmp_path / name) in message and field in message


def test_a_truncated_record_is_refused(records, tmp_path):
    for name, record in records.items():
        text = json.dumps(record, indent=2)
        with pytest.raises(InputError, match="not JSON"):
            READERS[name](_write(tmp_path, name, text[: len(text) // 2]))


# ----------------------------------------------------------------------------- properties


@st.composite
def damaged(draw, records):
    """``(name, text)``: one of the four records, damaged at one field the stages read (or
    truncated)."""
    name = draw(st.sampled_from(sorted(records)))
    record = copy.deepcopy(records[name])
    text_cut = draw(st.booleans()) and draw(st.integers(0, 9)) == 0
    if text_cut:
        text = json.dumps(record)
        return name, text[: draw(st.integers(0, len(text) - 1))]
    path = draw(st.sampled_from(CHECKED[name]))
    value = _get(record, path)
    kinds = ["drop", "type"]
    if isinstance(value, float | int) and not isinstance(value, bool):
        kinds.append("number")
    if any(str(key) in OUT_OF_RANGE for key in path):
        kinds.append("range")
    kind = draw(st.sampled_from(kinds))
    if kind == "drop":
        _drop(record, path)
    elif kind == "number":
        _set(record, path, draw(st.sampled_from(BAD_NUMBERS)))
    elif kind == "range":
        key = next(str(k) for k in path if str(k) in OUT_OF_RANGE)
        _set(record, path, OUT_OF_RANGE[key])
    elif isinstance(value, str):
        _set(record, path, draw(st.sampled_from(BAD_STRINGS)))
    elif isinstance(value, bool):
        _set(record, path, draw(st.sampled_from(("yes", 1, None, 0.0))))
    elif isinstance(value, dict):
        _set(record, path, draw(st.sampled_from((None, [], "config", 1))))
    else:
        _set(record, path, draw(st.sampled_from(("0.5", None, True, {"v": 1}))))
    return name, json.dumps(record)


def _never_accepted(records, tmp_path_factory, case) -> None:
    name, text = case
    run = tmp_path_factory.mktemp("damaged")
    with pytest.raises(InputError) as err:  # any other exception fails the test
        READERS[name](_write(run, name, text))
    assert "\n" not in str(err.value) and str(run / name) in str(err.value)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_damaged_records_are_refused_in_one_line(records, tmp_path_factory, data):
    _never_accepted(records, tmp_path_factory, data.draw(damaged(records)))


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(READERS))
def test_damaged_records_are_refused_500_per_schema(records, tmp_path_factory, name):
    one = {name: records[name]}

    @settings(
        max_examples=500, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
    )
    @given(data=st.data())
    def check(data):
        _never_accepted(one, tmp_path_factory, data.draw(damaged(one)))

    check()
