"""A two-pad pinch rig: the physics config's skin contact checked against mechanics on paper.

Two pads face each other along world x, each on a prismatic joint of a fixed frame and pressed
with a constant force ``normal_force`` N (PyBullet TORQUE_CONTROL on the joint; for a
prismatic joint it is a force). They hold a box between them, its faces normal to x; gravity
(world -z) is tangential to both contacts. The pads have the BioTac skin's contact
(:func:`stages.sim.world.apply_skin_contact`, the config's ``robot_contact``) and the box the
config's default object contact, so the pair friction is PyBullet's product
``skin_lateral_friction * object lateral_friction`` and the pair's spinning friction (a torque
per newton of normal force, m) is Bullet's ``s_skin * mu_obj + s_obj * mu_skin``.

What Coulomb friction says (2 pads, normal force N each, pair coefficient mu):

- translation: the box of mass m holds while ``mu * 2 N >= m g`` and slides below;
- torsion: with its centre of mass ``d`` m off the pinch axis (along the box's long axis, y) the
  box feels ``m g d`` N*m about x; each point pad resists up to ``s * N``, so it turns once
  ``m g d > 2 s N`` (``pad="tip"``: a sphere, one contact point, so that this is the only
  torsional resistance; ``pad="skin"``: the skin's capsule, whose line contact adds lateral
  friction at separated points).

The sequence: gravity off, the pads ramp to ``normal_force`` over ``press_time`` and settle;
gravity is ramped in over ``gravity_ramp`` s (released gently, as the anchors' pinch,
``shared/reference/grasp_physics_anchors.md``) and held for ``hold_time`` s. Units: m, kg, s, N.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pybullet as p

from stages.sim.config import SimConfig

if TYPE_CHECKING:
    from stages.sim.world import World

Timing = tuple[float, float, float, float]
"""s: press time, gravity ramp, hold time, creep window (:func:`pinch`'s)."""

SKIN_RADIUS = 0.009
"""m, the BioTac skin capsule's radius (:mod:`stages.robot.description`)."""
SKIN_LENGTH = 0.0244
"""m, distance between the skin capsule's sphere centres (:mod:`stages.robot.description`)."""
PAD_MASS = 0.02
"""kg per pad (about a BioTac, 18 g; facts §1)."""


@dataclass(frozen=True)
class PinchResult:
    """``drop_m``: how far the box's centre of mass fell from the moment gravity came on to
    the end; ``creep_m``: the fall over the last ``creep_window`` s; ``turn_deg``: its rotation
    about world x over the same span as ``drop_m``; ``normal_force_n`` (2,) the contact
    normal force on each pad at the end (sum over contact points)."""

    drop_m: float
    creep_m: float
    turn_deg: float
    normal_force_n: tuple[float, float]

    @property
    def held(self) -> bool:
        """Fell less than 2 mm and turned less than 2 degrees."""
        return self.drop_m < 0.002 and self.turn_deg < 2.0


def pair_friction(config: SimConfig) -> tuple[float, float]:
    """``(mu, s)``: the pad-box pair's lateral friction coefficient and spinning friction (m)
    as PyBullet combines them (Bullet's ``btManifoldResult::calculateCombined*``)."""
    rc, obj = config.robot_contact, config.object_contact.default
    mu = rc.skin_lateral_friction * obj.lateral_friction
    s = (
        rc.skin_spinning_friction * obj.lateral_friction
        + obj.spinning_friction * rc.skin_lateral_friction
    )
    return mu, s


def pinch(
    mass: float,
    normal_force: float,
    config: SimConfig | None = None,
    *,
    pad: str = "skin",
    box_size: tuple[float, float, float] = (0.05, 0.05, 0.05),
    com_offset: float = 0.0,
    press_time: float = 0.3,
    gravity_ramp: float = 0.3,
    hold_time: float = 1.0,
    creep_window: float = 1.0,
) -> PinchResult:
    """Pinch a box of ``mass`` kg and ``box_size`` (3,) m full extents between two pads
    pressing with ``normal_force`` N each, its centre of mass ``com_offset`` m along +y from
    its centre; see the module docstring. ``pad``: ``skin`` (the capsule, axis vertical) or
    ``tip`` (a sphere of the skin's radius). The engine is ``config.engine``'s (MuJoCo:
    :func:`_pinch_mujoco`, the same rig with :mod:`stages.sim.mujoco_world`'s contact)."""
    from stages.sim.world import World

    cfg = config or SimConfig()
    if pad not in ("skin", "tip"):
        raise ValueError(f"pad must be 'skin' or 'tip', not {pad!r}")
    timing = (press_time, gravity_ramp, hold_time, creep_window)
    if cfg.engine == "mujoco":
        return _pinch_mujoco(mass, normal_force, cfg, pad, box_size, com_offset, timing)
    world = World(cfg, robot=None)
    try:
        return _pinch_pybullet(world, mass, normal_force, cfg, pad, box_size, com_offset, timing)
    finally:
        world.close()


def _pinch_pybullet(
    world: World,
    mass: float,
    normal_force: float,
    cfg: SimConfig,
    pad: str,
    box_size: tuple[float, float, float],
    com_offset: float,
    timing: Timing,
) -> PinchResult:
    """:func:`pinch` on PyBullet, in ``world`` (a table only)."""
    from stages.sim.world import apply_skin_contact

    c = world.client
    centre = np.array([0.0, 0.0, 0.6])
    half = np.asarray(box_size, float) / 2
    box_shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
    box = p.createMultiBody(
        mass,
        box_shape,
        -1,
        centre.tolist(),
        baseInertialFramePosition=[0.0, com_offset, 0.0],
        physicsClientId=c,
    )
    from stages.objects.contact import apply_contact

    apply_contact(cfg.object_contact.default, c, box, -1)
    if pad == "skin":
        pad_shape = p.createCollisionShape(
            p.GEOM_CAPSULE, radius=SKIN_RADIUS, height=SKIN_LENGTH, physicsClientId=c
        )
    else:
        pad_shape = p.createCollisionShape(p.GEOM_SPHERE, radius=SKIN_RADIUS, physicsClientId=c)
    gap = half[0] + SKIN_RADIUS + 0.001  # pad centre 1 mm off the face
    rig = p.createMultiBody(
        0.0,
        -1,
        -1,
        centre.tolist(),
        linkMasses=[PAD_MASS, PAD_MASS],
        linkCollisionShapeIndices=[pad_shape, pad_shape],
        linkVisualShapeIndices=[-1, -1],
        linkPositions=[[-gap, 0.0, 0.0], [gap, 0.0, 0.0]],
        linkOrientations=[[0, 0, 0, 1], [0, 0, 0, 1]],
        linkInertialFramePositions=[[0, 0, 0], [0, 0, 0]],
        linkInertialFrameOrientations=[[0, 0, 0, 1], [0, 0, 0, 1]],
        linkParentIndices=[0, 0],
        linkJointTypes=[p.JOINT_PRISMATIC, p.JOINT_PRISMATIC],
        linkJointAxis=[[1, 0, 0], [-1, 0, 0]],  # + pushes each pad towards the box
        physicsClientId=c,
    )
    for link in (0, 1):
        apply_skin_contact(cfg.robot_contact, c, rig, link)
        p.setJointMotorControl2(rig, link, p.VELOCITY_CONTROL, force=0.0, physicsClientId=c)
        p.changeDynamics(rig, link, jointDamping=0.0, physicsClientId=c)
    p.setCollisionFilterPair(rig, world.table, -1, -1, 0, physicsClientId=c)

    def step(force: float, gravity: float) -> None:
        p.setGravity(0, 0, gravity, physicsClientId=c)
        for link in (0, 1):
            p.setJointMotorControl2(rig, link, p.TORQUE_CONTROL, force=force, physicsClientId=c)
        p.stepSimulation(physicsClientId=c)

    drop, creep, turn = _sequence(
        step, lambda: _com_height_and_roll(c, box), normal_force, cfg, timing
    )

    def pad_force(link: int) -> float:
        hits = p.getContactPoints(rig, box, link, -1, physicsClientId=c)
        return float(sum(cp[9] for cp in hits))

    return PinchResult(drop, creep, turn, (pad_force(0), pad_force(1)))


def _sequence(
    step: Callable[[float, float], None],
    height_and_roll: Callable[[], tuple[float, float]],
    normal_force: float,
    cfg: SimConfig,
    timing: Timing,
) -> tuple[float, float, float]:
    """The pinch's sequence on either engine: ``step(force N, gravity m/s^2)`` one physics step,
    ``height_and_roll()`` the box's (COM height m, roll rad). Returns (drop m, creep m, turn
    deg) as :class:`PinchResult` defines them."""
    press_time, gravity_ramp, hold_time, creep_window = timing
    dt, g = cfg.physics.time_step, cfg.physics.gravity
    n_press = max(1, round(press_time / dt))
    for k in range(1, n_press + 1):
        step(normal_force * min(1.0, 2.0 * k / n_press), 0.0)  # ramp, then settle
    z0, roll0 = height_and_roll()
    n_ramp = max(1, round(gravity_ramp / dt))
    for k in range(1, n_ramp + 1):
        step(normal_force, g * k / n_ramp)
    n_hold = round(hold_time / dt)
    n_window = min(n_hold, round(creep_window / dt))
    z_window = None
    for k in range(n_hold):
        if k == n_hold - n_window:
            z_window = height_and_roll()[0]
        step(normal_force, g)
    z1, roll1 = height_and_roll()
    if z_window is None:
        z_window = z1
    return float(z0 - z1), float(z_window - z1), abs(math.degrees(roll1 - roll0))


def _pinch_mujoco(
    mass: float,
    normal_force: float,
    cfg: SimConfig,
    pad: str,
    box_size: tuple[float, float, float],
    com_offset: float,
    timing: Timing,
) -> PinchResult:
    """:func:`pinch` on MuJoCo: the same pads, box, forces and sequence; contact, cones and
    solver as :class:`stages.sim.mujoco_world.MujocoWorld` sets them."""
    import mujoco
    from scipy.spatial.transform import Rotation

    from stages.sim.mujoco_world import SKIN_PRIORITY, combined_friction

    rc, obj, mc = cfg.robot_contact, cfg.object_contact.default, cfg.mujoco
    half = np.asarray(box_size, float) / 2
    a, b, c = 2 * half
    inertia = mass / 12 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    gap = half[0] + SKIN_RADIUS + 0.001
    skin = (rc.skin_lateral_friction, rc.skin_spinning_friction, rc.skin_rolling_friction)
    own = (obj.lateral_friction, obj.spinning_friction, obj.rolling_friction)
    friction = " ".join(f"{v:.10g}" for v in combined_friction(skin, own))
    shape = (
        f'type="capsule" size="{SKIN_RADIUS} {SKIN_LENGTH / 2}"'
        if pad == "skin"
        else f'type="sphere" size="{SKIN_RADIUS}"'
    )
    solref = " ".join(map(str, mc.contact_solref))
    solimp = " ".join(map(str, (*mc.contact_solimp, 0.5, 2.0)))
    pads = "".join(
        f'<body name="pad{k}" pos="{x} 0 0.6"><joint type="slide" axis="{ax} 0 0"/>'
        f'<inertial pos="0 0 0" mass="{PAD_MASS}" diaginertia="1e-6 1e-6 1e-6"/>'
        f'<geom {shape} friction="{friction}" condim="6" priority="{SKIN_PRIORITY}"'
        f' solref="{solref}" solimp="{solimp}"/></body>'
        for k, x, ax in ((0, -gap, 1), (1, gap, -1))
    )
    xml = (
        f'<mujoco><option timestep="{cfg.physics.time_step!r}" gravity="0 0 0"'
        f' integrator="implicitfast" cone="{"elliptic" if mc.elliptic_cones else "pyramidal"}"'
        f' impratio="{mc.impratio}" noslip_iterations="{mc.noslip_iterations}"'
        f' iterations="{mc.solver_iterations}"/><worldbody>'
        f'<body name="box" pos="0 0 0.6"><freejoint/>'
        f'<inertial pos="0 {com_offset} 0" mass="{mass}"'
        f' diaginertia="{inertia[0]} {inertia[1]} {inertia[2]}"/>'
        f'<geom type="box" size="{half[0]} {half[1]} {half[2]}"'
        f' friction="{" ".join(map(str, own))}" condim="6"'
        f' solref="{solref}" solimp="{solimp}"/></body>{pads}'
        f"</worldbody></mujoco>"
    )
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    box = m.body("box").id
    pad_dofs = [m.jnt_dofadr[m.body_jntadr[m.body(f"pad{k}").id]] for k in (0, 1)]

    def step(force: float, gravity: float) -> None:
        m.opt.gravity[2] = gravity
        d.qfrc_applied[pad_dofs] = force
        mujoco.mj_step(m, d)

    def height_and_roll() -> tuple[float, float]:
        w, x, y, z = d.xquat[box]
        return float(d.xipos[box][2]), float(Rotation.from_quat([x, y, z, w]).as_euler("xyz")[0])

    drop, creep, turn = _sequence(step, height_and_roll, normal_force, cfg, timing)
    forces, f6 = [0.0, 0.0], np.zeros(6)
    pad_bodies = {m.body(f"pad{k}").id: k for k in (0, 1)}
    for i in range(d.ncon):
        b1, b2 = (int(m.geom_bodyid[g_]) for g_ in (d.contact[i].geom1, d.contact[i].geom2))
        for mine, other in ((b1, b2), (b2, b1)):
            if mine in pad_bodies and other == box:
                mujoco.mj_contactForce(m, d, i, f6)
                forces[pad_bodies[mine]] += float(f6[0])
    return PinchResult(drop, creep, turn, (forces[0], forces[1]))


def _com_height_and_roll(client: int, body: int) -> tuple[float, float]:
    """(m, rad): the body's centre-of-mass height and its rotation about world x."""
    position, quaternion = p.getBasePositionAndOrientation(body, physicsClientId=client)
    roll = p.getEulerFromQuaternion(quaternion, physicsClientId=client)[0]
    return float(position[2]), float(roll)
