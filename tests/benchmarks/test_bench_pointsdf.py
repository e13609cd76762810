"""PointSDF speed benchmarks (``make bench``; marker ``bench``), one CPU thread.

- one training epoch of the default network with the default ``train-sdf`` step settings
  (batch 32 views, 256 queries per view) over a fixed set of 64 synthetic labelled views;
- :class:`PointSDFField` queries of 1000 world points with gradients (``extra_info`` records the
  throughput in points per second).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from stages.models.pointsdf import PointSDF, PointSDFField
from stages.models.sdf_labels import QUERIES_PER_VIEW, make_sdf_labels
from stages.train_sdf import TrainSDFConfig, ViewSet, train_epoch

pytestmark = pytest.mark.bench

VIEWS = 64
QUERY_POINTS = 1000


def _box_view(seed: int) -> tuple[trimesh.Trimesh, np.ndarray, np.ndarray]:
    """A box of seeded size, pose (4, 4) world, and a (1000, 3) world cloud of its +x/+z faces."""
    rng = np.random.default_rng(seed)
    mesh = trimesh.creation.box(extents=rng.uniform(0.04, 0.2, 3))
    T = np.eye(4)
    T[:3, 3] = [0.6, 0.0, 0.1]
    world = mesh.copy().apply_transform(T)
    points, face = world.sample(4000, return_index=True, seed=seed)
    visible = points[world.face_normals[face] @ np.array([-1.0, 0.0, 0.5]) > 0.0]
    return mesh, T, visible[rng.choice(len(visible), 1000)]


@pytest.fixture(scope="module")
def views() -> ViewSet:
    examples = []
    for i in range(VIEWS):
        mesh, T, cloud = _box_view(i)
        examples.append(make_sdf_labels(cloud, mesh, np.random.default_rng(i), T))
    return ViewSet.from_labels(examples, [f"box{i}" for i in range(VIEWS)])


def test_pointsdf_train_epoch_64_views(benchmark, views):
    config = TrainSDFConfig(data=None, out=None)
    torch.manual_seed(0)
    model = PointSDF(config.network)
    optimiser = torch.optim.Adam(model.parameters(), lr=config.lr)
    rng = np.random.default_rng(0)
    benchmark.extra_info.update(
        views=VIEWS, batch_size=config.batch_size, queries=config.queries, labels=QUERIES_PER_VIEW
    )
    benchmark.pedantic(
        train_epoch,
        args=(model, optimiser, views, config.batch_size, config.queries, rng),
        rounds=3,
        iterations=1,
    )


def test_pointsdf_field_1000_points_with_gradients(benchmark):
    torch.manual_seed(0)
    _, T, cloud = _box_view(0)
    field = PointSDFField(PointSDF(), cloud)
    points = T[:3, 3] + np.random.default_rng(1).uniform(-0.1, 0.1, (QUERY_POINTS, 3))
    benchmark(field.query, points)
    benchmark.extra_info["points_per_second"] = QUERY_POINTS / benchmark.stats.stats.mean
