"""The lift-and-judge rule (Lu et al.'s simulation rule, paper §V-D).

A grasp succeeds when its lift was reachable, the object's lowest point ends at least
``success_height`` m above the table after the hold, and the object still touches the hand.
"""

from __future__ import annotations


def judge_lift(
    reachable: bool, lowest_point_m: float, touching: bool, success_height: float
) -> tuple[str, bool]:
    """``(status, success)``: ``lifted``, ``dropped`` or ``lift_unreachable``."""
    success = bool(reachable and lowest_point_m >= success_height and touching)
    status = "lifted" if success else ("dropped" if reachable else "lift_unreachable")
    return status, success
