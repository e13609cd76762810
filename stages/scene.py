"""``vtgrasp scene``: put one object on the table, let it settle, look at it once, perceive.

Writes into the run folder ``DIR``:

- ``scene.json``   what was set up and what perception found (schema ``vtgrasp.scene/1``):
  the object (set, name, yaw), camera intrinsics and pose, the perceived object frame
  ``T_world_object``, its ``size`` and voxel size, the table plane, ``warnings`` (a perceived
  object implausible for the view, also logged: :func:`stages.perception.perceive.
  view_warnings`), and under ``truth`` the
  settled object pose (for the oracle and for evaluation only: planning never reads it);
- ``rgb.png``      the colour image; ``depth.png`` 16-bit depth in millimetres (0 = missing);
- ``cloud.ply``    the segmented object cloud, world frame, metres;
- ``voxels.npy``   (32, 32, 32) uint8 occupancy of the object cloud in the object frame;
- ``voxels_full.npy`` the same grid filled from the true mesh (the autoencoder's target; truth).

A scene written into a folder that holds plans or results of a different scene
(:data:`DOWNSTREAM_FILES`, ``regrasp*``) removes them first, with a warning: they describe the
old scene. An identical ``scene.json`` (byte for byte) keeps them.
"""

from __future__ import annotations

import io
import json
import logging
import math
import shutil
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from PIL import Image

from stages.errors import InputError
from stages.io.atomic import atomic_path, write_bytes, write_text
from stages.io.manifest import MANIFEST_SUFFIX, write_manifest

log = logging.getLogger(__name__)

SCENE_SCHEMA = "vtgrasp.scene/1"
SCENE_FILE = "scene.json"


@dataclass(frozen=True)
class SceneConfig:
    """One scene."""

    object: str
    """Object name within the set (e.g. ``mustard``)."""
    run: Path
    """Run folder to write into (created)."""
    objects: str = "ycb-like"
    """Object set: ``ycb-like``, ``train`` or a folder of meshes."""
    yaw_deg: float = 0.0
    """Object yaw about world z, degrees."""
    seed: int = 0
    """Seeds the depth noise and everything random here."""
    noise: bool = True
    """Depth noise on (Azure Kinect model) or off."""
    settle_time: float = 3.0
    """Most simulated seconds to wait for the object to come to rest."""
    extra: dict = field(default_factory=dict)
    """Free-form notes copied into scene.json (e.g. by ``evaluate``)."""
    physics: Path | None = None
    """Physics config file (TOML / YAML); None: the defaults. Recorded in scene.json."""


@dataclass(frozen=True)
class SceneResult:
    run: Path
    scene: dict
    provenance: str | None = None
    """Where a mesh-folder object's mass and category came from
    (:func:`stages.objects.mesh_folder.provenance`; None for a built-in set's object)."""


def _png_bytes(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(array).save(buffer, format="PNG")
    return buffer.getvalue()


def _write_ply(path: Path, points: np.ndarray) -> None:
    import trimesh

    with atomic_path(path) as tmp:
        trimesh.PointCloud(points).export(tmp, file_type="ply")


def _write_npy(path: Path, array: np.ndarray) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        np.save(handle, array)


DOWNSTREAM_FILES = (
    "preshape.json",
    "contact.json",
    "outcome.json",
    "episode.h5",
    "grasp.png",
    "tactile.png",
    "episode.png",
)
"""What the later stages add to a run folder (each with its manifest), made from its scene;
``regrasp*`` (``regrasp.json``, ``regrasp-k/``) too."""


def _remove_downstream(run_dir: Path, scene_bytes: bytes) -> list[str]:
    """Remove the plans and results of an older scene before a different one is written.

    A scene identical to the folder's ``scene.json`` (byte for byte) keeps them; otherwise
    (another scene, or none recorded) they describe another scene and are removed, with their
    manifests, and a warning names them. Returns the names removed.
    """
    old = run_dir / SCENE_FILE
    if old.is_file() and old.read_bytes() == scene_bytes:
        return []
    names = [*DOWNSTREAM_FILES, *sorted(p.name for p in run_dir.glob("regrasp*"))]
    removed = []
    for name in names:
        path = run_dir / name
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif path.exists() or path.is_symlink():
            path.unlink()
        else:
            continue
        removed.append(name)
        (run_dir / (name + MANIFEST_SUFFIX)).unlink(missing_ok=True)
    if removed:
        log.warning(
            "%s: the new scene differs from the folder's old one; removed what was made from "
            "it: %s",
            run_dir,
            ", ".join(removed),
        )
    return removed


def run(config: SceneConfig) -> SceneResult:
    """Build the world, settle the object, render and perceive; write the run folder (locked
    while this runs: a second ``scene`` on the same folder is refused with the pid)."""
    from stages.io.lock import ArtifactLock
    from stages.objects.checks import check_physics
    from stages.objects.registry import get_object
    from stages.sim.config import load_sim_config

    if not math.isfinite(config.yaw_deg):
        raise InputError(f"--yaw must be a finite number of degrees, got {config.yaw_deg}")
    if config.seed < 0:
        raise InputError(f"--seed must be 0 or more, got {config.seed}")
    if Path(config.run).exists() and not Path(config.run).is_dir():
        raise InputError(f"--run {config.run} is a file, not a folder")
    model = get_object(config.objects, config.object)  # unknown: one line, nothing written
    check_physics(load_sim_config(config.physics), config.objects, config.physics, model)
    from stages.objects.mesh_folder import provenance

    with ArtifactLock(Path(config.run) / SCENE_FILE, what=f"run folder {config.run}"):
        return replace(_run(config), provenance=provenance(model))


def _render(config: SceneConfig, model, sim_config):
    """Settle the object on the table and render it once: ``(frame, camera target (3,) m,
    true object pose (4, 4) world, settle time s)``."""
    from stages.episode.scene import place_object
    from stages.sim.camera import CameraConfig, render
    from stages.sim.world import World

    with World(sim_config, robot="full", seed=config.seed) as world:
        sim = world.config
        xy = sim.object_xy
        spawned, settle_time = place_object(
            world, model, math.radians(config.yaw_deg), config.settle_time
        )
        T_world_obj_true = spawned.pose_world_obj()
        target = np.array([xy[0], xy[1], sim.table.top_z + 0.5 * model.height])
        camera = CameraConfig.looking_at(target, noise=config.noise, seed=config.seed)
        frame = render(world.client, camera)
    return frame, target, T_world_obj_true, settle_time


def _scene_record(config: SceneConfig, model, frame, perception, warnings, truth, sim_config):
    """``scene.json``: the object, the camera, what was perceived and the truth."""
    intr = frame.intrinsics
    return {
        "schema": SCENE_SCHEMA,
        "object": {
            "set": config.objects,
            "name": model.name,
            "yaw_deg": config.yaw_deg,
            "category": model.category,
            "display_name": model.display_name,
        },
        "seed": config.seed,
        "camera": {
            "width": intr.width,
            "height": intr.height,
            "fx": intr.fx,
            "fy": intr.fy,
            "cx": intr.cx,
            "cy": intr.cy,
            "T_world_camera": frame.T_world_camera.tolist(),
            "noise": config.noise,
        },
        "perception": {
            "T_world_object": perception.T_world_object.tolist(),
            "size": perception.size.tolist(),
            "voxel_size": perception.voxel_size,
            "table_plane": perception.table_plane.tolist(),
            "n_object_points": int(len(perception.object_indices)),
            "n_scene_points": int(len(perception.cloud_world)),
            "warnings": warnings,
        },
        "truth": truth,
        "extra": config.extra,
        "physics": replace(sim_config, engine="pybullet").record(),  # (only PyBullet renders)
    }


def _run(config: SceneConfig) -> SceneResult:
    from stages.objects.registry import get_object
    from stages.perception.perceive import perceive, view_warnings
    from stages.sim.config import load_sim_config

    if not math.isfinite(config.yaw_deg):
        raise InputError(f"--yaw must be a finite number of degrees, got {config.yaw_deg}")
    model = get_object(config.objects, config.object)
    sim_config = load_sim_config(config.physics)
    run_dir = Path(config.run)
    run_dir.mkdir(parents=True, exist_ok=True)
    frame, target, T_world_obj_true, settle_time = _render(config, model, sim_config)
    perception = perceive(
        frame.depth, frame.intrinsics, frame.T_world_camera, expected_object_xyz=target
    )
    warnings = view_warnings(perception.object_cloud_world, perception.table_plane)
    for line in warnings:
        log.warning("%s/%s: %s", config.objects, model.name, line)
    mesh_world = model.surface_mesh().apply_transform(T_world_obj_true)
    full = perception.full_voxels(mesh_world, mesh_frame="world")
    truth = {
        "T_world_object": T_world_obj_true.tolist(),
        "extents": model.extents.tolist(),
        "mass": model.mass,
        "settle_time": settle_time,
    }
    from stages.objects.mesh_folder import provenance

    if (origin := provenance(model)) is not None:  # an object of your own: where mass came from
        truth["provenance"] = origin
    scene = _scene_record(config, model, frame, perception, warnings, truth, sim_config)
    scene_text = json.dumps(scene, indent=2) + "\n"
    _remove_downstream(run_dir, scene_text.encode("utf-8"))
    write_bytes(run_dir / "rgb.png", _png_bytes(frame.rgb))
    depth_mm = np.clip(np.round(frame.depth * 1000.0), 0, 65535).astype(np.uint16)
    write_bytes(run_dir / "depth.png", _png_bytes(depth_mm))
    _write_ply(run_dir / "cloud.ply", perception.object_cloud_world)
    _write_npy(run_dir / "voxels.npy", perception.voxels.astype(np.uint8))
    _write_npy(run_dir / "voxels_full.npy", full.astype(np.uint8))
    scene_path = write_text(run_dir / SCENE_FILE, scene_text)
    write_manifest(scene_path, "scene", config, seed=config.seed, physics=scene["physics"])
    log.info("scene %s/%s written to %s", config.objects, model.name, run_dir)
    return SceneResult(run_dir, scene)
