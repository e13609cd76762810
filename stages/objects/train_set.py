"""The ``train`` set: training shapes, disjoint from the ycb-like test objects.

Two families, indexed in this order:

1. ``blob_NNN``: PyBullet's shipped ``pybullet_data/random_urdfs/NNN/NNN.obj``, scaled by 0.015
   as ``shared/reference/pybullet_grasp_probe.md`` (last section) did: largest extent about
   9-15 cm. Each OBJ is already a convex decomposition (one ``o`` object per piece), so PyBullet
   gives the dynamic body one convex hull per piece. The shipped URDFs' mass and inertia are
   ignored (0.1 kg with ixx = iyy = 1 kg·m², physically wrong, see the probe); mass is density x
   volume and the inertia comes from the union surface of the pieces (marching cubes, see
   ``stages.objects.surfaces.convex_union_surface``).
2. ``box_JJJJ``, ``cylinder_JJJJ``, ``sphere_JJJJ``, ``capsule_JJJJ`` (kind cycling with J):
   primitives with sizes drawn in a graspable range (4-12 cm) and a density drawn from the
   range of the YCB envelope densities (reference ``biotac_ycb_contact_facts.md`` §2: 83-930
   kg/m³). A draw whose sizes fall within ``min_difference`` of a ycb-like box or cylinder on
   every axis is redrawn, so no training primitive duplicates a test object.
3. ``tall_JJJJ`` and ``low_JJJJ`` (box and cylinder alternating with J): the shapes the
   paper's two test categories have and the ranges above lack: tall (14-26 cm high, 4-10 cm
   across, up to 1.2 kg, the YCB bottles and boxes' range: ``biotac_ycb_contact_facts.md``
   §2) and low profile (2-6 cm high, 6-14 cm across: cans, gelatin boxes), with the same
   densities and the same redraw rule against the ycb-like boxes and cylinders.

Everything is a pure function of (index, seed): each object draws from its own generator,
``numpy.random.default_rng([seed, index])``, so objects do not depend on each other.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import pybullet_data
import trimesh

from stages.errors import InputError
from stages.objects.model import ObjectModel, RigidObject
from stages.objects.parts import Part
from stages.objects.surfaces import (
    box_corner_angles,
    box_radii,
    convex_union_surface,
    loft,
    ring_angles,
)
from stages.objects.ycb_like import ycb_like_specs

log = logging.getLogger(__name__)

SET_NAME = "train"
PRIMITIVE_KINDS = ("box", "cylinder", "sphere", "capsule")
BLOB_SCALE = 0.015
"""Scale of the random_urdfs meshes (as their URDFs and the grasp probe use)."""


@dataclass(frozen=True)
class TrainSetConfig:
    """Ranges of the parametric training shapes (metres, kg/m³, kg); each is (low, high)."""

    primitives: int = 1000
    """Number of parametric shapes after the blobs."""
    box_side: tuple[float, float] = (0.04, 0.12)
    cylinder_diameter: tuple[float, float] = (0.04, 0.10)
    cylinder_height: tuple[float, float] = (0.04, 0.12)
    sphere_diameter: tuple[float, float] = (0.04, 0.10)
    capsule_diameter: tuple[float, float] = (0.03, 0.08)
    capsule_length: tuple[float, float] = (0.06, 0.12)
    """Tip-to-tip length; at least the diameter plus 5 mm."""
    density: tuple[float, float] = (150.0, 900.0)
    mass: tuple[float, float] = (0.02, 0.6)
    """Masses are clipped to this range; 0.6 kg is where the probe needed >= 0.7 N·m joints."""
    tall: int = 500
    """Number of tall shapes (after the primitives)."""
    tall_height: tuple[float, float] = (0.14, 0.26)
    tall_width: tuple[float, float] = (0.04, 0.10)
    """Box sides across / cylinder diameter."""
    low: int = 500
    """Number of low-profile shapes (after the tall ones)."""
    low_height: tuple[float, float] = (0.02, 0.06)
    low_width: tuple[float, float] = (0.06, 0.14)
    large_mass: tuple[float, float] = (0.02, 1.2)
    """Mass range of the tall and low shapes (the heaviest ycb-like object is 1.13 kg)."""
    min_difference: float = 0.006
    """m; a primitive this close to a ycb-like box/cylinder on every axis is redrawn."""
    blob_voxel_fraction: float = 1.0 / 80.0
    """Marching-cubes voxel of a blob surface, as a fraction of its largest extent."""


DEFAULT_TRAIN = TrainSetConfig()


@cache
def blob_files() -> tuple[Path, ...]:
    """The random_urdfs OBJ files shipped with pybullet, sorted by folder number."""
    root = Path(pybullet_data.getDataPath()) / "random_urdfs"
    files = sorted(root.glob("[0-9][0-9][0-9]/[0-9][0-9][0-9].obj"))
    if not files:
        log.warning("no random_urdfs meshes under %s; the train set has primitives only", root)
    return tuple(files)


def train_names(config: TrainSetConfig = DEFAULT_TRAIN) -> list[str]:
    """Names of the whole train set, in index order (independent of the seed)."""
    blobs = [f"blob_{path.stem}" for path in blob_files()]
    prims = [f"{PRIMITIVE_KINDS[j % 4]}_{j:04d}" for j in range(config.primitives)]
    tall = [f"tall_{j:04d}" for j in range(config.tall)]
    low = [f"low_{j:04d}" for j in range(config.low)]
    return blobs + prims + tall + low


def train_size(config: TrainSetConfig = DEFAULT_TRAIN) -> int:
    """Number of training objects."""
    return len(blob_files()) + config.primitives + config.tall + config.low


def train_object(
    index: int | str, seed: int = 0, config: TrainSetConfig = DEFAULT_TRAIN
) -> ObjectModel:
    """Training object ``index`` (0 <= index < train_size) or name, drawn with ``seed`` (>= 0)."""
    names = train_names(config)
    if isinstance(index, str):
        try:
            index = names.index(index)
        except ValueError:
            raise InputError(
                f"unknown object {index!r} in set {SET_NAME}: expected blob_000..blob_"
                f"{len(blob_files()) - 1:03d}, <box|cylinder|sphere|capsule>_JJJJ "
                f"(J < {config.primitives}), tall_JJJJ (J < {config.tall}) or low_JJJJ "
                f"(J < {config.low})"
            ) from None
    if not 0 <= index < len(names):
        raise InputError(f"train object index {index} out of range 0..{len(names) - 1}")
    if seed < 0:
        raise InputError(f"seed must be >= 0, got {seed}")
    rng = np.random.default_rng([seed, index])
    n_blobs = len(blob_files())
    if index < n_blobs:
        return _blob(names[index], blob_files()[index], rng, config, seed)
    if index < n_blobs + config.primitives:
        return _primitive(names[index], index - n_blobs, rng, config, seed)
    j = index - n_blobs - config.primitives
    family = "tall" if j < config.tall else "low"
    return _primitive(
        names[index], j if family == "tall" else j - config.tall, rng, config, seed, family
    )


# ------------------------------------------------------------------------------ blobs


def _blob(
    name: str, path: Path, rng: np.random.Generator, config: TrainSetConfig, seed: int
) -> ObjectModel:
    scale = (BLOB_SCALE, BLOB_SCALE, BLOB_SCALE)
    part = Part("mesh", file=path, scale=scale)
    from stages.objects.parts import obj_object_vertices

    if not all(np.isfinite(v).all() for v in obj_object_vertices(path)):
        # pybullet_data's random_urdfs/168 has "v nan nan nan" lines
        raise InputError(f"train object {name}: {path} has non-finite vertices")
    pieces = part.hulls()  # the decomposition's pieces touch but barely overlap: volumes add
    hull_volume = float(sum(piece.volume for piece in pieces))
    density = rng.uniform(*config.density)
    mass = float(np.clip(density * hull_volume, *config.mass))
    extent = float(np.max(np.ptp(np.concatenate([h.vertices for h in pieces]), axis=0)))
    pitch = extent * config.blob_voxel_fraction

    def surface() -> trimesh.Trimesh:
        return convex_union_surface(pieces, pitch)

    return RigidObject(
        name,
        SET_NAME,
        mass=mass,
        collision=[part],
        surface=surface,
        rgba=tuple(rng.uniform(0.2, 0.9, 3)) + (1.0,),
        meta={
            "source": f"pybullet_data/random_urdfs/{path.parent.name}",
            "seed": seed,
            "density_kg_m3": float(density),
        },
    )


# ------------------------------------------------------------------------------ primitives


@cache
def _ycb_sizes() -> tuple[tuple[tuple[float, ...], ...], tuple[tuple[float, float], ...]]:
    """Sorted box sizes and (diameter, height) of the ycb-like boxes and cylinders, m."""
    boxes, cylinders = [], []
    for spec in ycb_like_specs():
        if spec.shape == "box":
            boxes.append(tuple(sorted(spec.size)))
        elif spec.shape == "cylinder":
            cylinders.append((spec.size["diameter"], spec.size["height"]))
    return tuple(boxes), tuple(cylinders)


def _near_test_object(kind: str, dims: tuple[float, ...], tol: float) -> bool:
    boxes, cylinders = _ycb_sizes()
    if kind == "box":
        key, table = tuple(sorted(dims)), boxes
    elif kind == "cylinder":
        key, table = dims, cylinders
    else:
        return False
    return any(all(abs(a - b) < tol for a, b in zip(key, ref, strict=True)) for ref in table)


def _draw_dims(
    kind: str, rng: np.random.Generator, config: TrainSetConfig, family: str = "primitive"
) -> tuple[float, ...]:
    if family != "primitive":  # tall or low: a box (x, y, height) or a cylinder (d, height)
        width, height = (
            (config.tall_width, config.tall_height)
            if family == "tall"
            else (config.low_width, config.low_height)
        )
        h = float(rng.uniform(*height))
        if kind == "box":
            return float(rng.uniform(*width)), float(rng.uniform(*width)), h
        return float(rng.uniform(*width)), h
    if kind == "box":
        return tuple(float(v) for v in rng.uniform(*config.box_side, size=3))
    if kind == "cylinder":
        return (
            float(rng.uniform(*config.cylinder_diameter)),
            float(rng.uniform(*config.cylinder_height)),
        )
    if kind == "sphere":
        return (float(rng.uniform(*config.sphere_diameter)),)
    diameter = float(rng.uniform(*config.capsule_diameter))
    low = max(config.capsule_length[0], diameter + 0.005)
    return diameter, float(rng.uniform(low, max(low, config.capsule_length[1])))


def _primitive(
    name: str,
    j: int,
    rng: np.random.Generator,
    config: TrainSetConfig,
    seed: int,
    family: str = "primitive",
) -> ObjectModel:
    """Shape ``j`` of a family: ``primitive`` (kinds cycling box, cylinder, sphere, capsule),
    ``tall`` or ``low`` (box and cylinder alternating)."""
    kind = PRIMITIVE_KINDS[j % 4] if family == "primitive" else ("box", "cylinder")[j % 2]
    for _ in range(100):
        dims = _draw_dims(kind, rng, config, family)
        if not _near_test_object(kind, dims, config.min_difference):
            break
    else:
        raise InputError(f"train config ranges leave no {kind} distinct from the ycb-like set")
    collision, surface = _primitive_geometry(kind, dims)
    volume = surface.volume
    density = float(rng.uniform(*config.density))
    masses = config.mass if family == "primitive" else config.large_mass
    mass = float(np.clip(density * volume, *masses))
    return RigidObject(
        name,
        SET_NAME,
        mass=mass,
        collision=collision,
        surface=lambda: surface,
        rgba=tuple(rng.uniform(0.2, 0.9, 3)) + (1.0,),
        meta={
            "source": "parametric",
            "family": family,
            "kind": kind,
            "seed": seed,
            "density_kg_m3": density,
            "dims_m": ",".join(f"{d:.4f}" for d in dims),
        },
    )


def _primitive_geometry(kind: str, dims: tuple[float, ...]) -> tuple[list[Part], trimesh.Trimesh]:
    """Collision parts and closed surface, object frame at the bottom centre, +z up; a capsule
    lies along x (its stable rest pose)."""
    if kind == "box":
        sx, sy, sz = dims
        angles = ring_angles(4, box_corner_angles(sx, sy))
        r = box_radii(angles, sx, sy)
        return [Part("box", dims, (0.0, 0.0, 0.5 * sz))], loft([(r, 0.0), (r, sz)], angles)
    if kind == "cylinder":
        radius, height = 0.5 * dims[0], dims[1]
        angles = ring_angles(96)
        r = np.full(len(angles), radius)
        part = Part("cylinder", (radius, height), (0.0, 0.0, 0.5 * height))
        return [part], loft([(r, 0.0), (r, height)], angles)
    if kind == "sphere":
        radius = 0.5 * dims[0]
        part = Part("sphere", (radius,), (0.0, 0.0, radius))
        return [part], part.mesh(sections=64)
    radius, length = 0.5 * dims[0], dims[1] - dims[0]
    quat = (0.0, float(np.sin(np.pi / 4)), 0.0, float(np.cos(np.pi / 4)))
    part = Part("capsule", (radius, length), (0.0, 0.0, radius), quat)
    return [part], part.mesh(sections=64)
