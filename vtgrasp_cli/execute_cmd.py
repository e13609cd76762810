"""``vtgrasp execute``: run a run folder's plan with one controller; episode.h5 + outcome.json."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stages.execute import SDF_CHOICES, SQUEEZE_MODES, ExecuteConfig
from vtgrasp_cli.options import default, parse_numbers
from vtgrasp_cli.stage_config import StageOptions, build_config, config_option, from_option

EXECUTE = StageOptions(
    stage="execute",
    config_class=ExecuteConfig,
    fields={
        "run": "run",
        "controller": "episode.controller",
        "seed": "seed",
        "sdf": "sdf",
        "hc": "hc",
        "hc_threshold": "episode.hc_threshold",
        "models": "models",
        "lift_height": "episode.lift_height",
        "object_offset": "object_offset",
        "physics": "physics",
        "pictures": "pictures",
        "force": "force",
        "squeeze": "episode.squeeze.mode",
        "regrasp": "regrasp",
    },
    convert={"object_offset": lambda text: parse_numbers(text, "--object-offset", 3)},
)
"""Which option sets which field of :class:`ExecuteConfig` (and its :class:`EpisodeConfig`)."""


RunOption = Annotated[
    Path, typer.Option("--run", help="Run folder with scene, preshape and contact.")
]
ControllerOption = Annotated[
    str,
    typer.Option(
        "--controller",
        help="Closing controller: ours (pi, Eq. 6), b1 (stall stop), b2 (tactile stop) or b5 "
        "(the plan open loop).",
    ),
]
SeedOption = Annotated[int, typer.Option("--seed", help="Random seed (BioTac noise, lift IK).")]
SdfOption = Annotated[
    str,
    typer.Option(
        "--sdf",
        help=f"SDF^ of ours' gradient step: {', '.join(SDF_CHOICES)} "
        "(plan: the one contact.json was planned on).",
    ),
]
HcOption = Annotated[
    bool,
    typer.Option("--hc/--no-hc", help="Gate the lift with h_c (default: on for ours, off for b*)."),
]
HcThresholdOption = Annotated[
    float, typer.Option("--hc-threshold", min=0.0, max=1.0, help="Lift if h_c >= this.")
]
ModelsOption = Annotated[
    Path, typer.Option("--models", help="Learned models folder (pointsdf, h_c).")
]
LiftHeightOption = Annotated[float, typer.Option("--lift-height", help="m, straight up.")]
ObjectOffsetOption = Annotated[
    str, typer.Option("--object-offset", help="x,y,z m: move the object before executing.")
]
PhysicsOption = Annotated[
    Path,
    typer.Option("--physics", help="Physics config (TOML or YAML; default: the built-in values)."),
]
PicturesOption = Annotated[
    bool, typer.Option("--pictures/--no-pictures", help="--no-pictures: skip grasp/tactile.png.")
]
ForceOption = Annotated[bool, typer.Option("--force", help="Run even if outcome.json matches.")]
SqueezeOption = Annotated[
    str,
    typer.Option(
        "--squeeze",
        help=f"{' or '.join(SQUEEZE_MODES)}: tips 2 cm along their pad normals, the paper's "
        "+0.7/+0.5 rad, a flexor push regulated by touch, tip forces towards the tips' "
        "centroid on the Allegro's joint PD, or balanced forces inside the contacts' friction "
        "cones on it.",
    ),
]
RegraspOption = Annotated[
    int,
    typer.Option(
        "--regrasp", min=0, help="After an h_c rejection, replan and retry up to N times."
    ),
]


def execute_command(
    ctx: typer.Context,
    run: RunOption = None,
    controller: ControllerOption = default(ExecuteConfig, "episode.controller"),
    seed: SeedOption = default(ExecuteConfig, "seed"),
    sdf: SdfOption = default(ExecuteConfig, "sdf"),
    hc: HcOption = default(ExecuteConfig, "hc"),
    hc_threshold: HcThresholdOption = default(ExecuteConfig, "episode.hc_threshold"),
    models: ModelsOption = None,
    lift_height: LiftHeightOption = default(ExecuteConfig, "episode.lift_height"),
    object_offset: ObjectOffsetOption = None,
    physics: PhysicsOption = None,
    pictures: PicturesOption = default(ExecuteConfig, "pictures"),
    force: ForceOption = default(ExecuteConfig, "force"),
    squeeze: SqueezeOption = default(ExecuteConfig, "episode.squeeze.mode"),
    regrasp: RegraspOption = default(ExecuteConfig, "regrasp"),
    config_file: Path = config_option(),
    from_manifest: Path = from_option(),
) -> None:
    """Execute the plan: DIR/episode.h5, outcome.json, grasp.png, tactile.png."""
    from stages import execute

    config = build_config(ctx, EXECUTE)
    outcome = execute.run(config)
    for h in outcome.get("regrasp", [])[1:]:
        typer.echo(f"regrasp {h['attempt']}: {h['status']} (h_c {h['hc_probability']})")
    tips = outcome.get("fingertips_in_contact") or {}
    line = f"{config.controller}: {outcome['status']}"
    if tips:
        line += (
            f", fingertips in contact {tips['tactile']} (tactile) / {tips['true']} (true)"
            f", tilt {outcome['object_tilt_deg']:.1f} deg"
        )
    if outcome.get("reason"):
        line += f" ({outcome['reason']})"
    typer.echo(f"{line} -> {config.run}")
