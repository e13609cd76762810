"""Where SDF^ comes from: PointSDF, the visible-surface mesh (B4) or the true mesh (oracle).

``plan-contact`` plans on one of them and ``execute`` follows the same one's gradient in the
controller's step (paper Eq. 6), so both build it here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stages.errors import InputError
from stages.io.run_files import read_cloud

SDF_SOURCES = ("pointsdf", "visible-mesh", "true-mesh")


def build_sdf(source: str, scene: dict, run_dir: Path, models: Path | None = None, seed: int = 0):
    """The SignedDistance (world frame, m) of ``source`` for a run folder, and its input files.

    Args:
        source: one of :data:`SDF_SOURCES`.
        scene: the run's ``scene.json`` record; run_dir: the run folder (``cloud.ply``).
        models: folder with ``pointsdf.pt`` (None: the shipped checkpoints).
        seed: seeds PointSDF's resampling of the cloud.
    """
    if source == "pointsdf":
        from stages.models.bundle import POINTSDF_FILE, default_models_dir
        from stages.models.pointsdf import PointSDFField, load_pointsdf

        folder = Path(models) if models is not None else default_models_dir()
        model = load_pointsdf(folder / POINTSDF_FILE)
        cloud = read_cloud(run_dir)
        return PointSDFField(model, cloud, seed=seed), {
            "pointsdf": folder / POINTSDF_FILE,
            "cloud": run_dir / "cloud.ply",
        }
    if source == "visible-mesh":
        from stages.planning.visible_mesh import VisibleMeshSDF

        voxel = scene.get("perception", {}).get("voxel_size")
        return VisibleMeshSDF.from_cloud(read_cloud(run_dir), voxel_size=voxel), {
            "cloud": run_dir / "cloud.ply"}  # fmt: skip
    if source == "true-mesh":
        from stages.objects.registry import get_object
        from stages.planning.sdf import MeshSDF

        obj = scene["object"]
        T_true = np.asarray(scene["truth"]["T_world_object"], dtype=float)
        mesh = get_object(obj["set"], obj["name"]).surface_mesh().apply_transform(T_true)
        return MeshSDF(mesh), {}
    raise InputError(f"--sdf must be one of {', '.join(SDF_SOURCES)}, got {source!r}")
