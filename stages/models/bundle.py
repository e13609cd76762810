"""The trained models a planner or controller needs, loaded from one folder and checked together.

A models folder (``--models DIR``; default: the checkpoints shipped in ``data/checkpoints/``)
holds ``autoencoder.pt``, ``classifiers.pt`` and ``pointsdf.pt`` as the ``train-*`` commands
write them. ``classifiers.pt`` records the sha256 of the autoencoder it was trained on; a folder
whose two files do not belong together is refused with one line, since the classifiers are only
meaningful on the latents of their own encoder. Each file is checked against the sha256 its
manifest records before it is read, so a damaged checkpoint is refused, not silently loaded.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from stages.errors import InputError
from stages.io.checkpoint import load_checkpoint, require_complete, require_input
from stages.io.manifest import sha256_file
from stages.models.grasp_classifier import ALL_JOINTS, PRESHAPE_JOINTS, GraspClassifier
from stages.models.mdn import MixtureDensityNetwork
from stages.models.palm_orientation import ORIENTATIONS
from stages.models.voxel_autoencoder import VoxelAutoencoder

AUTOENCODER_FILE = "autoencoder.pt"
CLASSIFIERS_FILE = "classifiers.pt"
POINTSDF_FILE = "pointsdf.pt"


def default_models_dir() -> Path:
    """The shipped checkpoints (``data/checkpoints``)."""
    from stages.resources import data_path

    return data_path("checkpoints")


def _frozen(model: torch.nn.Module) -> torch.nn.Module:
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model


@dataclass
class PlanningModels:
    """Frozen encoder, classifiers h_p / h_c, MDN priors g / g_pos and (optionally) PointSDF.

    Attributes:
        folder: where they were loaded from.
        encoder: voxel autoencoder (its ``encode`` maps (B, 1, 32, 32, 32) -> (B, 100)).
        h_p, h_c: grasp classifiers over 8 / 16 joints.
        g, g_pos: MDNs over the 14-number preshape (all grasps / successful grasps), with the
            orientation model their checkpoint records (``euler`` when it records none).
        lower, upper: (14,) box of the training preshapes (m, rad): the optimiser's bounds.
        pointsdf: the PointSDF network, or None when not loaded.
        checksums: file name -> sha256 of every loaded checkpoint (for manifests).
    """

    folder: Path
    encoder: VoxelAutoencoder
    h_p: GraspClassifier
    h_c: GraspClassifier
    g: MixtureDensityNetwork
    g_pos: MixtureDensityNetwork
    lower: np.ndarray
    upper: np.ndarray
    pointsdf: torch.nn.Module | None
    checksums: dict[str, str]

    @torch.no_grad()
    def encode(self, voxels: np.ndarray) -> torch.Tensor:
        """(1, 100) latent of one (32, 32, 32) partial-view occupancy grid (object frame)."""
        grid = np.asarray(voxels)
        if grid.shape != (32, 32, 32):
            raise InputError(f"voxel grid must be (32, 32, 32), got {grid.shape}")
        return self.encoder.encode(torch.as_tensor(grid, dtype=torch.float32)[None, None])

    @torch.no_grad()
    def hc_probability(
        self, voxels: np.ndarray, size: np.ndarray, palm_pose: np.ndarray, q_hand: np.ndarray
    ) -> float:
        """h_c's success probability for a closed hand.

        Args:
            voxels: (32, 32, 32) partial-view grid; size: (3,) m, perceived object size.
            palm_pose: (6,) palm pose in the perceived object frame, xyz m + URDF rpy rad.
            q_hand: (16,) measured hand joints after the squeeze, rad.
        """
        t = lambda a: torch.as_tensor(np.asarray(a, dtype=np.float32))[None]  # noqa: E731
        return float(self.h_c.probability(self.encode(voxels), t(size), t(palm_pose), t(q_hand)))

    def pointsdf_field(self, cloud_world: np.ndarray, seed: int = 0):
        """The world-frame SignedDistance (m) of PointSDF for one observed cloud (N, 3) m."""
        from stages.models.pointsdf import PointSDFField

        if self.pointsdf is None:
            raise InputError(f"{self.folder} has no {POINTSDF_FILE} loaded")
        return PointSDFField(self.pointsdf, cloud_world, seed=seed)


def mdn_kwargs(model_config: dict) -> dict:
    """g's and g_pos' keyword arguments from a classifiers checkpoint's ``model_config``: its
    ``mdn`` record (orientation model and angle floor, :mod:`stages.models.palm_orientation`),
    or ``euler`` for a checkpoint written before the record existed."""
    mdn = dict(model_config.get("mdn", {"orientation": "euler"}))
    if mdn.get("orientation") not in ORIENTATIONS:
        raise InputError(
            f"classifiers checkpoint: unknown MDN orientation {mdn.get('orientation')!r}"
        )
    return mdn


def load_planning_models(folder: str | Path, pointsdf: bool = False) -> PlanningModels:
    """Load ``autoencoder.pt`` + ``classifiers.pt`` (+ ``pointsdf.pt``) from ``folder``.

    InputError (one line) when a file is missing, damaged (its sha256 is not the one its
    manifest records: :func:`stages.io.checkpoint.verify_checkpoint`, run by every load),
    unfinished, of another kind, or when the classifiers were trained on another autoencoder
    than the folder's.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"models folder not found: {folder}")
    ae_path, clf_path = folder / AUTOENCODER_FILE, folder / CLASSIFIERS_FILE
    ae = load_checkpoint(ae_path, "autoencoder")
    require_complete(ae, ae_path)
    clf = load_checkpoint(clf_path, "classifiers")
    require_complete(clf, clf_path)
    ae_sha = sha256_file(ae_path)
    require_input(clf, "autoencoder", ae_sha, clf_path, ae_path)
    encoder = VoxelAutoencoder(**ae["model_config"]["autoencoder"])
    encoder.load_state_dict(ae["models"]["autoencoder"])
    latent_dim = int(clf["model_config"]["latent_dim"])
    encoding = clf["model_config"].get("pose_encoding", "rpy")
    dropout = float(clf["model_config"].get("object_dropout", 0.0))  # inert once frozen
    mdn = mdn_kwargs(clf["model_config"])
    nets = {
        "h_p": GraspClassifier(PRESHAPE_JOINTS, latent_dim, encoding, dropout),
        "h_c": GraspClassifier(ALL_JOINTS, latent_dim, encoding, dropout),
        "g": MixtureDensityNetwork(latent_dim, **mdn),
        "g_pos": MixtureDensityNetwork(latent_dim, **mdn),
    }
    for name, net in nets.items():
        net.load_state_dict(clf["models"][name])
        _frozen(net)
    bounds = clf["model_config"]["bounds"]
    checksums = {AUTOENCODER_FILE: ae_sha, CLASSIFIERS_FILE: sha256_file(clf_path)}
    sdf_model = None
    if pointsdf:
        from stages.models.pointsdf import load_pointsdf

        sdf_model = _frozen(load_pointsdf(folder / POINTSDF_FILE))
        checksums[POINTSDF_FILE] = sha256_file(folder / POINTSDF_FILE)
    return PlanningModels(
        folder=folder,
        encoder=_frozen(encoder),
        **nets,
        lower=np.asarray(bounds["lower"]),
        upper=np.asarray(bounds["upper"]),
        pointsdf=sdf_model,
        checksums=checksums,
    )


def hc_gate_for_run(run: str | Path, models: str | Path | None = None):
    """The in-contact gate h_c of one run folder: a callable ``q_hand (16,) rad -> probability``.

    It closes over the run's partial-view ``voxels.npy`` (32, 32, 32), the perceived object size
    (3,) m from ``scene.json`` and the planned palm pose (6,) (xyz m + URDF rpy rad, object
    frame) from ``preshape.json``: the object is assumed not to move while closing (paper
    §IV-C). ``models`` defaults to the shipped checkpoints. InputError when a file is missing or
    the preshape has no palm pose.
    """
    from stages.io.run_files import read_preshape, read_scene, read_voxels

    run = Path(run)
    bundle = load_planning_models(models if models is not None else default_models_dir())
    voxels = read_voxels(run)
    size = np.asarray(read_scene(run)["perception"]["size"], float)
    palm_pose = np.asarray(read_preshape(run).get("palm_pose", []), float)
    if palm_pose.shape != (6,):
        raise InputError(f"{run / 'preshape.json'}: no (6,) palm_pose for the h_c gate")
    return lambda q_hand: bundle.hc_probability(voxels, size, palm_pose, q_hand)
