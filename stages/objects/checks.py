"""Geometry checked at the door: mesh files, URDF numbers and object sizes, refused in one line.

Every object read from a folder of meshes (``stages.objects.mesh_folder``) passes these checks
when it is loaded, before anything is built from it, so a bad file is one :class:`InputError`
naming the file and the cause instead of a silently wrong scene, a ``QhullError`` or a
``LinAlgError`` later, or a misleading "depth image has no valid pixels":

- :func:`check_mesh_vertices`: every vertex of the file, as the file stores it (PyBullet reads
  the file, not trimesh's cleaned copy), is finite; trimesh drops a NaN vertex and its faces
  silently, PyBullet renders it.
- :func:`check_solid`: the points span a volume (collinear or coplanar points have no hull).
- :func:`check_scale`, :func:`check_mass`, :func:`check_inertia`, :func:`check_origin`: URDF
  numbers finite, scales and masses positive (a ``<mass>`` of 0, PyBullet's "static body", keeps
  meaning "no mass given").
- :func:`check_fits`: the object fits the table and the camera, from :func:`fit_limits`, which
  derives every limit from the configs the scene uses (nothing here is a tuned constant):

  * largest: the perception workspace, ``Workspace.around`` (``stages/perception/cloud.py``)
    around the scene's camera target (``stages/scene.py``: the object location at half the
    object's height), must hold the whole object and the table top under it: height at most
    2 x its ``below`` (0.3 m), x-y reach from the mesh origin (which is placed at
    ``SimConfig.object_xy``) at most its half width (0.35 m); the reach must also stay on the
    table top (``SimConfig.table``: 0.53 m from ``object_xy`` to the nearest edge), and every
    point must lie in the camera's image and range (``stages/sim/camera.py``:
    ``CameraConfig.looking_at`` of that target, 640 x 576 px, 75 x 65 deg, 0.5-3.86 m).
  * smallest: taller than ``SegmentationConfig.min_height`` (5 mm; lower points are table,
    ``stages/perception/segmentation.py``), and the camera must be able to see at least
    ``SegmentationConfig.min_object_points`` (30) pixels of it: at the best yaw, the number of
    pixel centres inside the object's projected silhouette, bounded above by area + half the
    perimeter + 1 (Nosarzewska's bound on lattice points in a convex region).

  A too-large mesh that would fit at 1/1000 of its size gets the hint that it looks like
  millimetres.
- :func:`check_contact_overrides`: every ``object_contact.overrides`` entry of a physics config
  names a known object (the set in use, or a built-in set).

A stage that reads its own physics config calls :func:`check_physics` with it: overrides of
unknown objects, an ``object_xy`` off the table and (given the object) a table too small for
it, all refused before anything is written.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stages.errors import InputError

if TYPE_CHECKING:
    import trimesh

    from stages.objects.model import ObjectModel
    from stages.sim.camera import CameraConfig
    from stages.sim.config import SimConfig

YAW_SAMPLES = 72
"""Yaws (every 5 deg) at which the camera's view of an object is measured for the smallest-size
check; the check takes the best one (an object is refused only when no yaw shows enough)."""
VOLUME_TOLERANCE = 1e-9
"""A hull whose volume is below this share of its bounding box's is flat (rounding noise of the
hull computation, not a thin object: a 0.1 mm sheet of 10 x 10 cm has 1e-3)."""
UNIT_HINTS = ((1e-3, "millimetres"),)
"""Scales tried on a mesh that is too large, and the unit it then looks to be in (YCB scans
and CAD exports in millimetres are the common case)."""


# ------------------------------------------------------------------------------ mesh files


def mesh_file_vertices(path: Path) -> np.ndarray:
    """(N, 3) every vertex of a mesh file as stored (OBJ: its ``v`` lines, read as PyBullet's
    loader does; other formats: trimesh without processing). InputError when unreadable."""
    path = Path(path)
    if path.suffix.lower() == ".obj":
        with open(path, encoding="utf-8", errors="replace") as handle:
            lines = [line for line in handle if line.startswith("v ")]
        try:
            vertices = np.array([line.split()[1:4] for line in lines], float)
        except ValueError:  # a word that is no number, or a short line: named below
            vertices = np.zeros((0, 0))
        if vertices.shape == (len(lines), 3):
            return vertices
        for line in lines:
            try:
                ok = len([float(v) for v in line.split()[1:4]]) == 3
            except ValueError:
                ok = False
            if not ok:
                raise InputError(f"mesh {path}: {line.strip()!r} is not a vertex (v x y z)")
        return np.zeros((0, 3))  # no vertex lines
    import trimesh

    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as err:  # trimesh raises many types for unreadable files
        raise InputError(f"cannot read mesh {path}: {err}") from err
    return np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), float).reshape(-1, 3)


def check_mesh_vertices(path: Path) -> None:
    """InputError when a vertex of the mesh file ``path`` is NaN or infinite."""
    vertices = mesh_file_vertices(path)
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"mesh {path}: {int(bad.sum())} of its {len(vertices)} vertices are not finite "
            f"(NaN or inf; the first is vertex {first + 1}: {vertices[first].tolist()})"
        )


def check_solid(points: np.ndarray, what: str) -> np.ndarray:
    """The (M, 3) vertices of the convex hull of ``points`` (N, 3); InputError naming ``what``
    when they are fewer than 4, collinear or coplanar (no volume)."""
    from scipy.spatial import ConvexHull, QhullError

    points = np.asarray(points, float).reshape(-1, 3)
    size = _size_text(points)
    if len(points) < 4:
        raise InputError(f"{what} has no volume: only {len(points)} vertices ({size})")
    try:
        hull = ConvexHull(points)
    except (QhullError, ValueError):
        raise InputError(
            f"{what} has no volume: its {len(points)} vertices are collinear or coplanar ({size})"
        ) from None
    box = float(np.prod(np.ptp(points, axis=0)))
    if not math.isfinite(hull.volume) or hull.volume <= VOLUME_TOLERANCE * box:
        raise InputError(
            f"{what} has no volume: its convex hull is flat ({hull.volume:.3g} m^3, {size})"
        )
    return np.asarray(points[hull.vertices], float)


def check_hull_volume(hulls: trimesh.Trimesh, what: str) -> None:
    """InputError when the collision ``hulls`` (closed) of ``what`` enclose no finite, positive
    volume."""
    with np.errstate(divide="ignore", invalid="ignore"):  # trimesh divides by a volume of 0
        volume = float(hulls.volume)
    if not math.isfinite(volume) or volume <= 0.0:
        raise InputError(f"{what}: the collision hulls enclose no volume ({volume:.3g} m^3)")


# ------------------------------------------------------------------------------ URDF numbers


def check_scale(scale: Sequence[float], urdf: Path, mesh: Path) -> None:
    """InputError when a URDF mesh ``scale`` is not three finite, positive numbers."""
    if not all(math.isfinite(s) and s > 0.0 for s in scale):
        raise InputError(
            f"{urdf}: mesh {Path(mesh).name} has scale {_numbers(scale)}; a scale must be "
            "finite and positive on every axis"
        )


def check_origin(xyz: Sequence[float], rpy: Sequence[float], urdf: Path) -> None:
    """InputError when a URDF ``<origin>`` holds a NaN or infinite number."""
    if not all(math.isfinite(v) for v in (*xyz, *rpy)):
        raise InputError(f"{urdf}: <origin xyz={_numbers(xyz)} rpy={_numbers(rpy)}> must be finite")


def check_mass(mass: float, urdf: Path) -> None:
    """InputError when a URDF ``<mass>`` is not finite or negative (0 is allowed: PyBullet's
    static body, read as "no mass given")."""
    if not math.isfinite(mass) or mass < 0.0:
        raise InputError(f"{urdf}: <mass value={mass!r}> must be a finite, positive number of kg")


INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def check_inertia(values: dict[str, float], mass: float | None, urdf: Path) -> None:
    """InputError when a URDF ``<inertia>`` holds a NaN or infinite number, or (for a body with
    mass) a diagonal moment that is not positive. The values are checked, not used: the inertia
    comes from the collision hulls (``stages.objects.mass``)."""
    for key, value in values.items():
        if not math.isfinite(value):
            raise InputError(f"{urdf}: <inertia {key}={value!r}> must be finite")
    if mass:
        for key in ("ixx", "iyy", "izz"):
            if key in values and values[key] <= 0.0:
                raise InputError(
                    f"{urdf}: <inertia {key}={values[key]!r}> must be positive for a body "
                    f"of mass {mass:g} kg"
                )


# ------------------------------------------------------------------------------ sizes


@dataclass(frozen=True)
class FitLimits:
    """What fits the table and the camera, m (see the module docstring for the sources)."""

    min_height: float
    """``SegmentationConfig.min_height``: lower points are removed with the table."""
    max_height: float
    """Twice the workspace's ``below``: the table top under the object's centre in the box."""
    max_reach: float
    """Largest x-y distance of the surface from the mesh origin: the workspace's half width,
    or the distance from ``object_xy`` to the nearest table edge when that is smaller."""
    min_pixels: int
    """``SegmentationConfig.min_object_points``."""
    table_edge: float
    """Distance from ``object_xy`` to the nearest table edge (negative: off the table)."""

    def text(self) -> str:
        """The accepted range, for messages."""
        return (
            f"accepted: height {self.min_height:g}-{self.max_height:g} m, at most "
            f"{self.max_reach:g} m from the mesh origin in x-y, and at least {self.min_pixels} "
            "depth pixels in view (from Workspace.around and SegmentationConfig in "
            "stages/perception, the table and object_xy in stages/sim/config.py, the camera "
            "in stages/sim/camera.py)"
        )


def fit_limits(sim: SimConfig | None = None) -> FitLimits:
    """The size limits of an object in the scene of ``sim`` (default: the built-in config)."""
    from stages.perception.cloud import Workspace
    from stages.perception.segmentation import SegmentationConfig
    from stages.sim.config import SimConfig

    sim = SimConfig() if sim is None else sim
    x, y = (float(v) for v in sim.object_xy)
    top = float(sim.table.top_z)
    box = Workspace.around((x, y, top))  # the box is centred on the camera target's x-y
    lo, hi = np.asarray(box.min_xyz), np.asarray(box.max_xyz)
    half = float(min(hi[0] - x, x - lo[0], hi[1] - y, y - lo[1]))
    below, above = top - float(lo[2]), float(hi[2]) - top
    cx, cy = (float(v) for v in sim.table.center_xy)
    sx, sy = float(sim.table.size[0]), float(sim.table.size[1])
    edge = min(cx + sx / 2 - x, x - (cx - sx / 2), cy + sy / 2 - y, y - (cy - sy / 2))
    seg = SegmentationConfig()  # PerceptionConfig's default segmentation
    return FitLimits(
        min_height=float(seg.min_height),
        max_height=2.0 * min(below, above),  # the target sits at half the height
        max_reach=min(half, edge),
        min_pixels=int(seg.min_object_points),
        table_edge=edge,
    )


def check_fits(
    points: np.ndarray,
    source: str,
    sim: SimConfig | None = None,
    unit_fix: str = "convert the file to metres",
) -> None:
    """InputError naming ``source`` when the object whose surface has the (N, 3) ``points``
    (object frame, m, +z up; e.g. its hull vertices) is too large or too small for the table
    and camera of ``sim`` (see the module docstring), or ``sim`` places it off the table.
    ``unit_fix`` is the advice given with the millimetres hint (``{scale}``: the scale)."""
    limits = fit_limits(sim)
    if limits.table_edge <= 0.0:
        raise InputError(_off_table(sim))
    points = np.asarray(points, float).reshape(-1, 3)
    reason = _misfit(points, limits, sim)
    if reason is None:
        return
    hint = ""
    if reason.startswith("too large"):
        for scale, unit in UNIT_HINTS:
            if _misfit(points * scale, limits, sim) is None:
                fix = unit_fix.format(scale=f"{scale:g}")
                hint = (
                    f"; it looks like {unit}: scaled by {scale:g} it is "
                    f"{_size_text(points * scale)}, which fits ({fix})"
                )
                break
    raise InputError(f"{source}: object {reason}{hint}; {limits.text()}")


def check_placement(model: ObjectModel, sim: SimConfig, source: str | None = None) -> None:
    """:func:`check_fits` of a loaded object in the scene of a stage's own physics config (an
    ``object_xy`` off the table, a smaller table); ``source`` names it (default: its set/name)."""
    from scipy.spatial import ConvexHull, QhullError

    points = np.asarray(model.surface_mesh().vertices, float)
    try:
        points = points[ConvexHull(points).vertices]
    except (QhullError, ValueError):
        pass
    check_fits(points, source or f"{model.set_name}/{model.name}", sim)


def _misfit(points: np.ndarray, limits: FitLimits, sim: SimConfig | None) -> str | None:
    """Why the object of ``points`` does not fit, or None."""
    height = float(np.ptp(points[:, 2]))
    reach = float(np.hypot(points[:, 0], points[:, 1]).max())
    measured = f"{_size_text(points)} (height {height:.3g} m, {reach:.3g} m from its origin in x-y)"
    if height > limits.max_height or reach > limits.max_reach:
        centre = 0.5 * (points[:, :2].min(axis=0) + points[:, :2].max(axis=0))
        own = float(np.hypot(*(points[:, :2] - centre).T).max())  # reach about its own centre
        if height <= limits.max_height and own <= limits.max_reach:
            return (
                f"lies too far from its mesh origin (which is placed at object_xy): {measured}; "
                f"its x-y centre is {float(np.hypot(*centre)):.3g} m from the origin"
            )
        return f"too large: {measured}"
    outside = _outside_camera(height, reach, sim)
    if outside:
        return f"too large: {measured}; {outside}"
    if height <= limits.min_height:
        return f"too small: {measured}"
    pixels = _most_pixels(points, sim, enough=limits.min_pixels)
    if pixels < limits.min_pixels:
        return f"too small: {measured}; the camera sees at most {pixels} pixels of it"
    return None


def _camera(height: float, sim: SimConfig | None) -> tuple[CameraConfig, np.ndarray, np.ndarray]:
    """The scene's camera for an object of ``height`` (stages/scene.py): (config, world from
    camera (4, 4), where the object's bottom is (3,))."""
    from stages.sim.camera import CameraConfig
    from stages.sim.config import SimConfig

    sim = SimConfig() if sim is None else sim
    x, y = (float(v) for v in sim.object_xy)
    top = float(sim.table.top_z)
    camera = CameraConfig.looking_at(np.array([x, y, top + 0.5 * height]))
    return camera, camera.pose(), np.array([x, y, top])


def _project(camera: CameraConfig, T_world_camera: np.ndarray, world: np.ndarray) -> np.ndarray:
    """(N, 3) pixel u, v and depth z of world points (N, 3)."""
    intr = camera.intrinsics
    R, t = T_world_camera[:3, :3], T_world_camera[:3, 3]
    cam = (world - t) @ R
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intr.fx * cam[:, 0] / z + intr.cx
        v = intr.fy * cam[:, 1] / z + intr.cy
    return np.stack([u, v, z], axis=1)


def _outside_camera(height: float, reach: float, sim: SimConfig | None) -> str | None:
    """Why a cylinder of ``reach`` and ``height`` on the table leaves the camera's image or
    range, or None."""
    camera, T, base = _camera(height, sim)
    angles = np.linspace(0.0, 2.0 * math.pi, 64, endpoint=False)
    ring = np.stack([reach * np.cos(angles), reach * np.sin(angles)], axis=1)
    world = np.concatenate(
        [np.column_stack([ring, np.full(len(ring), z)]) + base for z in (0.0, height)]
    )
    uvz = _project(camera, T, world)
    if (uvz[:, 2] < camera.min_range).any() or (uvz[:, 2] > camera.max_range).any():
        return (
            f"parts of it lie outside the camera's range {camera.min_range:g}-"
            f"{camera.max_range:g} m"
        )
    width, height_px = camera.width, camera.height
    inside = (uvz[:, 0] >= 0) & (uvz[:, 0] <= width - 1) & (uvz[:, 1] >= 0)
    if not (inside & (uvz[:, 1] <= height_px - 1)).all():
        return f"parts of it lie outside the camera's {width} x {height_px} image"
    return None


def _most_pixels(points: np.ndarray, sim: SimConfig | None, enough: float = math.inf) -> int:
    """The most depth pixels the scene's camera can see of the object of ``points`` (object
    frame) over :data:`YAW_SAMPLES` yaws: lattice points in the projected silhouette, bounded
    by area + perimeter / 2 + 1 (convex region, unit lattice in pixel coordinates). Stops at
    the first yaw that shows ``enough``."""
    from scipy.spatial import ConvexHull, QhullError

    height = float(np.ptp(points[:, 2]))
    camera, T, base = _camera(height, sim)
    lifted = points - np.array([0.0, 0.0, points[:, 2].min()])
    best = 0.0
    for yaw in np.linspace(0.0, 2.0 * math.pi, YAW_SAMPLES, endpoint=False):
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        uv = _project(camera, T, lifted @ R.T + base)[:, :2]
        try:
            hull = ConvexHull(uv)
        except (QhullError, ValueError):
            continue  # a silhouette of no area holds no pixel centre in general
        # in 2-D, scipy's hull "volume" is the area and its "area" the perimeter
        best = max(best, hull.volume + hull.area / 2.0 + 1.0)
        if best >= enough:
            break
    return int(math.floor(best))


def _off_table(sim: SimConfig | None) -> str:
    from stages.sim.config import SimConfig

    sim = SimConfig() if sim is None else sim
    cx, cy = sim.table.center_xy
    sx, sy = sim.table.size[0], sim.table.size[1]
    return (
        f"object placed off the table: object_xy {_numbers(sim.object_xy)} m lies outside the "
        f"table top x {cx - sx / 2:g} to {cx + sx / 2:g}, y {cy - sy / 2:g} to {cy + sy / 2:g} m "
        "(the physics config's object_xy, table.center_xy and table.size)"
    )


# ------------------------------------------------------------------------------ a stage's physics


def check_physics(
    sim: SimConfig,
    object_set: str | Path,
    source: str | Path | None = None,
    model: ObjectModel | None = None,
) -> None:
    """A stage's own physics config ``sim`` (read from ``source``; None: the built-in one)
    against the objects it runs: every ``object_contact.overrides`` entry names a known object
    (:func:`check_contact_overrides`), ``object_xy`` lies on the table, and ``model``, when
    given, fits that table and the camera (:func:`check_placement`). InputError, one line."""
    where = "built-in physics config" if source is None else str(source)
    check_contact_overrides(sim.object_contact.overrides, object_set, where)
    if fit_limits(sim).table_edge <= 0.0:
        raise InputError(f"{where}: {_off_table(sim)}")
    if model is not None:
        check_placement(model, sim)


def check_contact_overrides(
    names: Iterable[str], object_set: str | Path, source: str = "physics config"
) -> None:
    """InputError naming ``source`` when an ``object_contact.overrides`` entry (``names``)
    names no object of ``object_set`` nor of the built-in sets (a physics file may serve
    several sets, so an object of another set is not an error)."""
    from stages.objects.spec import load_spec  # the names alone (no meshes, no trimesh)

    ycb_like = [spec.name for spec in load_spec("ycb_like.yaml")[1]]
    names = [name for name in names if name not in set(ycb_like)]
    if not names:
        return  # (the built-in override, the foam brick's, is a ycb-like object)
    from stages.objects.registry import load_object_set  # (the mesh sets: trimesh, scipy)
    from stages.objects.train_set import DEFAULT_TRAIN, train_names

    in_use = list(load_object_set(object_set))
    known = set(in_use) | set(train_names(DEFAULT_TRAIN))
    unknown = [name for name in names if name not in known]
    if unknown:
        listed = _listing(in_use)
        if str(object_set) != "ycb-like":
            listed += f"; in ycb-like: {_listing(ycb_like)}"
        raise InputError(
            f"{source}: object_contact.overrides names unknown object {unknown[0]!r} "
            f"(names are exact); known in {object_set}: {listed}"
        )


def _listing(names: Sequence[str], limit: int = 24) -> str:
    names = list(names)
    if len(names) <= limit:
        return ", ".join(names)
    return ", ".join(names[:limit]) + f", ... ({len(names)} in all)"


# ------------------------------------------------------------------------------ text


def _numbers(values: Iterable[float]) -> str:
    return "(" + ", ".join(f"{float(v):g}" for v in values) + ")"


def _size_text(points: np.ndarray) -> str:
    points = np.asarray(points, float).reshape(-1, 3)
    if len(points) == 0:
        return "empty"
    return " x ".join(f"{v:.3g}" for v in np.ptp(points, axis=0)) + " m"
