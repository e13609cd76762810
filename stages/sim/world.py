"""The simulated world: a PyBullet DIRECT client with a table, the robot and (later) one object.

Frames: world z up; the table top is the plane z = ``table.top_z`` (0 by default); the robot base
(``lbr4_base_link``) stands on it at the world origin, facing +x, where the object's test location
is. Control: joint position targets at 100 Hz, each held for ``steps_per_control`` physics steps
(PyBullet's stiff position servos with the config's effort caps, or, for the hand with
``drive.hand_joint_pd`` or from :meth:`World.use_hand_joint_pd` on, the Allegro's joint PD as
torques with motor inertia and gravity compensation, to which a command may add joint torques
and full gain matrices); the BioTac model is advanced at every physics step and sampled once
per control step.

Every physics number comes from the world's :class:`SimConfig`: the URDFs carry geometry, inertia
and limits only, and :class:`World` sets joint damping, frictions, effort caps and drive gains at
load; :meth:`World.spawn_object` gives an object its contact from ``config.object_contact``.
"""

from __future__ import annotations

import abc
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import TYPE_CHECKING, Self

import numpy as np
import pybullet as p
from numpy.typing import ArrayLike

from stages.resources import data_path
from stages.robot.description import (
    ALLOWED_COLLISIONS,
    ARM_BASE_LINK,
    ARM_JOINTS,
    HAND_JOINTS,
    HAND_URDF,
    PALM_LINK,
    ROBOT_URDF,
    SKIN_LINKS,
)
from stages.sim.config import RobotContactConfig, SimConfig
from stages.sim.tactile import BioTacArray, BioTacConfig

if TYPE_CHECKING:
    from stages.objects.model import ObjectModel, SpawnedObject
    from stages.sim.protocol import SimWorld, SubstepHook
    from stages.sim.setpoint import JointSetpoint

log = logging.getLogger(__name__)


def apply_skin_contact(rc: RobotContactConfig, client: int, body: int, link: int) -> None:
    """Give link ``link`` of ``body`` the BioTac skin's contact of ``rc`` (lateral, spinning and
    rolling friction, friction anchor): the robot's skins and the pads of
    :mod:`stages.sim.pinch_rig` are made the same way."""
    compliance = {}
    if rc.skin_contact_stiffness is not None:
        compliance = dict(
            contactStiffness=rc.skin_contact_stiffness, contactDamping=rc.skin_contact_damping
        )
    p.changeDynamics(
        body,
        link,
        lateralFriction=rc.skin_lateral_friction,
        spinningFriction=rc.skin_spinning_friction,
        rollingFriction=rc.skin_rolling_friction,
        frictionAnchor=int(rc.skin_friction_anchor),
        physicsClientId=client,
        **compliance,
    )


class HandCommands(abc.ABC):
    """The hand's command state shared by both engines' worlds: the position target (16,) rad,
    the feedforward torque (16,) N*m and full gain matrices (16, 16) of a joint-PD command, and
    the effort caps (16,) N*m in force (``hand_efforts``, the configured caps); the
    three drives' commands (:class:`stages.sim.protocol.SimWorld`), each a call of the world's
    ``_command``."""

    config: SimConfig
    hand_efforts: np.ndarray
    _hand_caps: np.ndarray
    _kp: np.ndarray
    _kd: np.ndarray
    _hand_setpoint: JointSetpoint
    _arm_setpoint: JointSetpoint
    _hand_target: np.ndarray | None = None
    _hand_torque: np.ndarray | None = None
    _hand_stiffness: np.ndarray | None = None
    _hand_damping: np.ndarray | None = None
    _joint_pd: bool = False

    @abc.abstractmethod
    def _command(
        self,
        q_hand: ArrayLike | None,
        q_arm: ArrayLike | None,
        torque: ArrayLike | None,
        gains: tuple[ArrayLike, ArrayLike] | None,
        arm_next: ArrayLike | None,
    ) -> None:
        """The engine's command of the hand (``q_hand`` (16,) rad, None: none; a joint-PD
        ``torque`` (16,) N*m and ``gains`` or None) and the arm (``q_arm`` (7,) rad,
        ``arm_next`` (7,) rad or None), under the configured caps."""

    def command_positions(
        self,
        q_hand: ArrayLike | None,
        q_arm: ArrayLike | None = None,
        *,
        arm_next: ArrayLike | None = None,
    ) -> None:
        """As :meth:`stages.sim.protocol.SimWorld.command_positions`: position targets for
        the hand (16,) and/or the arm (7,) rad under the configured caps."""
        self._command(q_hand, q_arm, None, None, arm_next)

    def command_torques(
        self,
        q_hand: ArrayLike,
        torque: ArrayLike | None,
        gains: tuple[ArrayLike, ArrayLike] | None = None,
        q_arm: ArrayLike | None = None,
        *,
        arm_next: ArrayLike | None = None,
    ) -> None:
        """As :meth:`stages.sim.protocol.SimWorld.command_torques`: the joint PD towards
        ``q_hand`` (16,) rad plus ``torque`` (16,) N*m, with full ``gains`` (16, 16) or the
        configured diagonal ones; ValueError without the joint PD."""
        if not self._joint_pd:
            raise ValueError("a hand torque or gains need the joint PD (use_hand_joint_pd)")
        self._command(q_hand, q_arm, torque, gains, arm_next)

    def hand_pd_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """(16,) N*m/rad and (16,) N*m*s/rad, the joint PD's configured gains (Allegro order:
        index, middle, ring, thumb, joints 0-3 each)."""
        d = self.config.drive
        kp = np.array(3 * list(d.hand_pd_kp_finger) + list(d.hand_pd_kp_thumb), float)
        kd = np.array(3 * list(d.hand_pd_kd_finger) + list(d.hand_pd_kd_thumb), float)
        return kp, kd

    def _store_hand_command(
        self,
        q_hand: ArrayLike,
        hand_torque: ArrayLike | None,
        hand_gains: tuple[ArrayLike, ArrayLike] | None,
    ) -> None:
        """Keep a hand command (see :meth:`_command`)."""
        self._hand_torque = None if hand_torque is None else np.asarray(hand_torque, float)
        self._hand_stiffness, self._hand_damping = (
            (None, None)
            if hand_gains is None
            else (np.asarray(hand_gains[0], float), np.asarray(hand_gains[1], float))
        )
        self._hand_target = np.asarray(q_hand, float).copy()

    def _make_setpoints(self) -> None:
        """The arm's and the hand's :class:`~stages.sim.setpoint.JointSetpoint` (the config's
        ``drive.smooth_targets``)."""
        from stages.sim.setpoint import JointSetpoint

        n, dt = self.config.steps_per_control, self.config.physics.time_step
        smooth = self.config.drive.smooth_targets
        self._hand_setpoint = JointSetpoint(n, dt, smooth)
        self._arm_setpoint = JointSetpoint(n, dt, smooth)

    def _refuse_torque_without_pd(
        self, hand_torque: ArrayLike | None, hand_gains: tuple[ArrayLike, ArrayLike] | None
    ) -> None:
        if (hand_torque is not None or hand_gains is not None) and not self._joint_pd:
            raise ValueError("a hand torque or gains need the joint PD (use_hand_joint_pd)")

    def _pd_torque(
        self, q: np.ndarray, dq: np.ndarray, caps: np.ndarray, q_ref: np.ndarray, dq_ref: np.ndarray
    ) -> np.ndarray:
        """(16,) N*m, the joint PD's torque at joints ``q`` (16,) rad and rates ``dq`` (16,)
        rad/s towards the setpoint ``q_ref`` (16,) rad moving at ``dq_ref`` (16,) rad/s
        (:class:`stages.sim.setpoint.JointSetpoint`): ``kp (q_ref - q) - kd (dq - dq_ref)`` (or
        the command's full gains), plus its feedforward torque, clipped to ``caps`` (16,)."""
        rate_error = dq - dq_ref
        if self._hand_stiffness is None:
            torque = self._kp * (q_ref - q) - self._kd * rate_error
        else:
            assert self._hand_damping is not None
            torque = self._hand_stiffness @ (q_ref - q) - self._hand_damping @ rate_error
        if self._hand_torque is not None:
            torque = torque + self._hand_torque
        clipped: np.ndarray = np.clip(torque, -caps, caps)
        return clipped


@dataclass(frozen=True)
class ContactPoint:
    """One contact point between a robot link and an object body in the last physics step:
    ``link`` the robot link's name, ``position`` (3,) m world (PyBullet: on the link; MuJoCo:
    between the surfaces), ``normal_force`` N, ``friction`` (3,) N world, the friction force
    vector (PyBullet: its two lateral friction forces along their directions), ``normal`` (3,)
    unit world, the contact normal from the object towards the robot link (PyBullet's
    ``contactNormalOnB`` with the robot as A; None where an engine gives none)."""

    link: str
    position: np.ndarray
    normal_force: float
    friction: np.ndarray
    normal: np.ndarray | None = None


@dataclass(frozen=True)
class BodyPose:
    """Pose of a body's URDF/mesh frame: ``position`` (3,) m and ``quaternion`` (4,) xyzw."""

    position: np.ndarray
    quaternion: np.ndarray

    def matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = np.asarray(p.getMatrixFromQuaternion(self.quaternion)).reshape(3, 3)
        T[:3, 3] = self.position
        return T


class World(HandCommands):
    """One simulated world on PyBullet. ``robot``: "full" (LBR4 + hand on the table), "hand"
    (the hand alone, fixed at ``T_world_palm``) or None (table only). Close it with
    :meth:`close` or ``with``."""

    engine = "pybullet"

    def __init__(
        self,
        config: SimConfig | None = None,
        robot: str | None = "full",
        T_world_palm: np.ndarray | None = None,
        tactile: BioTacConfig | None = None,
        seed: int = 0,
    ):
        self.config = config or SimConfig()
        self.seed = seed
        self.client = p.connect(p.DIRECT)
        c, phys = self.client, self.config.physics
        p.setGravity(0, 0, phys.gravity, physicsClientId=c)
        p.setTimeStep(phys.time_step, physicsClientId=c)
        p.setPhysicsEngineParameter(
            numSolverIterations=phys.solver_iterations,
            deterministicOverlappingPairs=1,
            physicsClientId=c,
        )
        self.table = self._make_table()
        self.robot: int | None = None
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {}
        self.tactile: BioTacArray | None = None
        self.time = 0.0
        self._make_setpoints()
        self._substep_hooks: list[SubstepHook] = []
        if robot is not None:
            self._load_robot(robot, T_world_palm, tactile, seed)

    @staticmethod
    def default_table_top() -> float:
        """m; world height of the table top of the default :class:`SimConfig`."""
        return SimConfig().table.top_z

    # ----------------------------------------------------------------------------- building

    def _make_table(self) -> int:
        t, c = self.config.table, self.client
        half = [s / 2 for s in t.size]
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
        visual = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half, rgbaColor=t.rgba, physicsClientId=c
        )
        body = p.createMultiBody(
            0.0,
            shape,
            visual,
            [t.center_xy[0], t.center_xy[1], t.top_z - half[2]],
            physicsClientId=c,
        )
        p.changeDynamics(body, -1, lateralFriction=t.lateral_friction, physicsClientId=c)
        return int(body)

    def _load_robot(
        self,
        robot: str,
        T_world_palm: np.ndarray | None,
        tactile: BioTacConfig | None,
        seed: int,
    ) -> None:
        c = self.client
        if robot == "full":
            self.robot = p.loadURDF(
                str(data_path("robots", ROBOT_URDF)),
                [0, 0, self.config.table.top_z],
                useFixedBase=True,
                flags=p.URDF_USE_SELF_COLLISION,
                physicsClientId=c,
            )
        elif robot == "hand":
            T = np.eye(4) if T_world_palm is None else np.asarray(T_world_palm, float)
            from scipy.spatial.transform import Rotation

            self.robot = p.loadURDF(
                str(data_path("robots", HAND_URDF)),
                T[:3, 3].tolist(),
                Rotation.from_matrix(T[:3, :3]).as_quat().tolist(),
                useFixedBase=True,
                flags=p.URDF_USE_SELF_COLLISION,
                physicsClientId=c,
            )
        else:
            raise ValueError(f"robot must be 'full', 'hand' or None, not {robot!r}")
        self.link_index[ARM_BASE_LINK if robot == "full" else PALM_LINK] = -1  # the base
        for i in range(p.getNumJoints(self.robot, physicsClientId=c)):
            info = p.getJointInfo(self.robot, i, physicsClientId=c)
            self.joint_index[info[1].decode()] = i
            self.link_index[info[12].decode()] = i
        for pair in ALLOWED_COLLISIONS:
            a, b = sorted(pair)
            if a in self.link_index and b in self.link_index:
                p.setCollisionFilterPair(
                    self.robot,
                    self.robot,
                    self.link_index[a],
                    self.link_index[b],
                    0,
                    physicsClientId=c,
                )
        self.arm_joints = [self.joint_index[n] for n in ARM_JOINTS if n in self.joint_index]
        self.hand_joints = [self.joint_index[n] for n in HAND_JOINTS]
        joints, drive = self.config.joints, self.config.drive
        for group, damping in (
            (self.hand_joints, joints.hand_damping),
            (self.arm_joints, joints.arm_damping),
        ):
            for j in group:
                p.changeDynamics(self.robot, j, jointDamping=damping, physicsClientId=c)
        # the client caches joint info at load: refresh it so getJointInfo reports the damping
        p.syncBodyInfo(physicsClientId=c)
        self.hand_efforts = np.full(len(self.hand_joints), drive.hand_effort)
        """(16,) N*m motor caps of the hand joints (the ``forces`` of :meth:`command`)."""
        self.arm_efforts = np.asarray(drive.arm_effort[: len(self.arm_joints)], float)
        """(7,) N*m motor caps of the arm joints; (0,) without the arm."""
        self._hand_caps = self.hand_efforts.copy()
        if drive.hand_joint_pd:
            self.use_hand_joint_pd()
        rc = self.config.robot_contact
        skins = [self.link_index[n] for n in SKIN_LINKS]
        for link in [-1, *self.link_index.values()]:
            p.changeDynamics(
                self.robot, link, lateralFriction=rc.link_lateral_friction, physicsClientId=c
            )
        for link in skins:
            apply_skin_contact(rc, c, self.robot, link)
        self.tactile = BioTacArray(
            c, self.robot, skins, self.config.physics.time_step, tactile, seed=seed
        )

    @property
    def hand_joint_pd(self) -> bool:
        """Whether the hand is driven by the joint PD (from the config, or since
        :meth:`use_hand_joint_pd`)."""
        return self._joint_pd

    def use_hand_joint_pd(self) -> None:
        """Drive the hand by the Allegro's joint PD from now on (a no-op when it already is):
        the PD's gains (16,), the motors' inertia on the moving hand links (every link below
        the palm), their weights (for gravity compensation), and the servos released. The PD
        holds the joints measured now until the next :meth:`command`."""
        if self._joint_pd:
            return
        self._joint_pd = True
        d, c = self.config.drive, self.client
        self._kp, self._kd = self.hand_pd_gains()
        palm = self.link_index[PALM_LINK]
        parent = {
            i: p.getJointInfo(self.robot, i, physicsClientId=c)[16]
            for i in range(p.getNumJoints(self.robot, physicsClientId=c))
        }

        def below_palm(link: int) -> bool:
            if palm == -1:  # the hand alone: the palm is the base
                return True
            while link != -1:
                link = parent[link]
                if link == palm:
                    return True
            return False

        g = -self.config.physics.gravity
        self._carried_links, self._carried_lift = [], []
        for i in filter(below_palm, parent):
            mass, _, inertia = p.getDynamicsInfo(self.robot, i, physicsClientId=c)[:3]
            if mass > 0:  # massless frames (the BioTac surface) carry no weight
                self._carried_links.append(i)
                self._carried_lift.append((0.0, 0.0, g * mass))
            if i in self.hand_joints:  # the link a motor turns carries that motor's inertia
                p.changeDynamics(
                    self.robot,
                    i,
                    localInertiaDiagonal=[m + d.hand_armature for m in inertia],
                    physicsClientId=c,
                )
        p.setJointMotorControlArray(
            self.robot, self.hand_joints, p.VELOCITY_CONTROL, forces=[0.0] * 16, physicsClientId=c
        )
        if self.hand_joints and self._hand_target is not None:
            self._hand_target = self.hand_joint_positions()
            self._hand_setpoint.reset(self._hand_target)

    def _drive_hand(self) -> None:
        """The joint PD's torques for the next physics step, clipped to the effort caps, and
        the hand links' weight carried (gravity compensation)."""
        c, d = self.client, self.config.drive
        states = p.getJointStates(self.robot, self.hand_joints, physicsClientId=c)
        q = np.fromiter((s[0] for s in states), float, 16)
        dq = np.fromiter((s[1] for s in states), float, 16)
        torque = self._pd_torque(q, dq, self._hand_caps, *self._hand_setpoint.advance())
        p.setJointMotorControlArray(
            self.robot,
            self.hand_joints,
            p.TORQUE_CONTROL,
            forces=torque.tolist(),
            physicsClientId=c,
        )
        if d.hand_gravity_compensation:
            links = p.getLinkStates(self.robot, self._carried_links, physicsClientId=c)
            for link, state, lift in zip(
                self._carried_links, links, self._carried_lift, strict=True
            ):
                p.applyExternalForce(
                    self.robot, link, lift, state[0], p.WORLD_FRAME, physicsClientId=c
                )

    def close(self) -> None:
        if self.client is not None and p.isConnected(self.client):
            p.disconnect(self.client)
        self.client = None

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # ----------------------------------------------------------------------------- objects

    def spawn_object(
        self,
        model: ObjectModel,
        yaw: float = 0.0,
        xy: tuple[float, float] | None = None,
        *,
        visual: bool = True,
    ) -> SpawnedObject:
        """Put ``model`` upright on the table, ``yaw`` rad about world +z, its object-frame
        origin at ``xy`` (2,) m (default ``config.object_xy``), 1 mm above the top; its friction
        and compliance are ``config.object_contact.for_object(model.name, model.mass)``."""
        xy = self.config.object_xy if xy is None else xy
        position = model.resting_position(xy, self.config.table.top_z)
        contact = self.config.object_contact.for_object(model.name, model.mass)
        # the (3,) array is read as a sequence of floats
        return model.spawn(self.client, position, yaw, visual=visual, contact=contact)  # type: ignore[arg-type]

    # ----------------------------------------------------------------------------- contacts

    def contact_points(self, bodies: Sequence[int], link: str | None = None) -> list[ContactPoint]:
        """The contact points of the last physics step between the robot (or its link
        ``link``) and any of ``bodies``, body by body in PyBullet's order."""
        c = self.client
        names = {index: name for name, index in self.link_index.items()}
        extra = {} if link is None else {"linkIndexA": self.link_index[link]}
        return [
            ContactPoint(
                names.get(hit[3], str(hit[3])),
                np.asarray(hit[5]),
                hit[9],
                # getContactPoints: [10] lateral friction 1 (N) along [11], [12] along [13]
                hit[10] * np.asarray(hit[11]) + hit[12] * np.asarray(hit[13]),
                np.asarray(hit[7]),  # contactNormalOnB: on the object, towards the robot
            )
            for body in bodies
            for hit in p.getContactPoints(self.robot, body, physicsClientId=c, **extra)
        ]

    def table_force(self, bodies: Sequence[int]) -> float:
        """N, the table's summed normal push on ``bodies`` in the last physics step."""
        total: float = sum(
            max(hit[9], 0.0)
            for body in bodies
            for hit in p.getContactPoints(body, self.table, physicsClientId=self.client)
        )
        return total

    def object_mass(self, bodies: Sequence[int]) -> float:
        """kg, the summed mass of ``bodies`` (every link)."""
        total, c = 0.0, self.client
        for body in bodies:
            for link in range(-1, p.getNumJoints(body, physicsClientId=c)):
                total += p.getDynamicsInfo(body, link, physicsClientId=c)[0]
        return total

    def object_friction(self, bodies: Sequence[int]) -> float:
        """The object's lateral friction coefficient (its base link's; PyBullet multiplies it
        with the skin's for a contact pair)."""
        return float(p.getDynamicsInfo(bodies[0], -1, physicsClientId=self.client)[1])

    # ----------------------------------------------------------------------------- robot state

    def reset_joints(self, q_hand: ArrayLike | None = None, q_arm: ArrayLike | None = None) -> None:
        """Teleport joints (no dynamics) and make the motors hold them."""
        c = self.client
        for joints, q in ((self.hand_joints, q_hand), (self.arm_joints, q_arm)):
            if q is None:
                continue
            for j, v in zip(joints, np.asarray(q, float), strict=True):
                p.resetJointState(self.robot, j, float(v), 0.0, physicsClientId=c)
        if q_hand is not None:
            self._hand_setpoint.reset(q_hand)
        if q_arm is not None:
            self._arm_setpoint.reset(q_arm)
        self.command_positions(q_hand, q_arm)

    def _command(
        self,
        q_hand: ArrayLike | None,
        q_arm: ArrayLike | None,
        hand_torque: ArrayLike | None,
        hand_gains: tuple[ArrayLike, ArrayLike] | None,
        arm_next: ArrayLike | None,
    ) -> None:
        """Set position targets (rad) for the hand (16,) and/or arm (7,) motors under their
        configured caps. Only with the joint PD: ``hand_torque`` (16,) N*m is added to its
        torques before the caps (None: none), and ``hand_gains`` = (stiffness, damping), each
        (16, 16) N*m/rad and N*m*s/rad, replace its diagonal gains for this command (None: the
        configured gains). ``arm_next`` (7,) rad: the arm command after this one, when the arm
        follows a planned path (its setpoint is then a C1 curve through the commands,
        :class:`stages.sim.setpoint.JointSetpoint`). The drives' public commands
        (:meth:`command_positions`, :meth:`command_torques`) call it."""
        d = self.config.drive
        if q_hand is not None:
            self._store_hand_command(q_hand, hand_torque, hand_gains)
            self._hand_caps = self.hand_efforts  # a cap set on hand_efforts holds from here
            assert self._hand_target is not None
            self._hand_setpoint.command(self._hand_target)
            if not (self._joint_pd or d.smooth_targets):  # held servo target: set it once
                self._servo_hand(self._hand_target, None)
        if q_arm is not None and self.arm_joints:
            self._arm_setpoint.command(q_arm, arm_next)
            if not d.smooth_targets:
                assert self._arm_setpoint.target is not None
                self._servo_arm(self._arm_setpoint.target, None)

    def _servo_hand(self, q_ref: np.ndarray, dq_ref: np.ndarray | None) -> None:
        """The hand's position servos towards ``q_ref`` (16,) rad at ``dq_ref`` (16,) rad/s
        (None: PyBullet's default zero target velocity), under the command's caps."""
        d = self.config.drive
        self._servo(self.hand_joints, q_ref, dq_ref, self._hand_caps, d.hand_position_gain,
                    d.hand_velocity_gain)  # fmt: skip

    def _servo_arm(self, q_ref: np.ndarray, dq_ref: np.ndarray | None) -> None:
        """The arm's position servos towards ``q_ref`` (7,) rad at ``dq_ref`` (7,) rad/s (None:
        zero target velocity)."""
        d = self.config.drive
        self._servo(self.arm_joints, q_ref, dq_ref, self.arm_efforts, d.arm_position_gain,
                    d.arm_velocity_gain)  # fmt: skip

    def _servo(
        self,
        joints: list[int],
        q_ref: np.ndarray,
        dq_ref: np.ndarray | None,
        caps: np.ndarray,
        position_gain: float,
        velocity_gain: float,
    ) -> None:
        """PyBullet's POSITION_CONTROL on ``joints`` towards ``q_ref`` rad at ``dq_ref`` rad/s
        (None: its default zero target velocity) under ``caps`` N*m, with the drive's gains."""
        velocity = {} if dq_ref is None else {"targetVelocities": np.asarray(dq_ref).tolist()}
        p.setJointMotorControlArray(
            self.robot,
            joints,
            p.POSITION_CONTROL,
            targetPositions=np.asarray(q_ref, float).tolist(),
            forces=np.asarray(caps, float).tolist(),
            positionGains=[position_gain] * len(joints),
            velocityGains=[velocity_gain] * len(joints),
            physicsClientId=self.client,
            **velocity,
        )

    def hand_joint_positions(self) -> np.ndarray:
        """(16,) measured hand joints, rad."""
        states = p.getJointStates(self.robot, self.hand_joints, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def hand_joint_torques(self) -> np.ndarray:
        """(16,) N*m, the torques the hand's motors applied in the last physics step, as
        PyBullet reports them (``appliedJointMotorTorque``: what the position servos push
        with)."""
        states = p.getJointStates(self.robot, self.hand_joints, physicsClientId=self.client)
        return np.array([s[3] for s in states])

    def arm_joint_targets(self) -> np.ndarray:
        """(7,) rad, the arm's last command (the measured joints before any): where a planned
        motion continues from, so that its commands never jump to the measured joints."""
        target = self._arm_setpoint.target
        return self.arm_joint_positions() if target is None else target.copy()

    def arm_joint_positions(self) -> np.ndarray:
        """(7,) measured arm joints, rad."""
        states = p.getJointStates(self.robot, self.arm_joints, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def robot_clear(self, bodies: Sequence[int], clearance: float) -> bool:
        """True when every robot link above the arm's base (whose plate stands on the table)
        keeps ``clearance`` m from each of ``bodies`` at the current joint positions."""
        base = {self.link_index[n] for n in (ARM_BASE_LINK, "lbr4_0_link") if n in self.link_index}
        return not any(
            hit[3] not in base
            for body in bodies
            for hit in p.getClosestPoints(self.robot, body, clearance, physicsClientId=self.client)
        )

    def link_pose(self, name: str) -> BodyPose:
        """World pose of a robot link's URDF frame."""
        if self.link_index[name] == -1:
            position, quaternion = p.getBasePositionAndOrientation(
                self.robot, physicsClientId=self.client
            )
        else:
            state = p.getLinkState(
                self.robot,
                self.link_index[name],
                computeForwardKinematics=True,
                physicsClientId=self.client,
            )
            position, quaternion = state[4], state[5]
        return BodyPose(np.asarray(position), np.asarray(quaternion))

    # ----------------------------------------------------------------------------- time

    def physics_step(self) -> None:
        """One physics step: the drives' setpoints for it first (the hand's joint PD, when
        configured; with ``drive.smooth_targets`` the servos' interpolated targets and their
        velocities), then the step; the BioTacs integrate their skin forces, and the substep
        hooks (:meth:`add_substep_hook`) read the world."""
        if self._hand_target is not None:
            if self._joint_pd:
                self._drive_hand()
            elif self.config.drive.smooth_targets:
                self._servo_hand(*self._hand_setpoint.advance())
        if self.config.drive.smooth_targets and self._arm_setpoint.target is not None:
            self._servo_arm(*self._arm_setpoint.advance())
        p.stepSimulation(physicsClientId=self.client)
        self.time += self.config.physics.time_step
        if self.tactile is not None:
            self.tactile.physics_step()
        for hook in self._substep_hooks:
            hook()

    def add_substep_hook(self, hook: SubstepHook) -> None:
        """Call ``hook()`` after every physics step from now on (a probe that measures what the
        simulator does between control steps); :meth:`remove_substep_hook` stops it."""
        self._substep_hooks.append(hook)

    def remove_substep_hook(self, hook: SubstepHook) -> None:
        self._substep_hooks.remove(hook)

    def control_step(self) -> np.ndarray | None:
        """One 10 ms control period; returns the (4,) raw P_DC sample at its end (or None
        without a robot)."""
        for _ in range(self.config.steps_per_control):
            self.physics_step()
        return None if self.tactile is None else self.tactile.sample()

    def settle(self, body: int, max_time: float = 3.0, speed: float = 2e-3) -> float:
        """Step until ``body`` rests (linear speed < ``speed`` m/s and angular < 10x that rad/s
        for 0.2 s) or ``max_time`` s pass; returns the simulated time taken."""
        c, dt = self.client, self.config.physics.time_step
        still, t = 0.0, 0.0
        while t < max_time:
            self.physics_step()
            t += dt
            v, w = p.getBaseVelocity(body, physicsClientId=c)
            still = (
                still + dt
                if (np.linalg.norm(v) < speed and np.linalg.norm(w) < 10 * speed)
                else 0.0
            )
            if still >= 0.2:
                break
        log.debug("body %d settled after %.2f s", body, t)
        return t


def _conforms(world: World) -> SimWorld:
    """(For the type checker: fails when :class:`World` drifts from the protocol.)"""
    return world
