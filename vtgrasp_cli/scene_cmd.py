"""``vtgrasp scene``: settle an object on the table, render it once, perceive it."""

from __future__ import annotations

from pathlib import Path

import typer

from stages import scene


def scene_command(
    object_name: str = typer.Option(..., "--object", help="Object name, e.g. mustard."),
    run: Path = typer.Option(..., "--run", help="Run folder to write."),
    objects: str = typer.Option(
        "ycb-like", "--objects", help="Object set (ycb-like, train) or a folder of meshes."
    ),
    yaw: float = typer.Option(0.0, "--yaw", help="Object yaw about world z, degrees."),
    seed: int = typer.Option(0, "--seed", help="Random seed (depth noise)."),
    no_noise: bool = typer.Option(False, "--no-noise", help="Render clean depth."),
) -> None:
    """Write DIR/scene.json, rgb.png, depth.png, cloud.ply, voxels.npy."""
    config = scene.SceneConfig(
        object=object_name, run=run, objects=objects, yaw_deg=yaw, seed=seed, noise=not no_noise
    )
    result = scene.run(config)
    perceived = result.scene["perception"]
    size = ", ".join(f"{s * 100:.1f}" for s in perceived["size"])
    typer.echo(
        f"{result.scene['object']['name']}: {perceived['n_object_points']} object points, "
        f"size ({size}) cm -> {result.run}"
    )
