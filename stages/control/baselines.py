"""The closing baselines of paper §V-B.

- **B1** (:class:`VelocityClosingController`, ``stop_on="stall"``): the heuristic grasp
  controller of Lu et al. (RA-L 2019): every finger closes at constant joint velocity along the
  line from its preshape through its contact target (and on beyond it, ``overshoot``), and stops
  when its measured joint velocities stall (the object blocks it). No touch sensing.
- **B2** (same class, ``stop_on="tactile"``): the same closing, but a finger stops when its
  tactile classifier fires.
- **B5** (:class:`OpenLoopController`): our planned equal-duration trajectory executed open
  loop for its K steps, ignoring touch.

A stopped finger holds the joints measured when it stopped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stages.control.base import FingerState, HandController, Observation
from stages.robot.joints import N_FINGERS, finger_slice


@dataclass(frozen=True)
class VelocityClosingConfig:
    """B1 / B2 closing. ESTIMATES where Lu et al. give no number."""

    velocity: float = 0.6
    """rad/s of each finger's fastest-moving joint (the other joints scale with it, so the
    finger moves along its preshape-to-target line); as the planned trajectories' limit."""
    overshoot: float = 1.5
    """The closing goes this multiple of the preshape-to-target distance (clipped to the
    joint limits): "towards the target or further", so a finger that finds the object farther
    away than planned keeps closing."""
    stall_velocity: float = 0.05
    """rad/s; a finger stalls when all its four measured joint speeds are below this ..."""
    stall_steps: int = 5
    """... for this many consecutive control steps ..."""
    grace_steps: int = 10
    """... after these first steps (the motors need them to start moving)."""
    settle_steps: int = 20
    """Steps after a finger's command reached its end before it counts as done."""
    max_steps: int = 600
    """Give up after this many steps (6 s)."""


@dataclass(frozen=True)
class OpenLoopConfig:
    """B5: the plan open loop."""

    settle_steps: int = 40
    """Control steps after the plan's last one for the fingers to arrive (as pi's)."""


class VelocityClosingController(HandController):
    """B1 (``stop_on="stall"``) or B2 (``stop_on="tactile"``).

    Args:
        q_start: (16,) rad, the preshape.
        q_target: (16,) rad, the contact plan: it gives each finger's closing direction.
        stop_on: ``"stall"`` (B1) or ``"tactile"`` (B2).
    """

    def __init__(
        self,
        q_start: np.ndarray,
        q_target: np.ndarray,
        stop_on: str = "stall",
        config: VelocityClosingConfig | None = None,
    ):
        super().__init__()
        if stop_on not in ("stall", "tactile"):
            raise ValueError(f"stop_on must be 'stall' or 'tactile', not {stop_on!r}")
        self.stop_on = stop_on
        self.name = "b1" if stop_on == "stall" else "b2"
        self.config = config or VelocityClosingConfig()
        self.q_start = np.asarray(q_start, dtype=float)
        delta = np.asarray(q_target, dtype=float) - self.q_start
        self.direction = np.zeros(16)
        self.length = np.zeros(N_FINGERS)  # rad of the fastest joint until the end
        for f in range(N_FINGERS):
            s = finger_slice(f)
            span = np.max(np.abs(delta[s]))
            if span < 1e-6:
                continue
            self.direction[s] = delta[s] / span
            self.length[f] = self.config.overshoot * span
        self._progress = np.zeros(N_FINGERS)
        self._still = np.zeros(N_FINGERS, dtype=int)
        self._ended_at = np.full(N_FINGERS, -1)
        self._q_previous: np.ndarray | None = None

    @classmethod
    def stall_stop(cls, setup, config: VelocityClosingConfig) -> VelocityClosingController:
        """B1 from a :class:`~stages.control.setup.ClosingSetup`."""
        return cls(setup.q_start, setup.q_target, "stall", config)

    @classmethod
    def tactile_stop(cls, setup, config: VelocityClosingConfig) -> VelocityClosingController:
        """B2 from a :class:`~stages.control.setup.ClosingSetup`."""
        return cls(setup.q_start, setup.q_target, "tactile", config)

    def reset(self, q_measured: np.ndarray) -> None:
        self.k = 0
        self.command = self.q_start.copy()
        self.states[:] = FingerState.MOVING
        self.states[self.length == 0] = FingerState.DONE
        self._progress[:] = 0.0
        self._still[:] = 0
        self._ended_at[:] = -1
        self._q_previous = np.asarray(q_measured, dtype=float).copy()

    def step(self, obs: Observation) -> np.ndarray:
        cfg = self.config
        self.k = k = obs.k
        q = np.asarray(obs.q, dtype=float)
        speed = np.abs(q - self._q_previous) / obs.dt
        self._q_previous = q.copy()
        for f in np.flatnonzero(self.states == FingerState.MOVING):
            s = finger_slice(f)
            if self.stop_on == "tactile" and obs.contact[f]:
                self._hold_measured(f, q, FingerState.CONTACT)
                continue
            if self.stop_on == "stall" and k > cfg.grace_steps:
                self._still[f] = self._still[f] + 1 if np.all(speed[s] < cfg.stall_velocity) else 0
                if self._still[f] >= cfg.stall_steps:
                    self._hold_measured(f, q, FingerState.STALLED)
                    continue
            if self._ended_at[f] >= 0:
                if k - self._ended_at[f] >= cfg.settle_steps:
                    self.states[f] = FingerState.DONE
                continue
            self._progress[f] = min(self.length[f], self._progress[f] + cfg.velocity * obs.dt)
            target = self.q_start[s] + self._progress[f] * self.direction[s]
            clipped = np.clip(target, self.lower[s], self.upper[s])
            self.command[s] = clipped
            if self._progress[f] >= self.length[f] or np.any(clipped != target):
                self._ended_at[f] = k  # the end of the line or a joint limit
        return self.command.copy()

    @property
    def finished(self) -> bool:
        return bool(np.all(self.states != FingerState.MOVING)) or self.k >= self.config.max_steps


class OpenLoopController(HandController):
    """B5: the planned waypoints (K + 1, 16) rad for K steps, then held; touch is ignored.

    ``settle_steps`` more steps let the fingers arrive (and the loop record the result)."""

    name = "b5"

    def __init__(self, waypoints: np.ndarray, settle_steps: int = 40):
        super().__init__()
        self.waypoints = np.asarray(waypoints, dtype=float)
        if self.waypoints.ndim != 2 or self.waypoints.shape[1] != 16 or len(self.waypoints) < 2:
            raise ValueError(f"waypoints must be (K + 1, 16), got {self.waypoints.shape}")
        self.K = len(self.waypoints) - 1
        self.settle_steps = settle_steps

    @classmethod
    def from_setup(cls, setup, config: OpenLoopConfig) -> OpenLoopController:
        """B5 on the setup's equal-duration trajectories."""
        planned = setup.finger_trajectories()
        controller = cls(planned.waypoints, config.settle_steps)
        controller.planned = planned
        return controller

    def reset(self, q_measured: np.ndarray) -> None:
        self.k = 0
        self.command = self.waypoints[0].copy()
        self.states[:] = FingerState.MOVING

    def step(self, obs: Observation) -> np.ndarray:
        self.k = obs.k
        self.command = self.waypoints[min(obs.k, self.K)].copy()
        if obs.k >= self.K:
            self.states[:] = FingerState.DONE
        return self.command.copy()

    @property
    def finished(self) -> bool:
        return self.k >= self.K + self.settle_steps
