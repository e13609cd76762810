"""Every physics number of the simulated world, in one documented config, and its file loader.

Sources: ``shared/reference/pybullet_grasp_probe.md`` (the probe),
``shared/reference/biotac_ycb_contact_facts.md`` (the facts) and
``shared/reference/kuka_arm_kinematics.yaml`` (K keys). The defaults are the values the project
has always simulated with; ``data/physics/default.toml`` lists every key at its default.

The robot URDFs carry geometry, inertia and joint limits only: :class:`stages.sim.world.World`
applies joint damping, motor effort caps, drive gains and every friction from its
:class:`SimConfig`, and gives each object the contact of :meth:`ObjectContactConfig.for_object`.

A config file (TOML or YAML, chosen by extension) mirrors the dataclasses as nested tables and may
give any subset; see :func:`load_sim_config`. Field layout::

    physics          time_step, solver_iterations, gravity
    control_rate_hz
    robot_contact    skin_lateral_friction, skin_spinning_friction, skin_rolling_friction,
                     skin_friction_anchor, link_lateral_friction
    joints           hand_damping, arm_damping
    drive            hand_position_gain, hand_velocity_gain, arm_position_gain,
                     arm_velocity_gain, hand_effort, arm_effort, hand_joint_pd,
                     hand_armature, hand_pd_kp_finger, hand_pd_kp_thumb,
                     hand_pd_kd_finger, hand_pd_kd_thumb, hand_gravity_compensation,
                     smooth_targets
    table            size, center_xy, top_z, lateral_friction, rgba
    object_contact   default (ContactParams), overrides (object name -> ContactOverride)
    object_xy
    engine           "pybullet" (the default) or "mujoco" (``execute`` only)
    mujoco           elliptic_cones, impratio, noslip_iterations, solver_iterations,
                     contact_solref, contact_solimp, hand_servo_kp, hand_servo_kv
                     (read only with engine = "mujoco")

A record (:meth:`SimConfig.record`) names ``engine`` and ``mujoco`` only when the engine is
MuJoCo, so the records of PyBullet runs are the same as before the MuJoCo backend existed.
"""

from __future__ import annotations

import math
import tomllib
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any

import yaml

from stages.errors import InputError

CONTROL_RATE_HZ = 100.0
"""Controller and BioTac sampling rate (paper §IV-D: the sensor is sampled at 100 Hz)."""


def _bounded(
    default: Any, gt: float | None = None, ge: float | None = None, le: float | None = None
) -> Any:
    """A dataclass field whose number (or each number of a tuple) must be within bounds; the
    loader checks them (:func:`load_sim_config`). Every number must be finite."""
    return field(default=default, metadata={"gt": gt, "ge": ge, "le": le})


# --------------------------------------------------------------------------------------------
# the groups


@dataclass(frozen=True)
class PhysicsConfig:
    """Time stepping and solver."""

    time_step: float = _bounded(1.0 / 300.0, gt=0.0)
    """s. The probe found 1/240 s the most stable step for grasps (more stable grasps than at
    1/500 s or 1/1000 s); 1/300 s is the nearest step that divides the 10 ms control period
    exactly, so each control step is exactly 3 physics steps."""
    solver_iterations: int = _bounded(600, ge=1)
    """Iterations of Bullet's constraint solver per step. The probe: 10 is too few (tilt 21
    deg). A mechanics measurement decided 600: the palm of a lift (0.15 m smoothstep in 1.5 s,
    0.4 m/s^2 at most along the path), sampled at every physics step while the hand holds an
    object, peaks at 2.34 / 1.03 / 0.71 / 0.51 m/s^2 with 50 / 150 / 300 / 600 iterations
    (cheezeit 120 deg, the normal squeeze) and at 1.39 / 1.25 / 0.92 with 150 / 300 / 600
    (jello brown 0 deg): below 600 the solver stops before the arm-hand-object chain of
    contacts converges, and its residual shows as a two-step alternation of +-0.5 m/s^2 and
    isolated jolts; at 300-600 four other scenes sit at the path's own 0.51-0.52. Bullet's
    maintainers advise many more iterations for grasps (bullet3 #2035); pybullet_envs' Kuka
    grasping uses 150. Cost: an episode's physics about 2.7 times that at 50."""
    gravity: float = -9.81
    """m/s^2 along world z."""


@dataclass(frozen=True)
class RobotContactConfig:
    """Friction of the robot's links (PyBullet multiplies the two values of a contact pair)."""

    skin_lateral_friction: float = _bounded(0.8, ge=0.0)
    """BioTac skin: FE-calibrated 0.78 (facts [S5]); the probe: 0.8-1.0 best."""
    skin_spinning_friction: float = _bounded(0.003, ge=0.0)
    """m; soft-finger disc (2/3) mu a with a ~ 1.5-5 mm (facts §3: 0.001-0.005)."""
    skin_rolling_friction: float = _bounded(0.0, ge=0.0)
    """m; the PyBullet doc notes keep rolling friction near zero (facts [S17])."""
    skin_friction_anchor: bool = True
    """The probe: friction anchors on the tips halved in-hand tilt (7 vs 14 deg)."""
    link_lateral_friction: float = _bounded(0.5, ge=0.0)
    """Aluminium links and the palm (PyBullet's default, facts [S18])."""
    skin_contact_stiffness: float | None = _bounded(None, gt=0.0)
    """N/m; a compliant skin (PyBullet's penetration spring on every contact of the skin
    links); ``None`` keeps the rigid contact (the default). A Hertz contact of the BioTac's FE
    material (E 1.5 MPa, nu 0.317; facts [S5]) on the 9 mm skin gives a secant 6.1e3 N/m at
    5 N (with ~31 N*s/m, critical for a 40 g fingertip): re-executing stored plans with it
    lifted no more grasps than the rigid contact, so it stays off (measured:
    docs/design-measurements.md, "RobotContactConfig.skin_contact_stiffness")."""
    skin_contact_damping: float | None = _bounded(None, ge=0.0)
    """N*s/m; set together with ``skin_contact_stiffness``."""

    def __post_init__(self) -> None:
        if (self.skin_contact_stiffness is None) != (self.skin_contact_damping is None):
            raise ValueError("skin_contact_stiffness and skin_contact_damping must be set together")


@dataclass(frozen=True)
class JointConfig:
    """Passive joint dynamics, applied with ``changeDynamics(jointDamping=...)``; no joint
    friction (the probe, pitfall 6)."""

    hand_damping: float = _bounded(0.05, ge=0.0)
    """N*m*s/rad on each Allegro joint. The probe (pitfall 6): the SimLab URDF's 3-10 with
    10-65 g links blew PyBullet up at 1/240 s; 0.05 was stable."""
    arm_damping: float = _bounded(0.5, ge=0.0)
    """N*m*s/rad on each LBR4 joint, as pybullet_data's iiwa (K3); K1a's 5 is for Gazebo."""


@dataclass(frozen=True)
class DriveConfig:
    """Joint-space position control with effort caps: PyBullet's stiff POSITION_CONTROL servos, or
    for the hand (``hand_joint_pd``) the Allegro's joint PD applied as torques."""

    hand_position_gain: float = _bounded(0.3, ge=0.0)
    """PyBullet ``positionGain`` of the hand motors (dimensionless, per step)."""
    hand_velocity_gain: float = _bounded(1.0, ge=0.0)
    """PyBullet ``velocityGain`` of the hand motors."""
    arm_position_gain: float = _bounded(0.3, ge=0.0)
    """PyBullet ``positionGain`` of the arm motors."""
    arm_velocity_gain: float = _bounded(1.0, ge=0.0)
    """PyBullet ``velocityGain`` of the arm motors."""
    hand_effort: float = _bounded(0.7, ge=0.0)
    """N*m, the motor cap of each of the 16 Allegro joints. The probe: a 0.6 kg object needs
    >= 0.7 N*m (half that lifted it seldom); S1's 15 N*m is not a motor spec."""
    arm_effort: tuple[float, float, float, float, float, float, float] = _bounded(
        (176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0), ge=0.0
    )
    """N*m, motor caps of lbr4_j0..j6 (K1a, the LL4MA LBR4 model)."""
    hand_joint_pd: bool = False
    """The hand's motors as the Allegro's own joint PD (instead of the stiff servo above): each
    joint is given the torque ``kp (q_target - q) - kd dq/dt``, clipped to ``hand_effort``, at
    every physics step, so a finger stopped by the object presses with ``kp`` times its angle
    error instead of with the whole cap. Needs ``hand_armature``: without motor inertia the
    10-65 g finger links make an explicit torque PD swing at +-100 rad/s at 1/300 s."""
    hand_armature: float = _bounded(1e-3, ge=0.0)
    """kg*m^2 added to each moving hand link's principal moments with ``hand_joint_pd``: the
    motor's rotor inertia seen through its gearbox (J_rotor N^2). ESTIMATE: the Allegro's
    rotor and reduction are not published; a coreless micromotor rotor of ~1e-8 kg*m^2 through
    a reduction of a few hundred gives 1e-4-1e-3. Of 3e-4 and 1e-3 (the order of magnitude the
    environment notes give), 1e-3 is the one at which the PD below holds a preshape under
    gravity at the 1/300 s step (3e-4 drifted 0.27 rad in 2 s); no evaluation chose it."""
    hand_pd_kp_finger: tuple[float, float, float, float] = _bounded((0.5, 0.5, 0.5, 0.833), ge=0.0)
    """N*m/rad, joints 0-3 of index, middle and ring: the Allegro driver's default PD gains
    (600, 600, 600, 1000; simlabrobotics/allegro_hand_ros_v4, allegro_hand_joint_pd.cpp)
    divided by its torque conversion constant 1200 of a version-4 hand (AllegroHandDrv); the
    MuJoCo Menagerie's Allegro uses kp 1."""
    hand_pd_kp_thumb: tuple[float, float, float, float] = _bounded(
        (0.833, 0.833, 0.833, 0.5), ge=0.0
    )
    """N*m/rad, thumb joints 0-3: the same source's (1000, 1000, 1000, 600) / 1200."""
    hand_pd_kd_finger: tuple[float, float, float, float] = _bounded(
        (0.0125, 0.0167, 0.0125, 0.0125), ge=0.0
    )
    """N*m*s/rad, joints 0-3 of the fingers: the same source's (15, 20, 15, 15) / 1200."""
    hand_pd_kd_thumb: tuple[float, float, float, float] = _bounded(
        (0.025, 0.0167, 0.0167, 0.0125), ge=0.0
    )
    """N*m*s/rad, thumb joints 0-3: the same source's (30, 20, 20, 15) / 1200."""
    hand_gravity_compensation: bool = True
    """With ``hand_joint_pd``: the hand's links carry their own weight (an upward m g at each
    link's centre of mass every physics step), as the Allegro's grasp library compensates
    gravity; without it the soft PD sags ~0.1 rad under a 0.14 kg finger."""
    smooth_targets: bool = True
    """Every position-driven joint (arm and hand, servo or joint PD) follows its command
    between control steps: the target is interpolated at each physics step from the last
    command to the new one over the control period, with that segment's joint velocity as the
    drive's velocity target (PyBullet's ``targetVelocities``; MuJoCo's servo and the joint PD
    through their damping terms). False: each command is held for the whole period with zero
    target velocity, which makes PyBullet's servos saw at the control rate (a mechanics
    measurement, ``shared/reference/execution_forensics.md`` section 2: the palm's vertical
    speed 0.10 -> 0.20 m/s inside every 10 ms of a 0.15 m/s lift, peaks near 3 g); kept only
    to re-execute records made before the fix."""


@dataclass(frozen=True)
class TableConfig:
    """The table: a box whose top face is the plane z = ``top_z``."""

    size: tuple[float, float, float] = _bounded((1.2, 1.4, 0.05), gt=0.0)
    """m, full extents."""
    center_xy: tuple[float, float] = (0.55, 0.0)
    """m; the robot base stands on the same top at the world origin."""
    top_z: float = 0.0
    """m, world height of the top face."""
    lateral_friction: float = _bounded(0.5, ge=0.0)
    """With objects at 1.0 the pair is 0.5 (facts §3)."""
    rgba: tuple[float, float, float, float] = _bounded((0.72, 0.6, 0.45, 1.0), ge=0.0, le=1.0)
    """Colour (not physics; the camera sees it)."""


@dataclass(frozen=True)
class ContactParams:
    """PyBullet dynamics settings of every link of a spawned object (facts §3).

    PyBullet *multiplies* the lateral coefficients of a contact pair, so tip 0.8 x object 1.0
    gives the pair 0.8 (facts [S18]).
    """

    lateral_friction: float = _bounded(1.0, ge=0.0)
    """Coulomb coefficient (dimensionless) on objects (facts §3, [S18])."""
    spinning_friction: float = _bounded(0.001, ge=0.0)
    """Torsional friction about the contact normal, metres (torque = coefficient x normal force):
    soft-finger estimate, consistent with the PyBullet YCB URDFs (facts §3, [S16])."""
    rolling_friction: float = _bounded(0.001, ge=0.0)
    """Rolling resistance, metres: the PyBullet YCB URDFs [S16]; the doc notes keep it near
    zero [S17]."""
    restitution: float = _bounded(0.0, ge=0.0, le=1.0)
    """Coefficient of restitution (dimensionless); PyBullet's default 0 [S18]."""
    linear_damping: float = _bounded(0.04, ge=0.0)
    """PyBullet's velocity damping of the body, 1/s (its default [S17])."""
    angular_damping: float = _bounded(0.04, ge=0.0)
    """PyBullet's angular velocity damping of the body, 1/s (its default [S17])."""
    contact_stiffness: float | None = _bounded(None, gt=0.0)
    """N/m; ``None`` keeps PyBullet's rigid contact (constraint-based, no penetration spring)."""
    contact_damping: float | None = _bounded(None, ge=0.0)
    """N*s/m; set together with ``contact_stiffness``."""

    def __post_init__(self) -> None:
        if (self.contact_stiffness is None) != (self.contact_damping is None):
            raise ValueError("contact_stiffness and contact_damping must be set together")

    def softened(self, stiffness: float, mass: float, damping_ratio: float = 1.0) -> ContactParams:
        """A copy with a compliant contact of ``stiffness`` N/m, damped at ``damping_ratio``.

        The damping is ``damping_ratio * 2 * sqrt(stiffness * mass)`` (N*s/m), critical damping of
        the object's ``mass`` (kg) bouncing on the contact spring.
        """
        damping = damping_ratio * 2.0 * math.sqrt(stiffness * mass)
        return replace(self, contact_stiffness=stiffness, contact_damping=damping)


@dataclass(frozen=True)
class ContactOverride:
    """One object's changes to ``object_contact.default``; ``None`` keeps the default's value.

    A ``contact_stiffness`` without ``contact_damping`` is damped at ``damping_ratio`` times the
    critical damping of the object's mass (:meth:`ContactParams.softened`, at spawn time).
    """

    lateral_friction: float | None = _bounded(None, ge=0.0)
    """Replaces ``default.lateral_friction`` (same unit); None: the default's."""
    spinning_friction: float | None = _bounded(None, ge=0.0)
    """Replaces ``default.spinning_friction`` (same unit); None: the default's."""
    rolling_friction: float | None = _bounded(None, ge=0.0)
    """Replaces ``default.rolling_friction`` (same unit); None: the default's."""
    restitution: float | None = _bounded(None, ge=0.0, le=1.0)
    """Replaces ``default.restitution`` (same unit); None: the default's."""
    linear_damping: float | None = _bounded(None, ge=0.0)
    """Replaces ``default.linear_damping`` (same unit); None: the default's."""
    angular_damping: float | None = _bounded(None, ge=0.0)
    """Replaces ``default.angular_damping`` (same unit); None: the default's."""
    contact_stiffness: float | None = _bounded(None, gt=0.0)
    """N/m."""
    contact_damping: float | None = _bounded(None, ge=0.0)
    """N*s/m; only with ``contact_stiffness``."""
    damping_ratio: float = _bounded(1.0, gt=0.0)
    """Of critical damping, when ``contact_stiffness`` comes without ``contact_damping``."""

    def __post_init__(self) -> None:
        if self.contact_damping is not None and self.contact_stiffness is None:
            raise ValueError("contact_damping needs contact_stiffness in the same override")


def _default_overrides() -> dict[str, ContactOverride]:
    return {
        # The foam brick (YCB 061) is soft: contact stiffness about 3e3 N/m (facts §2 suggests
        # 1e3-5e3 N/m, an ESTIMATE), critically damped for its 28 g.
        "squishy_brick": ContactOverride(contact_stiffness=3.0e3, damping_ratio=1.0),
    }


@dataclass(frozen=True)
class ObjectContactConfig:
    """Friction and compliance of objects: one default and per-object overrides, keyed by the
    object's ``name`` (its CLI slug, e.g. ``squishy_brick``)."""

    default: ContactParams = field(default_factory=ContactParams)
    """Rigid object contact with the reference friction values."""
    overrides: dict[str, ContactOverride] = field(default_factory=_default_overrides)
    """Object name -> its changes to ``default``."""

    def __hash__(self) -> int:  # the dict keeps the frozen config hashable by its content
        return hash((self.default, tuple(sorted(self.overrides.items()))))

    def for_object(self, name: str, mass: float) -> ContactParams:
        """The contact of the object ``name`` of ``mass`` kg (mass sets a softened contact's
        critical damping)."""
        override = self.overrides.get(name)
        if override is None:
            return self.default
        given = {
            f.name: getattr(override, f.name)
            for f in fields(ContactParams)
            if f.name not in ("contact_stiffness", "contact_damping")
            and getattr(override, f.name) is not None
        }
        params = replace(self.default, **given)
        if override.contact_stiffness is None:
            return params
        if override.contact_damping is not None:
            return replace(
                params,
                contact_stiffness=override.contact_stiffness,
                contact_damping=override.contact_damping,
            )
        return params.softened(override.contact_stiffness, mass, override.damping_ratio)


ENGINES = ("pybullet", "mujoco")
"""Physics engines the episode engine can run on (:func:`stages.sim.worlds.make_world`)."""


@dataclass(frozen=True)
class MujocoConfig:
    """MuJoCo's contact solver and the hand's servo there (:mod:`stages.sim.mujoco_world`).

    Everything else (time step, frictions, effort caps, damping, motor inertia, table, objects)
    is read from the same groups as PyBullet's, so the two engines run the same world. Sources:
    ``shared/reference/grasp_physics_anchors.md`` (DexGraspBench's MuJoCo grasp test; the
    Menagerie Allegro scene; the pinch measured here in both engines).
    """

    elliptic_cones: bool = True
    """Elliptic friction cones (the Menagerie Allegro scene, DexGraspBench; a high
    ``impratio`` needs them, google-deepmind/mujoco #786); False: pyramidal."""
    impratio: float = _bounded(10.0, ge=1.0)
    """Ratio of frictional to normal constraint impedance (DexGraspBench: 10; MuJoCo's
    modelling guide's advice against slip)."""
    noslip_iterations: int = _bounded(2, ge=0)
    """Post-solver no-slip iterations (DexGraspBench: 2; with 0 the anchors' pinch slid 6-22 mm,
    with 2 it held within 0.3 mm like PyBullet's)."""
    solver_iterations: int = _bounded(100, ge=1)
    """Main solver iterations (MuJoCo's default)."""
    contact_solref: tuple[float, float] = _bounded((0.005, 1.0), gt=0.0)
    """(time constant s, damping ratio) of every contact (DexGraspBench); MuJoCo raises a time
    constant below two time steps to two time steps (6.7 ms at 1/300 s)."""
    contact_solimp: tuple[float, float, float] = _bounded((0.5, 0.99, 1e-4), gt=0.0)
    """(d0, d_width, width m) impedance of every contact (DexGraspBench)."""
    hand_servo_kp: float = _bounded(20.0, gt=0.0)
    """N*m/rad, the hand's position servo (when ``drive.hand_joint_pd`` is off): a stand-in for
    PyBullet's stiff servo, which pushes with its whole cap at any error; at 20 N*m/rad the
    0.7 N*m cap is reached 2 degrees past the target. ESTIMATE, set before any run: the
    stiffest gain that is stable at 1/300 s with the motors' inertia (``drive.hand_armature``,
    natural frequency 141 rad/s, 0.47 rad per step)."""
    hand_servo_kv: float = _bounded(0.3, ge=0.0)
    """N*m*s/rad, the servo's damping (about critical, 2 sqrt(kp J) = 0.28, for the motor
    inertia 1e-3 kg*m^2)."""


@dataclass(frozen=True)
class SimConfig:
    """The whole simulated world (see the module docstring for the layout)."""

    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    control_rate_hz: float = _bounded(CONTROL_RATE_HZ, gt=0.0)
    """Hz; the controller and BioTac sampling rate (paper §IV-D)."""
    robot_contact: RobotContactConfig = field(default_factory=RobotContactConfig)
    joints: JointConfig = field(default_factory=JointConfig)
    drive: DriveConfig = field(default_factory=DriveConfig)
    table: TableConfig = field(default_factory=TableConfig)
    object_contact: ObjectContactConfig = field(default_factory=ObjectContactConfig)
    object_xy: tuple[float, float] = (0.62, 0.0)
    """m; the fixed test location of the object on the table, in front of the robot."""
    engine: str = "pybullet"
    """The physics engine of ``execute``'s episodes (:data:`ENGINES`); the scene, the camera
    and data collection are PyBullet's whatever it says."""
    mujoco: MujocoConfig = field(default_factory=MujocoConfig)
    """MuJoCo's solver and hand servo (read only with ``engine = "mujoco"``)."""

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {self.engine!r}")

    @property
    def steps_per_control(self) -> int:
        """Physics steps per control step (exact by the choice of ``time_step``)."""
        n = round(1.0 / (self.control_rate_hz * self.physics.time_step))
        if n < 1 or abs(n * self.physics.time_step * self.control_rate_hz - 1.0) > 1e-9:
            raise ValueError("physics.time_step must divide the control period")
        return n

    def record(self) -> dict[str, Any]:
        """Every value as a JSON-ready dict (tuples as lists, ``None`` as null); the inverse of
        :meth:`from_record`. ``engine`` and ``mujoco`` are left out for PyBullet (the records
        of PyBullet runs stay what they were before the MuJoCo backend)."""
        record: dict[str, Any] = _to_record(self)
        if self.engine == "pybullet":
            del record["engine"], record["mujoco"]
        return record

    @classmethod
    def from_record(cls, record: Mapping[str, Any], source: str = "physics record") -> SimConfig:
        """The config of a :meth:`record` (e.g. read back from a run manifest). Missing keys take
        their defaults; ``object_contact.overrides``, when given, is the whole mapping. Bad
        values raise :class:`InputError` naming ``source`` and the key."""
        return _build(cls, record, source, complete=True)


# --------------------------------------------------------------------------------------------
# loading


def load_sim_config(path: Path | str | None) -> SimConfig:
    """The config of a TOML (``.toml``) or YAML (``.yaml``/``.yml``) file; ``None``: defaults.

    The file mirrors :class:`SimConfig` as nested tables and may give any subset of keys; the
    others keep their defaults. Entries of ``object_contact.overrides`` are added to the built-in
    ones, an entry of the same name replaces the built-in entry as a whole (an empty table
    ``[object_contact.overrides.squishy_brick]`` makes the foam brick rigid). An unknown key, a
    wrong type, a non-finite or out-of-range value, or a missing or unreadable file raise
    :class:`InputError` with one line naming the file and the key.
    """
    if path is None:
        return SimConfig()
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".yaml", ".yml"):
        raise InputError(f"{path}: a physics config must be .toml, .yaml or .yml")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        raise InputError(f"{path}: cannot read the physics config ({reason})") from None
    try:
        raw = tomllib.loads(text) if suffix == ".toml" else yaml.safe_load(text)
    except (tomllib.TOMLDecodeError, yaml.YAMLError) as err:
        message = " ".join(str(err).split())
        raise InputError(f"{path}: not valid {suffix[1:].upper()} ({message})") from None
    if raw is None:
        raw = {}
    return _build(SimConfig, raw, str(path), complete=False)


def _build(cls: type[SimConfig], raw: Any, source: str, complete: bool) -> SimConfig:
    if not isinstance(raw, Mapping):
        raise InputError(f"{source}: expected a table of physics settings, got {_kind(raw)}")
    config: SimConfig = _parse_dataclass(cls, raw, cls(), "", source, complete)
    try:
        _ = config.steps_per_control
    except ValueError:
        raise InputError(
            f"{source}: physics.time_step: {config.physics.time_step!r} s does not divide the "
            f"control period 1/control_rate_hz = {1.0 / config.control_rate_hz!r} s"
        ) from None
    return config


def _parse_dataclass(
    cls: Any, raw: Mapping[str, Any], base: Any, prefix: str, source: str, complete: bool
) -> Any:
    """``base`` (an instance of ``cls``) with the keys of ``raw`` replaced, checked."""
    hints = typing.get_type_hints(cls)
    by_name = {f.name: f for f in fields(cls)}
    changes = {}
    for key, value in raw.items():
        name = f"{prefix}{key}"
        if key not in by_name:
            known = ", ".join(by_name)
            raise InputError(f"{source}: unknown key {name!r} (known here: {known})")
        f = by_name[key]
        changes[key] = _parse_value(
            hints[key], value, getattr(base, key), f.metadata, name, source, complete
        )
    try:
        return replace(base, **changes)
    except ValueError as err:
        raise InputError(f"{source}: {prefix.rstrip('.') or 'config'}: {err}") from None


def _parse_value(
    hint: Any,
    value: Any,
    base: Any,
    metadata: Mapping[str, Any] | None,
    name: str,
    source: str,
    complete: bool,
) -> Any:
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if is_dataclass(hint):
        if not isinstance(value, Mapping):
            raise InputError(f"{source}: {name}: expected a table, got {_kind(value)}")
        return _parse_dataclass(hint, value, base, f"{name}.", source, complete)
    if origin is dict:
        if not isinstance(value, Mapping):
            raise InputError(f"{source}: {name}: expected a table, got {_kind(value)}")
        item_type = args[1]
        parsed = {}
        for key, item in value.items():
            if not isinstance(key, str) or not key:
                raise InputError(f"{source}: {name}: keys must be non-empty names, got {key!r}")
            if item is None:
                item = {}
            if not isinstance(item, Mapping):
                raise InputError(f"{source}: {name}.{key}: expected a table, got {_kind(item)}")
            parsed[key] = _parse_dataclass(
                item_type, item, item_type(), f"{name}.{key}.", source, complete
            )
        return parsed if complete else {**base, **parsed}
    if origin in (types.UnionType, typing.Union):  # X | None
        if value is None:
            return None
        (hint,) = [a for a in args if a is not type(None)]
        return _parse_value(hint, value, None, metadata, name, source, complete)
    if origin is tuple:
        if not isinstance(value, list | tuple) or len(value) != len(args):
            raise InputError(
                f"{source}: {name}: expected a list of {len(args)} numbers, got {_kind(value)}"
            )
        return tuple(
            _parse_scalar(a, v, metadata, f"{name}[{i}]", source)
            for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    return _parse_scalar(hint, value, metadata, name, source)


def _parse_scalar(
    hint: Any, value: Any, metadata: Mapping[str, Any] | None, name: str, source: str
) -> Any:
    if hint is str:
        if not isinstance(value, str):
            raise InputError(f"{source}: {name}: expected a name in quotes, got {_kind(value)}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise InputError(f"{source}: {name}: expected true or false, got {_kind(value)}")
        return value
    number: float
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{source}: {name}: expected an integer, got {_kind(value)}")
        number = value
    elif hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(
                f"{source}: {name}: expected a number, got {_kind(value)}{_hint(value)}"
            )
        number = float(value)
        if not math.isfinite(number):
            raise InputError(f"{source}: {name}: must be finite, got {number!r}")
    else:  # pragma: no cover - a field type the loader does not know
        raise TypeError(f"unsupported config field type {hint!r} of {name}")
    checks: tuple[tuple[str, Callable[[float], bool], str], ...] = (
        ("gt", lambda b: number > b, ">"),
        ("ge", lambda b: number >= b, ">="),
        ("le", lambda b: number <= b, "<="),
    )
    for bound, ok, text in checks:
        limit = (metadata or {}).get(bound)
        if limit is not None and not ok(limit):
            raise InputError(f"{source}: {name}: must be {text} {limit:g}, got {number!r}")
    return number


def _hint(value: Any) -> str:
    """Why a number may have been read as text (PyYAML follows YAML 1.1: 3e3 is a string)."""
    try:
        float(value)
    except (TypeError, ValueError):
        return ""
    return " (YAML reads 3e3 as text: write 3.0e+3)" if isinstance(value, str) else ""


def _kind(value: Any) -> str:
    text = repr(value)
    if len(text) > 40:
        text = text[:37] + "..."
    return f"{text} ({type(value).__name__})"


def _to_record(value: Any) -> Any:
    if is_dataclass(value):
        return {f.name: _to_record(getattr(value, f.name)) for f in fields(value)}
    if isinstance(value, Mapping):
        return {str(k): _to_record(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [_to_record(v) for v in value]
    return value
