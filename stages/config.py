"""A stage's config from a file: a TOML file or the ``config`` record of an artifact's manifest.

Every stage reads its whole config from one dataclass; its field names are the keys here
(a nested dataclass, e.g. :class:`stages.execute.ExecuteConfig`'s ``episode``, is a table).
:func:`config_from_record` builds the dataclass from such a mapping over a base (the class
defaults, or another config): unknown keys and values of the wrong type are an
:class:`~stages.errors.InputError` of one line. Values are converted to the field's type the
way the stages write them (a path from a string, a tuple from a list, a float from an int), so
a config rebuilt from its manifest records the same values and the stage writes the same
artifact. Light on purpose (the command line imports it for ``--help``).
"""

from __future__ import annotations

import dataclasses
import json
import sys
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from stages.errors import InputError
from stages.io.manifest import MANIFEST_SUFFIX

SEED_MAX = 2**63 - 1
"""The largest seed a stage takes (NumPy's generators take any, but HDF5 attributes and the
records hold int64)."""


def read_toml_config(path: str | Path) -> dict[str, Any]:
    """The table of a ``--config`` TOML file; InputError (one line) when it is missing or not
    TOML."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"--config {path}: no such file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise InputError(f"--config {path}: not TOML ({' '.join(str(err).split())})") from None


def read_manifest_config(path: str | Path, stage: str) -> dict[str, Any]:
    """The ``config`` record of the manifest ``path`` (``<artifact>.manifest.json``) written by
    ``stage``; InputError (one line) when it is missing, not a manifest, or another stage's."""
    return read_manifest_record(path, stage)["config"]


def with_record_defaults(cls: type, record: Mapping[str, Any]) -> dict[str, Any]:
    """A manifest's ``config`` record with the values it ran with for the fields it leaves out:
    ``cls.RECORD_DEFAULTS`` (name -> value) names the fields whose default changed after
    records were written without them (a field added later, or one recorded only when it was
    not the default). A ``--from`` rerun of an older checkpoint is then the same run, not one
    with today's defaults. Keys the record has are kept."""
    earlier: Mapping[str, Any] = getattr(cls, "RECORD_DEFAULTS", {})
    return {**earlier, **record}


def recorded_input(manifest: str | Path, role: str, option: str) -> Path | None:
    """The file the manifest ``manifest`` records as its input ``role``, as it is here: the
    recorded path (relative to the working directory, as written), else the file of that name
    next to the manifest (checkpoints travel together); None when it records no such input.
    InputError (one line, naming ``option``) when neither file is there or the file's sha256
    is not the recorded one: a rerun ``--from`` the manifest would not be the same run."""
    from stages.io.manifest import sha256_file

    manifest = Path(manifest)
    inputs = read_manifest_record(manifest, None).get("inputs")
    entry = inputs.get(role) if isinstance(inputs, dict) else None
    if not isinstance(entry, dict) or not isinstance(entry.get("path"), str):
        return None
    recorded = Path(entry["path"])
    candidates = [recorded, manifest.parent / recorded.name]
    found = next((c for c in candidates if c.is_file()), None)
    if found is None:
        raise InputError(
            f"--from {manifest}: its {role} {recorded} is not here; pass {option} FILE"
        )
    want = entry.get("sha256")
    if want is not None and sha256_file(found) != want:
        raise InputError(
            f"--from {manifest}: {found} has changed since (its sha256 is not the recorded "
            f"{want[:12]}...); pass {option} {found} to use it as it is"
        )
    return found


def read_manifest_record(path: str | Path, stage: str | None) -> dict[str, Any]:
    """The manifest ``path`` (``<artifact>.manifest.json``) written by ``stage`` (None: any);
    InputError (one line) when it is missing, not a manifest, has no config record or is
    another stage's."""
    path = Path(path)
    if not path.name.endswith(MANIFEST_SUFFIX):
        raise InputError(f"--from {path}: not a manifest (<artifact>{MANIFEST_SUFFIX})")
    try:
        record = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"--from {path}: no such file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(f"--from {path}: not a JSON manifest ({err})") from None
    if not isinstance(record, dict) or not isinstance(record.get("config"), dict):
        raise InputError(f"--from {path}: no config record")
    if stage is not None and record.get("stage") != stage:
        raise InputError(f"--from {path}: written by {record.get('stage')!r}, not by {stage!r}")
    return record


def manifest_artifact(path: str | Path) -> Path:
    """The artifact a manifest ``path`` describes (its name without the manifest suffix)."""
    path = Path(path)
    return path.with_name(path.name[: -len(MANIFEST_SUFFIX)])


def deep_merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``over``'s keys on top; tables (dicts) on both sides merge key by key."""
    merged = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
            merged[key] = deep_merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def nest(flat: Mapping[str, Any]) -> dict[str, Any]:
    """``{"episode.squeeze.mode": v}`` -> ``{"episode": {"squeeze": {"mode": v}}}``."""
    nested: dict[str, Any] = {}
    for path, value in flat.items():
        *parents, leaf = path.split(".")
        table = nested
        for part in parents:
            table = table.setdefault(part, {})
        table[leaf] = value
    return nested


def field_default(cls: type, path: str) -> Any:
    """The default of field ``path`` (dotted through nested dataclasses) of ``cls``;
    KeyError when a field on the way has none."""
    head, _, rest = path.partition(".")
    for f in dataclasses.fields(cls):
        if f.name != head:
            continue
        if f.default is not dataclasses.MISSING:
            value = f.default
        elif f.default_factory is not dataclasses.MISSING:
            value = f.default_factory()
        else:
            break
        for name in rest.split(".") if rest else ():  # the nested default as configured here
            value = getattr(value, name)  # (an evaluate's execute template gates at 0, say)
        return value
    raise KeyError(f"{cls.__name__} has no default for {path!r}")


def config_from_record(
    cls: type, record: Mapping[str, Any], base: Any = None, where: str = "config"
) -> Any:
    """The dataclass ``cls`` with ``record``'s keys (field names; nested dataclasses as tables)
    over ``base`` (an instance of ``cls``; None: the class defaults). InputError (one line,
    naming ``where`` and the key) for an unknown key, a value of the wrong type or a required
    field without a value. A key of a removed field (``cls.RETIRED_FIELDS``: name -> the one
    value it can still be read with, its old default) is dropped when it holds that value, so
    records written before the removal still load; with any other value it is an InputError."""
    if not isinstance(record, Mapping):
        raise InputError(f"{where}: expected a table, got {type(record).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    record = _without_retired(cls, record, where)
    unknown = [k for k in record if k not in fields]
    if unknown:
        raise InputError(
            f"{where}: unknown key(s) {', '.join(map(repr, unknown))} for {cls.__name__} "
            f"(known: {', '.join(fields)})"
        )
    hints = _hints(cls)
    values: dict[str, Any] = {}
    for name, f in fields.items():
        hint = hints.get(name, Any)
        current = _base_value(f, base)
        nested = _dataclass_in(hint)
        if nested is None and dataclasses.is_dataclass(current) and not isinstance(current, type):
            nested = type(current)  # a hint only type checkers resolve: the default's type
        if name in record:
            value = record[name]
            if nested is not None and isinstance(value, Mapping):
                inner = current if isinstance(current, nested) else None
                values[name] = config_from_record(nested, value, inner, f"{where}: {name}")
            else:
                values[name] = _convert(value, hint, f"{where}: {name}")
        elif current is not dataclasses.MISSING:
            values[name] = current
        elif f.init:
            raise InputError(f"{where}: {name} is required ({cls.__name__})")
    return cls(**{k: v for k, v in values.items() if fields[k].init})


def _without_retired(cls: type, record: Mapping[str, Any], where: str) -> Mapping[str, Any]:
    """``record`` without the keys of ``cls``'s removed fields that hold their old default;
    InputError for one that holds another value (that behaviour is gone)."""
    retired: Mapping[str, Any] = getattr(cls, "RETIRED_FIELDS", {})
    kept = {}
    for key, value in record.items():
        if key not in retired:
            kept[key] = value
        elif value != retired[key]:
            raise InputError(
                f"{where}: {key} = {value!r} was removed from vtgrasp (a record can hold only "
                f"its old default, {retired[key]!r}; see CHANGELOG.md)"
            )
    return kept


def _base_value(f: dataclasses.Field, base: Any) -> Any:
    if base is not None:
        return getattr(base, f.name)
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _hints(cls: type) -> dict[str, Any]:
    """The field types of ``cls``; a hint naming what only type checkers import is left out
    (its values are taken as they come)."""
    try:
        return typing.get_type_hints(cls)
    except (NameError, TypeError):
        pass
    namespace = vars(sys.modules[cls.__module__])
    hints = {}
    for f in dataclasses.fields(cls):
        try:
            hints[f.name] = (
                eval(f.type, namespace) if isinstance(f.type, str) else f.type  # noqa: S307
            )
        except Exception:  # noqa: BLE001 - an unresolvable hint: no conversion
            continue
    return hints


def _dataclass_in(hint: Any) -> type | None:
    """The dataclass ``hint`` is (or ``X | None`` holds), else None."""
    for option in _options(hint):
        if dataclasses.is_dataclass(option) and isinstance(option, type):
            return option
    return None


def _options(hint: Any) -> tuple[Any, ...]:
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return typing.get_args(hint)
    return (hint,)


def _convert(value: Any, hint: Any, where: str) -> Any:
    """``value`` (from JSON or TOML) as the field type ``hint`` wants it."""
    options = _options(hint)
    if value is None:
        if type(None) in options or hint is Any:
            return None
        raise InputError(f"{where}: may not be empty")
    errors = []
    for option in options:
        if option is type(None):
            continue
        try:
            return _convert_one(value, option, where)
        except _Mismatch as err:
            errors.append(str(err))
    raise InputError(f"{where}: expected {' or '.join(errors) or hint}, got {value!r}")


class _Mismatch(Exception):
    pass


def _convert_one(value: Any, hint: Any, where: str) -> Any:
    origin = typing.get_origin(hint)
    if hint is Any:
        return value
    if hint is bool:
        if isinstance(value, bool):
            return value
        raise _Mismatch("true or false")
    if hint is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise _Mismatch("an integer")
    if hint is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        raise _Mismatch("a number")
    if hint is str:
        if isinstance(value, str):
            return value
        raise _Mismatch("a string")
    if hint is Path:
        if isinstance(value, str | Path):
            return Path(value)
        raise _Mismatch("a path")
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise _Mismatch("a list")
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            kinds = [args[0]] * len(value)
        elif args:
            if len(args) != len(value):
                raise _Mismatch(f"a list of {len(args)}")
            kinds = list(args)
        else:
            kinds = [Any] * len(value)
        return tuple(_convert(v, k, where) for v, k in zip(value, kinds, strict=True))
    if origin is list:
        if not isinstance(value, list | tuple):
            raise _Mismatch("a list")
        (kind,) = typing.get_args(hint) or (Any,)
        return [_convert(v, kind, where) for v in value]
    if origin is dict or hint is dict:
        if isinstance(value, Mapping):
            return dict(value)
        raise _Mismatch("a table")
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        if isinstance(value, hint):
            return value
        raise _Mismatch("a table")
    return value  # a type not checked here (the stage validates it)


def seed_fields(config: Any, prefix: str = "") -> list[tuple[str, Any]]:
    """``(dotted field path, value)`` of every seed of the dataclass ``config`` (fields named
    ``seed`` or ``*_seed``, nested configs included)."""
    found = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        path = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            found += seed_fields(value, f"{path}.")
        elif f.name == "seed" or f.name.endswith("_seed"):
            found.append((path, value))
    return found


def check_seeds(config: Any, names: Mapping[str, str] | None = None) -> None:
    """InputError (one line) for a seed of ``config`` that is not an integer in [0,
    :data:`SEED_MAX`]; ``names``: field path -> how to call it (``--seed``)."""
    for path, value in seed_fields(config):
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= SEED_MAX:
            name = (names or {}).get(path, path)
            raise InputError(f"{name} must be an integer from 0 to 2**63 - 1, got {value}")


def physics_config_class() -> type:
    """The schema of a ``--physics`` file (:class:`stages.sim.config.SimConfig`), for tools
    that document every config key (imported when asked: the config layer stays light)."""
    from stages.sim.config import SimConfig

    return SimConfig
