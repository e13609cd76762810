"""Helpers shared by the command modules: option defaults read from the stage configs, and
parsing of list-valued options. Imports nothing heavy (``vtgrasp --help`` stays fast)."""

from __future__ import annotations

from collections.abc import Iterable
from enum import Enum
from typing import Any

import typer

from stages.config import field_default
from stages.errors import InputError


def default(config_class: type, name: str) -> Any:
    """The default of field ``name`` (dotted through nested dataclasses, e.g.
    ``episode.squeeze.mode``) of the dataclass ``config_class``: the one place it is set."""
    return field_default(config_class, name)


def parse_numbers(text: str, option: str, count: int | None = None) -> tuple[float, ...]:
    """``"0.1,0.2 0.3"`` (commas and/or spaces) -> floats; InputError naming ``option``."""
    parts = [t for t in text.replace(",", " ").split() if t]
    try:
        values = tuple(float(t) for t in parts)
    except ValueError:
        raise InputError(f"{option}: could not read {text!r} as a list of numbers") from None
    if count is not None and len(values) != count:
        raise InputError(f"{option} needs {count} numbers, got {len(values)}")
    return values


def choices(name: str, values: Iterable[str]) -> type[Enum]:
    """A ``str`` Enum named ``name`` of ``values`` (a registry's names): as an option's type,
    click shows it as ``[a|b|c]``, refuses any other value and completes it. A member equals
    its value (``Squeeze("normal") == "normal"``)."""
    return Enum(name, {value: value for value in values}, type=str)  # type: ignore[return-value]


def plain(value: Any) -> Any:
    """An option's value as its config field holds it: an Enum member's value, else itself."""
    return value.value if isinstance(value, Enum) else value


def comma_choices(values: Iterable[str]):
    """A ``parser`` for an option that takes a comma list of names from ``values`` (e.g.
    ``--methods ours,b3``): case and spaces ignored, each name once in the order given; a name
    outside ``values`` is a usage error (one line, exit 2) naming the choices. Gives a tuple."""
    values = tuple(values)

    def parse(text: str | tuple[str, ...]) -> tuple[str, ...]:
        if isinstance(text, tuple):
            return text
        names = tuple(dict.fromkeys(m.strip().lower() for m in str(text).split(",") if m.strip()))
        unknown = [m for m in names if m not in values]
        if unknown or not names:
            raise typer.BadParameter(
                f"{', '.join(map(repr, unknown)) or 'no name'}: not one of {', '.join(values)}"
            )
        return names

    return parse


def comma_metavar(values: Iterable[str]) -> str:
    """How a comma list of ``values`` shows in ``--help``: ``[a|b|c],...``."""
    return "[" + "|".join(values) + "],..."
