"""``vtgrasp plan-preshape`` and ``vtgrasp plan-contact``: options -> config, one summary line.

The options' defaults are the configs' (:class:`stages.plan_preshape.PlanPreshapeConfig`,
:class:`stages.plan_contact.PlanContactConfig`); :data:`PLAN_PRESHAPE` and
:data:`PLAN_CONTACT` say which option sets which field.
"""

from __future__ import annotations

from pathlib import Path

import typer

from stages.plan_contact import ALPHAS, SDF_SOURCES, PlanContactConfig
from stages.plan_preshape import METHODS, PlanPreshapeConfig
from vtgrasp_cli.options import choices, default
from vtgrasp_cli.stage_config import StageOptions, build_config, config_option, from_option

Method = choices("Method", METHODS)
SdfSource = choices("SdfSource", SDF_SOURCES)
Alpha = choices("Alpha", ALPHAS)

PLAN_PRESHAPE = StageOptions(
    stage="plan-preshape",
    config_class=PlanPreshapeConfig,
    fields={
        name: name
        for name in (
            "run",
            "models",
            "method",
            "seed",
            "samples",
            "paper_faithful",
            "contact_checks",
            "prefer_opposed",
            "approach_sdf",
        )
    },
)
PLAN_CONTACT = StageOptions(
    stage="plan-contact",
    config_class=PlanContactConfig,
    fields={
        name: name
        for name in (
            "run",
            "sdf",
            "models",
            "alpha",
            "seed",
            "polish",
            "table_clearance",
            "link_clearance",
        )
    },
    not_fields=("paper_faithful",),  # a preset over the fields (PlanContactConfig.paper_faithful)
)


def plan_preshape_command(
    ctx: typer.Context,
    run: Path = typer.Option(None, "--run", help="Run folder written by vtgrasp scene."),
    models: Path = typer.Option(None, "--models", help="Checkpoints folder (default: shipped)."),
    method: Method = typer.Option(
        default(PlanPreshapeConfig, "method"),
        "--method",
        help="ours: MDN draws optimised with L-BFGS-B; b3: g_pos draws; heuristic: Lu's "
        "bounding-box preshapes.",
    ),
    seed: int = typer.Option(
        default(PlanPreshapeConfig, "seed"),
        "--seed",
        help="Random seed (MDN draws, IK, RRT-Connect).",
    ),
    samples: int = typer.Option(
        default(PlanPreshapeConfig, "samples"),
        "--samples",
        min=1,
        help="MDN draws (optimiser starts).",
    ),
    paper_faithful: bool = typer.Option(
        default(PlanPreshapeConfig, "paper_faithful"),
        "--paper-faithful/--no-paper-faithful",
        help="The paper's planner: no table-aware term or check, no contact check.",
    ),
    contact_checks: int = typer.Option(
        default(PlanPreshapeConfig, "contact_checks"),
        "--contact-checks",
        min=0,
        help="Failed checks allowed of candidates (Eq. 5, alpha 0, on PointSDF) before the "
        "arm path; 0: off.",
    ),
    prefer_opposed: int = typer.Option(
        default(PlanPreshapeConfig, "prefer_opposed"),
        "--prefer-opposed",
        min=1,
        help="Beyond the paper: of the first N feasible candidates take the one whose checked "
        "contacts oppose best; 1: the first (the paper's order).",
    ),
    approach_sdf: bool = typer.Option(
        default(PlanPreshapeConfig, "approach_sdf"),
        "--approach-sdf/--no-approach-sdf",
        help="Beyond the paper (opt-in): pass over preshapes whose hand is within the "
        "clearance of SDF^, and keep it off SDF^ on the arm path's final approach.",
    ),
    config_file: list[Path] = config_option(),
    from_manifest: Path = from_option(),
) -> None:
    """Plan a grasp preshape and a collision-free arm path to it, into RUN/preshape.json."""
    from stages import plan_preshape as stage

    config = build_config(ctx, PLAN_PRESHAPE)
    record = stage.run(config)
    line = f"preshape: {record['status']}"
    if "objective" in record:
        o = record["objective"]
        line += f"  h_p {o['h_p']:.2f}  log g {o['log_g']:.1f}"
    typer.echo(f"{line}  ({record['timing']['total']:.2f} s) -> {config.run / 'preshape.json'}")


def plan_contact_command(
    ctx: typer.Context,
    run: Path = typer.Option(None, "--run", help="Run folder with preshape.json."),
    sdf: SdfSource = typer.Option(
        default(PlanContactConfig, "sdf"),
        "--sdf",
        help="SDF^ the contacts are planned on: PointSDF, a mesh of the visible cloud, or the "
        "true mesh (an oracle).",
    ),
    models: Path = typer.Option(None, "--models", help="Checkpoints folder (default: shipped)."),
    alpha: Alpha = typer.Option(
        default(PlanContactConfig, "alpha"),
        "--alpha",
        help="Weight of the joint-motion term at iteration j: inverse_square (1/j², the paper) "
        "or zero.",
    ),
    seed: int = typer.Option(
        default(PlanContactConfig, "seed"), "--seed", help="Random seed (cloud resampling)."
    ),
    polish: bool = typer.Option(
        default(PlanContactConfig, "polish"),
        "--polish/--no-polish",
        help="Re-solve an unconverged solve with alpha = 0 from where it stopped.",
    ),
    table_clearance: float = typer.Option(
        default(PlanContactConfig, "table_clearance"),
        "--table-clearance",
        min=0.0,
        help="m above the table below which SDF^ is cut (no fingertips on the table).",
    ),
    paper_faithful: bool = typer.Option(
        False,
        "--paper-faithful/--no-paper-faithful",
        help="The paper's Eq. 5 on SDF^ alone (no table cut).",
    ),
    link_clearance: bool = typer.Option(
        default(PlanContactConfig, "link_clearance"),
        "--link-clearance/--no-link-clearance",
        help="Beyond the paper: keep the distal links, BioTac base and skin (but the pad) off "
        "SDF^ (more skins on the object, fewer tips reaching it; slower).",
    ),
    config_file: list[Path] = config_option(),
    from_manifest: Path = from_option(),
) -> None:
    """Plan fingertip contacts on SDF^ (the paper's equation 5), into RUN/contact.json."""
    from stages import plan_contact as stage

    config = build_config(ctx, PLAN_CONTACT)
    record = stage.run(config.paper_faithful() if paper_faithful else config)
    line = f"contact: {record['status']}"
    if "sdf_at_fingertips" in record:
        worst = max(abs(v) for v in record["sdf_at_fingertips"]) * 1000
        line += f"  worst |SDF^| at a tip {worst:.1f} mm  {record['iterations']} iterations"
    typer.echo(f"{line}  ({record['timing']['total']:.2f} s) -> {config.run / 'contact.json'}")
