"""Self-collision of the hand: free when open, caught when curled or crossed."""

from __future__ import annotations

import numpy as np
import pytest

from stages.robot.description import hand_joint_limits
from stages.robot.joints import HAND_OPEN
from stages.robot.self_collision import HandSelfCollision


@pytest.fixture(scope="module")
def checker():
    with HandSelfCollision() as c:
        yield c


def _q(**joints):
    q = HAND_OPEN.copy()
    for name, value in joints.items():
        q[int(name[1:])] = value
    return q


KNOWN_COLLISIONS = {
    # index yawed towards the middle finger, middle towards the index, both flexed: they cross
    "index_middle_crossed": (
        _q(q0=-0.5, q1=1.0, q4=0.5, q5=1.0),
        ("index_link_2", "middle_link_2"),
    ),
    "middle_ring_crossed": (_q(q4=-0.5, q5=1.0, q8=0.5, q9=1.0), ("middle_link_2", "ring_link_2")),
    # index curled all the way: its BioTac goes into the palm
    "index_curled_into_palm": (_q(q1=1.71, q2=1.809, q3=1.718), ("palm_link", "index_biotac_skin")),
    # thumb swung across and curled: its tip goes into the palm
    "thumb_curled_into_palm": (
        _q(q12=1.496, q13=1.263, q14=1.744, q15=1.819),
        ("palm_link", "thumb_biotac_skin"),
    ),
}


def test_open_hand_is_collision_free(checker):
    result = checker.check(HAND_OPEN)
    assert result.free and result.n_links == 0 and result.pairs == ()
    assert result.min_distance > 0.005  # m of clearance between the closest links
    zero = np.clip(np.zeros(16), *hand_joint_limits().T)  # flat hand, thumb at its lower limit
    assert checker.count(zero) == 0


@pytest.mark.parametrize("name", sorted(KNOWN_COLLISIONS))
def test_curled_and_crossed_configurations_collide(checker, name):
    q, pair = KNOWN_COLLISIONS[name]
    result = checker.check(q)
    assert result.n_links >= 2
    assert pair in result.pairs
    assert result.min_distance < -1e-3  # penetrating by more than a millimetre
    assert checker.count(q) == result.n_links


def test_distance_shrinks_towards_a_collision(checker):
    """The clearance a line search uses decreases monotonically as two fingers close in."""
    distances = [
        checker.check(_q(q0=-a, q1=1.0, q4=a, q5=1.0)).min_distance
        for a in np.linspace(0.0, 0.5, 6)
    ]
    assert distances[0] > 0 > distances[-1]
    assert all(b <= a + 1e-9 for a, b in zip(distances, distances[1:], strict=False))


def test_batch_count_matches_single_checks(checker):
    rng = np.random.default_rng(0)
    q = rng.uniform(*hand_joint_limits().T, size=(40, 16))
    counts = checker.count_batch(q)
    assert counts.shape == (40,)
    assert list(counts) == [checker.count(row) for row in q]
    assert 0 < (counts > 0).sum() < 40  # random configurations: some collide, some do not


def test_culling_gives_the_same_answers_as_asking_every_pair(checker):
    """The bounding-sphere cull only skips pairs Bullet would report nothing for: on random
    joints (about half of them colliding) the culled check equals the full one exactly."""
    limits = hand_joint_limits()
    lower, upper = limits[:, 0], limits[:, 1]
    rng = np.random.default_rng(7)
    colliding = 0
    with HandSelfCollision(cull=False) as everything:
        for q in lower + (upper - lower) * rng.random((300, 16)):
            culled = checker.check(q)
            assert culled == everything.check(q)
            colliding += not culled.free
    assert 50 < colliding < 250
    assert checker.cull and len(checker._near_pairs(0.02)) < len(checker.pairs)


def test_remembered_finger_groups_give_the_same_answers(checker):
    """Moving one finger at a time (as a finite difference or a per-finger line search does)
    reuses the other fingers' answers; every answer equals a fresh full query."""
    limits = hand_joint_limits()
    lower, upper = limits[:, 0], limits[:, 1]
    rng = np.random.default_rng(11)
    with HandSelfCollision(cull=False) as fresh:
        for base in lower + (upper - lower) * rng.random((20, 16)):
            for k in range(16):
                q = base.copy()
                q[k] = np.clip(q[k] + 0.05, lower[k], upper[k])
                fresh._answers.clear()
                assert checker.check(q) == fresh.check(q)
                assert checker.check(base) == fresh.check(base)


def test_pair_distance_is_the_distance_the_check_reports(checker):
    """One pair's query (the contact planner's finite-difference cuts) gives, bit for bit, the
    smallest distance a full check reports when that pair is the closest, and the query radius
    for a pair out of reach."""
    limits = hand_joint_limits()
    lower, upper = limits[:, 0], limits[:, 1]
    rng = np.random.default_rng(3)
    seen = 0
    for q in lower + (upper - lower) * rng.random((60, 16)):
        result = checker.check(q)
        if result.closest is None:
            continue
        seen += 1
        assert checker.pair_distance(q, result.closest) == result.min_distance
    assert seen > 30
    far = ("index_biotac_skin", "thumb_biotac_skin")
    assert checker.pair_distance(HAND_OPEN, far) == pytest.approx(0.02)
    with pytest.raises(ValueError, match="pair of hand links"):
        checker.pair_distance(HAND_OPEN, ("palm_link", "no_such_link"))
