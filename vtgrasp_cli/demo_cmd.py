"""``vtgrasp demo``: the whole pipeline on one object with the shipped checkpoints."""

from __future__ import annotations

from pathlib import Path

import typer

from stages.demo import DemoConfig
from vtgrasp_cli.options import default


def demo_command(
    out: Path = typer.Option(Path("runs/demo"), "--out", help="Folder to write into."),
    object: str = typer.Option(default(DemoConfig, "object"), "--object", help="Object name."),
    objects: str = typer.Option(
        default(DemoConfig, "objects"), "--objects", help="Object set or mesh folder."
    ),
    yaw: float = typer.Option(default(DemoConfig, "yaw_deg"), "--yaw", help="Object yaw, degrees."),
    seed: int = typer.Option(default(DemoConfig, "seed"), "--seed", help="Random seed."),
    models: Path = typer.Option(None, "--models", help="Checkpoints folder (default: shipped)."),
    physics: Path = typer.Option(
        None, "--physics", help="Physics config (TOML or YAML; default: the built-in values)."
    ),
) -> None:
    """Scene -> plan-preshape -> plan-contact (PointSDF) -> execute, on shipped checkpoints."""
    from stages import demo

    def report(stage: str, summary: dict) -> None:
        typer.echo(f"  {stage:<14} " + "  ".join(f"{k} {v}" for k, v in summary.items()))

    typer.echo(f"vtgrasp demo: {object} at {yaw:g} deg")
    result = demo.run(
        DemoConfig(
            out=out,
            object=object,
            objects=objects,
            yaw_deg=yaw,
            seed=seed,
            models=models,
            physics=physics,
        ),
        progress=report,
    )
    o = result["outcome"]
    tips = o.get("fingertips_in_contact") or {}
    line = f"outcome: {o['status']}"
    if "success" in o:
        line += f", success {o['success']}"
    if tips:
        line += f", fingertips in contact {tips.get('tactile')} tactile / {tips.get('true')} true"
    if o.get("hc_probability") is not None:
        line += f", h_c {o['hc_probability']:.2f}"
    typer.echo(line)
    typer.echo("times: " + ", ".join(f"{k} {v:.1f} s" for k, v in result["times"].items()))
    typer.echo("pictures: " + ", ".join(str(p) for p in result["pictures"]))
