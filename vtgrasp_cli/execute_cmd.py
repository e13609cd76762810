"""``vtgrasp execute``: run a run folder's plan with one controller; episode.h5 + outcome.json."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stages.execute import CONTROLLERS, SQUEEZE_MODES, SQUEEZES, ExecuteConfig
from vtgrasp_cli.options import choices, default
from vtgrasp_cli.stage_config import StageOptions, build_config, config_option, from_option

Controller = choices("Controller", CONTROLLERS)
Squeeze = choices("Squeeze", SQUEEZE_MODES)

EXECUTE = StageOptions(
    stage="execute",
    config_class=ExecuteConfig,
    fields={
        "run": "run",
        "controller": "episode.controller",
        "squeeze": "episode.squeeze.mode",
        "seed": "seed",
        "models": "models",
        "hc": "hc",
        "regrasp": "regrasp",
        "physics": "physics",
        "pictures": "pictures",
        "force": "force",
    },
)
"""Which option sets which field of :class:`ExecuteConfig` (and its :class:`EpisodeConfig`).
The others (the controller's SDF^ ``sdf``, ``episode.hc_threshold``, ``episode.lift_height``,
``object_offset``, the squeeze's parameters) are config keys (``--config FILE``;
docs/config-reference.md)."""


def _controllers_help() -> str:
    """``--controller``'s help: every registered controller with its summary."""
    listed = "; ".join(f"{name}: {spec.summary}" for name, spec in CONTROLLERS.items())
    return f"Closing controller. {listed}."


def _squeezes_help() -> str:
    """``--squeeze``'s help: every registered squeeze with its summary."""
    listed = "; ".join(f"{name}: {spec.summary}" for name, spec in SQUEEZES.items())
    return f"How the grip is tightened after closing. {listed}."


RunOption = Annotated[
    Path, typer.Option("--run", help="Run folder with scene, preshape and contact.")
]
ControllerOption = Annotated[Controller, typer.Option("--controller", help=_controllers_help())]
SqueezeOption = Annotated[Squeeze, typer.Option("--squeeze", help=_squeezes_help())]
SeedOption = Annotated[int, typer.Option("--seed", help="Random seed (BioTac noise, lift IK).")]
ModelsOption = Annotated[
    Path, typer.Option("--models", help="Learned models folder (pointsdf, h_c).")
]
HcOption = Annotated[
    bool,
    typer.Option(
        "--hc/--no-hc",
        help="Gate the lift with h_c at episode.hc_threshold (default: on for ours, off for "
        "the baselines).",
    ),
]
RegraspOption = Annotated[
    int,
    typer.Option(
        "--regrasp", min=0, help="After an h_c rejection, replan and retry up to N times."
    ),
]
PhysicsOption = Annotated[
    Path,
    typer.Option("--physics", help="Physics config (TOML or YAML; default: the built-in values)."),
]
PicturesOption = Annotated[
    bool, typer.Option("--pictures/--no-pictures", help="Draw grasp.png and tactile.png.")
]
ForceOption = Annotated[
    bool,
    typer.Option(
        "--force/--no-force", help="Run again even if outcome.json holds this config's result."
    ),
]


def execute_command(
    ctx: typer.Context,
    run: RunOption = None,
    controller: ControllerOption = default(ExecuteConfig, "episode.controller"),
    squeeze: SqueezeOption = default(ExecuteConfig, "episode.squeeze.mode"),
    seed: SeedOption = default(ExecuteConfig, "seed"),
    models: ModelsOption = None,
    hc: HcOption = default(ExecuteConfig, "hc"),
    regrasp: RegraspOption = default(ExecuteConfig, "regrasp"),
    physics: PhysicsOption = None,
    pictures: PicturesOption = default(ExecuteConfig, "pictures"),
    force: ForceOption = default(ExecuteConfig, "force"),
    config_file: list[Path] = config_option(),
    from_manifest: Path = from_option(),
) -> None:
    """Execute the run's plan, into RUN/episode.h5, outcome.json, grasp.png and tactile.png."""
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
