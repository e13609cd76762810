"""What every hand controller sees and answers, and the per-finger states they share.

Joint vectors are (16,) rad in Allegro order (index 0-3, middle 4-7, ring 8-11, thumb 12-15);
finger vectors (4,) in the order index, middle, ring, thumb. Step ``k`` counts control steps
(10 ms at 100 Hz) since the controller was reset: the command returned at step ``k`` is held
by the motors during the period from ``(k - 1) / rate`` to ``k / rate``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from stages.robot.description import hand_joint_limits
from stages.robot.joints import N_FINGERS, finger_slice


class FingerState(IntEnum):
    """Where one finger is in its closing."""

    MOVING = 0
    """Following its trajectory (or its constant-velocity closing)."""
    CONTACT = 1
    """Stopped because the tactile classifier fired; holds the joints measured then."""
    GRADIENT = 2
    """Reached its trajectory end without contact; following -gamma grad_q SDF^ (Eq. 6)."""
    DONE = 3
    """Finished its motion without a detected contact; holds its last command."""
    STALLED = 4
    """Stopped because its measured joint velocities stalled (B1); holds the joints then."""


@dataclass(frozen=True)
class Observation:
    """Sensing available to a controller at control step ``k`` (>= 1).

    ``q`` (16,) rad: measured hand joints at the start of the step; ``contact`` (4,) bool: the
    tactile classifier t(.) per fingertip (latched, from tared P_DC); ``dt`` s: control period.
    """

    k: int
    q: np.ndarray
    contact: np.ndarray
    dt: float = 0.01


class HandController(ABC):
    """A closing controller: :meth:`reset` once, then :meth:`step` every control step until
    :attr:`finished`."""

    name: str = "controller"
    planned = None
    """The :class:`~stages.control.trajectory.FingerTrajectory` it follows, if it plans one."""

    def __init__(self) -> None:
        self.lower, self.upper = hand_joint_limits().T
        self.states = np.full(N_FINGERS, FingerState.MOVING, dtype=int)
        self.command = np.zeros(16)
        self.k = 0

    @abstractmethod
    def reset(self, q_measured: np.ndarray) -> None:
        """Start closing from the measured joints (16,) rad."""

    @abstractmethod
    def step(self, obs: Observation) -> np.ndarray:
        """The (16,) rad joint targets for the next control period."""

    @property
    @abstractmethod
    def finished(self) -> bool:
        """True once the controller has nothing more to do (the loop stops)."""

    def _hold_measured(self, f: int, q: np.ndarray, state: FingerState) -> None:
        """Stop finger ``f``: command the joints measured now and mark it ``state``."""
        s = finger_slice(f)
        self.command[s] = np.clip(q[s], self.lower[s], self.upper[s])
        self.states[f] = state

    def finger_states(self) -> list[str]:
        """The (4,) finger states by name (``moving``, ``contact``, ...)."""
        return [FingerState(int(s)).name.lower() for s in self.states]
