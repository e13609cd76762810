"""One collection trial: its outcome is pinned, and its shortcuts answer as the plain way does.

A trial's label comes out of about 1,700 physics steps with contacts, which amplify any change
in the numbers that reach them: a 1e-16 change of a forward-kinematics product moved a
trial's final hand joints by up to 0.02 rad and flipped one label in 40 (measured for issue
15). So the speed-ups of the trial (chunked IK, lifts planned as needed, batched FK of the
candidate filter) must keep every number as it was, and these tests hold them to that:

- :func:`test_trial_outcomes_are_pinned` re-runs two trials and compares them with the values
  stored here. A change that alters them (a speed-up that is not bit-exact, or a deliberate
  change of planning or physics) fails it; a deliberate one updates the values, printed by
  ``python tests/test_collect_trial.py``. They were taken on x86-64 (AVX-512) with the
  pinned torch and pybullet wheels; another CPU or build may need its own.
- the other tests compare the shortcuts with the straightforward computations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from stages.collection.trial import _first_feasible, run_trial
from stages.robot.arm_ik import ArmIK
from stages.robot.kinematics import shared_robot_kinematics
from stages.robot.lift import LIFT_HEIGHT, plan_lift

PINNED_TRIALS = (
    ("train", "box_0236", 2.1906328293395436, 1755808193),
    ("ycb-like", "spam", -1.780532100324435, 720037739),
)
"""Two trials of the 40-trial schedule issue 15's speed-ups were checked on (both executed)."""
PINNED = {
    # (object set, name, yaw, seed): status, label, solver status, tips, q_contact, q_final
    ("train", "box_0236", 2.1906328293395436, 1755808193): {
        "status": "ok",
        "label": 1,
        "solver_status": "converged",
        "tips_in_contact": 3,
        "q_contact": [
            -0.48838150578871753,
            0.43148067675376833,
            0.4153101764574271,
            0.6782222019690359,
            -0.16557639159213938,
            0.6368259373024457,
            0.16744418324239363,
            0.3604706993907365,
            0.15192630801189363,
            0.614087089302969,
            0.3199483252704228,
            0.551956974956296,
            1.3172686190231027,
            0.45995603293373755,
            0.5835082360382587,
            0.47837347789136814,
        ],
        "q_final": [
            -0.48705583857038814,
            0.337303197283935,
            0.6084581062411658,
            0.9465947917830554,
            -0.16548824953680352,
            0.5323318529015654,
            0.3659908314602128,
            0.6812673633397978,
            0.14519294862072715,
            0.5179786302690641,
            0.504212994359558,
            0.8268476915406628,
            1.1992384806623504,
            0.5991173375436927,
            0.26553388386896437,
            0.8193251392899387,
        ],
    },
    ("ycb-like", "spam", -1.780532100324435, 720037739): {
        "status": "ok",
        "label": 0,
        "solver_status": "converged",
        "tips_in_contact": 2,
        "q_contact": [
            -0.26267708010479207,
            0.48902110099465945,
            0.36732664375343976,
            0.643483714098424,
            0.05505077975650888,
            0.5791035005080599,
            0.2734778775049765,
            0.47470071879247483,
            0.2713809117983766,
            0.31977063838658826,
            0.47518987828940806,
            0.7173461335884854,
            1.2646924063823657,
            0.6860623461051127,
            0.4645097725393814,
            0.5050240343120465,
        ],
        "q_final": [
            -0.26282349684827583,
            0.39462653814342336,
            0.5607024561971304,
            0.9240493484627176,
            0.05499571270210452,
            0.48132838459310245,
            0.471551753312607,
            0.7688405161152078,
            0.2703782932068663,
            0.22621927350952542,
            0.6612481318554786,
            0.9758685360508184,
            1.1505291700276072,
            0.8228266402947229,
            0.5493583927086975,
            0.8046177844818253,
        ],
    },
}


def _outcome(record: dict) -> dict:
    return {
        "status": record["status"],
        "label": record["label"],
        "solver_status": record.get("solver_status"),
        "tips_in_contact": record.get("tips_in_contact"),
        "q_contact": np.asarray(record["q_contact"]).tolist() if "q_contact" in record else None,
        "q_final": np.asarray(record["q_final"]).tolist() if "q_final" in record else None,
    }


@pytest.mark.parametrize("trial", sorted(PINNED), ids=lambda t: f"{t[1]}-{t[3]}")
def test_trial_outcomes_are_pinned(trial):
    got, want = _outcome(run_trial(*trial)), PINNED[trial]
    for key in ("status", "label", "solver_status", "tips_in_contact"):
        assert got[key] == want[key], key
    # q_contact is planning only; q_final has been through the physics (pinned 2026-12-24 under
    # pyproject's exact numpy / scipy / pybullet; unpinned builds moved it by up to 8 mrad with the
    # same labels)
    np.testing.assert_allclose(got["q_contact"], want["q_contact"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(got["q_final"], want["q_final"], rtol=0, atol=1e-6)


def test_a_trial_repeats_exactly():
    a, b = (run_trial("ycb-like", "jello_red", 2.0795641505140283, 130138820) for _ in range(2))
    assert a["status"] == b["status"]
    for key in ("cloud", "voxels", "voxels_full", "T_world_object"):
        np.testing.assert_array_equal(a[key], b[key])


def test_lowest_link_origins_equal_the_one_hand_values():
    hand = shared_robot_kinematics().hand
    rng = np.random.default_rng(0)
    q = rng.uniform(hand.lower.numpy(), hand.upper.numpy(), (12, 16))
    T = np.tile(np.eye(4), (12, 1, 1))
    T[:, :3, 3] = rng.uniform(-0.5, 0.5, (12, 3))
    T[:, :3, :3] = Rotation.random(12, random_state=1).as_matrix()
    got = hand.lowest_link_origins(q, T)
    want = [hand.lowest_link_origin(qi, Ti) for qi, Ti in zip(q, T, strict=True)]
    assert got.tolist() == want


@dataclass(frozen=True, eq=False)
class _Candidate:
    T_world_palm: np.ndarray
    q_hand: np.ndarray


def test_first_feasible_is_the_one_of_a_single_batch():
    """Chunked IK and lifts planned as needed pick what one IK batch and one lift batch of all
    candidates pick, with the same sequence of scene checks (which pose the robot)."""
    kin = shared_robot_kinematics()
    g = torch.Generator().manual_seed(5)
    q = kin.arm_lower + (kin.arm_upper - kin.arm_lower) * torch.rand(10, 7, generator=g)
    T = kin.palm_pose(q.to(kin.dtype), world=False).numpy()
    T[[0, 5], 0, 3] += 2.0  # out of reach
    candidates = [_Candidate(T[k], np.full(16, 0.01 * k)) for k in range(len(T))]
    ik = ArmIK(kin, restarts=4)

    def lift_reachable(q_arm):
        return plan_lift(q_arm, LIFT_HEIGHT, kin).reachable

    solutions = ik.solve(T, seed=11, q_preferred=np.zeros(7))
    lifts = lift_reachable(solutions.q_arm)
    assert solutions.reachable.tolist() == [0, 1, 1, 1, 1, 0, 1, 1, 1, 1]
    assert lifts.tolist() == [0, 1, 0, 1, 0, 0, 1, 1, 1, 0]
    # picked in the first chunk, in the second (after rejections), or none
    for rejected, pick in (((), 1), ((1,), 3), ((1, 3), 6), ((1, 3, 6, 7, 8), None)):
        calls: list[list[int]] = [[], []]

        def clear(candidate, log, rejected=rejected):
            log.append(candidates.index(candidate))
            return log[-1] not in rejected

        got = _first_feasible(
            candidates, ik, 11, lift_reachable, lambda c, q, log=calls[0]: clear(c, log)
        )
        want = (None, None)
        for k, candidate in enumerate(candidates):
            if solutions.reachable[k] and lifts[k] and clear(candidate, calls[1]):
                want = (candidate, solutions.q_arm[k])
                break
        assert calls[0] == calls[1]
        assert got[0] is want[0] and (pick is None or got[0] is candidates[pick])
        if pick is None:
            assert got[1] is None
        else:
            np.testing.assert_array_equal(got[1], want[1])


if __name__ == "__main__":  # print the pinned values of this checkout
    for trial in PINNED_TRIALS:
        print(f"{trial!r}: {_outcome(run_trial(*trial))!r},")
