"""``docs/config-reference.md``: every key a ``--config FILE`` or a ``--physics FILE`` may set.

Everything is read at run time: the stage commands from the typer app (each command whose
callback uses a :class:`~vtgrasp_cli.stage_config.StageOptions`), the keys, types and defaults
from the config dataclasses (nested dataclasses flattened to dotted keys, defaults through
:func:`stages.config.field_default`), each key's option from the command's ``fields`` mapping
and each key's description from the attribute docstring under the field in the source (read
with :mod:`ast`). The physics keys are :class:`stages.sim.config.SimConfig`'s, one table per
group.

``python -m vtgrasp_cli.config_reference [FILE]`` writes FILE atomically (``make docs``), or
prints to stdout without one; ``tests/cli/test_config_reference.py`` fails when the committed
file differs from a fresh rendering. The command line never imports this module.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import importlib
import inspect
import json
import math
import pkgutil
import re
import sys
import textwrap
import typing
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
"""The checkout: absolute default paths inside it are written relative to it."""
PRESETS = REPO / "data" / "configs"
"""Shipped ``--config`` files (listed in the header when the folder exists)."""
REQUIRED = "**required**"
UNSET = "*unset*"
PHYSICS_TITLE = "Physics (`--physics FILE`)"


@dataclass(frozen=True)
class Row:
    """One key of a reference table (cells as Markdown)."""

    key: str
    type: str
    default: str
    extra: str
    """The option that sets it (stage tables) or its bounds (physics tables)."""
    description: str


@dataclass(frozen=True)
class StageCommand:
    """A stage command: its words after ``vtgrasp``, its click command and its options' map."""

    name: str
    command: Any
    spec: Any


# ------------------------------------------------------------------------------ descriptions


@functools.cache
def attribute_docs(cls: type) -> dict[str, str]:
    """``{field name: its description}`` of the dataclass ``cls`` and its dataclass bases (a
    subclass's wins): the attribute docstring under the field, else its entry in an
    ``Attributes:`` section of the class docstring; fields with neither are absent."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        docs.update(_attributes_section(klass))
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):  # no source (a class made at run time): no docstrings
            continue
        body = tree.body[0].body  # type: ignore[attr-defined]
        for statement, following in zip(body, body[1:], strict=False):
            if not (
                isinstance(statement, ast.AnnAssign) and isinstance(statement.target, ast.Name)
            ):
                continue
            if (
                isinstance(following, ast.Expr)
                and isinstance(following.value, ast.Constant)
                and isinstance(following.value.value, str)
            ):
                docs[statement.target.id] = following.value.value
    return docs


def _attributes_section(cls: type) -> dict[str, str]:
    """``{name: text}`` of the ``Attributes:`` section of ``cls``'s own docstring (Google
    style: ``name: text`` one indent in, continuation lines deeper); {} without one."""
    doc = inspect.cleandoc(cls.__dict__.get("__doc__") or "")
    entries: dict[str, str] = {}
    lines = iter(doc.splitlines())
    for line in lines:
        if line.strip() == "Attributes:":
            break
    name, indent = None, None
    for line in lines:
        if not line.strip() or not line[:1].isspace():
            break  # the section ends at a blank or unindented line
        depth = len(line) - len(line.lstrip())
        entry = re.match(r"(\w+)(?: \([^)]*\))?: (.*)", line.strip())
        if entry and (indent is None or depth == indent):
            indent, name = depth, entry.group(1)
            entries[name] = entry.group(2)
        elif name is not None:
            entries[name] += " " + line.strip()
    return entries


def class_summary(cls: type) -> str:
    """The first paragraph of ``cls``'s own docstring ("" without one)."""
    doc = cls.__dict__.get("__doc__") or ""
    if doc.startswith(f"{cls.__name__}("):  # the signature dataclasses invent
        return ""
    return inspect.cleandoc(doc).split("\n\n")[0]


def field_description(cls: type, name: str, value: Any) -> str:
    """The description of field ``name`` of ``cls``: its attribute docstring; for a table (a
    nested dataclass ``value``) without one, the first paragraph of its class's docstring."""
    doc = attribute_docs(cls).get(name, "")
    if not doc and dataclasses.is_dataclass(value):
        doc = class_summary(type(value))
    return doc


def markdown(doc: str) -> str:
    """A docstring as one Markdown table cell: one line, reST roles and double backticks as
    code spans, pipes escaped."""
    text = " ".join(inspect.cleandoc(doc).split())
    text = re.sub(r":\w+:`(~?)([^`]+)`", _role, text)
    return text.replace("``", "`").replace("|", "\\|")


def _role(match: re.Match[str]) -> str:
    """A reST role as a code span of its target (``~``: its last name only)."""
    target = match.group(2)
    return f"`{target.rsplit('.', 1)[-1] if match.group(1) else target}`"


# ------------------------------------------------------------------------------ values


def toml_value(value: Any) -> str:
    """``value`` as TOML writes it (None has no TOML form: the caller marks it); TypeError for
    a value TOML cannot hold."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, Path):
        if value.is_absolute() and value.is_relative_to(REPO):
            value = value.relative_to(REPO)
        return json.dumps(value.as_posix(), ensure_ascii=False)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        value = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        items = [f"{_toml_key(k)} = {toml_value(v)}" for k, v in value.items() if v is not None]
        return "{ " + ", ".join(items) + " }" if items else "{}"
    raise TypeError(f"no TOML form for {value!r} ({type(value).__name__})")


def _toml_key(key: Any) -> str:
    """A bare TOML key when it can be one, else a quoted one."""
    key = str(key)
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def default_cell(value: Any) -> str:
    """A default as a table cell: TOML in a code span; :data:`UNSET` for None."""
    if value is None:
        return UNSET
    return "`" + toml_value(value).replace("|", "\\|") + "`"


def type_cell(annotation: Any) -> str:
    """A field's annotation as written in its source, in a code span."""
    if isinstance(annotation, str):
        text = annotation
    elif isinstance(annotation, type):
        text = annotation.__name__
    else:
        text = str(annotation).replace("typing.", "")
    return "`" + text.replace("|", "\\|") + "`"


# ------------------------------------------------------------------------------ stage commands


def stage_commands() -> list[StageCommand]:
    """Every stage command of the app, in the app's order; RuntimeError for a
    :class:`StageOptions` of a ``*_cmd`` module that no command uses (it would be left out)."""
    import typer

    from vtgrasp_cli.app import app
    from vtgrasp_cli.stage_config import StageOptions

    found: list[StageCommand] = []

    def walk(command: Any, words: tuple[str, ...]) -> None:
        if hasattr(command, "commands"):
            for word, sub in command.commands.items():
                walk(sub, (*words, word))
            return
        callback = inspect.unwrap(command.callback)
        for name in callback.__code__.co_names:
            spec = callback.__globals__.get(name)
            if isinstance(spec, StageOptions):
                found.append(StageCommand(" ".join(words), command, spec))
                return

    walk(typer.main.get_command(app), ())
    used = {id(c.spec) for c in found}
    for module in _command_modules():
        for name, value in vars(module).items():
            if isinstance(value, StageOptions) and id(value) not in used:
                raise RuntimeError(f"{module.__name__}.{name}: no command of the app uses it")
    return found


def _command_modules() -> list[Any]:
    """The ``vtgrasp_cli.*_cmd`` modules, imported, by name."""
    import vtgrasp_cli

    names = sorted(m.name for m in pkgutil.iter_modules(vtgrasp_cli.__path__))
    return [importlib.import_module(f"vtgrasp_cli.{n}") for n in names if n.endswith("_cmd")]


def option_text(param: Any) -> str:
    """A click option as its help shows it: ``--polish/--no-polish``; an option of choices
    (a ``str`` Enum, or click's ``Choice``) adds ``[a|b|c]``."""
    text = "/".join([*param.opts[:1], *getattr(param, "secondary_opts", [])[:1]])
    kind = getattr(getattr(param, "type_descriptor", None), "annotation", None)
    if isinstance(kind, type) and issubclass(kind, Enum):
        choices = [member.value for member in kind]
    else:
        choices = getattr(getattr(param, "type", None), "choices", None)
    if choices:
        text += " [" + "|".join(str(c) for c in choices) + "]"
    return text


def config_rows(stage: StageCommand) -> list[Row]:
    """One row per field of ``stage``'s config, nested dataclasses as a row for the table and
    rows for its keys (dotted), in declaration order."""
    from stages.config import field_default

    params = {p.name: p for p in stage.command.params}
    options: dict[str, list[str]] = {}
    for param, path in stage.spec.fields.items():
        if param in params:
            options.setdefault(path, []).append(option_text(params[param]))
    top = stage.spec.config_class
    rows: list[Row] = []

    def walk(cls: type, prefix: str) -> None:
        for f in dataclasses.fields(cls):
            if not f.init:
                continue
            path = f"{prefix}{f.name}"
            try:
                value, default = field_default(top, path), None
            except KeyError:
                value, default = None, REQUIRED
            table = dataclasses.is_dataclass(value) and not isinstance(value, type)
            if table:
                default = "(table)"
            option = ", ".join(f"`{o}`".replace("|", "\\|") for o in options.get(path, []))
            rows.append(
                Row(
                    key=f"`{path}`",
                    type=f"`{type(value).__name__}` table" if table else type_cell(f.type),
                    default=default or default_cell(value),
                    extra=option or "—",
                    description=markdown(field_description(cls, f.name, value)),
                )
            )
            if table:
                walk(type(value), f"{path}.")

    walk(top, "")
    return rows


def stage_section(stage: StageCommand) -> list[str]:
    """The Markdown lines of one stage command's section."""
    cls = stage.spec.config_class
    summary = (stage.command.help or "").strip().split("\n\n")[0]
    lines = [f"## `vtgrasp {stage.name}`", ""]
    if summary:
        lines += [" ".join(summary.split()), ""]
    lines += [
        f"Config: `{cls.__name__}` (`{cls.__module__}`); its manifests record the stage "
        f"`{stage.spec.stage}` (what `--from` accepts).",
        "",
    ]
    lines += table(("TOML key", "type", "default", "option", "description"), config_rows(stage))
    presets = sorted((PRESETS / stage.name.replace(" ", "-")).glob("*.toml"))
    if presets:
        names = ", ".join(f"`{p.relative_to(REPO).as_posix()}`" for p in presets)
        lines += ["", f"Presets: {names}."]
    params = {p.name: p for p in stage.command.params}
    loose = [params[n] for n in stage.spec.not_fields if n in params]
    if loose:
        lines += ["", "Options that set no key of the file:", ""]
        for param in loose:
            text = markdown(param.help or "")
            lines.append(f"- `{option_text(param)}`" + (f": {text}" if text else ""))
    return [*lines, ""]


def table(header: tuple[str, ...], rows: list[Row]) -> list[str]:
    """A Markdown table of ``rows`` under ``header`` (five columns)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        lines.append(f"| {r.key} | {r.type} | {r.default} | {r.extra} | {r.description} |")
    return lines


# ------------------------------------------------------------------------------ physics


@dataclass(frozen=True)
class Group:
    """One table of the physics file: its TOML table name ("" for the top level)."""

    name: str
    description: str
    rows: list[Row]


def bounds_cell(metadata: Mapping[str, Any]) -> str:
    """A physics field's bounds (``> 0``, ``>= 0, <= 1``), or "—"."""
    signs = {"gt": ">", "ge": ">=", "le": "<="}
    parts = [f"{signs[k]} {metadata[k]:g}" for k in signs if metadata.get(k) is not None]
    return ", ".join(parts) or "—"


def physics_groups() -> list[Group]:
    """The groups of :class:`SimConfig` in declaration order: the top-level keys first, then
    each nested table (``object_contact.overrides.<name>``: one entry's keys)."""
    from stages.config import physics_config_class

    SimConfig = physics_config_class()  # noqa: N806

    groups: list[Group] = []

    def walk(cls: type, base: Any, name: str, description: str) -> None:
        hints = typing.get_type_hints(cls)
        rows, later = [], []
        for f in dataclasses.fields(cls):
            value, hint = getattr(base, f.name), hints[f.name]
            path = f"{name}.{f.name}" if name else f.name
            doc = field_description(cls, f.name, value)
            if dataclasses.is_dataclass(value):
                later.append((type(value), value, path, doc))
            elif typing.get_origin(hint) is dict:
                item = typing.get_args(hint)[1]
                built_in = ", ".join(f"`{k} = {toml_value(v)}`" for k, v in value.items())
                doc = f"{doc} One table per object name." if doc else "One table per object."
                if built_in:
                    doc += f" Built in: {built_in}."
                later.append((item, item(), f"{path}.<name>", doc))
            else:
                rows.append(
                    Row(
                        key=f"`{f.name}`",
                        type=type_cell(f.type),
                        default=default_cell(value),
                        extra=bounds_cell(f.metadata),
                        description=markdown(doc),
                    )
                )
        if rows:
            groups.append(Group(name, description, rows))
        for item in later:
            walk(*item)

    walk(SimConfig, SimConfig(), "", "Keys outside any table.")
    return groups


def physics_section(stages: list[StageCommand]) -> list[str]:
    """The Markdown lines of the physics keys: one table per group."""
    readers = [
        f"`vtgrasp {s.name}`"
        for s in stages
        if any("--physics" in p.opts for p in s.command.params if p.opts)
    ]
    lines = [
        f"## {PHYSICS_TITLE}",
        "",
        "The simulated world's numbers, read from a TOML (`.toml`) or YAML (`.yaml`, `.yml`) "
        f"file given with `--physics FILE` (to {', '.join(readers) or 'no command'}). The file "
        "mirrors `SimConfig` (`stages.sim.config`) as nested tables and may give any subset "
        "of keys; the others keep their defaults. `data/physics/default.toml` lists every key "
        "at its default. An unknown key, a value of the wrong type or out of its bounds is an "
        "error of one line.",
        "",
    ]
    for group in physics_groups():
        lines += [f"### `[{group.name}]`" if group.name else "### Top level", ""]
        if group.description:
            lines += [markdown(group.description), ""]
        lines += table(("key", "type", "default", "bounds", "description"), group.rows)
        lines.append("")
    return lines


# ------------------------------------------------------------------------------ the document


def header(stages: list[StageCommand]) -> list[str]:
    """The document's opening lines: what it is and how the files are given."""
    from vtgrasp_cli.stage_config import config_option, from_option

    config, source = config_option().param_decls[0], from_option().param_decls[0]
    repeatable = any(
        p.multiple for s in stages for p in s.command.params if config in (p.opts or ())
    )
    again = " (repeatable: a later file wins over an earlier one)" if repeatable else ""
    lines = [
        "# Config reference",
        "",
        "<!-- Generated from the config dataclasses by `make docs` "
        "(python -m vtgrasp_cli.config_reference); do not edit by hand. "
        "tests/cli/test_config_reference.py fails when it is out of date. -->",
        "",
        "Every stage command reads its whole config from one dataclass, whose fields are "
        "the keys below. A key's value comes from, lowest first (each overriding the ones "
        "before):",
        "",
        "1. the dataclass defaults (the *default* column);",
        f"2. `{source} RUN/<artifact>.manifest.json`: the config recorded in an artifact's "
        "manifest, rerun so that it writes next to that manifest (a manifest of another "
        "stage is refused);",
        f"3. `{config} FILE`{again}: a TOML file whose keys are the field names below; a nested "
        'config is a table (`[episode.squeeze]` then `mode = "joints"`, or the dotted key '
        '`episode.squeeze.mode = "joints"`); an unknown key or a value of the wrong type '
        "is an error of one line (exit code 2);",
        "4. the options given on the command line (an option left at its default sets "
        "nothing, so it does not undo the file).",
        "",
        f"Defaults are written as TOML would write them; {UNSET} marks a field that is None "
        f"(TOML has no null: leave the key out), {REQUIRED} one without a default (an option, "
        "the file or the manifest must give it). The *option* column names the command-line "
        "option that sets the key; a key without one is set through the file only.",
        "",
    ]
    if any(PRESETS.rglob("*.toml")):
        where = PRESETS.relative_to(REPO).as_posix()
        lines += [
            f"Shipped `{config}` files (presets) are in `{where}/<command>/`, listed under their "
            "command.",
            "",
        ]
    lines += ["Commands:", ""]
    lines += [f"- [`vtgrasp {s.name}`](#{_anchor('vtgrasp ' + s.name)})" for s in stages]
    lines += [f"- [{PHYSICS_TITLE}](#{_anchor(PHYSICS_TITLE)})", ""]
    return lines


def _anchor(title: str) -> str:
    """GitHub's anchor of a heading ``title`` (code spans dropped to their text)."""
    text = title.lower().replace("`", "")
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def render() -> str:
    """The whole reference as Markdown (deterministic: no paths of this machine, no times)."""
    stages = stage_commands()
    lines = header(stages)
    for stage in stages:
        lines += stage_section(stage)
    lines += physics_section(stages)
    return "\n".join(lines).rstrip("\n") + "\n"


def missing_descriptions() -> list[str]:
    """``"Class.field"`` of every stage config field and physics key without a description
    (each class once, in the reference's order)."""
    from stages.config import field_default, physics_config_class

    SimConfig = physics_config_class()  # noqa: N806

    missing: list[str] = []

    def walk(cls: type, value_of: Any) -> None:
        for f in dataclasses.fields(cls):
            if not f.init:
                continue
            value = value_of(f.name)
            entry = f"{cls.__module__}.{cls.__qualname__}.{f.name}"
            if not field_description(cls, f.name, value) and entry not in missing:
                missing.append(entry)
            if dataclasses.is_dataclass(value) and not isinstance(value, type):
                walk(type(value), lambda name, v=value: getattr(v, name))
            elif isinstance(value, Mapping):
                for item in value.values():
                    if dataclasses.is_dataclass(item):
                        walk(type(item), lambda name, v=type(item)(): getattr(v, name))

    for stage in stage_commands():
        top = stage.spec.config_class

        def top_value(name: str, top: type = top) -> Any:
            try:
                return field_default(top, name)
            except KeyError:
                return None

        walk(top, top_value)
    walk(SimConfig, lambda name: getattr(SimConfig(), name))
    return missing


def main(argv: list[str] | None = None) -> int:
    """Write the reference to ``argv[0]`` atomically, or print it; returns the exit code."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) > 1 or any(a.startswith("-") for a in args):
        print("usage: python -m vtgrasp_cli.config_reference [FILE]", file=sys.stderr)
        return 2
    text = render()
    if not args:
        sys.stdout.write(text)
        return 0
    target = Path(args[0])
    temporary = target.with_name(f".{target.name}.tmp")
    temporary.write_text(text)
    temporary.replace(target)  # atomic: a reader sees the old file or the new one
    print(f"wrote {args[0]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
