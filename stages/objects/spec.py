"""Object-set spec files (``data/objects/*.yaml``): parsing and validation into SI units.

A spec lists objects with a CLI slug ``name``, the paper's ``display_name``, a YCB id and
aliases (folder names of real scans, e.g. ``YcbMasterChefCan``), a ``category``, a mass in grams,
the YCB listing in mm, a ``shape`` kind with its ``size_mm`` parameters and a colour. Object
friction and compliance are not here: they come from the physics config
(``SimConfig.object_contact``, overrides by object name). Lengths become metres
and masses kilograms here; nothing downstream sees millimetres.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import yaml

from stages.errors import InputError
from stages.resources import data_path

SCHEMA = "vtgrasp.object_set/1"
SHAPES = ("box", "cylinder", "bottle", "oval_bottle", "cup", "bowl", "pitcher", "chain")


@dataclass(frozen=True)
class ObjectSpec:
    """One object of a spec file, in SI units.

    ``size``: the shape's parameters, lengths in metres (lists and nested mappings kept; counts
    such as ``links`` and ratios such as ``bottom_ratio`` left as numbers). ``listed``: the YCB
    listing in metres.
    """

    name: str
    display_name: str
    ycb_id: str
    aliases: tuple[str, ...]
    category: str
    mass: float
    listed: tuple[float, ...]
    shape: str
    size: Any
    rgba: tuple[float, float, float, float]
    estimates: str = ""


_UNITLESS = {"links", "bottom_ratio", "damping_ratio"}


def _to_si(value: Any, key: str = "") -> Any:
    if key in _UNITLESS:
        return value
    if isinstance(value, dict):
        return {k: _to_si(v, k) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return tuple(_to_si(v) for v in value)
    if isinstance(value, int | float) and not isinstance(value, bool):
        return float(value) * 1e-3
    return value


def parse_spec(raw: dict, source: str) -> tuple[str, list[ObjectSpec]]:
    """(set name, objects) of a parsed spec mapping; ``source`` names the file in errors."""
    if not isinstance(raw, dict) or raw.get("schema") != SCHEMA:
        raise InputError(f"{source}: not an object-set spec (expected schema: {SCHEMA})")
    specs, seen = [], set()
    for i, entry in enumerate(raw.get("objects") or []):
        try:
            name = str(entry["name"])
            shape = str(entry["shape"])
            if shape not in SHAPES:
                raise InputError(f"{source}: object {name!r} has unknown shape {shape!r}")
            if name in seen:
                raise InputError(f"{source}: object {name!r} is listed twice")
            seen.add(name)
            specs.append(
                ObjectSpec(
                    name=name,
                    display_name=str(entry.get("display_name", name)),
                    ycb_id=str(entry.get("ycb_id", "")),
                    aliases=tuple(str(a) for a in entry.get("aliases") or ()),
                    category=str(entry["category"]),
                    mass=float(entry["mass_g"]) * 1e-3,
                    listed=tuple(float(v) * 1e-3 for v in entry.get("listed_mm") or ()),
                    shape=shape,
                    size=_to_si(entry["size_mm"]),
                    rgba=tuple(float(c) for c in entry.get("rgba", (0.7, 0.7, 0.7, 1.0))),
                    estimates=str(entry.get("estimates", "")),
                )
            )
        except (KeyError, TypeError, ValueError) as err:
            if isinstance(err, InputError):
                raise
            raise InputError(f"{source}: object #{i} is malformed ({err!r})") from err
    if not specs:
        raise InputError(f"{source}: the spec lists no objects")
    return str(raw.get("set", Path(source).stem)), specs


@cache
def load_spec(filename: str = "ycb_like.yaml") -> tuple[str, tuple[ObjectSpec, ...]]:
    """(set name, objects) of the shipped spec ``data/objects/<filename>``."""
    path = data_path("objects", filename)
    with open(path, encoding="utf-8") as handle:
        raw = yaml.safe_load(handle)
    set_name, specs = parse_spec(raw, str(path))
    return set_name, tuple(specs)
