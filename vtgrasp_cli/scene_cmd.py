"""``vtgrasp scene``: settle an object on the table, render it once, perceive it."""

from __future__ import annotations

from pathlib import Path

import typer

from stages.scene import SceneConfig
from vtgrasp_cli.options import default
from vtgrasp_cli.stage_config import StageOptions, build_config, config_option, from_option

SCENE = StageOptions(
    stage="scene",
    config_class=SceneConfig,
    fields={
        "object_name": "object",
        "run": "run",
        "objects": "objects",
        "yaw": "yaw_deg",
        "seed": "seed",
        "noise": "noise",
        "physics": "physics",
    },
)
"""Which option sets which field of :class:`SceneConfig`."""


def scene_command(
    ctx: typer.Context,
    object_name: str = typer.Option(None, "--object", help="Object name, e.g. mustard."),
    run: Path = typer.Option(None, "--run", help="Run folder to write."),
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
    config_file: list[Path] = config_option(),
    from_manifest: Path = from_option(),
) -> None:
    """Place an object, let it settle and perceive it, into RUN/scene.json and its images."""
    from stages import scene

    config = build_config(ctx, SCENE)
    result = scene.run(config)
    perceived = result.scene["perception"]
    size = ", ".join(f"{s * 100:.1f}" for s in perceived["size"])
    typer.echo(
        f"{result.scene['object']['name']}: {perceived['n_object_points']} object points, "
        f"size ({size}) cm -> {result.run}"
    )
    if result.provenance is not None:
        typer.echo(result.provenance)
