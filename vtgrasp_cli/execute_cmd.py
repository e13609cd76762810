"""``vtgrasp execute``: run a run folder's plan with one controller; episode.h5 + outcome.json."""

from __future__ import annotations

from pathlib import Path

import typer

from stages import execute
from stages.errors import InputError

SDF_CHOICES = ("plan", "pointsdf", "visible-mesh", "true-mesh", "none")


def execute_command(
    run: Path = typer.Option(..., "--run", help="Run folder with scene, preshape and contact."),
    controller: str = typer.Option("ours", "--controller", help="ours, b1, b2 or b5."),
    seed: int = typer.Option(0, "--seed", help="Random seed (BioTac noise, lift IK)."),
    sdf: str = typer.Option(
        "plan",
        "--sdf",
        help="SDF^ of ours' gradient step: plan (contact.json's), pointsdf, "
        "visible-mesh, true-mesh or none.",
    ),
    hc: bool = typer.Option(
        None, "--hc/--no-hc", help="Gate the lift with h_c (default: on for ours, off for b*)."
    ),
    hc_threshold: float = typer.Option(0.5, "--hc-threshold", help="Lift if h_c >= this."),
    models: Path = typer.Option(None, "--models", help="Learned models folder (pointsdf, h_c)."),
    lift_height: float = typer.Option(0.15, "--lift-height", help="m, straight up."),
    object_offset: str = typer.Option(
        None, "--object-offset", help="x,y,z m: move the object before executing."
    ),
    no_pictures: bool = typer.Option(False, "--no-pictures", help="Skip grasp/tactile.png."),
    force: bool = typer.Option(False, "--force", help="Run even if outcome.json matches."),
    squeeze: str = typer.Option(
        "normal",
        "--squeeze",
        help="normal (tips 2 cm along their pad normals) or joints (the paper's +0.7/+0.5 rad).",
    ),
    regrasp: int = typer.Option(
        0, "--regrasp", min=0, help="After an h_c rejection, replan and retry up to N times."
    ),
) -> None:
    """Execute the plan: DIR/episode.h5, outcome.json, grasp.png, tactile.png."""
    from stages.robot.joints import parse_joint_vector

    if controller not in execute.CONTROLLERS:
        raise InputError(f"--controller must be one of {', '.join(execute.CONTROLLERS)}")
    if sdf not in SDF_CHOICES:
        raise InputError(f"--sdf must be one of {', '.join(SDF_CHOICES)}")
    offset = (0.0, 0.0, 0.0)
    if object_offset:
        values = parse_joint_vector(object_offset)
        if values.size != 3:
            raise InputError(f"--object-offset needs 3 numbers, got {values.size}")
        offset = tuple(float(v) for v in values)
    from stages.control.squeeze import SqueezeConfig
    from stages.io.run_files import read_contact, read_scene
    from stages.models.bundle import hc_gate_for_run
    from stages.planning.sdf_sources import controller_sdf

    if sdf == "plan":
        sdf = read_contact(run).get("sdf", "none")
    if hc is None:
        hc = controller == "ours"

    def attempt(folder: Path, attempt_seed: int) -> dict:
        field = None
        if controller == "ours" and sdf != "none":
            field, _ = controller_sdf(
                sdf, read_contact(folder), read_scene(folder), folder, models, attempt_seed
            )
        gate = hc_gate_for_run(folder, models) if hc else None
        return execute.run(
            execute.ExecuteConfig(
                run=folder,
                controller=controller,
                seed=attempt_seed,
                hc_threshold=hc_threshold,
                lift_height=lift_height,
                object_offset=offset,
                sdf=field,
                squeeze=SqueezeConfig(mode=squeeze),
                sdf_name=None if field is None else sdf,
                hc_gate=gate,
                hc_name="h_c" if gate is not None else None,
                pictures=not no_pictures,
                force=force,
            )
        )

    outcome = attempt(run, seed)
    if regrasp and outcome["status"] == "rejected":
        from stages.regrasp import regrasp as retry

        history = retry(run, outcome, regrasp, seed, models, read_contact(run).get("sdf"), attempt)
        for h in history[1:]:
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
