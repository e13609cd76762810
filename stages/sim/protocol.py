"""The interface both physics engines' worlds implement: :class:`SimWorld`.

:func:`stages.sim.worlds.make_world` returns a :class:`SimWorld` (PyBullet's
:class:`stages.sim.world.World` or MuJoCo's :class:`stages.sim.mujoco_world.MujocoWorld`); the
episode engine, the closing loop and the measurements of :mod:`stages.episode` use a world only
through it. Each world module asserts its class against it (``_conforms``), so that the type
checker (``make lint``) fails when one drifts.

Conventions: SI units (m, rad, s, N, N*m, kg); frames: world, z up, the table top the plane
z = ``config.table.top_z``; quaternions (x, y, z, w). Joint vectors are in the order of
:data:`stages.robot.description.HAND_JOINTS` (16: index, middle, ring, thumb, joints 0-3 each)
and :data:`stages.robot.description.ARM_JOINTS` (7). ``bodies`` are the engine's body ids of an
object (:attr:`stages.objects.model.SpawnedObject.body_ids`).

A hand command takes one of two drives (each holds until the next command; the arm's targets
ride along on either):

- :meth:`SimWorld.command_positions`: position targets under the configured effort caps;
- :meth:`SimWorld.command_torques`: the Allegro joint PD (:meth:`SimWorld.use_hand_joint_pd`)
  towards position targets, plus a feedforward torque and optionally full gain matrices.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from types import TracebackType
from typing import TYPE_CHECKING, Protocol, Self

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    from stages.objects.model import ObjectModel, SpawnedObject
    from stages.sim.config import SimConfig
    from stages.sim.tactile import BioTacArray
    from stages.sim.world import BodyPose, ContactPoint

SubstepHook = Callable[[], None]
"""Called with no arguments after every physics step (it reads the world it was given)."""


class SimWorld(Protocol):
    """One simulated world (table, robot, at most one object per MuJoCo world) on one physics
    engine, stepped at ``config.physics.time_step`` with control periods of
    ``config.steps_per_control`` physics steps (100 Hz)."""

    # ----------------------------------------------------------------------------- state

    @property
    def config(self) -> SimConfig:
        """Every physics number of this world (engine, time step, drives, frictions, table)."""
        ...

    @property
    def tactile(self) -> BioTacArray | None:
        """The four BioTacs on the robot's skins (None without a robot)."""
        ...

    @property
    def time(self) -> float:
        """s, simulated time since the world was built."""
        ...

    @property
    def seed(self) -> int:
        """The seed of this world's sensor noise (the BioTacs' and the sensed contacts')."""
        ...

    @property
    def client(self) -> int | None:
        """The PyBullet client id the camera (:func:`stages.sim.camera.render`) draws from;
        None where the world is not PyBullet's (nothing can render it)."""
        ...

    @property
    def hand_joint_pd(self) -> bool:
        """Whether the hand is driven by the joint PD (from ``config.drive.hand_joint_pd``, or
        since :meth:`use_hand_joint_pd`)."""
        ...

    def close(self) -> None:
        """Release the engine's resources; the world is unusable afterwards."""
        ...

    def __enter__(self) -> Self: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """:meth:`close`."""
        ...

    # ----------------------------------------------------------------------------- objects

    def spawn_object(
        self,
        model: ObjectModel,
        yaw: float = 0.0,
        xy: tuple[float, float] | None = None,
        *,
        visual: bool = True,
    ) -> SpawnedObject:
        """Put ``model`` upright on the table, turned ``yaw`` rad about world +z, its
        object-frame origin at ``xy`` (2,) m world (None: ``config.object_xy``), just above the
        top; its friction and compliance from ``config.object_contact``. ``visual``: give it a
        visual shape (PyBullet only)."""
        ...

    def settle(self, body: int, max_time: float = 3.0, speed: float = 2e-3) -> float:
        """Step until the object of main body ``body`` rests (linear speed < ``speed`` m/s and
        angular < 10 x ``speed`` rad/s for 0.2 s) or ``max_time`` s pass; returns the
        simulated time taken, s."""
        ...

    # ----------------------------------------------------------------------------- contacts

    def contact_points(self, bodies: Sequence[int], link: str | None = None) -> list[ContactPoint]:
        """The contact points of the last physics step between the robot (or only its link
        named ``link``) and any of ``bodies``, in the engine's order (world frame, N)."""
        ...

    def table_force(self, bodies: Sequence[int]) -> float:
        """N, the table's summed normal push on ``bodies`` in the last physics step."""
        ...

    def object_mass(self, bodies: Sequence[int]) -> float:
        """kg, the summed mass of ``bodies``."""
        ...

    def object_friction(self, bodies: Sequence[int]) -> float:
        """The object's own lateral friction coefficient (the engine combines it with the
        skin's for a contact pair)."""
        ...

    # ----------------------------------------------------------------------------- robot

    def reset_joints(self, q_hand: ArrayLike | None = None, q_arm: ArrayLike | None = None) -> None:
        """Teleport the hand to ``q_hand`` (16,) rad and/or the arm to ``q_arm`` (7,) rad (None:
        as they are; no dynamics, zero velocities) and hold them there by position commands
        (:meth:`command_positions`)."""
        ...

    def command_positions(
        self,
        q_hand: ArrayLike | None,
        q_arm: ArrayLike | None = None,
        *,
        arm_next: ArrayLike | None = None,
    ) -> None:
        """Position targets for the hand ``q_hand`` (16,) rad under the configured effort caps
        (the servos, or the joint PD when it drives the hand) and/or the arm ``q_arm`` (7,)
        rad; None: that group keeps its command. ``arm_next`` (7,) rad: the arm's command
        after this one when the arm follows a planned path (its setpoint is then a C1 curve
        through the commands, :class:`stages.sim.setpoint.JointSetpoint`)."""
        ...

    def command_torques(
        self,
        q_hand: ArrayLike,
        torque: ArrayLike | None,
        gains: tuple[ArrayLike, ArrayLike] | None = None,
        q_arm: ArrayLike | None = None,
        *,
        arm_next: ArrayLike | None = None,
    ) -> None:
        """The joint PD towards ``q_hand`` (16,) rad plus the feedforward ``torque`` (16,) N*m
        (None: none), before the configured caps; ``gains`` = (stiffness, damping), each
        (16, 16) N*m/rad and N*m*s/rad, replace the PD's diagonal gains for this command
        (None: :meth:`hand_pd_gains`). Needs the joint PD (:meth:`use_hand_joint_pd`;
        ValueError otherwise). ``q_arm``, ``arm_next`` as :meth:`command_positions`."""
        ...

    def hand_pd_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """The joint PD's configured gains: (16,) N*m/rad and (16,) N*m*s/rad."""
        ...

    def use_hand_joint_pd(self) -> None:
        """Drive the hand by the Allegro's joint PD from now on (a no-op when it already is);
        it holds the joints measured now until the next command."""
        ...

    def hand_joint_positions(self) -> np.ndarray:
        """(16,) rad, the measured hand joints."""
        ...

    def hand_joint_torques(self) -> np.ndarray:
        """(16,) N*m, the torques the hand's motors applied in the last physics step."""
        ...

    def arm_joint_positions(self) -> np.ndarray:
        """(7,) rad, the measured arm joints ((0,) without the arm)."""
        ...

    def arm_joint_targets(self) -> np.ndarray:
        """(7,) rad, the arm's last command (the measured joints before any)."""
        ...

    def link_pose(self, name: str) -> BodyPose:
        """World pose of the robot link ``name``'s URDF frame."""
        ...

    # ----------------------------------------------------------------------------- time

    def physics_step(self) -> None:
        """One physics step (``config.physics.time_step`` s): the drives' setpoints, the step,
        the BioTacs' integration, then the substep hooks."""
        ...

    def control_step(self) -> np.ndarray | None:
        """One control period (``config.steps_per_control`` physics steps); returns the (4,)
        int raw P_DC sample at its end (None without a robot)."""
        ...

    def add_substep_hook(self, hook: SubstepHook) -> None:
        """Call ``hook()`` after every physics step from now on."""
        ...

    def remove_substep_hook(self, hook: SubstepHook) -> None:
        """Stop calling ``hook`` (added by :meth:`add_substep_hook`)."""
        ...
