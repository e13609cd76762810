"""Where SDF^ comes from: PointSDF, the visible-surface mesh (B4) or the true mesh (oracle).

``plan-contact`` plans on one of them and ``execute`` follows the same one's gradient in the
controller's step (paper Eq. 6), so both build it here. Beyond the paper, each is cut at
:data:`TABLE_CLEARANCE` above the table (:class:`stages.geometry.sdf.AboveTableSDF`) unless
``table_clearance`` is None (``--paper-faithful``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stages.errors import InputError
from stages.io.run_files import read_cloud

SDF_SOURCES = ("pointsdf", "visible-mesh", "true-mesh")
TABLE_CLEARANCE = 0.015
"""m above the table top below which SDF^ is cut away: the BioTac skin is a 9 mm-radius capsule
around the fingertip point, so a fingertip planned lower presses the skin on the table."""


def build_sdf(
    source: str,
    scene: dict,
    run_dir: Path,
    models: Path | None = None,
    seed: int = 0,
    table_clearance: float | None = TABLE_CLEARANCE,
):
    """The SignedDistance (world frame, m) of ``source`` for a run folder, and its input files.

    Args:
        source: one of :data:`SDF_SOURCES`.
        scene: the run's ``scene.json`` record; run_dir: the run folder (``cloud.ply``).
        models: folder with ``pointsdf.pt`` (None: the shipped checkpoints).
        seed: seeds PointSDF's resampling of the cloud.
        table_clearance: m; SDF^ is cut this far above the table top; None: not cut (paper).
    """
    sdf, inputs = _source_sdf(source, scene, run_dir, models, seed)
    if table_clearance is None:
        return sdf, inputs
    from stages.geometry.sdf import AboveTableSDF
    from stages.sim.world import World

    return AboveTableSDF(sdf, World.default_table_top(), table_clearance), inputs


def controller_sdf(
    source: str,
    contact: dict,
    scene: dict,
    run_dir: Path,
    models: Path | None = None,
    seed: int = 0,
):
    """:func:`build_sdf` cut as the contact plan ``contact`` (``contact.json``'s record) was,
    for the controller's gradient step; a plan written before the table cut (no
    ``table_clearance`` recorded) gets the uncut SDF^ it was planned on."""
    return build_sdf(source, scene, run_dir, models, seed, contact.get("table_clearance"))


def _source_sdf(source: str, scene: dict, run_dir: Path, models: Path | None, seed: int):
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
            "cloud": run_dir / "cloud.ply"
        }
    if source == "true-mesh":
        from stages.geometry.sdf import MeshSDF
        from stages.objects.registry import get_object

        try:
            obj_set, obj_name = scene["object"]["set"], scene["object"]["name"]
            T_true = np.asarray(scene["truth"]["T_world_object"], dtype=float)
        except (KeyError, TypeError, ValueError):
            raise InputError(
                f"{run_dir}/scene.json: no object set, name and true pose (run vtgrasp scene)"
            ) from None
        if T_true.shape != (4, 4) or not np.isfinite(T_true).all():
            raise InputError(f"{run_dir}/scene.json: the true object pose is malformed")
        mesh = get_object(obj_set, obj_name).surface_mesh().apply_transform(T_true)
        return MeshSDF(mesh), {}
    raise InputError(f"--sdf must be one of {', '.join(SDF_SOURCES)}, got {source!r}")
