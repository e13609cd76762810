"""Option parsing shared by the commands."""

from __future__ import annotations

import pytest

from stages.errors import InputError
from vtgrasp_cli.options import parse_numbers


def test_parse():
    assert parse_numbers("0.1, 0.2 0.3", "--joints") == (0.1, 0.2, 0.3)
    with pytest.raises(InputError, match="could not read"):
        parse_numbers("0.1,x", "--joints")
    with pytest.raises(InputError, match="--object-offset needs 3 numbers, got 2"):
        parse_numbers("1 2", "--object-offset", 3)
