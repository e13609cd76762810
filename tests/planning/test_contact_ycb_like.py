"""Eq. 5 on the paper's objects: 50 heuristic preshape starts per ycb-like object, true mesh.

Issue 4's acceptance number: all four fingertip points within 2 mm of the surface in >= 80 %
of the starts, never outside the joint bounds, never in self-collision.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

from stages.geometry.sdf import MeshSDF
from stages.objects.registry import get_object
from stages.planning.contact import ContactOptions, ContactSolver
from stages.planning.heuristic_preshape import sample_preshape
from stages.robot.description import hand_joint_limits

log = logging.getLogger(__name__)

OBJECTS = ("domino", "master_chef", "mustard", "cheezeit", "rubiks_cube")
N_STARTS = 50


def success_rate(name: str, alpha: str, n: int = N_STARTS, seed: int = 0) -> dict:
    """Fraction of ``n`` heuristic starts on object ``name`` that end with all four fingertips
    within 2 mm of its surface, plus the bound and self-collision invariants."""
    model = get_object("ycb-like", name)
    mesh = model.surface_mesh()
    lower, upper = model.bounds
    T_box = np.eye(4)
    T_box[:3, 3] = (lower + upper) / 2
    sdf = MeshSDF(mesh)
    rng = np.random.default_rng(seed)
    limits = hand_joint_limits()
    ok = in_bounds = collision_free = 0
    with ContactSolver(ContactOptions(alpha=alpha)) as solver:
        for _ in range(n):
            start = sample_preshape(T_box, upper - lower, rng)
            result = solver.solve(start.q_hand, start.T_world_palm, sdf)
            ok += bool(result.in_contact(2e-3).all())
            in_bounds += bool(
                np.all(result.q >= limits[:, 0] - 1e-9) and np.all(result.q <= limits[:, 1] + 1e-9)
            )
            collision_free += solver.self_collision.check(result.q).free
    return {"success": ok / n, "in_bounds": in_bounds / n, "collision_free": collision_free / n}


@pytest.mark.slow
@pytest.mark.parametrize("name", OBJECTS)
def test_alpha_zero_reaches_the_surface_from_heuristic_starts(name):
    rates = success_rate(name, "zero")
    log.info("%s: %s", name, rates)
    assert rates["in_bounds"] == 1.0 and rates["collision_free"] == 1.0
    assert rates["success"] >= 0.8
