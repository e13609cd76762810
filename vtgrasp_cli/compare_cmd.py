"""``vtgrasp compare``: two evaluations of the same scenes, method by method."""

from __future__ import annotations

from pathlib import Path

import typer

from stages.evaluate import METHODS
from vtgrasp_cli.options import comma_choices, comma_metavar


def compare_command(
    a: Path = typer.Argument(..., help="Evaluation folder or its results.csv (side a)."),
    b: Path = typer.Argument(..., help="Evaluation folder or its results.csv (side b)."),
    methods: str = typer.Option(
        None,
        "--methods",
        parser=comma_choices(METHODS),
        metavar=comma_metavar(METHODS),
        help="Methods to compare, a comma list (default: all in both).",
    ),
    out: Path = typer.Option(None, "--out", help="Also write the comparison as JSON here."),
) -> None:
    """Pair two evaluations by method and scene (object, yaw): each side's success with its 95 %
    Clopper-Pearson interval, the scenes only one side lifted, and the exact McNemar p on them."""
    from stages import compare

    compared = compare.run(compare.CompareConfig(a=a, b=b, methods=methods))
    typer.echo(f"a: {a}\nb: {b}\n")
    typer.echo(compare.render(compared))
    if out is not None:
        typer.echo(f"-> {compare.write_json(compared, a, b, out)}")
