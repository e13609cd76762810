"""An oracle plan for a scene: the data-collection planner (paper §V-A) on the TRUE object.

Heuristic bounding-box preshape (:mod:`stages.planning.heuristic_preshape`) on the true object
box, arm IK, a robot-clearance check in a world holding the object, and Eq. 5 on the true mesh
(:mod:`stages.planning.contact`). The result is a ``preshape.json`` / ``contact.json`` pair in the
run-folder schema (:mod:`stages.io.run_files`), so that ``execute`` can run without the learned
planners: test fixtures, the controller experiments, and upper bounds in ``evaluate``.

The arm path is two waypoints: the arm configuration of the palm ``retreat`` m back along its
approach axis, then the preshape (a straight joint-space approach; not an RRT-Connect plan).
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass, field

import numpy as np

from stages.io.grasp_dataset import PRESHAPE_JOINT_INDICES
from stages.planning.heuristic_preshape import HeuristicConfig, backed_off, sample_preshape


@dataclass(frozen=True)
class OracleConfig:
    """Settings of the oracle planner."""

    attempts: int = 64
    """Heuristic preshapes drawn; the first that passes every check is used."""
    ik_batch: int = 16
    clearance: float = 0.004
    """m the robot must keep from the table and the object at the preshape."""
    retreat: float = 0.08
    """m the first arm waypoint backs the palm off along its approach (palm -x)."""
    approach: str | None = None
    """``"top"`` or ``"side"`` to keep only that approach; None for both."""
    link_clearance: bool = False
    """Eq. 5 keeps the distal links, the BioTac base and the skin off the true mesh except at
    the pad (:attr:`stages.planning.contact.ContactOptions.link_clearance`)."""
    table_clearance: float | None = None
    """m; the true mesh cut this far above the table for Eq. 5 (as ``plan-contact`` cuts SDF^;
    None: uncut)."""
    back_offs: tuple[float, ...] = (0.0,)
    """m; each drawn preshape is also tried with its palm this much further back along its
    approach (palm -x), nearest first: the heuristic's 3 cm side standoff puts the distal
    links into most objects (of 32 side draws on the soft scrub, none cleared it)."""
    choose: int = 1
    """Feasible candidates whose contacts are planned (Eq. 5 on the true mesh); of them the one
    whose contacts hold the most weight at the object's true centre of mass is kept
    (:func:`stages.geometry.gravity_hold.liftable_weight`, planning friction and torsion);
    1: the first feasible one, as data collection takes it."""
    holding_rounds: int = 3
    """Rounds of ``choose`` feasible candidates tried while none of their contacts holds any
    weight (the first round is the first batch's, as data collection draws them); after
    that the scene has ``no_holding_plan``."""
    heuristic: HeuristicConfig = field(default_factory=HeuristicConfig)


def plan_oracle(
    world, spawned, model, seed: int, config: OracleConfig | None = None
) -> tuple[dict, dict]:
    """Plan a grasp of ``spawned`` (a settled :class:`SpawnedObject` of ``model`` in ``world``,
    a full-robot :class:`stages.sim.world.World`).

    Returns ``(preshape_record, contact_record)`` without their ``schema`` key (write them with
    :func:`stages.io.run_files.write_json_file`). ``preshape_record["status"]`` is ``ok`` or
    ``no_preshape``; the contact record's status is the solver's (or ``no_preshape``). The
    world's robot is left where it was (joints restored).
    """
    from stages.planning.contact import ContactOptions, solve_contact
    from stages.robot.arm_ik import ArmIK
    from stages.robot.kinematics import shared_robot_kinematics
    from stages.robot.self_collision import HandSelfCollision

    cfg = config or OracleConfig()
    rng = np.random.default_rng(seed)
    T_world_obj = spawned.pose_world_obj()
    kin = shared_robot_kinematics()
    ik = ArmIK(kin, restarts=12)
    # the robot base frame stands at (0, 0, table top) (World loads it there); the base's
    # link_pose is its inertial frame, not the URDF frame (probe pitfall 5)
    T_world_base = np.eye(4)
    T_world_base[2, 3] = world.config.table.top_z
    q_hand0, q_arm0 = world.hand_joint_positions(), world.arm_joint_positions()
    with HandSelfCollision() as self_collision:
        candidates = _Candidates(
            world, spawned, model, cfg, rng, kin, ik, self_collision, T_world_obj, T_world_base
        )
        true_sdf, planned_on = _true_mesh_sdfs(model, T_world_obj, world.config.table.top_z, cfg)
        options = ContactOptions(link_clearance=cfg.link_clearance)

        def plan(c):
            return solve_contact(
                c.q_hand, c.T_world_palm, planned_on, options, self_collision=self_collision
            )

        first = candidates.feasible_in(candidates.next_batch())
        later = itertools.chain(first, candidates.stream())
        centre = _centre_of_mass(spawned)
        restore = functools.partial(world.reset_joints, q_hand0, q_arm0)
        chosen, q_arm, contact, weights, seen = _holding_plan(
            first, later, plan, true_sdf, centre, cfg, restore
        )
        restore()
        if chosen is None:
            status = "no_holding_plan" if seen else "no_preshape"
            record = {"status": status, "method": "oracle"}
            if weights:
                record["liftable_weights"] = [float(w) for w in weights]
            return record, {"status": status, "sdf": "true-mesh"}
        arm_path = _arm_path(ik, chosen.T_world_palm, q_arm, T_world_base, cfg.retreat, seed)
    preshape = _preshape_record(chosen, q_arm, arm_path, T_world_obj)
    return preshape, _contact_record(chosen, contact, weights, cfg)


class _Candidates:
    """The oracle's candidates, drawn as needed: heuristic preshapes on the true object box
    (of the drawn ``cfg.approach``), each with its back-offs, kept when the hand is free of
    itself and above the table, then in batches the ones the arm reaches, lifts from and
    keeps clear of the table and the object. Every draw comes from ``rng``: a batch's
    preshapes, then (when the batch's feasible ones are asked for) its IK seed."""

    def __init__(
        self, world, spawned, model, cfg, rng, kin, ik, self_collision, T_world_obj, T_world_base
    ):
        self.world, self.spawned, self.model, self.cfg, self.rng = world, spawned, model, cfg, rng
        self.kin, self.ik, self.self_collision = kin, ik, self_collision
        lo, hi = model.bounds
        self.T_world_box = T_world_obj.copy()
        self.T_world_box[:3, 3] = T_world_obj[:3, :3] @ ((lo + hi) / 2) + T_world_obj[:3, 3]
        self.T_world_base = T_world_base
        self.table_z = world.config.table.top_z
        self._draws = iter(range(cfg.attempts))

    def next_batch(self) -> list:
        """The next up to ``ik_batch`` drawn candidates clear of self-collision and the
        table (a draw's back-offs stay together)."""
        cfg, kin = self.cfg, self.kin
        batch = []
        for _ in self._draws:
            drawn = sample_preshape(self.T_world_box, self.model.extents, self.rng, cfg.heuristic)
            if cfg.approach is not None and drawn.approach != cfg.approach:
                continue
            if not self.self_collision.check(drawn.q_hand).free:
                continue
            for back in cfg.back_offs:
                c = backed_off(drawn, back)
                if (
                    kin.hand.lowest_link_origin(c.q_hand, c.T_world_palm)
                    >= self.table_z + cfg.clearance
                ):
                    batch.append(c)
            if len(batch) >= cfg.ik_batch:
                break
        return batch

    def feasible_in(self, batch: list):
        """The batch's candidates the arm reaches, lifts from and keeps clear, in order, each
        with its arm joints (7,) (a generator: its IK runs when the first is asked for)."""
        from stages.robot.lift import LIFT_HEIGHT, plan_lift

        if not batch:
            return
        world = self.world
        T_base = np.linalg.inv(self.T_world_base) @ np.stack([c.T_world_palm for c in batch])
        solutions = self.ik.solve(
            T_base, seed=int(self.rng.integers(1 << 31)), q_preferred=np.zeros(7)
        )
        lifts = plan_lift(solutions.q_arm, LIFT_HEIGHT, self.kin)  # the lift must follow
        for k, c in enumerate(batch):
            if not (solutions.reachable[k] and lifts.reachable[k]):
                continue
            world.reset_joints(c.q_hand, solutions.q_arm[k])
            if world.robot_clear([world.table, *self.spawned.body_ids], self.cfg.clearance):
                yield c, solutions.q_arm[k]

    def stream(self):
        """The feasible candidates of every further batch, until the draws run out."""
        while True:
            batch = self.next_batch()
            if not batch:
                return
            yield from self.feasible_in(batch)


def _true_mesh_sdfs(model, T_world_obj, table_z: float, cfg: OracleConfig):
    """``(true SDF, SDF Eq. 5 plans on)``: the true mesh at ``T_world_obj``, and it cut
    ``cfg.table_clearance`` above the table top ``table_z`` (m) when that is set (else itself)."""
    from stages.geometry.sdf import MeshSDF

    true_sdf = MeshSDF(model.surface_mesh(), T_world_obj)
    planned_on = true_sdf
    if cfg.table_clearance is not None:
        from stages.geometry.sdf import AboveTableSDF

        planned_on = AboveTableSDF(true_sdf, table_z, cfg.table_clearance)
    return true_sdf, planned_on


def _holding_plan(first, later, plan, true_sdf, centre, cfg: OracleConfig, restore):
    """The candidate whose contacts hold the most weight at the true centre of mass
    ``centre`` (:func:`stages.geometry.gravity_hold.liftable_weight`, planning friction and
    torsion, normals from ``true_sdf``), never one that holds none.

    The first round takes up to ``cfg.choose`` feasible candidates of ``first`` (the first
    batch's); while none of a round's contacts holds any weight, the next round takes as many
    of ``later`` (``first``'s rest, then further batches), for ``cfg.holding_rounds`` rounds.
    ``plan(candidate)`` solves Eq. 5, with the robot put back by ``restore()`` first.
    Returns ``(candidate, q_arm, contact, weights, seen)``: the first three None when no
    round found one, ``weights`` every planned candidate's, ``seen`` how many were planned.
    """
    from stages.geometry.gravity_hold import PLANNING_TORSION, liftable_weight
    from stages.planning.opposition import PLANNING_FRICTION

    weights: list[float] = []
    seen = 0
    for round_ in range(cfg.holding_rounds):
        group = list(itertools.islice(first if round_ == 0 else later, cfg.choose))
        if not group:
            break
        seen += len(group)
        restore()
        plans = [plan(c) for c, _ in group]
        round_weights = [
            liftable_weight(
                solved.points,
                -true_sdf.query(solved.points).gradients,
                centre,
                PLANNING_FRICTION,
                PLANNING_TORSION,
            )
            for solved in plans
        ]
        weights += round_weights
        best = int(np.argmax(round_weights))
        if round_weights[best] > 0.0:  # never a plan whose contacts hold no weight
            (chosen, q_arm), contact = group[best], plans[best]
            return chosen, q_arm, contact, weights, seen
    return None, None, None, weights, seen


def _arm_path(ik, T_world_palm, q_arm, T_world_base, retreat: float, seed: int) -> list:
    """The two-waypoint arm path: the arm joints with the palm ``retreat`` m back along its
    approach axis (palm -x; IK from ``q_arm``), then ``q_arm``; only ``q_arm`` when the
    retreat is out of reach."""
    T_back = T_world_palm.copy()
    T_back[:3, 3] -= retreat * T_world_palm[:3, 0]
    back = ik.solve(np.linalg.inv(T_world_base) @ T_back, seed=seed, q_preferred=q_arm)
    return [back.q_arm[0], q_arm] if back.reachable[0] else [q_arm]


def _preshape_record(chosen, q_arm, arm_path, T_world_obj) -> dict:
    """The ``preshape.json`` record of the chosen candidate (schema key left out)."""
    T_object_palm = np.linalg.inv(T_world_obj) @ chosen.T_world_palm
    return {
        "status": "ok",
        "method": "oracle",
        "approach": chosen.approach,
        "T_world_palm": chosen.T_world_palm.tolist(),
        "T_object_palm": T_object_palm.tolist(),
        "preshape_joints": chosen.q_hand[list(PRESHAPE_JOINT_INDICES)].tolist(),
        "q_hand": chosen.q_hand.tolist(),
        "q_arm": np.asarray(q_arm).tolist(),
        "arm_path": np.asarray(arm_path).tolist(),
    }


def _contact_record(chosen, contact, weights: list[float], cfg: OracleConfig) -> dict:
    """The ``contact.json`` record of the chosen candidate's Eq. 5 plan (schema key left
    out), with every planned candidate's liftable weight."""
    record = {
        "status": str(contact.status),
        "sdf": "true-mesh",
        "q_preshape": chosen.q_hand.tolist(),
        "q_target": contact.q.tolist(),
        "contact_points": contact.points.tolist(),
        "fingertip_points": contact.fingertip_points.tolist(),
        "sdf_at_fingertips": contact.sdf_at_fingertips.tolist(),
        "iterations": int(contact.iterations),
        "timing": {"solve": float(contact.solve_time)},
    }
    if weights:
        record["liftable_weights"] = [float(w) for w in weights]
    if cfg.table_clearance is not None:
        record["table_clearance"] = cfg.table_clearance
    if cfg.link_clearance:
        record["link_clearance"] = True
    return record


def _centre_of_mass(spawned) -> np.ndarray:
    """(3,) m world, the spawned object's centre of mass (mass-weighted over its bodies)."""
    import pybullet as p

    masses = np.array(
        [p.getDynamicsInfo(b, -1, physicsClientId=spawned.client_id)[0] for b in spawned.body_ids]
    )
    centres = np.array([spawned.T_world_com(i)[:3, 3] for i in range(len(spawned.body_ids))])
    return (masses[:, None] * centres).sum(axis=0) / masses.sum()
