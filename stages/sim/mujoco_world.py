"""The simulated world on MuJoCo: the same table, robot, object, drives and BioTacs as
:class:`stages.sim.world.World`, for the episode engine (``execute`` with ``engine = "mujoco"``
in the physics config; issue 14, item 8).

What is the same as PyBullet's world: the robot URDF (MuJoCo loads it directly; fixed links
kept as bodies, visuals discarded), the table box, the object's collision pieces, mass and
principal inertia, every friction coefficient, damping, effort cap, time step and control rate of
the :class:`SimConfig`, the BioTac model (:class:`stages.sim.tactile.BioTacArray` fed the skins'
normal forces every physics step), the Allegro joint PD and its gravity compensation.

What MuJoCo does differently, and how it is set (:class:`stages.sim.config.MujocoConfig`):

- **contact**: soft constraints with elliptic friction cones, ``impratio`` and no-slip
  iterations (DexGraspBench's MuJoCo grasp test); the BioTac skins have ``condim`` 6, i.e. a
  torsional friction of ``robot_contact.skin_spinning_friction`` m (the soft-finger disc) and
  rolling friction, on top of sliding friction. A pair's coefficients are Bullet's combination
  of the two surfaces' (:func:`combined_friction`: skin 0.8 x object 1.0 = 0.8; torsion
  0.003 x 1.0 + 0.001 x 0.8 = 3.8 mm): the robot's and the table's geoms take priority over
  the object's and carry the pair's values (one object per world);
- **the arm** follows its commands exactly (its joints are given the commanded positions and
  velocities every physics step, linearly within each 10 ms control period, with a large motor
  inertia so that contact forces do not move it): MuJoCo has no kinematic joints, and
  PyBullet's LBR4 servos track with caps of 38-176 N*m that no grasped object reaches;
- **the hand's servo**: a position actuator of ``hand_servo_kp`` with the effort cap as its
  force range (PyBullet's stiff servo pushes with the cap at any error), and the motors'
  inertia ``drive.hand_armature`` on every hand joint always (MuJoCo's servo needs it to be
  stable; PyBullet's constraint servo does not);
- the foam brick's compliant contact (N/m, N*s/m) becomes MuJoCo's (time constant
  sqrt(m / k), damping ratio b / (2 sqrt(k m))) on every geom, since only one object is in the
  world; MuJoCo raises a time constant below two time steps to two steps (the brick's 3 ms
  becomes 6.7 ms at 1/300 s: as stiff as the engine allows at this step).

Not here: the camera (perception and the scene stay PyBullet's) and ``robot_clear`` (data
collection is PyBullet's). Frames: world z up, table top at ``config.table.top_z``; quaternions
in the API are (x, y, z, w) as in the rest of the tree (MuJoCo's own are w first).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from types import TracebackType
from typing import TYPE_CHECKING, Any, Self

import numpy as np
from numpy.typing import ArrayLike

from stages.errors import InputError
from stages.geometry.rigid import invert, to_matrix
from stages.objects.model import SpawnedObject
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
from stages.sim.config import SimConfig
from stages.sim.tactile import BioTacArray, BioTacConfig
from stages.sim.world import BodyPose, ContactPoint, HandCommands

if TYPE_CHECKING:
    from stages.objects.contact import ContactParams
    from stages.objects.model import ObjectModel
    from stages.objects.parts import Part
    from stages.sim.protocol import SimWorld, SubstepHook

ARM_ARMATURE = 1.0e4
"""kg*m^2 on each arm joint: makes the prescribed arm immovable by contact within a physics
step (a stand-in for a kinematic joint; no physical value)."""
SKIN_PRIORITY, ROBOT_PRIORITY = 2, 1
"""Geom priorities: a contact takes the higher-priority geom's friction and solver settings."""


def combined_friction(a: tuple[float, float, float], b: tuple[float, float, float]) -> list[float]:
    """A contact pair's (sliding, torsional m, rolling m) friction from its two surfaces' own
    ``(mu, spinning, rolling)`` as Bullet combines them (``btManifoldResult::
    calculateCombined*``): mu_a mu_b, s_a mu_b + s_b mu_a, r_a mu_b + r_b mu_a; MuJoCo takes a
    pair's values from the geom of higher priority, which carries these."""
    (mu_a, s_a, r_a), (mu_b, s_b, r_b) = a, b
    return [mu_a * mu_b, s_a * mu_b + s_b * mu_a, r_a * mu_b + r_b * mu_a]


def _wxyz(quaternion_xyzw: Sequence[float] | np.ndarray) -> np.ndarray:
    x, y, z, w = quaternion_xyzw
    return np.array([w, x, y, z], float)


def _xyzw(quaternion_wxyz: Sequence[float] | np.ndarray) -> np.ndarray:
    w, x, y, z = quaternion_wxyz
    return np.array([x, y, z, w], float)


def _quat_wxyz_of(R: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return _wxyz(Rotation.from_matrix(R).as_quat())


@dataclass(frozen=True)
class _ObjectBody:
    """One rigid body of an object, posed by its centre-of-mass frame (principal axes) in the
    object frame: ``T_obj_com`` (4, 4), ``mass`` kg, ``moments`` (3,) kg*m^2 principal,
    ``parts`` the collision pieces (object frame)."""

    T_obj_com: np.ndarray
    mass: float
    moments: np.ndarray
    parts: tuple[Part, ...]


def _object_bodies(
    model: ObjectModel,
) -> tuple[list[_ObjectBody], list[tuple[int, int, np.ndarray]]]:
    """The bodies of ``model`` and its ball joints (body a, body b, anchor (3,) in a's COM
    frame): one body for a rigid object, the links of a chain joined at their ends."""
    from stages.objects.chain import ChainObject
    from stages.objects.model import RigidObject

    if isinstance(model, RigidObject):
        props = model.mass_properties
        moments, _ = props.principal()
        return [_ObjectBody(model.T_obj_com, model.mass, moments, model.collision)], []
    if isinstance(model, ChainObject):
        props = model._link_mass
        moments, _ = props.principal()
        T_link_com = model._T_link_com
        bodies = [
            _ObjectBody(T @ T_link_com, props.mass, moments, _parts_in(model._link_part, T))
            for T in model._T_obj_links
        ]
        end = (invert(T_link_com) @ np.array([0.5 * model.layout.pitch, 0.0, 0.0, 1.0]))[:3]
        joints = [(i, i + 1, end) for i in range(len(bodies) - 1)]
        return bodies, joints
    raise InputError(f"the MuJoCo engine cannot build objects of type {type(model).__name__}")


def _parts_in(part: Part, T_obj_link: np.ndarray) -> tuple[Part, ...]:
    """``part`` (posed in a link frame) re-posed in the object frame by ``T_obj_link``."""
    from dataclasses import replace

    from stages.geometry.rigid import from_matrix

    position, orientation = from_matrix(T_obj_link @ part.T_obj_part())
    return (replace(part, position=position, orientation=orientation),)


class MujocoObject(SpawnedObject):
    """A :class:`SpawnedObject` living in a :class:`MujocoWorld`: ``body_ids`` are MuJoCo body
    ids, each body's frame is its centre-of-mass frame (as PyBullet's base frame)."""

    world: MujocoWorld

    def _qpos_address(self, index: int) -> int:
        m = self.world.model
        return int(m.jnt_qposadr[m.body_jntadr[self.body_ids[index]]])

    def _dof_address(self, index: int) -> int:
        m = self.world.model
        return int(m.jnt_dofadr[m.body_jntadr[self.body_ids[index]]])

    # arrays where PyBullet's are tuples: both read as sequences of floats
    def base_pose(self, index: int = 0) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[override]
        d, body = self.world.data, self.body_ids[index]
        return d.xpos[body].copy(), _xyzw(d.xquat[body])

    def T_world_com(self, index: int = 0) -> np.ndarray:
        d, body = self.world.data, self.body_ids[index]
        T = np.eye(4)
        T[:3, :3] = d.xmat[body].reshape(3, 3)
        T[:3, 3] = d.xpos[body]
        return T

    def reset_pose(self, T_world_obj: np.ndarray) -> None:
        d = self.world.data
        for i, T_obj_com in enumerate(self.T_obj_com):
            T = T_world_obj @ T_obj_com
            a, v = self._qpos_address(i), self._dof_address(i)
            d.qpos[a : a + 3] = T[:3, 3]
            d.qpos[a + 3 : a + 7] = _quat_wxyz_of(T[:3, :3])
            d.qvel[v : v + 6] = 0.0
        self.world.forward()

    def aabb_pybullet(self) -> np.ndarray:
        return self.bounds_world()

    def speed(self) -> float:
        d = self.world.data
        return max(
            float(np.linalg.norm(d.qvel[self._dof_address(i) : self._dof_address(i) + 3]))
            for i in range(len(self.body_ids))
        )

    def angular_speed(self, index: int = 0) -> float:
        v = self._dof_address(index)
        return float(np.linalg.norm(self.world.data.qvel[v + 3 : v + 6]))

    def remove(self) -> None:
        """Delete the object from its world (bodies, meshes, joints between them, exclusions)."""
        self.world._remove_object(self)


class MujocoWorld(HandCommands):
    """One simulated world on MuJoCo, with :class:`stages.sim.world.World`'s interface for the
    episode engine. ``robot``: "full" (LBR4 + hand on the table), "hand" (the hand alone, fixed
    at ``T_world_palm``) or None (table only)."""

    engine = "mujoco"

    def __init__(
        self,
        config: SimConfig | None = None,
        robot: str | None = "full",
        T_world_palm: np.ndarray | None = None,
        tactile: BioTacConfig | None = None,
        seed: int = 0,
    ):
        import mujoco

        self._mj = mujoco
        self.config = config or SimConfig()
        self.seed = seed
        if self.config.robot_contact.skin_contact_stiffness is not None:
            raise InputError(
                "the MuJoCo engine does not model robot_contact.skin_contact_stiffness"
            )
        self.client = None  # no PyBullet client: the camera cannot see this world
        self.time = 0.0
        self.robot: int | None = None
        self.table = 0  # the world body carries the table geom
        self.link_index: dict[str, int] = {}
        self.joint_index: dict[str, int] = {}
        self.tactile: BioTacArray | None = None
        self.spawned: MujocoObject | None = None
        self._object_friction = 1.0
        self._steps_per_control = self.config.steps_per_control
        self._dt = self.config.physics.time_step
        self._make_setpoints()
        self._substep_hooks: list[SubstepHook] = []
        self.spec = self._make_spec(robot, T_world_palm)
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        self._index(robot)
        self._runtime_parameters()
        if robot is not None:
            skins = [self.link_index[n] for n in SKIN_LINKS]
            self.tactile = BioTacArray(None, None, skins, self._dt, tactile, seed=seed)
            self._skin_finger = {body: k for k, body in enumerate(skins)}
            if self.config.drive.hand_joint_pd:
                self.use_hand_joint_pd()
        self.forward()

    # ----------------------------------------------------------------------------- building

    def _make_spec(self, robot: str | None, T_world_palm: np.ndarray | None) -> Any:
        mj, cfg = self._mj, self.config
        if robot == "full":
            spec = mj.MjSpec.from_file(str(data_path("robots", ROBOT_URDF)))
        elif robot == "hand":
            spec = mj.MjSpec.from_file(str(data_path("robots", HAND_URDF)))
        elif robot is None:
            spec = mj.MjSpec()
        else:
            raise ValueError(f"robot must be 'full', 'hand' or None, not {robot!r}")
        spec.compiler.discardvisual = True
        spec.compiler.fusestatic = False
        o, mc = spec.option, cfg.mujoco
        o.timestep = cfg.physics.time_step
        o.gravity = [0.0, 0.0, cfg.physics.gravity]
        o.integrator = mj.mjtIntegrator.mjINT_IMPLICITFAST
        o.cone = mj.mjtCone.mjCONE_ELLIPTIC if mc.elliptic_cones else mj.mjtCone.mjCONE_PYRAMIDAL
        o.impratio = mc.impratio
        o.noslip_iterations = mc.noslip_iterations
        o.iterations = mc.solver_iterations
        if robot is not None:
            root = spec.body(ARM_BASE_LINK if robot == "full" else PALM_LINK)
            if robot == "full":
                root.pos = [0.0, 0.0, cfg.table.top_z]
            else:
                T = np.eye(4) if T_world_palm is None else np.asarray(T_world_palm, float)
                root.pos = T[:3, 3].tolist()
                root.quat = _quat_wxyz_of(T[:3, :3]).tolist()
            for pair in ALLOWED_COLLISIONS:
                a, b = sorted(pair)
                if spec.body(a) is not None and spec.body(b) is not None:
                    spec.add_exclude(bodyname1=a, bodyname2=b)
            # PyBullet never collides a link with its parent; MuJoCo does when the parent is
            # welded to the world (the arm's base and first link)
            for body in spec.bodies:
                parent = body.parent
                if parent is not None and parent.name and parent.name != "world":
                    spec.add_exclude(bodyname1=parent.name, bodyname2=body.name)
            for joint in spec.joints:
                hand = joint.name in HAND_JOINTS
                joint.damping = [cfg.joints.hand_damping if hand else cfg.joints.arm_damping, 0, 0]
                joint.armature = cfg.drive.hand_armature if hand else ARM_ARMATURE
            kp, kv = mc.hand_servo_kp, mc.hand_servo_kv
            for name in HAND_JOINTS:
                spec.add_actuator(
                    name=name,
                    target=name,
                    trntype=mj.mjtTrn.mjTRN_JOINT,
                    gaintype=mj.mjtGain.mjGAIN_FIXED,
                    gainprm=[kp] + [0.0] * 9,
                    biastype=mj.mjtBias.mjBIAS_AFFINE,
                    biasprm=[0.0, -kp, -kv] + [0.0] * 7,
                    forcelimited=True,
                    forcerange=[-cfg.drive.hand_effort, cfg.drive.hand_effort],
                )
        t = cfg.table
        half = [s / 2 for s in t.size]
        spec.worldbody.add_geom(
            name="table",
            type=mj.mjtGeom.mjGEOM_BOX,
            size=half,
            pos=[t.center_xy[0], t.center_xy[1], t.top_z - half[2]],
        )
        self._set_contacts(spec, object_friction=1.0, spinning=0.0, rolling=0.0, solref=None)
        return spec

    def _set_contacts(
        self,
        spec: Any,
        object_friction: float,
        spinning: float,
        rolling: float,
        solref: Sequence[float] | None,
    ) -> None:
        """Every robot and table geom's friction for a pair with an object of lateral friction
        ``object_friction`` (spinning, rolling m; :func:`combined_friction`), and every geom's
        solver settings (``solref`` (2,): the object's compliant contact; None: the config's)."""
        rc, mc = self.config.robot_contact, self.config.mujoco
        solref = list(mc.contact_solref) if solref is None else list(solref)
        solimp = list(mc.contact_solimp) + [0.5, 2.0]
        obj = (object_friction, spinning, rolling)
        skin = (rc.skin_lateral_friction, rc.skin_spinning_friction, rc.skin_rolling_friction)
        skin_bodies = set(SKIN_LINKS)
        for geom in spec.geoms:
            geom.solref, geom.solimp = solref, solimp
            body = geom.parent.name if geom.parent is not None else ""
            if geom.name == "table":
                geom.priority, geom.condim = ROBOT_PRIORITY, 6
                geom.friction = combined_friction((self.config.table.lateral_friction, 0, 0), obj)
            elif body in skin_bodies:
                geom.priority, geom.condim = SKIN_PRIORITY, 6
                geom.friction = combined_friction(skin, obj)
            elif not body.startswith("object"):
                geom.priority, geom.condim = ROBOT_PRIORITY, 3
                geom.friction = combined_friction((rc.link_lateral_friction, 0, 0), obj)

    def _index(self, robot: str | None) -> None:
        m = self.model
        if robot is None:
            return
        root = ARM_BASE_LINK if robot == "full" else PALM_LINK
        self.robot = self.model.body(root).id
        for i in range(m.nbody):
            name = m.body(i).name
            if name and not name.startswith("object") and name != "world":
                self.link_index[name] = i
        for i in range(m.njnt):
            if m.jnt_type[i] == self._mj.mjtJoint.mjJNT_HINGE:
                self.joint_index[m.joint(i).name] = i
        self.arm_joints = [self.joint_index[n] for n in ARM_JOINTS if n in self.joint_index]
        self.hand_joints = [self.joint_index[n] for n in HAND_JOINTS]
        self._arm_q = np.array([m.jnt_qposadr[j] for j in self.arm_joints], int)
        self._arm_v = np.array([m.jnt_dofadr[j] for j in self.arm_joints], int)
        self._hand_q = np.array([m.jnt_qposadr[j] for j in self.hand_joints], int)
        self._hand_v = np.array([m.jnt_dofadr[j] for j in self.hand_joints], int)
        self._hand_act = np.array([m.actuator(n).id for n in HAND_JOINTS], int)
        self._robot_bodies = set(self.link_index.values())
        self.hand_efforts = np.full(16, self.config.drive.hand_effort)
        """(16,) N*m motor caps of the hand joints."""
        self.arm_efforts = np.asarray(self.config.drive.arm_effort[: len(self.arm_joints)], float)
        self._hand_caps = self.hand_efforts.copy()

    def _runtime_parameters(self) -> None:
        """Model values changed after compiling (kept across a recompile): the PD's motor
        actuators and gravity compensation, the hand's caps, the object's damping."""
        m = self.model
        if self.robot is not None:
            m.actuator_forcerange[self._hand_act] = np.stack([-self._hand_caps, self._hand_caps], 1)
            if self._joint_pd:
                m.actuator_gainprm[self._hand_act, 0] = 1.0
                m.actuator_biasprm[self._hand_act, :3] = 0.0
                if self.config.drive.hand_gravity_compensation:
                    # an upward m g at each finger link's centre of mass, as PyBullet's world
                    below = self._below_palm()
                    self.data.xfrc_applied[below, 2] = (
                        -self.config.physics.gravity * m.body_mass[below]
                    )
        if self.spawned is not None:
            damping = self.config.object_contact.for_object(self.spawned.name, 1.0)
            for i, body in enumerate(self.spawned.body_ids):
                v = self.spawned._dof_address(i)
                inertia = m.body_inertia[body]
                m.dof_damping[v : v + 3] = damping.linear_damping * m.body_mass[body]
                m.dof_damping[v + 3 : v + 6] = damping.angular_damping * inertia

    def _below_palm(self) -> list[int]:
        """Ids of the robot bodies below the palm (the fingers; every body but the palm when
        the hand stands alone)."""
        m, palm = self.model, self.link_index[PALM_LINK]
        below = []
        for body in self._robot_bodies:
            b = body
            while b > 0 and b != palm:
                b = int(m.body_parentid[b])
            if body != palm and b == palm:
                below.append(body)
        return below

    def close(self) -> None:
        self.model = self.data = None

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def forward(self) -> None:
        """Recompute positions and contacts of the current state (no time passes)."""
        self._mj.mj_forward(self.model, self.data)

    # ----------------------------------------------------------------------------- objects

    def spawn_object(
        self,
        model: ObjectModel,
        yaw: float = 0.0,
        xy: tuple[float, float] | None = None,
        *,
        visual: bool = True,
    ) -> MujocoObject:
        """Put ``model`` upright on the table as :meth:`stages.sim.world.World.spawn_object`
        does (its contact from ``config.object_contact``); one object per world."""
        from stages.geometry.rigid import yaw_quaternion

        if self.spawned is not None:
            raise ValueError("a MuJoCo world holds one object")
        xy = self.config.object_xy if xy is None else xy
        position = model.resting_position(xy, self.config.table.top_z)
        T_world_obj = to_matrix(position, yaw_quaternion(yaw))  # type: ignore[arg-type]
        contact = self.config.object_contact.for_object(model.name, model.mass)
        bodies, joints = _object_bodies(model)
        solref = None
        if contact.contact_stiffness is not None:  # the spring's period and damping ratio
            k, b, mass = contact.contact_stiffness, contact.contact_damping, model.mass
            solref = [float(np.sqrt(mass / k)), float(b / (2.0 * np.sqrt(k * mass)))]
        names = self._add_object_bodies(bodies, joints, T_world_obj)
        self._set_object_contact(contact, solref)
        self.model, self.data = self.spec.recompile(self.model, self.data)
        ids = tuple(self.model.body(n).id for n in names)
        spawned = MujocoObject(
            model.name,
            None,  # type: ignore[arg-type]  # no PyBullet client
            ids[0],
            ids,
            (),
            tuple(b.T_obj_com for b in bodies),
            _hulls_com(bodies),
        )
        object.__setattr__(spawned, "world", self)  # (a frozen dataclass)
        self.spawned = spawned
        self._runtime_parameters()
        self.forward()
        return spawned

    def _add_object_bodies(
        self,
        bodies: list[_ObjectBody],
        joints: list[tuple[int, int, np.ndarray]],
        T_world_obj: np.ndarray,
    ) -> list[str]:
        """Add an object's ``bodies`` (free, posed by ``T_world_obj`` (4, 4)) and the ball
        ``joints`` between them to the spec; returns the bodies' names."""
        mj = self._mj
        names = []
        for k, body in enumerate(bodies):
            T = T_world_obj @ body.T_obj_com
            b = self.spec.worldbody.add_body(
                name=f"object_{k}",
                pos=T[:3, 3].tolist(),
                quat=_quat_wxyz_of(T[:3, :3]).tolist(),
                mass=body.mass,
                ipos=[0.0, 0.0, 0.0],
                iquat=[1.0, 0.0, 0.0, 0.0],
                inertia=np.maximum(body.moments, 1e-12).tolist(),
                explicitinertial=True,
            )
            b.add_freejoint()
            T_com_obj = invert(body.T_obj_com)
            for j, part in enumerate(body.parts):
                self._add_part(b, part, T_com_obj, f"object_{k}_{j}")
            names.append(f"object_{k}")
        for a, bb, anchor in joints:
            self.spec.add_equality(
                type=mj.mjtEq.mjEQ_CONNECT,
                name1=names[a],
                name2=names[bb],
                objtype=mj.mjtObj.mjOBJ_BODY,
                data=list(anchor) + [0.0] * 9,
            )
            self.spec.add_exclude(bodyname1=names[a], bodyname2=names[bb])
        return names

    def _set_object_contact(self, contact: ContactParams, solref: list[float] | None) -> None:
        """The object geoms' friction from ``contact``, the robot's and the table's for a pair
        with it (:meth:`_set_contacts`, with the object's ``solref`` or None)."""
        for geom in self.spec.geoms:
            if geom.parent is not None and geom.parent.name.startswith("object"):
                geom.friction = [
                    contact.lateral_friction,
                    contact.spinning_friction,
                    contact.rolling_friction,
                ]
                geom.condim, geom.priority = 6, 0
        self._set_contacts(
            self.spec,
            contact.lateral_friction,
            contact.spinning_friction,
            contact.rolling_friction,
            solref,
        )
        self._object_friction = contact.lateral_friction

    def _remove_object(self, spawned: MujocoObject) -> None:
        """Delete ``spawned``'s bodies and everything added with them from the spec, recompile
        (the robot's state kept); the world can then hold another object."""
        spec = self.spec
        names = {self.model.body(b).name for b in spawned.body_ids}
        for equality in list(spec.equalities):
            if equality.name1 in names or equality.name2 in names:
                spec.delete(equality)
        for exclude in list(spec.excludes):
            if exclude.bodyname1 in names or exclude.bodyname2 in names:
                spec.delete(exclude)
        for name in names:
            spec.delete(spec.body(name))
        for mesh in list(spec.meshes):
            if mesh.name.startswith("object_"):
                spec.delete(mesh)
        self.model, self.data = spec.recompile(self.model, self.data)
        self.spawned = None
        self._runtime_parameters()
        self.forward()

    def _add_part(self, body: Any, part: Part, T_com_obj: np.ndarray, name: str) -> None:
        """One collision piece of an object (object frame) as geoms of ``body`` (COM frame)."""
        mj = self._mj
        if part.kind == "mesh":
            for h, hull in enumerate(part.hulls()):
                vertices = hull.vertices @ T_com_obj[:3, :3].T + T_com_obj[:3, 3]
                mesh = self.spec.add_mesh(name=f"{name}_{h}")
                mesh.uservert = vertices.astype(float).ravel().tolist()
                body.add_geom(name=f"{name}_{h}", type=mj.mjtGeom.mjGEOM_MESH, meshname=mesh.name)
            return
        T = T_com_obj @ part.T_obj_part()
        kind = {
            "box": (mj.mjtGeom.mjGEOM_BOX, [s / 2 for s in part.size]),
            "cylinder": (mj.mjtGeom.mjGEOM_CYLINDER, [part.size[0], part.size[1] / 2, 0.0]),
            "capsule": (mj.mjtGeom.mjGEOM_CAPSULE, [part.size[0], part.size[1] / 2, 0.0]),
            "sphere": (mj.mjtGeom.mjGEOM_SPHERE, [part.size[0], 0.0, 0.0]),
        }[part.kind]
        body.add_geom(
            name=name,
            type=kind[0],
            size=kind[1],
            pos=T[:3, 3].tolist(),
            quat=_quat_wxyz_of(T[:3, :3]).tolist(),
        )

    # ----------------------------------------------------------------------------- contacts

    def contact_points(self, bodies: Sequence[int], link: str | None = None) -> list[ContactPoint]:
        """The contacts of the last physics step between the robot (or its link ``link``) and
        any of ``bodies`` (object body ids), in the order MuJoCo lists them."""
        mj, m, d = self._mj, self.model, self.data
        wanted = set(bodies)
        robot = {self.link_index[link]} if link is not None else self._robot_bodies
        names = {i: n for n, i in self.link_index.items()}
        out, force = [], np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            if b1 in robot and b2 in wanted:
                mine, sign = b1, 1.0
            elif b2 in robot and b1 in wanted:
                mine, sign = b2, -1.0
            else:
                continue
            mj.mj_contactForce(m, d, i, force)
            frame = c.frame.reshape(3, 3)
            friction = sign * (force[1] * frame[1] + force[2] * frame[2])
            normal = -sign * frame[0]  # MuJoCo's normal points from geom1 to geom2
            out.append(
                ContactPoint(names[mine], c.pos.copy(), float(force[0]), friction, normal.copy())
            )
        return out

    def table_force(self, bodies: Sequence[int]) -> float:
        """N, the table's summed normal push on ``bodies`` in the last physics step."""
        mj, m, d = self._mj, self.model, self.data
        wanted, force, total = set(bodies), np.zeros(6), 0.0
        table = m.geom("table").id
        for i in range(d.ncon):
            c = d.contact[i]
            other = c.geom2 if c.geom1 == table else c.geom1 if c.geom2 == table else None
            if other is not None and int(m.geom_bodyid[other]) in wanted:
                mj.mj_contactForce(m, d, i, force)
                total += max(float(force[0]), 0.0)
        return total

    def object_mass(self, bodies: Sequence[int]) -> float:
        """kg, the summed mass of ``bodies``."""
        return float(sum(self.model.body_mass[b] for b in bodies))

    def object_friction(self, bodies: Sequence[int]) -> float:
        """The spawned object's lateral friction coefficient."""
        return self._object_friction

    def _skin_normal_forces(self) -> np.ndarray:
        """(4,) N: normal force on each skin from bodies other than the robot."""
        mj, m, d = self._mj, self.model, self.data
        skins = self._skin_finger
        forces, force = np.zeros(len(skins)), np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            for mine, other in ((b1, b2), (b2, b1)):
                if mine in skins and other not in self._robot_bodies:
                    mj.mj_contactForce(m, d, i, force)
                    forces[skins[mine]] += force[0]
        return forces

    # ----------------------------------------------------------------------------- robot state

    @property
    def hand_joint_pd(self) -> bool:
        return self._joint_pd

    def use_hand_joint_pd(self) -> None:
        """Drive the hand by the Allegro's joint PD from now on (torques computed every physics
        step, the links' weight carried when configured); holds the joints measured now."""
        if self._joint_pd:
            return
        self._joint_pd = True
        self._kp, self._kd = self.hand_pd_gains()
        self._runtime_parameters()
        if self._hand_target is not None:
            self._hand_target = self.hand_joint_positions()
            self._hand_setpoint.reset(self._hand_target)

    def reset_joints(self, q_hand: ArrayLike | None = None, q_arm: ArrayLike | None = None) -> None:
        """Teleport joints (no dynamics) and make the motors hold them."""
        d = self.data
        if q_hand is not None:
            d.qpos[self._hand_q] = np.asarray(q_hand, float)
            d.qvel[self._hand_v] = 0.0
            self._hand_setpoint.reset(q_hand)
        if q_arm is not None and len(self._arm_q):
            d.qpos[self._arm_q] = np.asarray(q_arm, float)
            d.qvel[self._arm_v] = 0.0
            self._arm_setpoint.reset(q_arm)
        self.forward()
        self.command_positions(q_hand, q_arm)

    def _command(
        self,
        q_hand: ArrayLike | None,
        q_arm: ArrayLike | None,
        hand_torque: ArrayLike | None,
        hand_gains: tuple[ArrayLike, ArrayLike] | None,
        arm_next: ArrayLike | None,
    ) -> None:
        """As :meth:`stages.sim.world.World._command`: hand (16,) and arm (7,) position targets,
        rad, under the configured caps; with the joint PD a feedforward torque
        (16,) N*m and full gain matrices (16, 16); ``arm_next`` the arm's next command on a
        planned path."""
        if q_hand is not None:
            self._store_hand_command(q_hand, hand_torque, hand_gains)
            caps = self.hand_efforts  # a cap set on hand_efforts holds from here
            if not np.array_equal(caps, self._hand_caps):
                self._hand_caps = caps
                self.model.actuator_forcerange[self._hand_act] = np.stack([-caps, caps], 1)
            assert self._hand_target is not None
            self._hand_setpoint.command(self._hand_target)
            if not (self._joint_pd or self.config.drive.smooth_targets):
                self.data.ctrl[self._hand_act] = self._hand_target
        if q_arm is not None and len(self._arm_q):
            self._arm_setpoint.command(q_arm, arm_next)

    def hand_joint_positions(self) -> np.ndarray:
        """(16,) measured hand joints, rad."""
        q: np.ndarray = self.data.qpos[self._hand_q].copy()
        return q

    def hand_joint_torques(self) -> np.ndarray:
        """(16,) N*m, the hand motors' torques of the last physics step."""
        torque: np.ndarray = self.data.actuator_force[self._hand_act].copy()
        return torque

    def arm_joint_targets(self) -> np.ndarray:
        """(7,) rad, the arm's last command (the measured joints before any): where a planned
        motion continues from, so that its commands never jump to the measured joints."""
        target = self._arm_setpoint.target
        return self.arm_joint_positions() if target is None else target.copy()

    def arm_joint_positions(self) -> np.ndarray:
        """(7,) measured arm joints, rad."""
        q: np.ndarray = self.data.qpos[self._arm_q].copy()
        return q

    def link_pose(self, name: str) -> BodyPose:
        """World pose of a robot link's URDF frame."""
        body = self.link_index[name]
        return BodyPose(self.data.xpos[body].copy(), _xyzw(self.data.xquat[body]))

    # ----------------------------------------------------------------------------- time

    def _drive_arm(self) -> None:
        """The arm at its prescribed position and velocity for this physics step: its
        :class:`~stages.sim.setpoint.JointSetpoint` between the last command and the new one."""
        if self._arm_setpoint.target is None or not len(self._arm_q):
            return
        # the step integrates qvel: start it at this step's setpoint with the velocity that
        # ends it at the next one
        q_now = self._arm_setpoint.position()
        q_next, _ = self._arm_setpoint.advance()
        self.data.qpos[self._arm_q] = q_now
        self.data.qvel[self._arm_v] = (q_next - q_now) / self._dt

    def _drive_hand(self) -> None:
        """The joint PD's torques for the next physics step (clipped to the caps by the
        actuators' force range)."""
        d = self.data
        d.ctrl[self._hand_act] = self._pd_torque(
            d.qpos[self._hand_q],
            d.qvel[self._hand_v],
            self._hand_caps,
            *self._hand_setpoint.advance(),
        )

    def _servo_hand(self) -> None:
        """The hand servos' interpolated setpoint for the next physics step, its velocity fed
        forward through the servo's damping: with ``ctrl = q_ref + (kv / kp) dq_ref`` the
        actuator's ``kp (ctrl - q) - kv dq`` is ``kp (q_ref - q) - kv (dq - dq_ref)``."""
        mc = self.config.mujoco
        q_ref, dq_ref = self._hand_setpoint.advance()
        self.data.ctrl[self._hand_act] = q_ref + (mc.hand_servo_kv / mc.hand_servo_kp) * dq_ref

    def physics_step(self) -> None:
        """One physics step; the BioTacs integrate their skin forces."""
        if self.robot is not None:
            self._drive_arm()
            if self._hand_target is not None:
                if self._joint_pd:
                    self._drive_hand()
                elif self.config.drive.smooth_targets:
                    self._servo_hand()
        self._mj.mj_step(self.model, self.data)
        self.time += self._dt
        if self.tactile is not None:
            self.tactile.physics_step(self._skin_normal_forces())
        for hook in self._substep_hooks:
            hook()

    def add_substep_hook(self, hook: SubstepHook) -> None:
        """As :meth:`stages.sim.world.World.add_substep_hook`."""
        self._substep_hooks.append(hook)

    def remove_substep_hook(self, hook: SubstepHook) -> None:
        self._substep_hooks.remove(hook)

    def control_step(self) -> np.ndarray | None:
        """One 10 ms control period; returns the (4,) raw P_DC sample at its end."""
        for _ in range(self._steps_per_control):
            self.physics_step()
        return None if self.tactile is None else self.tactile.sample()

    def settle(self, body: int, max_time: float = 3.0, speed: float = 2e-3) -> float:
        """Step until the spawned object rests (as :meth:`stages.sim.world.World.settle`);
        ``body``: its main body id. Returns the simulated time taken."""
        dt, still, t = self._dt, 0.0, 0.0
        obj = self.spawned
        index = obj.body_ids.index(body) if obj is not None else 0
        while t < max_time:
            self.physics_step()
            t += dt
            resting = obj is None or (obj.speed() < speed and obj.angular_speed(index) < 10 * speed)
            still = still + dt if resting else 0.0
            if still >= 0.2:
                break
        return t


def _hulls_com(bodies: list[_ObjectBody]) -> tuple[np.ndarray, ...]:
    """Per body, (N, 3) points in its COM frame whose convex hull is its collision geometry."""
    hulls = []
    for body in bodies:
        points = np.concatenate([h.vertices for part in body.parts for h in part.hulls()])
        T = invert(body.T_obj_com)
        hulls.append(points @ T[:3, :3].T + T[:3, 3])
    return tuple(hulls)


def _conforms(world: MujocoWorld) -> SimWorld:
    """(For the type checker: fails when :class:`MujocoWorld` drifts from the protocol.)"""
    return world
