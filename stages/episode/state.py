"""What an episode carries from phase to phase (:class:`EpisodeState`), and its control tick.

The phases of :mod:`stages.episode.phases` read the world, the plan and the config from the
state and write their measurements into its ``result`` (the outcome record), ``grip`` (the
grasp's force measurements) and ``timing``; every control step goes through
:meth:`EpisodeState.tick`, which commands the world, steps it and logs the step.
Units: m, rad, s; frames: world (z up) unless named.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from stages.control.squeezes import HandCommand, PositionCommand
from stages.episode.config import EpisodeConfig
from stages.io.episode import EpisodeLog
from stages.sim.protocol import SimWorld

if TYPE_CHECKING:
    from stages.sim.tactile import BioTacArray


class ObjectPoseTrace:
    """The object frame's world pose at every control step, for the log's ``object_pose``.

    Each step only reads the main body's base (centre-of-mass) pose from the engine; the rows,
    xyz m + quaternion xyzw of ``T_world_com @ inv(T_obj_com)`` (the object frame, as
    ``SpawnedObject.pose_world_obj``), are made in one batch by :meth:`rows` (the same scipy
    conversions as one per step, element by element, at a fraction of the cost).
    """

    def __init__(self, spawned: Any) -> None:
        from stages.geometry.rigid import invert

        self._spawned = spawned
        self._T_com_obj = invert(spawned.T_obj_com[0])
        self._samples: list[tuple[tuple[float, ...], tuple[float, ...]]] = []

    def sample(self) -> None:
        self._samples.append(self._spawned.base_pose(0))

    def rows(self) -> list[np.ndarray]:
        """(7,) float64 pose rows, one per :meth:`sample`."""
        from scipy.spatial.transform import Rotation

        if not self._samples:
            return []
        position = np.array([pos for pos, _ in self._samples], float)
        quaternion = np.array([quat for _, quat in self._samples], float)
        T_world_com = np.tile(np.eye(4), (len(position), 1, 1))
        T_world_com[:, :3, :3] = Rotation.from_quat(quaternion).as_matrix()
        T_world_com[:, :3, 3] = position
        T = T_world_com @ self._T_com_obj
        poses = np.concatenate([T[:, :3, 3], Rotation.from_matrix(T[:, :3, :3]).as_quat()], axis=1)
        return list(poses)

    def fill(self, log: EpisodeLog) -> None:
        """Put the sampled poses into ``log``'s ``object_pose`` rows (zeros until now)."""
        log.rows["object_pose"] = self.rows()


def with_next(rows: np.ndarray) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """``(row, next row)`` pairs of a planned path's commands (J,) (the last row's next is
    itself: the path ends at rest), for the drives' C1 setpoint
    (:class:`stages.sim.setpoint.JointSetpoint`)."""
    for k in range(len(rows)):
        yield rows[k], rows[min(k + 1, len(rows) - 1)]


_UNFILLED_POSE = np.zeros(7)
"""The log's object pose row until :meth:`ObjectPoseTrace.fill` writes the real ones."""


@dataclass
class EpisodeState:
    """One episode under way: its inputs, what the phases have measured, and the log.

    Inputs: ``world`` (a simulated world holding the settled object ``spawned``), ``plan`` (an
    :class:`stages.episode.engine.EpisodePlan`), ``config``, ``kinematics`` (a
    :class:`stages.robot.kinematics.RobotKinematics`), ``sdf`` / ``grip_sdf`` (SDF^ in the world
    frame for the controller / the grip; None: none) and ``hc_gate`` (measured hand joints (16,)
    rad -> h_c probability; None: no gate).
    """

    world: SimWorld
    spawned: Any
    plan: Any
    config: EpisodeConfig
    kinematics: Any
    sdf: Any = None
    grip_sdf: Any = None
    hc_gate: Any = None
    result: dict[str, Any] = field(default_factory=dict)
    """The outcome record (JSON-ready), filled phase by phase."""
    grip: dict[str, Any] = field(default_factory=dict)
    """The grasp's force measurements (``result["grip"]`` at the end)."""
    timing: dict[str, float] = field(default_factory=dict)
    """s of wall time per group of phases."""
    pictures: dict[str, np.ndarray] = field(default_factory=dict)
    log: EpisodeLog = field(default_factory=EpisodeLog)
    ended: bool = False
    """True once a phase has ended the grasp (an h_c rejection): only the phases that run
    after the end follow."""
    abandoned: bool = False
    """True once a phase has ended the episode before anything was grasped (a robot link
    touched the object while approaching): nothing follows, not even the grip's record."""
    # measured along the way (None until the phase that measures it; read through the
    # properties below, which refuse a phase that runs out of order)
    palm_measured: np.ndarray | None = None
    """(4, 4) the palm's pose measured after the tare."""
    controller: Any = None
    closing: Any = None
    """The :class:`stages.control.loop.ClosingRun` of the close phase."""
    closed: Any = None
    """The skins' contact state at the end of closing."""
    object_before: np.ndarray | None = None
    """(4, 4) the object's pose before closing."""
    object_after: np.ndarray | None = None
    """(4, 4) the object's pose after closing."""
    table_touch: Any = None
    squeeze: Any = None
    """The :class:`stages.control.squeezes.SqueezeDriver` from the switch on."""
    squeeze_step: int = 0
    raw: np.ndarray | None = None
    """The BioTacs' last raw sample."""
    q_final: np.ndarray = field(default_factory=lambda: np.zeros(16))
    """(16,) rad, the hand joints measured after the squeeze (the preshape until then)."""
    lift_waypoints: np.ndarray | None = None
    """(L, 7) rad, the arm's lift waypoints."""
    lift_reachable: bool = False
    friction: float = 0.0
    mass: float = 0.0
    poses: ObjectPoseTrace = field(init=False)

    def __post_init__(self) -> None:
        self.poses = ObjectPoseTrace(self.spawned)
        self.q_final = np.asarray(self.plan.q_preshape, float)

    @property
    def bodies(self) -> list[int]:
        return list(self.spawned.body_ids)

    @property
    def rate(self) -> float:
        """Hz, the control rate."""
        return float(self.world.config.control_rate_hz)

    @property
    def tactile(self) -> BioTacArray:
        """The robot's BioTacs (an episode needs them: its closing stops on touch)."""
        if self.world.tactile is None:
            raise RuntimeError("an episode needs a robot with BioTac fingertips")
        return self.world.tactile

    @property
    def T_world_palm(self) -> np.ndarray:
        """(4, 4) the palm's pose measured by the tare phase."""
        return _measured(self.palm_measured, "the palm's pose (tare)")

    @property
    def pose_before(self) -> np.ndarray:
        """(4, 4) the object's pose before closing (close)."""
        return _measured(self.object_before, "the object's pose before closing (close)")

    @property
    def pose_after(self) -> np.ndarray:
        """(4, 4) the object's pose after closing (close)."""
        return _measured(self.object_after, "the object's pose after closing (close)")

    @property
    def lift_path(self) -> np.ndarray:
        """(L, 7) rad, the arm's lift waypoints (lift)."""
        return _measured(self.lift_waypoints, "the lift's waypoints (lift)")

    def tick(
        self,
        phase: str,
        command: HandCommand | None,
        q_arm: np.ndarray | None = None,
        arm_next: np.ndarray | None = None,
        *,
        raw: np.ndarray | None = None,
        q_logged: np.ndarray | None = None,
        contact_flags: np.ndarray | None = None,
    ) -> np.ndarray | None:
        """One control step of ``phase``: send ``command`` (with the arm's (7,) rad and its
        next row) and step the world, or, with ``raw`` given, only log a step a closing loop
        has already taken (its command ``q_logged``). Returns the BioTacs' raw sample."""
        world = self.world
        if raw is None:
            if command is None:
                raise ValueError("a control step that is not logged only needs a command")
            command.send(world, q_arm, arm_next)
            raw = world.control_step()
            q_logged = command.q
        self.log.append(
            world.time,
            phase,
            q_logged,
            world.hand_joint_positions(),
            world.arm_joint_positions(),
            raw,
            np.zeros(4, bool) if contact_flags is None else contact_flags,
            _UNFILLED_POSE,  # ObjectPoseTrace.fill writes the rows before the log is returned
        )
        self.poses.sample()
        return raw

    def hold_position(
        self,
        phase: str,
        q_hand: np.ndarray,
        q_arm: np.ndarray | None = None,
        arm_next: np.ndarray | None = None,
    ) -> np.ndarray | None:
        """One step with the hand at position targets ``q_hand`` (16,) rad."""
        return self.tick(phase, PositionCommand(q_hand), q_arm, arm_next)

    def grip_command(self) -> HandCommand:
        """The squeeze's command for its next step, from the BioTacs' last sample."""
        biotac = self.tactile.config
        newton_per_count = biotac.pascal_per_count / biotac.gain_pa_per_newton
        self.squeeze_step += 1
        raw = _measured(self.raw, "the BioTacs' last sample")
        force = np.clip(self.tactile.tared(raw), 0.0, None) * newton_per_count
        command: HandCommand = self.squeeze.command(
            self.squeeze_step, self.world.hand_joint_positions(), force
        )
        return command


def _measured(value: np.ndarray | None, what: str) -> np.ndarray:
    """``value``, measured by an earlier phase; a phase run out of order is a RuntimeError."""
    if value is None:
        raise RuntimeError(f"{what} is not measured yet: the episode's phases ran out of order")
    return value
