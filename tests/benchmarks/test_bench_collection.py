"""Speed of one data-collection trial (issue 15: a cheap collection trial); ``make bench``.

``test_trial_schedule`` runs a fixed schedule of trials (the first of ``vtgrasp collect
--objects train --seed 0`` and of ``--objects ycb-like --seed 1``) once and reports, in
``extra_info``, each trial's CPU seconds (this process, one torch thread: what a collect worker
spends) and wall seconds, their means, the trials that yield a grasp, and the grasps per second
two such workers would give on two free cores. The other benchmarks time the trial's pieces
that issue 15 made cheaper.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch
import trimesh

pytestmark = pytest.mark.bench

SCHEDULE_TRAIN = 8
SCHEDULE_YCB = 4


def _schedule():
    from stages.collect import trial_specs
    from stages.objects.registry import load_object_set

    train = list(load_object_set("train"))
    ycb = list(load_object_set("ycb-like"))
    return trial_specs("train", train, 0, 0, SCHEDULE_TRAIN) + trial_specs(
        "ycb-like", ycb, 1, 0, SCHEDULE_YCB
    )


def test_trial_schedule(benchmark):
    from stages.collection.trial import run_trial

    specs = _schedule()
    run_trial("ycb-like", "spam", 0.0, 0)  # first-call costs (imports, kinematics) excluded
    rows = []

    def schedule():
        rows.clear()
        for spec in specs:
            cpu, wall = time.process_time(), time.perf_counter()
            record = run_trial(spec.object_set, spec.object_name, spec.yaw, spec.seed)
            rows.append(
                {
                    "trial": f"{spec.object_set}/{spec.object_name}/{spec.seed}",
                    "status": record["status"],
                    "cpu_s": time.process_time() - cpu,
                    "wall_s": time.perf_counter() - wall,
                }
            )

    benchmark.pedantic(schedule, rounds=1, iterations=1)
    cpu = np.array([r["cpu_s"] for r in rows])
    grasps = sum(r["status"] in ("ok", "lift_unreachable") for r in rows)
    benchmark.extra_info.update(
        trials=rows,
        cpu_s_per_trial=float(cpu.mean()),
        wall_s_per_trial=float(np.mean([r["wall_s"] for r in rows])),
        grasps=grasps,
        grasps_per_s_two_workers=float(2 * grasps / cpu.sum()),
    )


def test_full_voxels_of_a_train_blob(benchmark):
    from stages.objects.registry import get_object
    from stages.perception.voxels import VoxelGrid, occupancy_from_mesh

    mesh = get_object("train", "blob_878").surface_mesh()  # 44,876 faces
    T = np.eye(4)
    T[:3, 3] = mesh.bounds.mean(axis=0) + 0.002
    grid = VoxelGrid.for_object(T, mesh.extents)
    benchmark(occupancy_from_mesh, mesh, grid)


def test_full_voxels_of_a_ycb_like_cylinder(benchmark):
    from stages.perception.voxels import VoxelGrid, occupancy_from_mesh

    mesh = trimesh.creation.cylinder(radius=0.05, height=0.14, sections=192)
    T = np.eye(4)  # a perceived frame: turned and off the true centre, as in a trial
    T[:2, :2] = [[np.cos(0.3), -np.sin(0.3)], [np.sin(0.3), np.cos(0.3)]]
    T[:3, 3] = [0.001, -0.002, 0.0015]
    grid = VoxelGrid.for_object(T, mesh.extents)
    benchmark(occupancy_from_mesh, mesh, grid)


def test_depth_noise_of_one_frame(benchmark):
    from stages.sim.camera import CameraConfig

    cfg = CameraConfig()
    intr = cfg.intrinsics
    v, u = np.mgrid[0 : intr.height, 0 : intr.width]
    depth = 1.0 + 0.4 * v / intr.height + 0.05 * np.sin(u / 25.0)  # a slanted, rippled surface
    depth[: intr.height // 3] = 0.0  # a third of the image missing (background)
    benchmark(lambda: cfg.noise_model.apply(depth, intr, np.random.default_rng(0)))


def test_arm_ik_first_chunk_of_four_poses(benchmark):
    from stages.robot.arm_ik import ArmIK
    from stages.robot.kinematics import shared_robot_kinematics

    kin = shared_robot_kinematics()
    g = torch.Generator().manual_seed(0)
    q = kin.arm_lower + (kin.arm_upper - kin.arm_lower) * torch.rand(4, 7, generator=g)
    T = kin.palm_pose(q.to(kin.dtype), world=False).numpy()
    T[0, 0, 3] += 2.0  # one out of reach, as in a trial
    ik = ArmIK(kin, restarts=12)
    benchmark(ik.solve, T, 3, np.zeros(7))


def test_lift_plan_of_one_grasp(benchmark):
    from stages.robot.joints import ARM_HOME
    from stages.robot.kinematics import shared_robot_kinematics
    from stages.robot.lift import LIFT_HEIGHT, plan_lift

    kin = shared_robot_kinematics()
    benchmark(plan_lift, ARM_HOME, LIFT_HEIGHT, kin)
