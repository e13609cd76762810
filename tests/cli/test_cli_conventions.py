"""The command line follows its conventions, checked on the click tree of every command.

- A value from a registry is a choice (an Enum, shown as ``[a|b|c]`` and validated by click) or
  a comma list parsed against the registry: no free-string option takes registry names.
- One concept has one name: two options whose choices are the same registry share their name,
  and one name means one thing (the same choices, the same type) on every command.
- Every boolean is ``--x/--no-x``.
- ``--workers N``: N worker processes, ``0`` in this process, on every command that has it.
- The pipeline's four planning and execution commands keep at most 12 options.
- Every command's summary is one full sentence that ``vtgrasp --help`` shows uncut.
"""

from __future__ import annotations

import enum
import typing
from collections.abc import Iterator

import pytest
import typer

from stages.collect import EXECUTORS
from stages.evaluate import EXPERIMENTS, METHODS
from stages.execute import CONTROLLERS, SQUEEZE_MODES
from stages.plan_contact import ALPHAS, SDF_SOURCES
from stages.plan_preshape import METHODS as PRESHAPE_METHODS
from stages.train_sdf import LOSSES
from vtgrasp_cli.app import app

REGISTRIES = {
    "evaluation methods": tuple(METHODS),
    "preshape methods": PRESHAPE_METHODS,
    "experiments": EXPERIMENTS,
    "controllers": tuple(CONTROLLERS),
    "squeezes": SQUEEZE_MODES,
    "SDF^ sources": SDF_SOURCES,
    "alphas": ALPHAS,
    "executors": EXECUTORS,
    "losses": LOSSES,
}
"""Every registry of names a command line takes."""

FREE_TEXT = {
    "--objects": "an object set's name or a folder of meshes",
    "--object": "an object's name in its set (or folder)",
    "--back-offs": "a comma list of metres",
    "--address": "a Ray cluster address",
    "--eval-objects": "a folder of meshes",
    "--eval-yaws": "a list of degrees",
    "--yaws": "a list of degrees",
    "--joints": "a list of joint angles",
    "--arm": "a list of joint angles",
}
"""The options that take free text, and what they take (none of them a registry's names)."""

PLANNING_COMMANDS = ("plan-preshape", "plan-contact", "execute", "evaluate")
MAX_OPTIONS = 12
SUMMARY_WIDTH = 57
"""Characters ``vtgrasp --help`` gives a summary in an 80-column terminal (click: the width
less 6 and the longest command name, ``train-classifiers``)."""


def _commands() -> Iterator[tuple[str, object]]:
    def walk(command, path):
        if hasattr(command, "commands"):
            for name, sub in command.commands.items():
                yield from walk(sub, [*path, name])
        else:
            yield " ".join(path), command

    yield from walk(typer.main.get_command(app), [])


COMMANDS = dict(_commands())


def _options(command) -> list:
    return [p for p in command.params if p.opts and p.opts[0].startswith("--") and p.name != "help"]


def _choices(param) -> tuple[str, ...] | None:
    """The names an option accepts: its Enum's values, the registry of its comma-list
    parser, or None for an option without choices."""
    annotation = param.type_descriptor.annotation
    if isinstance(annotation, type) and issubclass(annotation, enum.Enum):
        return tuple(member.value for member in annotation)
    parser = getattr(param.type_descriptor.parameter_info, "parser", None)
    if parser is not None and parser.__closure__:
        for cell in parser.__closure__:
            if isinstance(cell.cell_contents, tuple):
                return cell.cell_contents
    return None


def _registry_of(choices: tuple[str, ...]) -> str:
    found = [name for name, names in REGISTRIES.items() if tuple(names) == tuple(choices)]
    assert found, f"choices {choices} are no registry's names"
    return found[0]


def _all_options():
    for name, command in COMMANDS.items():
        for param in _options(command):
            yield name, param


@pytest.mark.parametrize("name", list(COMMANDS))
def test_registry_values_are_choices_and_free_text_is_named(name):
    for param in _options(COMMANDS[name]):
        annotation = param.type_descriptor.annotation
        choices = _choices(param)
        if choices is not None:
            _registry_of(choices)  # exactly a registry's names, in its order
            continue
        if annotation is str:
            assert param.opts[0] in FREE_TEXT, (
                f"{name} {param.opts[0]}: a free-string option; give it the registry's choices "
                "(vtgrasp_cli.options.choices / comma_choices) or name what it takes in FREE_TEXT"
            )
        for registry, names in REGISTRIES.items():
            default = param.default
            assert not (isinstance(default, str) and default in names and annotation is str), (
                f"{name} {param.opts[0]} defaults to {default!r} of the {registry} as free text"
            )


def test_one_concept_one_name():
    names_of_registry: dict[str, set[str]] = {}
    meaning_of_name: dict[str, set[str]] = {}
    for _command, param in _all_options():
        choices = _choices(param)
        option = param.opts[0]
        if choices is not None:
            names_of_registry.setdefault(_registry_of(choices), set()).add(option)
            meaning = f"choices of the {_registry_of(choices)}"
        else:
            annotation = param.type_descriptor.annotation
            if typing.get_origin(annotation) is list:  # a repeatable option: one per use
                (annotation,) = typing.get_args(annotation)
            meaning = f"a {getattr(annotation, '__name__', '?')}"
        meaning_of_name.setdefault(option, set()).add(meaning)
    two_names = {r: n for r, n in names_of_registry.items() if len(n) > 1}
    assert not two_names, f"one registry under several option names: {two_names}"
    two_meanings = {n: m for n, m in meaning_of_name.items() if len(m) > 1}
    assert not two_meanings, f"one option name with several meanings: {two_meanings}"


def test_every_boolean_is_a_pair():
    single = [
        f"{command} {param.opts[0]}"
        for command, param in _all_options()
        if param.is_flag and not param.secondary_opts
    ]
    root = typer.main.get_command(app)
    single += [f"vtgrasp {p.opts[0]}" for p in _options(root) if p.is_flag and not p.secondary_opts]
    assert not single, f"booleans without their --no- form: {single}"


def test_workers_zero_is_in_this_process_everywhere():
    having = [c for c, p in _all_options() if p.opts[0] == "--workers"]
    assert set(having) >= {"collect", "evaluate"}
    for command, param in _all_options():
        if param.opts[0] == "--workers":
            assert param.min == 0, f"{command} --workers must accept 0"
            assert "0: in this process" in param.help, f"{command} --workers help"


@pytest.mark.parametrize("name", PLANNING_COMMANDS)
def test_the_planning_commands_keep_at_most_twelve_options(name):
    options = [p.opts[0] for p in _options(COMMANDS[name])]
    assert len(options) <= MAX_OPTIONS, f"{name}: {len(options)} options {options}"


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_summary_is_one_full_sentence_shown_uncut(name):
    words = name.split()
    group = typer.main.get_command(app)
    for word in words[:-1]:
        group = group.commands[word]
    command = group.commands[words[-1]]
    summary = command.get_short_help_str(limit=SUMMARY_WIDTH)
    assert not summary.endswith("..."), f"{name}: summary cut: {summary!r}"
    assert summary.endswith(".") and summary[0].isupper(), f"{name}: {summary!r}"
    assert summary.count(". ") == 0, f"{name}: more than one sentence: {summary!r}"
    description = (command.help or "").strip().split("\n\n")[0]
    assert description.endswith("."), f"{name}: its help's first paragraph: {description!r}"


def test_a_choice_outside_its_registry_is_refused_by_click(capsys):
    from vtgrasp_cli.app import main

    assert main(["execute", "--run", "/nowhere", "--squeeze", "force"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: Invalid value for '--squeeze'") and "'normal'" in err
    assert main(["evaluate", "--out", "/nowhere", "--methods", "ours,b9"]) == 2
    assert "'b9': not one of ours" in capsys.readouterr().err
