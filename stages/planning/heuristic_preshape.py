"""Geometry-based grasp preshapes for data collection (the heuristic planner of Lu et al.).

Palm poses are placed on the faces of the object's bounding box, as Lu et al. (RA-L 2019 /
RAM 2020) collect data: a top approach (palm face 6 cm above the top face) or a side approach
(palm face 3 cm from one of the four side faces), the palm's palmar normal (+x) pointing at the
face, a random spin about that normal and random offsets in the face plane; the fingers' two
proximal joints are drawn at random within a range around an open hand. Reachability (arm IK)
and collisions are checked by the caller (:mod:`stages.collection.trial`).

Frames: the box is given by ``T_world_box`` (4, 4) (centre and axes, z up for an upright
object) and ``size`` (3,) full extents in metres; palm poses are ``T_world_palm`` (4, 4).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stages.robot.description import hand_joint_limits

TOP_STANDOFF = 0.06  # m, palm face to the box's top face (paper §V-A / Lu pipeline)
SIDE_STANDOFF = 0.03  # m, palm face to a side face
PALM_FACE_X = 0.0113  # m, palmar face of the palm in palm_link (mesh bound, reference YAML)
GRASP_CENTRE_Z = 0.055  # m, along the fingers: between the finger pads and the thumb


@dataclass(frozen=True)
class HeuristicConfig:
    """Ranges of the heuristic preshape sampler (radians, metres)."""

    top_probability: float = 0.5
    """Chance of a top approach; otherwise one of the four side faces at random."""
    offset_fraction: float = 0.25
    """Palm offsets in the face plane, uniform within +- this fraction of the face size."""
    max_offset: float = 0.02
    """... and never more than this (m)."""
    standoff_jitter: float = 0.01
    """Uniform +- jitter added to the standoff (m)."""
    finger_joint0: tuple[float, float] = (-0.25, 0.25)
    finger_joint1: tuple[float, float] = (0.0, 0.6)
    thumb_joint0: tuple[float, float] = (0.9, 1.45)
    thumb_joint1: tuple[float, float] = (0.0, 0.6)
    distal: tuple[float, float] = (0.05, 0.25)
    """Joints 2 and 3 of every finger (not part of the 8-number preshape; kept slightly bent)."""
    min_table_clearance: float = 0.015
    """m; the grasp centre must stay this far above the table."""
    side_faces: tuple[int, ...] = field(default=(0, 1, 2, 3))


@dataclass(frozen=True)
class HeuristicPreshape:
    """``T_world_palm`` (4, 4), hand joints ``q_hand`` (16,) rad, and how it was made."""

    T_world_palm: np.ndarray
    q_hand: np.ndarray
    approach: str  # "top" | "side"
    face: int  # 4 = top, 0..3 = +x, -x, +y, -y side of the box


def backed_off(preshape: HeuristicPreshape, distance: float) -> HeuristicPreshape:
    """``preshape`` with its palm ``distance`` m further back along its approach (palm -x)."""
    if distance == 0.0:
        return preshape
    from dataclasses import replace

    T = preshape.T_world_palm.copy()
    T[:3, 3] -= distance * T[:3, 0]
    return replace(preshape, T_world_palm=T)


def _frame(normal_in: np.ndarray, finger_dir: np.ndarray) -> np.ndarray:
    """Rotation (3, 3) with palm +x = ``normal_in`` and +z = ``finger_dir`` (orthogonalised)."""
    x = normal_in / np.linalg.norm(normal_in)
    z = finger_dir - x * (finger_dir @ x)
    z /= np.linalg.norm(z)
    return np.stack([x, np.cross(z, x), z], axis=1)


def sample_preshape(
    T_world_box: np.ndarray,
    size: np.ndarray,
    rng: np.random.Generator,
    config: HeuristicConfig | None = None,
) -> HeuristicPreshape:
    """One heuristic preshape for the box ``(T_world_box, size)``."""
    cfg = config or HeuristicConfig()
    T_world_box, size = np.asarray(T_world_box, float), np.asarray(size, float)
    R, centre = T_world_box[:3, :3], T_world_box[:3, 3]
    half = size / 2
    if rng.random() < cfg.top_probability:
        face, approach = 4, "top"
        axis_out, standoff = R[:, 2], TOP_STANDOFF
        in_plane = (R[:, 0], R[:, 1])
        extents = (size[0], size[1])
        face_centre = centre + axis_out * half[2]
    else:
        face = int(rng.choice(cfg.side_faces))
        approach = "side"
        k, sign = face // 2, 1.0 - 2.0 * (face % 2)
        axis_out, standoff = sign * R[:, k], SIDE_STANDOFF
        other = 1 - k
        in_plane = (R[:, other], R[:, 2])
        extents = (size[other], size[2])
        face_centre = centre + axis_out * half[k]
    standoff += rng.uniform(-cfg.standoff_jitter, cfg.standoff_jitter)
    offsets = [rng.uniform(-1, 1) * min(cfg.max_offset, cfg.offset_fraction * e) for e in extents]
    target = face_centre + offsets[0] * in_plane[0] + offsets[1] * in_plane[1]
    # spin: the finger direction turns about the approach axis
    spin = rng.uniform(0.0, 2.0 * np.pi)
    u, v = in_plane
    finger_dir = np.cos(spin) * u + np.sin(spin) * v
    R_world_palm = _frame(-axis_out, finger_dir)
    # palm origin: the grasp centre of the palm sits ``standoff`` in front of the target point
    centre_in_palm = np.array([PALM_FACE_X, 0.0, GRASP_CENTRE_Z])
    position = target + axis_out * standoff - R_world_palm @ centre_in_palm
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_world_palm, position
    return HeuristicPreshape(T, sample_hand_joints(rng, cfg), approach, face)


def sample_hand_joints(
    rng: np.random.Generator, config: HeuristicConfig | None = None
) -> np.ndarray:
    """Random preshape joints (16,): proximal joints in the configured ranges, distal bent."""
    cfg = config or HeuristicConfig()
    q = np.empty(16)
    for f in range(4):
        j0, j1 = (
            (cfg.thumb_joint0, cfg.thumb_joint1)
            if f == 3
            else (cfg.finger_joint0, cfg.finger_joint1)
        )
        q[4 * f] = rng.uniform(*j0)
        q[4 * f + 1] = rng.uniform(*j1)
        q[4 * f + 2 : 4 * f + 4] = rng.uniform(*cfg.distal, size=2)
    lower, upper = hand_joint_limits().T
    return np.clip(q, lower, upper)


def draws_backed_off(
    T_world_box: np.ndarray,
    size: np.ndarray,
    rng: np.random.Generator,
    count: int,
    back_offs: tuple[float, ...],
    config: HeuristicConfig | None = None,
) -> list[HeuristicPreshape]:
    """``count`` draws of :func:`sample_preshape`, each followed by its ``back_offs`` (m, in
    order): the candidates data collection (and ``plan-preshape --method heuristic``) tries."""
    return [
        backed_off(preshape, back)
        for preshape in (sample_preshape(T_world_box, size, rng, config) for _ in range(count))
        for back in back_offs
    ]
