"""``vtgrasp robot ...``: look at the robot model."""

from __future__ import annotations

from pathlib import Path

import typer

from stages import robot_show
from vtgrasp_cli.options import default, parse_numbers
from vtgrasp_cli.stage_config import (
    StageOptions,
    artifact_out,
    build_config,
    config_option,
    from_option,
)

ROBOT_SHOW = StageOptions(
    stage="robot-show",
    config_class=robot_show.RobotShowConfig,
    fields={
        "out": "out",
        "joints": "hand_joints",
        "arm": "arm_joints",
        "width": "width",
        "height": "height",
    },
    # the joint counts and limits are checked by the stage, which names the option in its error
    convert={
        "joints": lambda text: list(parse_numbers(text, "--joints")),
        "arm": lambda text: list(parse_numbers(text, "--arm")),
    },
    location=artifact_out,
)
"""Which option sets which field of :class:`~stages.robot_show.RobotShowConfig`."""

app = typer.Typer(help="Inspect the LBR4 + Allegro + BioTac robot model.", no_args_is_help=True)


@app.command("show")
def show(
    ctx: typer.Context,
    out: Path = typer.Option(None, "--out", help="PNG to write."),
    joints: str = typer.Option(
        None,
        "--joints",
        help="16 hand joints (rad), comma-separated, Allegro order.",
        show_default="open hand, thumb opposed",
    ),
    arm: str = typer.Option(
        None,
        "--arm",
        help="7 arm joints (rad), comma-separated.",
        show_default="hand in front of the robot, palm down-forward",
    ),
    width: int = typer.Option(
        default(robot_show.RobotShowConfig, "width"),
        "--width",
        min=64,
        max=4096,
        help="Width of each view (pixels).",
    ),
    height: int = typer.Option(
        default(robot_show.RobotShowConfig, "height"),
        "--height",
        min=64,
        max=4096,
        help="Height (pixels).",
    ),
    config_file: list[Path] = config_option(),
    from_manifest: Path = from_option(),
) -> None:
    """Render the robot (whole arm + hand close-up) to a PNG."""
    config = build_config(ctx, ROBOT_SHOW)
    typer.echo(f"wrote {robot_show.run(config)}")
