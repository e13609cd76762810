"""``vtgrasp demo``: the whole pipeline on one object with the shipped checkpoints."""

from __future__ import annotations

from pathlib import Path

import typer

from stages.demo import DemoConfig
from vtgrasp_cli.options import default
from vtgrasp_cli.stage_config import StageOptions, build_config, config_option

DEMO = StageOptions(
    stage="demo",
    config_class=DemoConfig,
    fields={
        "out": "out",
        "object": "object",
        "objects": "objects",
        "yaw": "yaw_deg",
        "seed": "seed",
        "models": "models",
        "physics": "physics",
    },
)
"""Which option sets which field of :class:`DemoConfig` (the demo writes no manifest of its
own, so ``--config`` only; each stage's artifact has its own)."""


def demo_command(
    ctx: typer.Context,
    out: Path = typer.Option(default(DemoConfig, "out"), "--out", help="Folder to write into."),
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
    config_file: list[Path] = config_option(),
) -> None:
    """Run scene, plan-preshape, plan-contact (PointSDF) and execute on one object."""
    from stages import demo

    def report(stage: str, summary: dict) -> None:
        words = (f"{k} {v}" if k else str(v) for k, v in summary.items())
        typer.echo(f"  {stage:<14} " + "  ".join(words))

    config = build_config(ctx, DEMO)
    typer.echo(f"vtgrasp demo: {config.object} at {config.yaw_deg:g} deg")
    result = demo.run(config, progress=report)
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
