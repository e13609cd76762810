"""One data-collection grasp trial (paper §V-A): heuristic preshape, Eq. 5 on the true mesh
(cut 15 mm above the table, as plan-contact's SDF^), then the one episode engine
(:func:`stages.episode.engine.run_episode`) with the paper's collection closing: the plan open
loop, no touch sensing (controller ``b5``), and ``execute``'s default squeeze, lift, hold and
judge. A label is therefore exactly what ``vtgrasp execute --controller b5`` gives that plan.

The trial is a pure function of ``(object, yaw, seed, config)`` so that ``collect`` can run it in
a process pool or on Ray and get identical records. Expected failures (no reachable preshape,
the solver fails, the object slips) are part of the record, never exceptions.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from stages.episode.config import EpisodeConfig
from stages.errors import PerceptionFailure
from stages.planning.heuristic_preshape import HeuristicConfig, draws_backed_off

log = logging.getLogger(__name__)

CLOUD_POINTS = 1000  # fixed size of the stored partial cloud (PointSDF's input size)
COLLECTION_CONTROLLER = "b5"
"""The paper collects "using the true mesh of the object and no tactile feedback" (§V-A): the
contact plan is executed open loop."""


@dataclass(frozen=True)
class TrialConfig:
    """Planning settings of a trial and the episode that executes it."""

    preshape_attempts: int = 64
    """Heuristic preshapes drawn; those that keep the hand above the table go to IK."""
    ik_batch: int = 16
    """At most this many of them (each with its back-offs) are solved for (batched IK)."""
    clearance: float = 0.004
    """m; the preshape must keep the robot this far from the table and the object."""
    back_offs: tuple[float, ...] = (0.0,)
    """m; each drawn preshape is also tried backed off this far along its approach, in this
    order (the first feasible is used). ``(0.0,)``: Lu et al.'s standoffs only, where side
    draws seldom clear the object (their distal links are in it at the 3 cm standoff)."""
    heuristic: HeuristicConfig = field(default_factory=HeuristicConfig)
    episode: EpisodeConfig = field(
        default_factory=lambda: EpisodeConfig(controller=COLLECTION_CONTROLLER)
    )
    """How the plan is executed (no h_c gate in collection)."""
    snapshots: bool = False
    """Also return pictures after closing and after the hold (``record["snapshots"]``)."""


def run_trial(
    object_set: str,
    object_name: str,
    yaw: float,
    seed: int,
    config: TrialConfig | None = None,
    sim=None,
) -> dict:
    """Run one trial; returns a flat record (numpy arrays and scalars, see ``stages.collect``).

    ``yaw`` rad about world z; ``seed`` drives the depth noise, the preshape sampler, IK and
    the BioTac noise; ``sim``: the :class:`stages.sim.config.SimConfig` (None: defaults).
    """
    from stages.episode.engine import run_episode
    from stages.episode.scene import place_object
    from stages.objects.registry import get_object
    from stages.robot.kinematics import shared_robot_kinematics
    from stages.robot.self_collision import HandSelfCollision
    from stages.sim.world import World

    cfg = config or TrialConfig()
    rng = np.random.default_rng(seed)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    model = get_object(object_set, object_name)
    record: dict = {
        "object_set": object_set,
        "object_name": model.name,
        "yaw": yaw,
        "seed": seed,
        "status": "ok",
        "label": 0,
    }
    with World(sim, robot="full", seed=seed) as world, HandSelfCollision() as self_collision:
        spawned, _ = place_object(world, model, yaw)
        T_world_obj = spawned.pose_world_obj()
        mesh_world = model.surface_mesh().apply_transform(T_world_obj)
        perception = _perceive(world, model, T_world_obj, mesh_world, seed, record)
        if perception is None:
            return _finish(record, t0)
        timings["perceive"] = time.perf_counter() - t0

        # 1. a reachable, collision-free heuristic preshape on the perceived bounding box
        kin = shared_robot_kinematics()
        preshape, q_arm = _heuristic_preshape(
            world, spawned, perception, kin, self_collision, rng, cfg
        )
        timings["preshape"] = time.perf_counter() - t0 - timings["perceive"]
        if preshape is None:
            record.update(status="no_preshape", timing=timings)
            return _finish(record, t0)
        _record_preshape(record, perception, preshape, q_arm)

        # 2. Eq. 5 with alpha = 0 on the true mesh
        t1 = time.perf_counter()
        table_z = world.config.table.top_z
        contact, planned_on = _contact_on_true_mesh(mesh_world, table_z, preshape, self_collision)
        timings["contact"] = time.perf_counter() - t1
        record.update(
            solver_status=str(contact.status),
            q_contact=contact.q,
            solver_iterations=contact.iterations,
        )

        # 3. the episode
        t2 = time.perf_counter()
        plan = _episode_plan(model, T_world_obj, table_z, preshape, q_arm, contact)
        episode = run_episode(
            world, spawned, plan, _episode_config(cfg), kinematics=kin, grip_sdf=planned_on
        )
    _record_episode(record, episode, cfg)
    timings["execute"] = time.perf_counter() - t2
    record["timing"] = timings
    return _finish(record, t0)


def _perceive(world, model, T_world_obj, mesh_world, seed: int, record: dict):
    """The trial's one depth view of the placed object, perceived as plan-preshape perceives
    it; the perception (None when it finds no object, with ``record``'s status set). Adds the
    object's true pose ``T_world_obj`` and perceived pose, its size, the resampled cloud and
    both voxel grids (the full one of ``mesh_world``, the true surface in the world) to
    ``record``."""
    from stages.perception.perceive import perceive
    from stages.sim.camera import CameraConfig, render

    sim = world.config
    target = np.array([*sim.object_xy, sim.table.top_z + 0.5 * model.height])
    frame = render(world.client, CameraConfig.looking_at(target, seed=seed))
    try:
        perception = perceive(
            frame.depth, frame.intrinsics, frame.T_world_camera, expected_object_xyz=target
        )
    except PerceptionFailure as failure:
        record.update(status="no_object", message=str(failure))
        return None
    record.update(
        T_world_object_true=T_world_obj,
        T_world_object=perception.T_world_object,
        size=perception.size,
        cloud=perception.resampled_object_cloud(CLOUD_POINTS, seed=seed),
        voxels=perception.voxels.astype(np.uint8),
        voxels_full=perception.full_voxels(mesh_world, mesh_frame="world").astype(np.uint8),
    )
    return perception


def _heuristic_preshape(world, spawned, perception, kin, self_collision, rng, cfg: TrialConfig):
    """``(candidate, q_arm (7,))`` of the first heuristic preshape on the perceived box that
    keeps the hand above the table and free of itself, that IK reaches with a reachable lift
    and whose robot is clear of the table and the object (:func:`_first_feasible`); ``(None,
    None)`` when none is. Draws ``cfg.preshape_attempts`` (with their back-offs) from ``rng``,
    then one IK seed when any candidate is left."""
    from stages.robot.arm_ik import ArmIK
    from stages.robot.lift import plan_lift

    sim = world.config
    ik = ArmIK(kin, restarts=12)
    obstacles = [world.table, *spawned.body_ids]
    # candidates that keep the hand above the table and free of itself, then batched IK for
    # them; the first reachable one clear of the table and object is used
    table_floor = sim.table.top_z + cfg.clearance
    drawn = draws_backed_off(
        perception.T_world_object,
        perception.size,
        rng,
        cfg.preshape_attempts,
        cfg.back_offs,
        cfg.heuristic,
    )
    lowest = kin.hand.lowest_link_origins(
        np.stack([c.q_hand for c in drawn]),
        np.stack([c.T_world_palm for c in drawn]),
    )
    candidates = []
    for candidate, z in zip(drawn, lowest, strict=True):
        if len(candidates) == cfg.ik_batch * len(cfg.back_offs):
            break
        if z >= table_floor and self_collision.check(candidate.q_hand).free:
            candidates.append(candidate)

    def lift_reachable(q: np.ndarray) -> np.ndarray:
        return plan_lift(q, cfg.episode.lift_height, kin).reachable

    def clear(candidate, q: np.ndarray) -> bool:
        world.reset_joints(candidate.q_hand, q)
        return world.robot_clear(obstacles, cfg.clearance)

    if not candidates:
        return None, None
    seed_ik = int(rng.integers(1 << 31))
    return _first_feasible(candidates, ik, seed_ik, lift_reachable, clear)


def _record_preshape(record: dict, perception, preshape, q_arm: np.ndarray) -> None:
    """Add the chosen preshape (palm pose in the world and in the perceived object frame, hand
    joints, approach) and its arm joints ``q_arm`` (7,) to ``record``."""
    record.update(
        T_world_palm=preshape.T_world_palm,
        T_object_palm=np.linalg.inv(perception.T_world_object) @ preshape.T_world_palm,
        q_preshape=preshape.q_hand,
        q_arm=q_arm,
        approach=preshape.approach,
    )


def _contact_on_true_mesh(mesh_world, table_z: float, preshape, self_collision):
    """``(contact, SDF)``: Eq. 5 with alpha = 0 from ``preshape`` on the object's true surface
    ``mesh_world``, cut ``TABLE_CLEARANCE`` above the table top ``table_z`` (m) as plan-contact
    cuts SDF^ (uncut, the true mesh drew all four tips of low objects onto the bottom edge),
    and that cut SDF."""
    from stages.geometry.sdf import AboveTableSDF, MeshSDF
    from stages.planning.contact import ContactOptions, solve_contact
    from stages.planning.sdf_sources import TABLE_CLEARANCE

    planned_on = AboveTableSDF(MeshSDF(mesh_world), table_z, TABLE_CLEARANCE)
    contact = solve_contact(
        preshape.q_hand,
        preshape.T_world_palm,
        planned_on,
        ContactOptions(alpha="zero"),
        self_collision=self_collision,
    )
    return contact, planned_on


def _episode_plan(model, T_world_obj, table_z: float, preshape, q_arm, contact):
    """The :class:`~stages.episode.engine.EpisodePlan` of the trial: the robot stands at the
    preshape (placed there, clear of everything: the arm path does not change the grasp; the
    planning stages plan it with RRT-Connect); the grip is given the true object's centre and
    volume for the perceived ones."""
    from stages.episode.engine import EpisodePlan

    return EpisodePlan(
        preshape.q_hand,
        q_arm[None, :],
        contact.q,
        preshape.T_world_palm,
        contact.points,
        table_z=table_z,
        perceived_centre=T_world_obj[:3, :3] @ np.mean(model.bounds, axis=0) + T_world_obj[:3, 3],
        perceived_volume=float(np.prod(model.extents)),
    )


def _episode_config(cfg: TrialConfig) -> EpisodeConfig:
    """``cfg.episode``, with pictures after closing and after the hold when ``cfg.snapshots``."""
    if not cfg.snapshots:
        return cfg.episode
    from dataclasses import replace

    return replace(cfg.episode, snapshots=("closed", "lifted"))


def _record_episode(record: dict, episode, cfg: TrialConfig) -> None:
    """Add the episode's final joints, true touching tips after the squeeze, lift reach and
    height, label and status to ``record`` (status ``lift_unreachable`` when the lift was)."""
    outcome = episode.record
    lift = outcome.get("lift", {})
    record.update(
        q_final=episode.q_final,
        tips_in_contact=outcome.get("fingertips_in_contact", {}).get("after_squeeze_true", 0),
        lift_reachable=bool(lift.get("reachable", False)),
        lifted_height=float(lift.get("lowest_point_m", 0.0)),
        label=int(outcome["success"]),
        episode_status=outcome["status"],
    )
    if outcome["status"] == "lift_unreachable":
        record["status"] = "lift_unreachable"
    if cfg.snapshots:
        record["snapshots"] = episode.pictures


IK_FIRST_CHUNK = 4
"""Candidates solved in the first IK batch; the rest only when none of these is feasible (IK
and lift rows are independent: the same answers either way). The first feasible candidate is
usually among the first few; a pose that is not reached keeps its starts iterating to the
last iteration, so an IK batch costs about the same for 2 poses as for 16 unless all converge
(measured: docs/design-measurements.md, "IK_FIRST_CHUNK")."""


def _first_feasible(candidates, ik, seed: int, lift_reachable, clear):
    """``(candidate, q_arm (7,))`` of the first of ``candidates`` (in order) that IK reaches,
    whose lift is reachable (``lift_reachable``: (K, 7) -> (K,) bool) and that is clear of the
    scene (``clear(candidate, q_arm) -> bool``); ``(None, None)`` when none is.

    Solved in chunks (:data:`IK_FIRST_CHUNK`, then the rest), lifts planned for the chunk's
    reached candidates: every IK start is drawn from ``seed`` for each chunk alike, each pose is
    solved on its own rows and each lift on its own row, so the answer (and the sequence of
    ``clear`` calls, which pose the robot) is the one of one IK batch and one lift batch of all
    of them.
    """
    for begin, end in ((0, IK_FIRST_CHUNK), (IK_FIRST_CHUNK, len(candidates))):
        chunk = candidates[begin:end]
        if not chunk:
            break
        solutions = ik.solve(
            np.stack([c.T_world_palm for c in chunk]), seed=seed, q_preferred=np.zeros(7)
        )
        reached = np.flatnonzero(solutions.reachable)
        if not len(reached):
            continue
        # the lift must be executable too (as plan-preshape checks)
        lifts = lift_reachable(solutions.q_arm[reached])
        for k, lift_ok in zip(reached, lifts, strict=True):
            if lift_ok and clear(chunk[k], solutions.q_arm[k]):
                return chunk[k], solutions.q_arm[k]
    return None, None


def _finish(record: dict, t0: float) -> dict:
    record.setdefault("timing", {})["total"] = time.perf_counter() - t0
    log.debug(
        "trial %s seed %d: %s label %d",
        record["object_name"],
        record["seed"],
        record["status"],
        record["label"],
    )
    return record
