"""``vtgrasp plan-contact``: fingertip contacts on the estimated object surface (paper §IV-B).

From ``preshape.json`` (palm pose and hand joints) Eq. 5 is solved by Gauss-Newton
(:mod:`stages.planning.contact`; alpha = 1/j², line search projected out of self-collision;
beyond the paper, the distal links, BioTac bases and skins kept off SDF^ except at the pads,
``link_clearance``) against a signed distance SDF^ of the object:

- ``pointsdf`` (default): PointSDF's estimate of the *whole* object from the one partial view
  (``cloud.ply``), from ``pointsdf.pt`` in the models folder;
- ``visible-mesh`` (baseline B4): a mesh of the visible surface only
  (:mod:`stages.planning.visible_mesh`, marching cubes over the partial view);
- ``true-mesh``: the true mesh at its true pose (an oracle, for analysis only; the only
  option that reads ``scene.json``'s ``truth``).

Writes ``contact.json`` (:mod:`stages.io.run_files`). A ``preshape.json`` planned on another
scene than the folder's ``scene.json`` (its manifest records other inputs) is refused with one
line (:func:`stages.io.lineage.check_inputs`). A preshape whose status is not usable
gives a ``contact.json`` with status ``no_preshape`` (exit 0); a solver failure is its status.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from stages.errors import InputError
from stages.io.lineage import PLAN_INPUTS, check_inputs
from stages.io.manifest import write_manifest
from stages.io.run_files import (
    CONTACT_FILE,
    CONTACT_SCHEMA,
    PRESHAPE_FILE,
    read_contact,
    read_preshape,
    read_scene,
    write_json_file,
)
from stages.planning.sdf_sources import SDF_SOURCES, TABLE_CLEARANCE, build_sdf

log = logging.getLogger(__name__)

EXECUTABLE_PRESHAPES = ("ok", "table_collision")
"""Preshape statuses the contact planner plans from (a table collision is found at execution,
as on the paper's robot)."""
ALPHAS = ("inverse_square", "zero")
"""Values of ``--alpha`` (:attr:`stages.planning.contact.ContactOptions.alpha`)."""


@dataclass(frozen=True)
class PlanContactConfig:
    """One contact plan."""

    run: Path
    """Run folder with ``scene.json`` and ``preshape.json``; ``contact.json`` is written here."""
    sdf: str = "pointsdf"
    """SDF^ the contacts are planned on (:data:`~stages.planning.sdf_sources.SDF_SOURCES`):
    ``pointsdf``, ``visible-mesh`` (a mesh of the visible cloud) or ``true-mesh``."""
    models: Path | None = None
    """Folder with ``pointsdf.pt``; None: the shipped checkpoints."""
    alpha: str = "inverse_square"
    """Eq. 5's angle weight: ``inverse_square`` (1/j², the paper) or ``zero``."""
    polish: bool = True
    """When the solve does not converge, solve with alpha = 0 from its result and from the
    preshape and keep whichever of the three ends with the smallest worst fingertip |SDF^|
    (beyond the paper: the 1/j² schedule alone puts all four tips within 5 mm far less often
    than alpha = 0, measured: docs/experiments/2026-12-14-planning-survey.md; this keeps the paper's
    alignment where it converges and the contacts where it does not)."""
    seed: int = 0
    """Seeds PointSDF's resampling of the cloud to 1000 points."""
    table_clearance: float | None = TABLE_CLEARANCE
    """m; beyond the paper, SDF^ is cut this far above the table so that no fingertip is
    planned onto the object's bottom edge (:class:`stages.geometry.sdf.AboveTableSDF`); None:
    the paper's Eq. 5 on SDF^ alone."""
    link_clearance: bool = False
    """Beyond the paper (opt-in, ``--link-clearance``): keep the distal links, the BioTac base
    and the skin off SDF^ except at the pad
    (:attr:`stages.planning.contact.ContactOptions.link_clearance`). It keeps the links off
    the object and more skins on it after closing, but fewer plans end with every tip within
    5 mm of SDF^ and solves are slower (measured:
    docs/experiments/2026-12-16-grasp-losses.md, ``plan-contact --link-clearance``)."""

    def contact_options(self, alpha: str | None = None):
        """The :class:`~stages.planning.contact.ContactOptions` of this plan's solves (alpha
        schedule ``alpha``, the config's own when None)."""
        from stages.planning.contact import ContactOptions

        return ContactOptions(
            alpha=self.alpha if alpha is None else alpha, link_clearance=self.uses_link_clearance
        )

    def paper_faithful(self) -> PlanContactConfig:
        """This plan with the paper's Eq. 5 on SDF^ alone: no table cut, no link clearance."""
        return replace(self, table_clearance=None, link_clearance=False)

    @property
    def uses_link_clearance(self) -> bool:
        """Whether the solves keep the links off SDF^."""
        return bool(self.link_clearance)


def replan_config(first_run: Path, run: Path, models: Path | None, seed: int) -> PlanContactConfig:
    """The config that plans contacts in run folder ``run`` with ``seed`` as they were planned
    in ``first_run``: the config its ``contact.json`` manifest records, every option kept
    (``models`` replaces the recorded folder when given); for a folder without a manifest
    (older than manifests, or written by another stage), the SDF^ source ``contact.json``
    names and the defaults otherwise."""
    from stages.config import config_from_record
    from stages.io.manifest import recorded_config

    changes: dict = {"run": run, "seed": seed}
    if models is not None:
        changes["models"] = models
    recorded = recorded_config(Path(first_run) / CONTACT_FILE, "plan-contact")
    if recorded is not None:
        config = config_from_record(PlanContactConfig, recorded, where="contact manifest")
        return replace(config, **changes)
    sdf = read_contact(first_run).get("sdf") or PlanContactConfig.sdf
    return PlanContactConfig(sdf=sdf, **changes)


def _validate(config: PlanContactConfig) -> None:
    """InputError (one line) for an unknown SDF^ source or alpha schedule."""
    if config.sdf not in SDF_SOURCES:
        raise InputError(f"--sdf must be one of {', '.join(SDF_SOURCES)}, got {config.sdf!r}")
    if config.alpha not in ALPHAS:
        raise InputError(f"--alpha must be one of {', '.join(ALPHAS)}, got {config.alpha!r}")


def _preshape_hand(preshape: dict, run_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """The preshape's hand joints q (16,) rad and palm pose (4, 4) world; InputError (one
    line) when either is missing or malformed."""
    try:
        q0 = np.asarray(preshape["q_hand"], dtype=float)
        T_world_palm = np.asarray(preshape["T_world_palm"], dtype=float)
    except (KeyError, TypeError, ValueError):
        q0 = T_world_palm = np.zeros(0)
    if (
        q0.shape != (16,)
        or T_world_palm.shape != (4, 4)
        or not (np.isfinite(q0).all() and np.isfinite(T_world_palm).all())
    ):
        raise InputError(f"{run_dir}/preshape.json: q_hand or T_world_palm is malformed")
    return q0, T_world_palm


def _solve(config: PlanContactConfig, q0: np.ndarray, T_world_palm: np.ndarray, sdf):
    """Eq. 5 from the preshape, polished with alpha = 0 when it does not converge
    (:attr:`PlanContactConfig.polish`): ``(result, first solve's summary, polished)``."""
    from stages.planning.contact import solve_contact
    from stages.robot.self_collision import HandSelfCollision

    with HandSelfCollision() as self_collision:
        result = solve_contact(
            q0,
            T_world_palm,
            sdf,
            config.contact_options(),
            self_collision=self_collision,
        )
        first = {
            "status": str(result.status),
            "iterations": int(result.iterations),
            "worst_tip_sdf": float(np.abs(result.sdf_at_fingertips).max()),
        }
        polished = config.polish and str(result.status) != "converged"
        if polished:  # alpha = 0 from the unconverged result and from the preshape: best
            zero = config.contact_options("zero")
            tries = [
                solve_contact(start, T_world_palm, sdf, zero, self_collision=self_collision)
                for start in (result.q, q0)
            ]
            result = min([result, *tries], key=lambda r: float(np.abs(r.sdf_at_fingertips).max()))
    return result, first, polished


def _solution_record(result, sdf, q0: np.ndarray, first: dict, polished: bool) -> dict:
    """``contact.json``'s fields of a solve: opposition, status, joints, contacts, residual."""
    from stages.planning.opposition import opposition_angle

    tips = np.asarray(result.fingertip_points, dtype=float)
    record: dict = {"opposition_deg": opposition_angle(tips, sdf.query(tips).gradients)}
    record.update(
        status=str(result.status),
        message=result.message,
        q_preshape=q0.tolist(),
        q_target=result.q.tolist(),
        contact_points=result.points.tolist(),
        fingertip_points=result.fingertip_points.tolist(),
        fingertip_normals=result.fingertip_normals.tolist(),
        sdf_at_fingertips=result.sdf_at_fingertips.tolist(),
        residual=float(result.residual),
        link_gap=result.as_dict()["link_gap"],
        iterations=int(result.iterations),
        first_solve=first,
        polished=polished,
    )
    return record


def run(config: PlanContactConfig) -> dict:
    """Plan and write ``contact.json``; returns its record."""
    _validate(config)
    run_dir = Path(config.run)
    t0 = time.perf_counter()
    scene = read_scene(run_dir)
    preshape = read_preshape(run_dir)
    # the preshape must have been planned on this folder's scene (not one written over it)
    check_inputs(run_dir, PRESHAPE_FILE, PLAN_INPUTS[PRESHAPE_FILE])
    if not isinstance(preshape.get("status"), str):
        raise InputError(f"{run_dir}/preshape.json: no status")
    record: dict = {
        "sdf": config.sdf,
        "alpha": config.alpha,
        "preshape_status": preshape["status"],
        "table_clearance": config.table_clearance,
        "link_clearance": config.uses_link_clearance,
    }
    inputs = {"scene": run_dir / "scene.json", "preshape": run_dir / "preshape.json"}
    if preshape["status"] not in EXECUTABLE_PRESHAPES:
        record.update(status="no_preshape", timing={"total": time.perf_counter() - t0})
    else:
        q0, T_world_palm = _preshape_hand(preshape, run_dir)
        sdf, sdf_inputs = build_sdf(
            config.sdf, scene, run_dir, config.models, config.seed, config.table_clearance
        )
        inputs.update(sdf_inputs)
        t1 = time.perf_counter()
        result, first, polished = _solve(config, q0, T_world_palm, sdf)
        solve_time = time.perf_counter() - t1
        record.update(_solution_record(result, sdf, q0, first, polished))
        record["timing"] = {
            "build_sdf": t1 - t0,
            "solve": solve_time,
            "total": time.perf_counter() - t0,
        }
    path = write_json_file(run_dir / CONTACT_FILE, CONTACT_SCHEMA, record)
    write_manifest(path, "plan-contact", config, inputs, config.seed)
    return record
