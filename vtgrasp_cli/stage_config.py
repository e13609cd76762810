"""A command's options as its stage's config: the one mapping from options to dataclass fields.

Each stage command declares a :class:`StageOptions`: its stage's config dataclass, which of its
options set which field (dotted through nested dataclasses, e.g. ``episode.squeeze.mode``) and
how an option's text becomes the field's value. :func:`build_config` then layers, lowest
first: the dataclass defaults, the ``config`` record of ``--from RUN/<artifact>.manifest.json``
(with the artifact's location: rerunning writes next to the manifest), the ``--config FILE``
TOML table (keys: field names), and the options given on the command line. Options left at
their default set nothing, so an option's default must be the field's (``tests/cli/
test_config_options.py`` walks every command's options and checks it). Imports nothing heavy.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import typer

from stages.config import (
    check_seeds,
    config_from_record,
    deep_merge,
    manifest_artifact,
    nest,
    read_manifest_config,
    read_toml_config,
    recorded_input,
    with_record_defaults,
)
from stages.errors import InputError
from vtgrasp_cli.options import plain

CONFIG_HELP = (
    "TOML file of config fields (keys: docs/config-reference.md); repeatable, later files win; "
    "options given win over all."
)
FROM_HELP = (
    "Rerun from an artifact's manifest (RUN/<artifact>.manifest.json): its recorded config, "
    "writing next to it; options given win."
)
FILE_OPTIONS = ("config_file", "from_manifest")
"""Parameter names of ``--config`` and ``--from`` (every stage command has both)."""


def config_option() -> Any:
    """The ``--config FILE`` option (repeatable: the files are layered in order)."""
    return typer.Option(None, "--config", help=CONFIG_HELP, dir_okay=False, metavar="FILE")


def from_option() -> Any:
    """The ``--from MANIFEST`` option."""
    return typer.Option(None, "--from", help=FROM_HELP, dir_okay=False)


def run_folder(manifest: Path) -> dict[str, Any]:
    """``--from``'s location of a run-folder stage: the manifest's folder is the run."""
    return {"run": manifest.parent}


def artifact_out(manifest: Path) -> dict[str, Any]:
    """``--from``'s location of a stage whose ``out`` is the artifact itself."""
    return {"out": manifest_artifact(manifest)}


def artifact_folder_out(manifest: Path) -> dict[str, Any]:
    """``--from``'s location of a stage whose ``out`` is the artifact's folder."""
    return {"out": manifest.parent}


@dataclass(frozen=True)
class StageOptions:
    """How one command's options map onto its stage's config."""

    stage: str
    """The stage name its manifests record (``--from`` refuses another stage's)."""
    config_class: type
    fields: Mapping[str, str]
    """Parameter name -> field path (dotted through nested dataclasses)."""
    convert: Mapping[str, Callable[[Any], Any]] = field(default_factory=dict)
    """Parameter name -> its text as the field's value (the option default None: not given)."""
    location: Callable[[Path], dict[str, Any]] = run_folder
    """``--from`` manifest -> the fields that say where the rerun writes."""
    not_fields: tuple[str, ...] = ()
    """Parameters that set no field (presets applied after, output switches)."""
    recorded_inputs: Mapping[str, str] = field(default_factory=dict)
    """Parameter name -> the manifest input role (``inputs`` of the manifest) that ``--from``
    takes it from when neither the command line nor a ``--config`` file sets it: the file must
    be the recorded one (its sha256), found at its recorded path or next to the manifest."""


def given(ctx: typer.Context, name: str) -> bool:
    """Whether parameter ``name`` was given (on the command line or by its environment)."""
    source = ctx.get_parameter_source(name)
    return source is not None and source.name in ("COMMANDLINE", "ENVIRONMENT", "PROMPT")


def command_line_fields(ctx: typer.Context, spec: StageOptions) -> dict[str, Any]:
    """``{field path: value}`` of the options given on the command line."""
    flat: dict[str, Any] = {}
    for param, path in spec.fields.items():
        if not given(ctx, param):
            continue
        value = plain(ctx.params[param])
        convert = spec.convert.get(param)
        flat[path] = convert(value) if convert is not None and value is not None else value
    return flat


def build_config(ctx: typer.Context, spec: StageOptions) -> Any:
    """The stage's config: defaults < ``--from`` manifest < ``--config`` file < options given.
    InputError (one line, exit 2) for a bad file, an unknown key or a missing required
    field."""
    record: dict[str, Any] = {}
    source = "options"
    manifest = ctx.params.get("from_manifest")
    files = [read_toml_config(f) for f in ctx.params.get("config_file") or ()]
    cli = command_line_fields(ctx, spec)
    if manifest is not None:
        manifest = Path(manifest)
        recorded = with_record_defaults(
            spec.config_class, read_manifest_config(manifest, spec.stage)
        )
        record = deep_merge(recorded, nest(spec.location(manifest)))
        record = deep_merge(record, nest(_manifest_inputs(ctx, spec, manifest, files, cli)))
        source = f"--from {manifest}"
    for config_file, table in zip(ctx.params.get("config_file") or (), files, strict=True):
        record = deep_merge(record, table)
        source = f"--config {config_file}"
    record = deep_merge(record, nest(cli))
    _check_required(ctx, spec, record)
    config = config_from_record(spec.config_class, record, where=source)
    options = {p.name: p.opts[0] for p in ctx.command.params if p.opts}
    check_seeds(config, {path: options.get(param, path) for param, path in spec.fields.items()})
    return config


def _manifest_inputs(
    ctx: typer.Context,
    spec: StageOptions,
    manifest: Path,
    files: list[dict[str, Any]],
    cli: Mapping[str, Any],
) -> dict[str, Any]:
    """``{field path: file}`` of the inputs ``--from`` takes from the manifest: those of
    :attr:`StageOptions.recorded_inputs` that no ``--config`` file or option sets."""
    options = {p.name: p.opts[0] for p in ctx.command.params if p.opts}
    found: dict[str, Any] = {}
    for param, role in spec.recorded_inputs.items():
        path = spec.fields[param]
        if path in cli or any(_has_path(table, path) for table in files):
            continue
        recorded = recorded_input(manifest, role, options.get(param, param))
        if recorded is not None:
            found[path] = recorded
    return found


def _has_path(table: Mapping[str, Any], path: str) -> bool:
    """Whether a nested ``table`` sets the dotted field ``path``."""
    head, _, rest = path.partition(".")
    if head not in table:
        return False
    return not rest or (isinstance(table[head], Mapping) and _has_path(table[head], rest))


def _check_required(ctx: typer.Context, spec: StageOptions, record: Mapping[str, Any]) -> None:
    """InputError naming the option of a required field that nothing set."""
    options = {p.name: p.opts[0] for p in ctx.command.params if p.opts}
    for f in dataclasses.fields(spec.config_class):
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if required and f.init and f.name not in record:
            params = [p for p, path in spec.fields.items() if path == f.name]
            option = options.get(params[0], f.name) if params else f.name
            raise InputError(f"missing option {option} (or --config FILE / --from MANIFEST)")


def command_line(ctx: typer.Context, words: tuple[str, ...]) -> str:
    """The command line that gives this command's config: ``words`` (e.g. ``("vtgrasp",
    "evaluate")``) and every option given, in the command's order (for a report)."""
    import shlex

    out = list(words)
    for param in ctx.command.params:
        if not param.opts or not given(ctx, param.name):
            continue
        value = ctx.params[param.name]
        if getattr(param, "is_flag", False) and getattr(param, "is_bool_flag", True):
            flags = param.opts if value else getattr(param, "secondary_opts", [])
            out += flags[:1]
            continue
        if getattr(param, "multiple", False):  # repeated: --object a --object b
            for item in value:
                out += [param.opts[0], str(plain(item))]
        elif isinstance(value, list | tuple):  # a comma list: --methods ours,b1
            out += [param.opts[0], ",".join(str(plain(item)) for item in value)]
        else:
            out += [param.opts[0], str(plain(value))]
    return shlex.join(out)
