"""The preshape candidate filter chain: one verdict per candidate tried, in filter order, with
the reason strings and record keys of ``preshape.json``; planners closed; the contact-check
budget; the fallback to a deferred candidate; no candidate drawn after the chosen one."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from stages.planning import preshape_candidates as pc


class FakePlanner:
    """Stands in for :class:`ArmPathPlanner`: table, goal and path outcomes per rank."""

    made: list[int] = []
    closed: list[int] = []
    hand_clearance = None

    def __init__(self, rank: int, table: set, goal: set, path: dict):
        self.rank, self.table, self.goal, self.path = rank, table, goal, path
        FakePlanner.made.append(rank)

    def clear_of_table(self, q_arm):
        return self.rank not in self.table

    def valid(self, q_arm, box="motion"):
        assert box == "goal"
        return self.rank not in self.goal

    def plan(self, q_start, q_goal, seed=0):
        status = self.path.get(self.rank, "ok")
        q = np.zeros((5, 7)) if status == "ok" else np.zeros((0, 7))
        return SimpleNamespace(status=status, q=q, length=1.0 if status == "ok" else 0.0)

    def close(self):
        FakePlanner.closed.append(self.rank)


class FakeChecker:
    def __init__(self, colliding: set):
        self.colliding = colliding

    def check(self, q_hand):
        return SimpleNamespace(free=int(q_hand[0]) not in self.colliding)


class FakeContact:
    """Worst fingertip |SDF^| (m) and opposition angle (deg) per rank."""

    def __init__(self, worst: dict, opposition: dict | None = None):
        self.worst, self.opposition = worst, opposition or {}
        self.calls = []

    def check(self, q_hand, T_world_palm):
        rank = int(q_hand[0])
        self.calls.append(rank)
        return pc.ContactCheckResult(self.worst.get(rank, 0.001), self.opposition.get(rank, 10.0))


N = 10


def _scenario(
    *,
    colliding=(),
    unreachable=(),
    no_lift=(),
    table=(),
    goal=(),
    far=None,
    opposed_badly=None,
    path=None,
    budget=4,
    reject_table=True,
    pool=1,
    after_ranking=0,
):
    """Candidates 0..N-1 (q_hand[0] = rank) and the chain of plan-preshape with fakes."""
    FakePlanner.made, FakePlanner.closed = [], []
    path = path or {}
    drawn: list[int] = []

    def candidates():
        for rank in range(N):
            drawn.append(rank)
            planner = FakePlanner(rank, set(table), set(goal), path)
            FakePlanner.made.pop()  # counted when the chain asks for it

            def make(planner=planner, rank=rank):
                FakePlanner.made.append(rank)
                return planner

            yield pc.Candidate(
                rank=rank,
                sample=100 + rank,
                q_hand=np.full(16, float(rank)),
                T_world_palm=np.eye(4),
                q_arm=np.zeros(7),
                entry={"rank": rank, "sample": 100 + rank},
                make_planner=make,
            )

    reachable = np.array([r not in unreachable for r in range(N)])
    lift = SimpleNamespace(
        reachable=np.array([r not in no_lift for r in range(N)]), height=np.full(N, 0.07)
    )
    contact = FakeContact(far or {}, opposed_badly)
    contact_filter = pc.ContactReachFilter(lambda: contact, budget, 0.005)
    filters = [
        pc.SelfCollisionFilter(FakeChecker(set(colliding))),
        pc.ArmReachFilter(reachable),
        pc.LiftFilter(lift),
        pc.TableFilter(reject=reject_table),
        pc.ArmGoalFilter(),
        contact_filter,
        pc.ArmPathFilter(np.zeros(7), seed=0),
    ]
    score = lambda c: c.entry.get("contact_check_opposition_deg", 180.0)  # noqa: E731
    selection = pc.select_candidate(
        candidates(), filters, pool=pool, score=score, after_ranking=after_ranking
    )
    return selection, drawn, contact, contact_filter


def test_every_tried_candidate_gets_exactly_one_reason_in_filter_order():
    selection, drawn, contact, contact_filter = _scenario(
        colliding={0, 1},  # rank 1 is also unreachable: the first filter's reason wins
        unreachable={1, 2},
        no_lift={3},
        table={4},
        goal={5},
        far={6: 0.05},
        path={7: "no_path"},
    )
    reasons = [v.rejected for v in selection.verdicts]
    assert reasons == [
        "self_collision",
        "self_collision",
        "unreachable",
        "lift_unreachable",
        "table",
        "goal_invalid",
        "contact_out_of_reach",
        "no_path",
        None,
    ]
    assert [v.by for v in selection.verdicts][:3] == ["self_collision"] * 2 + ["arm_reach"]
    assert len(selection.verdicts) == len(selection.tried) == 9
    assert [c.rank for c in selection.tried] == list(range(9))
    assert selection.chosen is selection.tried[8] and selection.chosen.path.status == "ok"
    assert drawn == list(range(9))  # nothing drawn after the chosen candidate
    # the JSON records: reason keys, what the filters measured, and their order
    entries = [c.entry for c in selection.tried]
    assert [e.get("rejected", "accepted") for e in entries] == [*reasons[:-1], "accepted"]
    assert list(entries[3]) == ["rank", "sample", "rejected", "lift_height_reached"]
    assert entries[3]["lift_height_reached"] == pytest.approx(0.07)
    assert list(entries[5]) == ["rank", "sample", "rejected", "path_status"]
    assert entries[5]["path_status"] == "goal_invalid"
    checked = ["contact_check_worst_sdf_m", "contact_check_opposition_deg"]
    assert list(entries[6]) == ["rank", "sample", *checked, "rejected"]
    assert list(entries[7])[2:] == [*checked, "path_status", "rejected"]
    assert list(entries[8]) == ["rank", "sample", *checked, "path_status"]
    # planners: made from the table check on, each closed once
    assert FakePlanner.made == [4, 5, 6, 7, 8] and sorted(FakePlanner.closed) == [4, 5, 6, 7, 8]
    assert contact.calls == [6, 7, 8] and contact_filter.used and contact_filter.budget == 3


def test_contact_budget_then_unchecked():
    selection, _, contact, _ = _scenario(far={r: 0.05 for r in range(N)}, budget=2)
    reasons = [v.rejected for v in selection.verdicts]
    assert reasons == ["contact_out_of_reach", "contact_out_of_reach", None]
    assert contact.calls == [0, 1]  # only failed checks use the budget; then unchecked
    assert "contact_check_worst_sdf_m" not in selection.chosen.entry
    assert not selection.verdicts[-1].fallback


def test_fallback_to_the_first_deferred_candidate():
    selection, _, contact, _ = _scenario(
        far={r: 0.05 for r in range(N)}, budget=100, unreachable={0}
    )
    assert len(selection.verdicts) == N and contact.calls == list(range(1, N))
    chosen = selection.chosen
    assert chosen.rank == 1 and chosen.entry["rejected"] is None and chosen.entry["fallback"]
    assert chosen.entry["path_status"] == "ok"
    verdicts = {v.rank: v for v in selection.verdicts}
    assert verdicts[1].rejected is None and verdicts[1].fallback
    assert all(verdicts[r].rejected == "contact_out_of_reach" for r in range(2, N))
    assert FakePlanner.made.count(1) == 2  # a fresh planner for the fallback's path
    assert len(FakePlanner.closed) == len(FakePlanner.made)


def test_failed_fallback_and_no_candidate():
    selection, _, _, _ = _scenario(
        far={r: 0.05 for r in range(N)}, budget=100, path={r: "no_path" for r in range(N)}
    )
    assert selection.chosen is None and len(selection.verdicts) == N
    assert selection.verdicts[0].rejected == "no_path" and selection.verdicts[0].by == "arm_path"
    assert selection.tried[0].entry["rejected"] == "no_path"
    assert any(v.rejected in pc.PATH_FAILURES for v in selection.verdicts)
    none, _, _, _ = _scenario(colliding=set(range(N)))
    assert none.chosen is None and [v.rejected for v in none.verdicts] == ["self_collision"] * N
    assert not any(v.rejected in pc.PATH_FAILURES for v in none.verdicts)


def test_paper_faithful_table_is_noted_not_rejected():
    selection, _, _, _ = _scenario(table={0}, reject_table=False)
    assert selection.chosen.rank == 0 and selection.chosen.table_hit
    assert "rejected" not in selection.chosen.entry


def test_the_opposition_angle_is_recorded_and_never_rejects():
    selection, _, contact, contact_filter = _scenario(opposed_badly={0: 90.0})
    assert selection.chosen.rank == 0 and contact.calls == [0]
    assert selection.chosen.entry["contact_check_opposition_deg"] == 90.0
    assert contact_filter.budget == 4


def test_the_best_opposed_of_a_pool_of_feasible_candidates_is_chosen():
    selection, drawn, _, _ = _scenario(
        colliding={0}, opposed_badly={1: 50.0, 2: 20.0, 3: 30.0, 4: 5.0}, pool=3
    )
    assert drawn == [0, 1, 2, 3]  # three feasible drawn, none after
    assert selection.chosen.rank == 2
    reasons = [v.rejected for v in selection.verdicts]
    assert reasons == ["self_collision", "outscored", None, "outscored"]
    assert selection.tried[1].entry["score"] == 50.0
    # pool 1: the first feasible, as before
    first, _, _, _ = _scenario(colliding={0}, opposed_badly={1: 50.0, 2: 20.0}, pool=1)
    assert first.chosen.rank == 1


def _paths_planned(selection) -> list[int]:
    return [c.rank for c in selection.tried if "path_status" in c.entry]


def test_the_arm_path_is_planned_for_the_best_of_the_pool_only():
    scores = {1: 50.0, 2: 20.0, 3: 30.0, 4: 5.0}
    selection, drawn, _, _ = _scenario(colliding={0}, opposed_badly=scores, pool=3, after_ranking=1)
    assert drawn == [0, 1, 2, 3]
    assert selection.chosen.rank == 2  # the same choice as planning every path
    assert _paths_planned(selection) == [2]
    reasons = [v.rejected for v in selection.verdicts]
    assert reasons == ["self_collision", "outscored", None, "outscored"]
    # every path planned without it
    everything, _, _, _ = _scenario(colliding={0}, opposed_badly=scores, pool=3)
    assert _paths_planned(everything) == [1, 2, 3]


def test_a_pool_member_without_a_path_gives_way_to_the_next_best():
    scores = {0: 60.0, 1: 50.0, 2: 20.0}
    selection, _, _, _ = _scenario(
        opposed_badly=scores, pool=3, path={1: "no_path"}, after_ranking=1
    )
    assert selection.chosen.rank == 2  # the best has a path; the others are not planned
    assert _paths_planned(selection) == [2]
    selection, _, _, _ = _scenario(
        opposed_badly=scores, pool=3, path={2: "no_path"}, after_ranking=1
    )
    assert selection.chosen.rank == 1  # the next best of the pool
    reasons = [v.rejected for v in selection.verdicts]
    assert reasons == ["outscored", None, "no_path"]
    assert _paths_planned(selection) == [1, 2]


def test_when_no_pool_member_has_a_path_the_next_candidates_are_drawn():
    selection, drawn, _, _ = _scenario(
        opposed_badly={0: 10.0, 1: 20.0},
        pool=2,
        path={0: "no_path", 1: "no_path"},
        after_ranking=1,
    )
    assert drawn == [0, 1, 2]
    assert selection.chosen.rank == 2
    assert [v.rejected for v in selection.verdicts] == ["no_path", "no_path", None]


def test_hand_clearance_is_the_smallest_sdf_over_the_hand_points():
    """``ContactReachCheck.hand_clearance`` (the preshape check and ``--approach-sdf``): the
    smallest SDF^ over the hand's distal link and fingertip points at the palm pose; moving the
    palm up by 1 cm above a floor-like SDF raises it by 1 cm; the palm-frame points are built
    once per hand configuration."""
    from stages.geometry.sdf import DistanceQuery
    from stages.robot.joints import HAND_OPEN

    class Floor:  # SDF of the half-space z <= 0: the height above it
        def query(self, points):
            points = np.asarray(points, float)
            return DistanceQuery(points[:, 2], np.tile([0.0, 0.0, 1.0], (len(points), 1)))

    check = object.__new__(pc.ContactReachCheck)
    check.sdf, check._hand_points, check._palm_cache = Floor(), None, {}
    T = np.eye(4)
    T[2, 3] = 0.3
    low = check.hand_clearance(HAND_OPEN, T)
    points, finger = check._palm_points(HAND_OPEN)
    assert low == pytest.approx(0.3 + points[:, 2].min())
    assert len(points) > 1000 and set(finger.tolist()) == {0, 1, 2, 3}
    thumb = check.hand_clearance(HAND_OPEN, T, fingers={3})
    assert thumb == pytest.approx(0.3 + points[finger == 3, 2].min()) and thumb >= low
    assert check.hand_clearance(HAND_OPEN, T, fingers=set()) == np.inf
    T[2, 3] += 0.01
    assert check.hand_clearance(HAND_OPEN, T) == pytest.approx(low + 0.01)
    assert len(check._palm_cache) == 1


def test_approach_clearance_filter_passes_over_preshapes_that_touch_sdf():
    class Check:
        def __init__(self, value):
            self.value = value

        def hand_clearance(self, q_hand, T_world_palm):
            return self.value

    candidate = pc.Candidate(0, 0, np.zeros(16), np.eye(4), np.zeros(7), {}, lambda: None)
    touching = pc.ApproachClearanceFilter(lambda: Check(0.001), 0.004)(candidate)
    assert touching.reason == "preshape_touches" and touching.deferred
    assert candidate.entry["preshape_sdf_clearance_m"] == 0.001
    assert pc.ApproachClearanceFilter(lambda: Check(0.01), 0.004)(candidate) is None
