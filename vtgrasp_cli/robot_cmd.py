"""``vtgrasp robot ...``: look at the robot model."""

from __future__ import annotations

from pathlib import Path

import typer

from stages import robot_show
from vtgrasp_cli.options import default, parse_numbers

app = typer.Typer(help="Inspect the LBR4 + Allegro + BioTac robot model.", no_args_is_help=True)


@app.command("show")
def show(
    out: Path = typer.Option(..., "--out", help="PNG to write."),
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
) -> None:
    """Render the robot (whole arm + hand close-up) to a PNG."""
    # the joint counts and limits are checked by the stage, which names the option in its error
    config = robot_show.RobotShowConfig(
        out=out,
        hand_joints=(
            list(parse_numbers(joints, "--joints"))
            if joints is not None
            else default(robot_show.RobotShowConfig, "hand_joints")
        ),
        arm_joints=(
            list(parse_numbers(arm, "--arm"))
            if arm is not None
            else default(robot_show.RobotShowConfig, "arm_joints")
        ),
        width=width,
        height=height,
    )
    typer.echo(f"wrote {robot_show.run(config)}")
