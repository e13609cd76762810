"""One data-collection grasp trial (paper §V-A): heuristic preshape, Eq. 5 on the true mesh
(cut 15 mm above the table, as plan-contact's SDF^), close, squeeze, lift, label. No touch
sensing, as in the paper's data collection.

The trial is a pure function of ``(object, yaw, seed, config)`` so that ``collect`` can run it in
a process pool or on Ray and get identical records. Expected failures (no reachable preshape,
the solver fails, the object slips) are part of the record, never exceptions.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from stages.errors import PerceptionFailure
from stages.planning.heuristic_preshape import HeuristicConfig, sample_preshape
from stages.robot.description import hand_joint_limits
from stages.robot.lift import LIFT_HEIGHT, plan_lift, smoothstep_along

log = logging.getLogger(__name__)

CLOUD_POINTS = 1000  # fixed size of the stored partial cloud (PointSDF's input size)
SQUEEZE_JOINTS = (1, 2, 3, 5, 6, 7, 9, 10, 11, 14, 15)
"""Joints the squeeze closes further: all but the first of each finger, the last two of the
thumb (paper §IV-C's heuristic; data collection uses +0.2 rad on the same joints)."""


@dataclass(frozen=True)
class TrialConfig:
    """Timing and thresholds of a trial."""

    preshape_attempts: int = 64
    """Heuristic preshapes drawn; those that keep the hand above the table go to IK."""
    ik_batch: int = 16
    """At most this many of them are solved for (one batched IK)."""
    clearance: float = 0.004
    """m; the preshape must keep the robot this far from the table and the object."""
    close_time: float = 1.0
    """s; all fingers move from the preshape to the contact plan in this time (equal duration)."""
    squeeze: float = 0.2
    """rad added to ``SQUEEZE_JOINTS`` after closing (paper §V-A)."""
    squeeze_time: float = 0.3
    lift_height: float = LIFT_HEIGHT
    """m, straight up (paper §V-D)."""
    lift_time: float = 1.5
    hold_time: float = 1.0
    success_height: float = 0.05
    """m; success if the object's lowest point is this far above the table after the hold
    (Lu et al.'s simulation rule) and it still touches the hand."""
    heuristic: HeuristicConfig = field(default_factory=HeuristicConfig)
    snapshots: bool = False
    """Also return small pictures after closing and after the hold (``record["snapshots"]``)."""


def _ramp(world, q_from_hand, q_to_hand, duration: float, q_arm_from=None, q_arm_to=None):
    """Command straight joint-space lines at the control rate; all joints arrive together."""
    steps = max(1, round(duration * world.config.control_rate_hz))
    for k in range(1, steps + 1):
        s = k / steps
        s = s * s * (3 - 2 * s)  # smoothstep: zero velocity at both ends
        q_hand = None if q_to_hand is None else q_from_hand + s * (q_to_hand - q_from_hand)
        q_arm = None if q_arm_to is None else q_arm_from + s * (q_arm_to - q_arm_from)
        world.command(q_hand, q_arm)
        world.control_step()


def _follow(world, q_arm_path: np.ndarray, duration: float) -> None:
    """Command the arm along waypoints ``q_arm_path`` (N, 7) rad in ``duration`` s
    (:func:`smoothstep_along`); the hand keeps its last command."""
    steps = max(1, round(duration * world.config.control_rate_hz))
    for q_arm in smoothstep_along(q_arm_path, steps):
        world.command(None, q_arm)
        world.control_step()


def _hold(world, duration: float) -> None:
    for _ in range(round(duration * world.config.control_rate_hz)):
        world.control_step()


def _snapshot(world, target: np.ndarray) -> np.ndarray:
    """(240, 320, 3) uint8 picture of the grasp region (a fixed view from the front-left, above,
    aimed 8 cm above ``target`` so that both the closed hand and the lifted object are in it)."""
    from stages.sim.camera import CameraConfig, look_at, render

    aim = target + np.array([0.0, 0.0, 0.08])
    T = look_at(aim + np.array([0.45, 0.4, 0.2]), aim)
    config = CameraConfig(width=320, height=240, T_world_camera=tuple(map(tuple, T)), noise=False)
    return render(world.client, config).rgb


def _tips_in_contact(world, bodies) -> int:
    """Number of BioTac skins (0-4) touching any of ``bodies`` now."""
    import pybullet as p

    from stages.robot.description import SKIN_LINKS

    return sum(
        any(
            p.getContactPoints(
                world.robot, body, linkIndexA=world.link_index[skin], physicsClientId=world.client
            )
            for body in bodies
        )
        for skin in SKIN_LINKS
    )


def _touching(world, bodies) -> bool:
    import pybullet as p

    return any(
        p.getContactPoints(world.robot, body, physicsClientId=world.client) for body in bodies
    )


def run_trial(
    object_set: str, object_name: str, yaw: float, seed: int, config: TrialConfig | None = None
) -> dict:
    """Run one trial; returns a flat record (numpy arrays and scalars, see ``stages.collect``).

    ``yaw`` rad about world z; ``seed`` drives the depth noise, the preshape sampler and IK.
    """
    from stages.objects.registry import get_object
    from stages.perception.perceive import perceive
    from stages.planning.contact import ContactOptions, solve_contact
    from stages.planning.sdf import AboveTableSDF, MeshSDF
    from stages.planning.sdf_sources import TABLE_CLEARANCE
    from stages.robot.arm_ik import ArmIK
    from stages.robot.kinematics import RobotKinematics
    from stages.robot.self_collision import HandSelfCollision
    from stages.sim.camera import CameraConfig, render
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
    with World(robot="full", seed=seed) as world, HandSelfCollision() as self_collision:
        sim = world.config
        world.reset_joints(q_hand=None, q_arm=np.zeros(7))
        spawned = model.spawn(
            world.client, model.resting_position(sim.object_xy, sim.table.top_z), yaw
        )
        world.settle(spawned.body_id)
        T_world_obj = spawned.pose_world_obj()
        target = np.array([*sim.object_xy, sim.table.top_z + 0.5 * model.height])
        frame = render(world.client, CameraConfig.looking_at(target, seed=seed))
        try:
            perception = perceive(
                frame.depth, frame.intrinsics, frame.T_world_camera, expected_object_xyz=target
            )
        except PerceptionFailure as failure:
            record.update(status="no_object", message=str(failure))
            return _finish(record, t0)
        mesh_world = model.surface_mesh().apply_transform(T_world_obj)
        record.update(
            T_world_object_true=T_world_obj,
            T_world_object=perception.T_world_object,
            size=perception.size,
            cloud=perception.resampled_object_cloud(CLOUD_POINTS, seed=seed),
            voxels=perception.voxels.astype(np.uint8),
            voxels_full=perception.full_voxels(mesh_world, mesh_frame="world").astype(np.uint8),
        )
        timings["perceive"] = time.perf_counter() - t0

        # 1. a reachable, collision-free heuristic preshape on the perceived bounding box
        kin = RobotKinematics()
        hand_kin = kin.hand
        ik = ArmIK(kin, restarts=12)
        obstacles = [world.table, *spawned.body_ids]
        # candidates that keep the hand above the table and free of itself, then one batched
        # IK for all of them; the first reachable one clear of the table and object is used
        table_floor = sim.table.top_z + cfg.clearance
        candidates = [
            c
            for c in (
                sample_preshape(perception.T_world_object, perception.size, rng, cfg.heuristic)
                for _ in range(cfg.preshape_attempts)
            )
            if hand_kin.lowest_link_origin(c.q_hand, c.T_world_palm) >= table_floor
            and self_collision.check(c.q_hand).free
        ][: cfg.ik_batch]
        preshape = q_arm = None
        if candidates:
            solutions = ik.solve(
                np.stack([c.T_world_palm for c in candidates]),
                seed=int(rng.integers(1 << 31)),
                q_preferred=np.zeros(7),
            )
            # the lift must be executable too (as plan-preshape checks)
            lifts = plan_lift(solutions.q_arm, cfg.lift_height, kin)
            for k, candidate in enumerate(candidates):
                if not (solutions.reachable[k] and lifts.reachable[k]):
                    continue
                world.reset_joints(candidate.q_hand, solutions.q_arm[k])
                if world.robot_clear(obstacles, cfg.clearance):
                    preshape, q_arm = candidate, solutions.q_arm[k]
                    break
        timings["preshape"] = time.perf_counter() - t0 - timings["perceive"]
        if preshape is None:
            record.update(status="no_preshape", timing=timings)
            return _finish(record, t0)
        record.update(
            T_world_palm=preshape.T_world_palm,
            T_object_palm=np.linalg.inv(perception.T_world_object) @ preshape.T_world_palm,
            q_preshape=preshape.q_hand,
            q_arm=q_arm,
            approach=preshape.approach,
        )
        # the robot now stands at the preshape (placed there, clear of everything: the arm
        # path does not change the grasp; the planning stages plan it with RRT-Connect)

        # 2. Eq. 5 with alpha = 0 on the true mesh
        t1 = time.perf_counter()
        # cut 15 mm above the table as plan-contact does: uncut, the true mesh drew all four
        # tips of low objects onto the bottom edge, the skins on the table
        contact = solve_contact(
            preshape.q_hand,
            preshape.T_world_palm,
            AboveTableSDF(MeshSDF(mesh_world), sim.table.top_z, TABLE_CLEARANCE),
            ContactOptions(alpha="zero"),
            self_collision=self_collision,
        )
        timings["contact"] = time.perf_counter() - t1
        record.update(
            solver_status=str(contact.status),
            q_contact=contact.q,
            solver_iterations=contact.iterations,
        )

        # 3. close, squeeze, lift, hold
        t2 = time.perf_counter()
        _ramp(world, preshape.q_hand, contact.q, cfg.close_time)
        q_squeeze = contact.q.copy()
        q_squeeze[list(SQUEEZE_JOINTS)] += cfg.squeeze
        q_squeeze = np.clip(q_squeeze, *hand_joint_limits().T)
        _ramp(world, contact.q, q_squeeze, cfg.squeeze_time)
        record["q_final"] = world.hand_joint_positions()
        record["tips_in_contact"] = _tips_in_contact(world, spawned.body_ids)
        snapshots = {}
        if cfg.snapshots:
            snapshots["closed"] = _snapshot(world, target)
        # straight up along a Cartesian line from the measured arm configuration
        lift = plan_lift(world.arm_joint_positions(), cfg.lift_height, kin)
        if lift.reachable[0]:  # an unreachable lift is recorded, not attempted
            _follow(world, lift.q_arm[0], cfg.lift_time)
        _hold(world, cfg.hold_time)
        if cfg.snapshots:
            snapshots["lifted"] = _snapshot(world, target)
            record["snapshots"] = snapshots
        lowest = spawned.bounds_world()[0, 2] - sim.table.top_z
        touching = _touching(world, spawned.body_ids)
        record.update(
            lift_reachable=bool(lift.reachable[0]),
            lifted_height=float(lowest),
            label=int(lowest >= cfg.success_height and touching),
        )
        if not lift.reachable[0]:
            record["status"] = "lift_unreachable"
        timings["execute"] = time.perf_counter() - t2
        record["timing"] = timings
    return _finish(record, t0)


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


def yaw_for(index: int, seed: int) -> float:
    """Deterministic random yaw (rad) of trial ``index``."""
    return float(np.random.default_rng([seed, index, 7]).uniform(-math.pi, math.pi))
