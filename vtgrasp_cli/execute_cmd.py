"""``vtgrasp execute``: run a run folder's plan with one controller; episode.h5 + outcome.json."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import typer

from stages.execute import (
    SDF_CHOICES,
    SQUEEZE_MODES,
    EpisodeConfig,
    ExecuteConfig,
    SqueezeConfig,
)
from vtgrasp_cli.options import default, parse_numbers


def execute_command(
    run: Path = typer.Option(..., "--run", help="Run folder with scene, preshape and contact."),
    controller: str = typer.Option(
        default(EpisodeConfig, "controller"),
        "--controller",
        help="Closing controller: ours (pi, Eq. 6), b1 (stall stop), b2 (tactile stop) or b5 "
        "(the plan open loop).",
    ),
    seed: int = typer.Option(
        default(ExecuteConfig, "seed"), "--seed", help="Random seed (BioTac noise, lift IK)."
    ),
    sdf: str = typer.Option(
        default(ExecuteConfig, "sdf"),
        "--sdf",
        help=f"SDF^ of ours' gradient step: {', '.join(SDF_CHOICES)} "
        "(plan: the one contact.json was planned on).",
    ),
    hc: bool = typer.Option(
        None, "--hc/--no-hc", help="Gate the lift with h_c (default: on for ours, off for b*)."
    ),
    hc_threshold: float = typer.Option(
        default(EpisodeConfig, "hc_threshold"),
        "--hc-threshold",
        min=0.0,
        max=1.0,
        help="Lift if h_c >= this.",
    ),
    models: Path = typer.Option(None, "--models", help="Learned models folder (pointsdf, h_c)."),
    lift_height: float = typer.Option(
        default(EpisodeConfig, "lift_height"), "--lift-height", help="m, straight up."
    ),
    object_offset: str = typer.Option(
        None, "--object-offset", help="x,y,z m: move the object before executing."
    ),
    physics: Path = typer.Option(
        None, "--physics", help="Physics config (TOML or YAML; default: the built-in values)."
    ),
    no_pictures: bool = typer.Option(False, "--no-pictures", help="Skip grasp/tactile.png."),
    force: bool = typer.Option(False, "--force", help="Run even if outcome.json matches."),
    squeeze: str = typer.Option(
        default(SqueezeConfig, "mode"),
        "--squeeze",
        help=f"{' or '.join(SQUEEZE_MODES)}: tips 2 cm along their pad normals, the paper's "
        "+0.7/+0.5 rad, a flexor push regulated by touch, tip forces towards the tips' "
        "centroid on the Allegro's joint PD, or balanced forces inside the contacts' friction "
        "cones on it.",
    ),
    regrasp: int = typer.Option(
        default(ExecuteConfig, "regrasp"),
        "--regrasp",
        min=0,
        help="After an h_c rejection, replan and retry up to N times.",
    ),
) -> None:
    """Execute the plan: DIR/episode.h5, outcome.json, grasp.png, tactile.png."""
    from stages import execute

    episode = replace(
        EpisodeConfig(),
        controller=controller,
        hc_threshold=hc_threshold,
        lift_height=lift_height,
        squeeze=SqueezeConfig(mode=squeeze),
    )
    config = ExecuteConfig(
        run=run,
        episode=episode,
        seed=seed,
        sdf=sdf,
        models=models,
        hc=hc,
        object_offset=(
            parse_numbers(object_offset, "--object-offset", 3)
            if object_offset
            else default(ExecuteConfig, "object_offset")
        ),
        physics=physics,
        regrasp=regrasp,
        pictures=not no_pictures,
        force=force,
    )
    outcome = execute.run(config)
    for h in outcome.get("regrasp", [])[1:]:
        typer.echo(f"regrasp {h['attempt']}: {h['status']} (h_c {h['hc_probability']})")
    tips = outcome.get("fingertips_in_contact") or {}
    line = f"{controller}: {outcome['status']}"
    if tips:
        line += (
            f", fingertips in contact {tips['tactile']} (tactile) / {tips['true']} (true)"
            f", tilt {outcome['object_tilt_deg']:.1f} deg"
        )
    if outcome.get("reason"):
        line += f" ({outcome['reason']})"
    typer.echo(f"{line} -> {run}")
