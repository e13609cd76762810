"""Sphere-model self-collision speed (``make bench``; marker ``bench``), one CPU thread.

- :meth:`HandSpheres.self_collision` with closed-form Jacobians for a batch of 1 and of 64 hand
  configurations (``extra_info`` records the time per configuration);
- :meth:`HandSelfCollision.check` (PyBullet GJK/EPA over the 189 pairs) for one configuration,
  for comparison.

The configurations are drawn by :func:`sample_joints` (biased towards curled hands, so pairs are
often close and both methods do their full work); the single-configuration benchmarks take a new
one every round, as ``HandSelfCollision`` remembers the answers for joint values it has seen.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from stages.robot.hand_spheres import HandSpheres, sample_joints
from stages.robot.self_collision import HandSelfCollision

pytestmark = pytest.mark.bench

BATCH = 64
ROUNDS = 400  # single-configuration rounds, each on a new configuration


@pytest.fixture(scope="module")
def spheres() -> HandSpheres:
    return HandSpheres()


@pytest.fixture(scope="module")
def configurations(spheres) -> torch.Tensor:
    """(ROUNDS, 16) rad, distinct hand joint vectors."""
    lower, upper = spheres.kinematics.lower.numpy(), spheres.kinematics.upper.numpy()
    return torch.as_tensor(sample_joints(ROUNDS, np.random.default_rng(0), lower, upper))


def _one_at_a_time(rows):
    """pytest-benchmark setup: each round gets the next row."""
    rows = iter(rows)
    return lambda: ((next(rows),), {})


def test_sphere_self_collision_batch_1(benchmark, spheres, configurations):
    spheres.self_collision(configurations[:1])  # warm-up outside the rounds
    rows = [configurations[i : i + 1] for i in range(ROUNDS)]
    benchmark.pedantic(
        spheres.self_collision, setup=_one_at_a_time(rows), rounds=ROUNDS, iterations=1
    )
    benchmark.extra_info["configurations_per_call"] = 1


def test_sphere_self_collision_batch_64(benchmark, spheres, configurations):
    benchmark(spheres.self_collision, configurations[:BATCH], True)
    benchmark.extra_info["configurations_per_call"] = BATCH
    benchmark.extra_info["ms_per_configuration"] = benchmark.stats.stats.median * 1e3 / BATCH


def test_bullet_self_collision_check_one_configuration(benchmark, configurations):
    with HandSelfCollision() as checker:
        checker.check(np.zeros(16))  # warm-up outside the rounds
        benchmark.pedantic(
            checker.check,
            setup=_one_at_a_time(configurations.numpy()),
            rounds=ROUNDS,
            iterations=1,
        )
    benchmark.extra_info["configurations_per_call"] = 1
