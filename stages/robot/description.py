"""The robot description: KUKA LBR4 + mount + right Allegro v4 + BioTac tips (the facts).

Names (joints, links, skins), joint limits, link geometry and masses. Every number here is a fact
from ``shared/reference/allegro_right_kinematics.yaml`` (keys S1-S7, M) or
``shared/reference/kuka_arm_kinematics.yaml`` (keys K1-K5, M); the source key is named next to
it. Collision geometry is made of primitives only (boxes, capsules, cylinders, spheres), and the
visual geometry is the same primitives, so FK, self-collision and simulation see one robot.
Joint damping and motor effort caps are physics settings, not facts of the description: they are
in :class:`stages.sim.config.SimConfig` (``joints``, ``drive``) and applied at load by
:class:`stages.sim.world.World`.

:mod:`stages.robot.urdf_writer` writes the two shipped files (``make urdf``); a test checks they
are up to date:

- ``lbr4_allegro_biotac.urdf``: arm on a fixed base, flange mount, hand (23 actuated joints).
- ``allegro_biotac_hand.urdf``: the hand alone, root ``palm_link`` (floating palm).

Frames (see ARCHITECTURE §3): ``palm_link`` has +z along the fingers, +x palmar (out of the palm
face), +y towards the index finger and thumb. Each finger's distal link has +z along the link and
+x on the pad side. ``<finger>_biotac_surface`` sits at the BioTac central surface point with +z the
outward skin normal (the paper's fingertip point phi_p^i).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

FINGERS: tuple[str, ...] = ("index", "middle", "ring", "thumb")
"""Finger names in Allegro order: hand joints 0-3, 4-7, 8-11, 12-15."""

HAND_JOINTS: tuple[str, ...] = tuple(f"{f}_joint_{k}" for f in FINGERS for k in range(4))
ARM_JOINTS: tuple[str, ...] = tuple(f"lbr4_j{k}" for k in range(7))
SURFACE_LINKS: tuple[str, ...] = tuple(f"{f}_biotac_surface" for f in FINGERS)
SKIN_LINKS: tuple[str, ...] = tuple(f"{f}_biotac_skin" for f in FINGERS)
PALM_LINK = "palm_link"
ARM_BASE_LINK = "lbr4_base_link"
FLANGE_LINK = "lbr4_7_link"

ALLOWED_COLLISIONS: frozenset[frozenset[str]] = frozenset(
    frozenset(pair)
    for pair in (
        # the palm box stands for a palm whose real mesh is cut out around the thumb base; the
        # two boxes overlap in 73 % of uniformly random hand joint vectors (1,000 samples)
        (PALM_LINK, "thumb_link_1"),
        # arm primitives that overlap at every configuration through a short middle link
        ("lbr4_5_link", "lbr4_7_link"),
        ("lbr4_7_link", "hand_mount"),
    )
)
"""Non-adjacent link pairs whose primitives overlap by construction; never checked for
collision (as an allowed-collision matrix). Parent-child pairs are never checked either."""

HAND_URDF = "allegro_biotac_hand.urdf"
ROBOT_URDF = "lbr4_allegro_biotac.urdf"

FRAME_MASS = 1e-6
"""kg; mass of geometry-free frame links (PyBullet would otherwise give them 1 kg)."""


# --------------------------------------------------------------------------------------------
# primitives


@dataclass(frozen=True)
class Shape:
    """A primitive in its link's frame. ``kind`` in box|capsule|cylinder|sphere.

    ``dims``: box (sx, sy, sz) full extents; capsule/cylinder (radius, length) along local z,
    capsule length between the two sphere centres; sphere (radius,). Metres.
    """

    kind: str
    dims: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


def box(size, xyz=(0.0, 0.0, 0.0)) -> Shape:
    return Shape("box", tuple(size), tuple(xyz))


def cylinder(radius, length, xyz=(0.0, 0.0, 0.0)) -> Shape:
    return Shape("cylinder", (radius, length), tuple(xyz))


def sphere(radius, xyz=(0.0, 0.0, 0.0)) -> Shape:
    return Shape("sphere", (radius,), tuple(xyz))


def capsule_between(radius: float, p0, p1) -> Shape:
    """Capsule whose sphere centres are ``p0`` and ``p1`` (link frame, m)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    axis = p1 - p0
    length = float(np.linalg.norm(axis))
    from scipy.spatial.transform import Rotation

    rot, _ = Rotation.align_vectors([axis / length], [[0.0, 0.0, 1.0]])
    rpy = tuple(float(a) for a in rot.as_euler("xyz"))
    return Shape("capsule", (radius, length), tuple(float(c) for c in (p0 + p1) / 2), rpy)


@dataclass
class Link:
    name: str
    mass: float
    shapes: list[Shape] = field(default_factory=list)
    rgba: tuple[float, float, float, float] = (0.2, 0.2, 0.2, 1.0)


@dataclass
class Joint:
    name: str
    kind: str  # revolute | fixed
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float = 0.0
    upper: float = 0.0
    velocity: float = 0.0
    """rad/s, the joint's speed limit."""


# --------------------------------------------------------------------------------------------
# the hand (allegro_right_kinematics.yaml)

# colours: links dark, BioTac skin amber so the four tips stand out in pictures
_DARK = (0.15, 0.15, 0.17, 1.0)
_GREY = (0.45, 0.45, 0.48, 1.0)
_SKIN = (0.95, 0.62, 0.12, 1.0)
_MOUNT = (0.6, 0.6, 0.62, 1.0)
_KUKA = (0.95, 0.45, 0.05, 1.0)

# Allegro joints: velocity limit 7 rad/s (S1). Effort cap and damping: SimConfig.
HAND_VELOCITY = 7.0

# Raw joint limits (S1 .xacro before its 0.1 rad safety margin), rad.
_FINGER_LIMITS = ((-0.57, 0.57), (-0.296, 1.71), (-0.274, 1.809), (-0.327, 1.718))
_THUMB_LIMITS = ((0.363, 1.496), (-0.205, 1.263), (-0.289, 1.744), (-0.262, 1.819))

# Finger base origins in palm_link (S1): y offset and splay roll (-5 / 0 / +5 deg).
_FINGER_BASES = {
    "index": ((0.0, 0.0435, -0.001542), (-0.08726646255, 0.0, 0.0)),
    "middle": ((0.0, 0.0, 0.0007), (0.0, 0.0, 0.0)),
    "ring": ((0.0, -0.0435, -0.001542), (0.08726646255, 0.0, 0.0)),
}
# LL4MA thumb base (S3a/S3b: y +3 mm and yaw +0.1528 rad relative to S1).
_THUMB_BASE = ((-0.0182, 0.022333, -0.045987), (0.0, -1.65806278845, -1.417963259))

# BioTac on the distal link (S3d macro, composite frames M). The thumb's macro sits on a frame
# 15 mm further out along its distal link (S3b thumb_end_link_3).
_THUMB_BIOTAC_DZ = 0.015
_BIOTAC_BASE_BOX = ((0.0196, 0.0205, 0.0181), (0.0, 0.00005, 0.02045))  # rigid base (M)
_BIOTAC_BASE_BOTTOM = _BIOTAC_BASE_BOX[1][2] - _BIOTAC_BASE_BOX[0][2] / 2  # m, z of its bottom
"""The rigid base is modelled as a cylinder of the skin's radius on the skin capsule's axis
foot, from the box's bottom up to the capsule's lower sphere centre: flush with the skin where
they meet. (M's 19.6 x 20.5 mm box stood 1.5 mm proud of the 9 mm skin on the pad side near
the skin's base, so touches there hit the base, which has no sensing.)"""
_BIOTAC_SKIN_CAPSULE = (0.009, (-0.0006, 0.0008, 0.0307), (0.0057, 0.0008, 0.0543))  # M fit
_BIOTAC_SURFACE_POINT = (0.01271, 0.00199, 0.04875)  # origin of <f>_biotac_surface (S3)
_BIOTAC_SURFACE_NORMAL = (0.9394, -0.0015, -0.3427)  # outward = -z of that S3 frame (M)
_BIOTAC_LONG_AXIS = (0.3427, 0.0, 0.9394)  # x of the S3 frame: along the sensor (M)
_BIOTAC_MASS = 0.021  # S3d <f>_tip link
_BIOTAC_SKIN_MASS = 0.004  # share of the sensor mass put on the skin link (ESTIMATE)


def _surface_rpy() -> tuple[float, float, float]:
    """rpy of the surface frame in the distal link: +z outward normal, +x along the BioTac."""
    z = np.asarray(_BIOTAC_SURFACE_NORMAL)
    z = z / np.linalg.norm(z)
    x = np.asarray(_BIOTAC_LONG_AXIS)
    x = x - z * (x @ z)
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    from scipy.spatial.transform import Rotation

    return tuple(float(a) for a in Rotation.from_matrix(np.stack([x, y, z], 1)).as_euler("xyz"))


def _shift_z(xyz, dz: float) -> tuple[float, float, float]:
    return (xyz[0], xyz[1], xyz[2] + dz)


def _biotac(finger: str, distal: str, dz: float) -> tuple[list[Shape], list[Link], list[Joint]]:
    """BioTac on ``distal``: base box (on the distal link), skin link, surface frame link."""
    radius, p0, p1 = _BIOTAC_SKIN_CAPSULE
    height = p0[2] - _BIOTAC_BASE_BOTTOM
    base = cylinder(radius, height, (p0[0], p0[1], _BIOTAC_BASE_BOTTOM + height / 2 + dz))
    skin = Link(
        f"{finger}_biotac_skin",
        _BIOTAC_SKIN_MASS,
        [capsule_between(radius, _shift_z(p0, dz), _shift_z(p1, dz))],
        _SKIN,
    )
    surface = Link(f"{finger}_biotac_surface", FRAME_MASS)
    joints = [
        Joint(f"{finger}_biotac_skin_joint", "fixed", distal, skin.name, (0.0, 0.0, 0.0)),
        Joint(
            f"{finger}_biotac_surface_joint",
            "fixed",
            distal,
            surface.name,
            _shift_z(_BIOTAC_SURFACE_POINT, dz),
            _surface_rpy(),
        ),
    ]
    return [base], [skin, surface], joints


def hand_links_and_joints() -> tuple[list[Link], list[Joint]]:
    """The Allegro + BioTac hand rooted at ``palm_link`` (links in tree order)."""
    links = [_palm()]
    joints: list[Joint] = []
    for finger in ("index", "middle", "ring"):
        finger_links, finger_joints = _finger(finger)
        links += finger_links
        joints += finger_joints
    thumb_links, thumb_joints = _thumb()
    return links + thumb_links, joints + thumb_joints


def _palm() -> Link:
    """The palm: its front (S1) and the BioTac back cover behind it (M)."""
    return Link(
        PALM_LINK,
        0.415,  # S3b
        [
            box((0.0408, 0.1130, 0.0950), (-0.0093, 0.0, -0.0475)),  # palm front (S1)
            box((0.0574, 0.1174, 0.0880), (-0.0582, 0.0, -0.0415)),  # BioTac back cover (M)
        ],
        _GREY,
    )


def _revolute(finger: str, k: int, parent: str, child: str, xyz, rpy, axis, limits) -> Joint:
    """Joint ``k`` of ``finger`` (``limits[k]`` rad, the hand's velocity limit)."""
    lo, hi = limits[k]
    return Joint(
        f"{finger}_joint_{k}",
        "revolute",
        parent,
        child,
        xyz,
        rpy,
        axis,
        lo,
        hi,
        HAND_VELOCITY,
    )


def _finger(finger: str) -> tuple[list[Link], list[Joint]]:
    """Links 0-3 of the index, middle or ring ``finger`` with its BioTac on link 3, and their
    joints (joint 0 the spread about z on the palm, 1-3 the flexions about y)."""
    names = [f"{finger}_link_{k}" for k in range(4)]
    base_xyz, base_rpy = _FINGER_BASES[finger]
    biotac_shapes, biotac_links, biotac_joints = _biotac(finger, names[3], 0.0)
    links = [
        Link(names[0], 0.0119, [box((0.0196, 0.0275, 0.0164), (0, 0, 0.0082))], _DARK),
        Link(names[1], 0.065, [box((0.0196, 0.0275, 0.054), (0, 0, 0.027))], _DARK),
        Link(names[2], 0.0355, [box((0.0196, 0.0275, 0.0384), (0, 0, 0.0192))], _DARK),
        Link(
            names[3],
            0.0096 + _BIOTAC_MASS - _BIOTAC_SKIN_MASS,
            [box((0.0196, 0.0269, 0.022), (0, 0, 0.0047))] + biotac_shapes,  # S5 + M
            _DARK,
        ),
        *biotac_links,
    ]
    limits = _FINGER_LIMITS
    joints = [
        _revolute(finger, 0, PALM_LINK, names[0], base_xyz, base_rpy, (0, 0, 1), limits),
        _revolute(finger, 1, names[0], names[1], (0, 0, 0.0164), (0, 0, 0), (0, 1, 0), limits),
        _revolute(finger, 2, names[1], names[2], (0, 0, 0.054), (0, 0, 0), (0, 1, 0), limits),
        _revolute(finger, 3, names[2], names[3], (0, 0, 0.0384), (0, 0, 0), (0, 1, 0), limits),
        *biotac_joints,
    ]
    return links, joints


def _thumb() -> tuple[list[Link], list[Joint]]:
    """Thumb links 0-3 with its BioTac on link 3 (raised ``_THUMB_BIOTAC_DZ``), and their
    joints (0: the rotation about -x on the palm, 1: about z, 2-3: the flexions about y)."""
    names = [f"thumb_link_{k}" for k in range(4)]
    biotac_shapes, biotac_links, biotac_joints = _biotac("thumb", names[3], _THUMB_BIOTAC_DZ)
    links = [
        Link(names[0], 0.0176, [box((0.0358, 0.034, 0.0455), (-0.0179, 0.009, 0.0145))], _DARK),
        Link(names[1], 0.0119, [box((0.0196, 0.0275, 0.0177), (0, 0, 0.00885))], _DARK),
        # S1 box is 0.0514 long; the BioTac thumb's joint 3 sits at 0.051 (S3a), so end it there
        Link(names[2], 0.038, [box((0.0196, 0.0275, 0.051), (0, 0, 0.0255))], _DARK),
        Link(
            names[3],
            0.0388 + _BIOTAC_MASS - _BIOTAC_SKIN_MASS,
            [box((0.0196, 0.0269, 0.040), (0, 0, 0.01125))] + biotac_shapes,  # S5 + M
            _DARK,
        ),
        *biotac_links,
    ]
    thumb_xyz, thumb_rpy = _THUMB_BASE
    limits = _THUMB_LIMITS
    joints = [
        _revolute("thumb", 0, PALM_LINK, names[0], thumb_xyz, thumb_rpy, (-1, 0, 0), limits),
        _revolute(
            "thumb", 1, names[0], names[1], (-0.027, 0.005, 0.0399), (0, 0, 0), (0, 0, 1), limits
        ),
        _revolute("thumb", 2, names[1], names[2], (0, 0, 0.0177), (0, 0, 0), (0, 1, 0), limits),
        _revolute("thumb", 3, names[2], names[3], (0, 0, 0.051), (0, 0, 0), (0, 1, 0), limits),
        *biotac_joints,
    ]
    return links, joints


# --------------------------------------------------------------------------------------------
# the arm and the mount (kuka_arm_kinematics.yaml, LL4MA model K1a)

# (joint origin in parent, axis, limit rad, velocity rad/s) for lbr4_j0..j6 (K1a); the effort
# caps (K1a) and joint damping (K3) are in SimConfig
_ARM_JOINTS = (
    ((0, 0, 0.103), (0, 0, 1), 2.879, 1.91),
    ((0, -0.002, 0.208), (0, -1, 0), 2.007, 1.91),
    ((0, 0, 0.1915), (0, 0, 1), 2.879, 2.234),
    ((0, 0.002, 0.2085), (0, 1, 0), 2.007, 2.234),
    ((0, 0, 0.1915), (0, 0, 1), 2.879, 3.56),
    ((0, 0, 0.199), (0, -1, 0), 2.007, 3.211),
    ((0, 0, 0.078), (0, 0, 1), 2.879, 3.21),
)

# Flange -> palm with the Optoforce F/T sensor (K1d chain, composite M; the -0.00079 rad residual
# pitch of 1.57-vs-1.5708 is dropped, ideal value 0).
_FLANGE_TO_PALM_XYZ = (-0.00791, 0.0, 0.16351)
_FLANGE_TO_PALM_RPY = (0.0, 0.0, math.pi)


def arm_links_and_joints() -> tuple[list[Link], list[Joint]]:
    """LBR4 on a fixed base, cable cap and hand mount, ending in a fixed joint to ``palm_link``."""
    r = 0.06  # link capsule radius (M suggestion)
    links = [
        Link(ARM_BASE_LINK, 2.0, [box((0.3, 0.3, 0.019), (0, 0, 0.0095))], _MOUNT),  # mass ESTIMATE
        Link("lbr4_0_link", 1.5, [box((0.162, 0.162, 0.1195), (0, 0, 0.05975))], _KUKA),
        Link(
            "lbr4_1_link",
            1.5,
            [capsule_between(r, (0, 0, 0), (0, -0.002, 0.208)), sphere(0.07, (0, 0.02, 0.208))],
            _KUKA,
        ),
        Link("lbr4_2_link", 1.5, [capsule_between(r, (0, 0, 0), (0, 0, 0.1915))], _KUKA),
        Link("lbr4_3_link", 1.5, [capsule_between(r, (0, 0, 0), (0, 0.002, 0.2085))], _KUKA),
        Link("lbr4_4_link", 1.5, [capsule_between(r, (0, 0, 0), (0, 0, 0.1915))], _KUKA),
        Link("lbr4_5_link", 1.5, [capsule_between(r, (0, 0, 0), (0, 0, 0.199))], _KUKA),
        Link(
            "lbr4_6_link", 0.75, [sphere(0.075)], _KUKA
        ),  # r >= mesh |x|,|y| 0.0711 (M); 0.08 would reach past the flange
        Link(FLANGE_LINK, 0.075, [cylinder(0.04, 0.031, (0, 0, -0.0155))], _MOUNT),
        Link("lbr4_8_link", 0.05, [cylinder(0.0315, 0.01)], _DARK),  # LL4MA cable cap
        Link(
            "hand_mount",
            0.199 + 0.24 + 0.191,  # Optoforce + KUKA mount + Allegro plate (K1d)
            [
                cylinder(0.035, 0.04, (0, 0, 0.015)),  # Optoforce body, in lbr4_8_link's frame
                cylinder(0.042, 0.015, (0, 0, 0.043)),  # KUKA-side mount, flange z 0.0405-0.0555
                box((0.085, 0.085, 0.013), (0, 0, 0.057)),  # Allegro plate up to the palm face
            ],
            _MOUNT,
        ),
    ]
    joints = [
        Joint("lbr4_base_joint", "fixed", ARM_BASE_LINK, "lbr4_0_link", (0.0015, -0.0015, 0.019))
    ]
    parents = ["lbr4_0_link", *(f"lbr4_{k}_link" for k in range(1, 7))]
    for k, (xyz, axis, limit, velocity) in enumerate(_ARM_JOINTS):
        joints.append(
            Joint(
                f"lbr4_j{k}",
                "revolute",
                parents[k],
                f"lbr4_{k + 1}_link",
                xyz,
                (0, 0, 0),
                axis,
                -limit,
                limit,
                velocity,
            )
        )
    fx, fy, fz = _FLANGE_TO_PALM_XYZ
    joints += [
        Joint("lbr4_j7", "fixed", FLANGE_LINK, "lbr4_8_link", (0, 0, 0.005)),
        Joint("hand_mount_joint", "fixed", "lbr4_8_link", "hand_mount", (0, 0, 0)),
        Joint(
            "palm_mount_joint",
            "fixed",
            "hand_mount",
            PALM_LINK,
            (fx, fy, fz - 0.005),
            _FLANGE_TO_PALM_RPY,
        ),
    ]
    return links, joints


def joint_limits(joints: list[Joint], names: tuple[str, ...]) -> np.ndarray:
    """(len(names), 2) array of [lower, upper] (rad) for the named revolute joints."""
    by_name = {j.name: j for j in joints}
    return np.array([[by_name[n].lower, by_name[n].upper] for n in names])


@functools.cache
def _limits(which: str) -> np.ndarray:
    if which == "hand":
        return joint_limits(hand_links_and_joints()[1], HAND_JOINTS)
    return joint_limits(arm_links_and_joints()[1], ARM_JOINTS)


def hand_joint_limits() -> np.ndarray:
    """(16, 2) raw Allegro joint limits [lower, upper], rad, Allegro order (a fresh copy; the
    description is built once per process)."""
    return _limits("hand").copy()


def arm_joint_limits() -> np.ndarray:
    """(7, 2) LBR4 joint limits [lower, upper], rad (K1a: +-165 / +-115 deg)."""
    return _limits("arm").copy()


if __name__ == "__main__":  # the old entry point of `make urdf`; the writer is its own module now
    from stages.robot.urdf_writer import main

    main()
