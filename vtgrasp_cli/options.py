"""Helpers shared by the command modules: option defaults read from the stage configs, and
parsing of list-valued options. Imports nothing heavy (``vtgrasp --help`` stays fast)."""

from __future__ import annotations

from typing import Any

from stages.config import field_default
from stages.errors import InputError


def default(config_class: type, name: str) -> Any:
    """The default of field ``name`` (dotted through nested dataclasses, e.g.
    ``episode.squeeze.mode``) of the dataclass ``config_class``: the one place it is set."""
    return field_default(config_class, name)


def parse_methods(text: str | None) -> tuple[str, ...] | None:
    """``"ours, B1"`` -> ``("ours", "b1")``; None stays None (the command's default)."""
    if text is None:
        return None
    return tuple(m.strip().lower() for m in text.split(",") if m.strip())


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
