"""Helpers shared by the command modules: option defaults read from the stage configs, and
parsing of list-valued options. Imports nothing heavy (``vtgrasp --help`` stays fast)."""

from __future__ import annotations

import dataclasses
from typing import Any

from stages.errors import InputError


def default(config_class: type, name: str) -> Any:
    """The default of field ``name`` of the dataclass ``config_class`` (the one place it is
    set)."""
    for f in dataclasses.fields(config_class):
        if f.name == name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
            break
    raise KeyError(f"{config_class.__name__} has no default for {name!r}")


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
