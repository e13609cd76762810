"""``vtgrasp scene``: settle an object on the table, render it once, perceive it."""

from __future__ import annotations

from pathlib import Path

import typer

from stages.scene import SceneConfig
from vtgrasp_cli.options import default


def scene_command(
    object_name: str = typer.Option(..., "--object", help="Object name, e.g. mustard."),
    run: Path = typer.Option(..., "--run", help="Run folder to write."),
    objects: str = typer.Option(
        default(SceneConfig, "objects"),
        "--objects",
        help="Object set (ycb-like, train) or a folder of meshes.",
    ),
    yaw: float = typer.Option(
        default(SceneConfig, "yaw_deg"), "--yaw", help="Object yaw about world z, degrees."
    ),
    seed: int = typer.Option(
        default(SceneConfig, "seed"), "--seed", help="Random seed (depth noise)."
    ),
    noise: bool = typer.Option(
        default(SceneConfig, "noise"), "--noise/--no-noise", help="Azure Kinect depth noise."
    ),
    physics: Path = typer.Option(
        None, "--physics", help="Physics config (TOML or YAML; default: the built-in values)."
    ),
) -> None:
    """Write DIR/scene.json, rgb.png, depth.png, cloud.ply, voxels.npy."""
    from stages import scene

    config = SceneConfig(
        object=object_name,
        run=run,
        objects=objects,
        yaw_deg=yaw,
        seed=seed,
        noise=noise,
        physics=physics,
    )
    result = scene.run(config)
    perceived = result.scene["perception"]
    size = ", ".join(f"{s * 100:.1f}" for s in perceived["size"])
    typer.echo(
        f"{result.scene['object']['name']}: {perceived['n_object_points']} object points, "
        f"size ({size}) cm -> {result.run}"
    )
