"""``vtgrasp show``: one figure that explains a run folder (scene, plan, episode, outcome)."""

from __future__ import annotations

from pathlib import Path

import typer


def show_command(
    run: Path = typer.Option(..., "--run", help="Run folder (scene.json at least)."),
    out: Path = typer.Option(None, "--out", help="PNG to write.", show_default="RUN/episode.png"),
) -> None:
    """Draw what the run folder holds (depth, cloud, plan, snapshot, P_DC and object height over
    time, outcome numbers) into one 1600 x 900 px PNG."""
    from stages import show

    typer.echo(show.run(show.ShowConfig(run=run, out=out)))
