"""Speed benchmarks (``make bench`` -> ``runs/bench.json``); deselected from ``make test``.

Each benchmark times one call of a pipeline piece on this machine; pytest-benchmark reports
min / median / max and writes them as JSON.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from stages.geometry.sdf import MeshSDF
from stages.planning.contact import ContactOptions, ContactSolver
from stages.planning.heuristic_preshape import sample_preshape
from stages.robot.arm_ik import ArmIK
from stages.robot.kinematics import HandKinematics, RobotKinematics
from stages.robot.self_collision import HandSelfCollision

pytestmark = pytest.mark.bench


def test_fingertips_and_jacobians_batch_256(benchmark):
    hand = HandKinematics()
    q = hand.lower + (hand.upper - hand.lower) * torch.rand(256, 16, dtype=hand.dtype)
    benchmark(lambda: (hand.fingertips(q), hand.fingertip_jacobians(q)))


def test_self_collision_check(benchmark):
    """One check of a fresh configuration each round (the checker remembers answers per finger
    group, so repeating one configuration would time its memory)."""
    hand = HandKinematics()
    lower, upper = hand.lower.numpy(), hand.upper.numpy()
    rng = np.random.default_rng(0)
    with HandSelfCollision() as checker:
        benchmark(lambda: checker.check(lower + (upper - lower) * rng.random(16)))


def test_self_collision_check_every_pair(benchmark):
    """The check without the bounding-sphere cull (every pair asked): the previous path."""
    hand = HandKinematics()
    lower, upper = hand.lower.numpy(), hand.upper.numpy()
    rng = np.random.default_rng(0)
    with HandSelfCollision(cull=False) as checker:
        benchmark(lambda: checker.check(lower + (upper - lower) * rng.random(16)))


def test_fingertips_and_jacobians_batch_256_serial_chains(benchmark):
    """The previous path: pytorch-kinematics' per-finger serial chains."""
    hand = HandKinematics()
    q = hand.lower + (hand.upper - hand.lower) * torch.rand(256, 16, dtype=hand.dtype)
    benchmark(lambda: (hand.fingertip_frames_reference(q), hand.fingertip_jacobians_reference(q)))


def test_arm_ik_one_pose(benchmark):
    kin = RobotKinematics()
    ik = ArmIK(kin)
    T = kin.palm_pose(torch.tensor([0.3, 0.6, -0.2, -1.0, 0.4, 0.8, 0.1]), world=False).numpy()
    benchmark(ik.solve, T)


def test_mesh_sdf_20k_queries(benchmark):
    sdf = MeshSDF(trimesh.creation.icosphere(subdivisions=5, radius=0.05))  # 20,480 faces
    points = np.random.default_rng(0).uniform(-0.1, 0.1, (20_000, 3))
    benchmark(sdf.query, points)


def test_contact_solve_alpha_zero_on_a_box(benchmark):
    box = trimesh.creation.box(extents=(0.06, 0.06, 0.12))
    T_box = np.eye(4)
    T_box[:3, 3] = [0.6, 0.0, 0.06]
    start = sample_preshape(T_box, np.array([0.06, 0.06, 0.12]), np.random.default_rng(3))
    sdf = MeshSDF(box, T_box)
    with ContactSolver(ContactOptions(alpha="zero")) as solver:
        benchmark(solver.solve, start.q_hand, start.T_world_palm, sdf)


def test_one_grasp_trial(benchmark):
    from stages.collection.trial import run_trial

    benchmark.pedantic(run_trial, args=("ycb-like", "cheezeit", 0.3, 3), rounds=3, iterations=1)
