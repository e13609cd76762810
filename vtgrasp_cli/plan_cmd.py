"""``vtgrasp plan-preshape`` and ``vtgrasp plan-contact``: options -> config, one summary line.

The options' defaults are the configs' (:class:`stages.plan_preshape.PlanPreshapeConfig`,
:class:`stages.plan_contact.PlanContactConfig`); :data:`PLAN_PRESHAPE` and
:data:`PLAN_CONTACT` say which option sets which field.
"""

from __future__ import annotations

from pathlib import Path

import typer

from stages.plan_contact import PlanContactConfig
from stages.plan_preshape import PlanPreshapeConfig
from vtgrasp_cli.options import default
from vtgrasp_cli.stage_config import StageOptions, build_config, config_option, from_option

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
            "opposition",
            "prefer_opposed",
            "approach_sdf",
            "pool_score",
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
    method: str = typer.Option(
        default(PlanPreshapeConfig, "method"),
        "--method",
        help="ours (MDN + L-BFGS-B), b3 (g_pos draws) or heuristic (Lu's bounding-box preshapes).",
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
        "--paper-faithful",
        help="The paper's planner: no table-aware term or check, no contact check.",
    ),
    contact_checks: int = typer.Option(
        default(PlanPreshapeConfig, "contact_checks"),
        "--contact-checks",
        min=0,
        help="Failed checks allowed of candidates (Eq. 5, alpha 0, on PointSDF) before the "
        "arm path; 0: off.",
    ),
    opposition: bool = typer.Option(
        default(PlanPreshapeConfig, "opposition"),
        "--opposition/--no-opposition",
        help="Beyond the paper (opt-in): the check also passes over preshapes that touch SDF^ "
        "and contacts whose thumb does not oppose the fingers (within atan 0.8).",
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
    pool_score: str = typer.Option(
        default(PlanPreshapeConfig, "pool_score"),
        "--pool-score",
        help="How --prefer-opposed's pool is ranked: opposition (the checked contacts' "
        "opposition angle) or weight (beyond the paper: the weight they hold at SDF^'s "
        "centroid).",
    ),
    config_file: Path = config_option(),
    from_manifest: Path = from_option(),
) -> None:
    """Plan a grasp preshape and a collision-free arm path to it -> DIR/preshape.json."""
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
    sdf: str = typer.Option(
        default(PlanContactConfig, "sdf"), "--sdf", help="pointsdf, visible-mesh or true-mesh."
    ),
    models: Path = typer.Option(None, "--models", help="Checkpoints folder (default: shipped)."),
    alpha: str = typer.Option(
        default(PlanContactConfig, "alpha"), "--alpha", help="inverse_square (1/j²) or zero."
    ),
    seed: int = typer.Option(
        default(PlanContactConfig, "seed"), "--seed", help="Random seed (cloud resampling)."
    ),
    polish: bool = typer.Option(
        default(PlanContactConfig, "polish"),
        "--polish/--no-polish",
        help="--no-polish: keep an unconverged solve (no alpha = 0 re-solve from it).",
    ),
    table_clearance: float = typer.Option(
        default(PlanContactConfig, "table_clearance"),
        "--table-clearance",
        min=0.0,
        help="m above the table below which SDF^ is cut (no fingertips on the table).",
    ),
    paper_faithful: bool = typer.Option(
        False, "--paper-faithful", help="The paper's Eq. 5 on SDF^ alone (no table cut)."
    ),
    link_clearance: bool = typer.Option(
        default(PlanContactConfig, "link_clearance"),
        "--link-clearance",
        help="Beyond the paper: keep the distal links, BioTac base and skin (but the pad) off "
        "SDF^ (more skins on the object, fewer tips reaching it; slower).",
    ),
    config_file: Path = config_option(),
    from_manifest: Path = from_option(),
) -> None:
    """Plan fingertip contacts with Eq. 5 on SDF^ -> DIR/contact.json."""
    from stages import plan_contact as stage

    config = build_config(ctx, PLAN_CONTACT)
    record = stage.run(config.paper_faithful() if paper_faithful else config)
    line = f"contact: {record['status']}"
    if "sdf_at_fingertips" in record:
        worst = max(abs(v) for v in record["sdf_at_fingertips"]) * 1000
        line += f"  worst |SDF^| at a tip {worst:.1f} mm  {record['iterations']} iterations"
    typer.echo(f"{line}  ({record['timing']['total']:.2f} s) -> {config.run / 'contact.json'}")
