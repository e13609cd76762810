"""The grasp success classifiers h_p (preshape) and h_c (in contact), after Lu et al. (RAM 2020).

Both take the frozen voxel encoder's latent (not the voxels), the object size and a hand
configuration in the object frame, and return the logit of grasp success (ARCHITECTURE §4):

- object branch: [latent (100) + object size (3)] -> 128 -> 64;
- configuration branch: [palm pose (6: x, y, z in m; roll, pitch, yaw in rad) + joints] -> 14 -> 8,
  with 8 joints for h_p (joints 0 and 1 of each finger) and all 16 for h_c;
- head: concatenation (72) -> 64 -> 32 -> 1 logit; sigmoid gives the success probability.

Pose encoding. Lu's network reads the palm pose as 6 numbers (xyz + roll, pitch, yaw). Top
grasps sit at pitch -pi/2, where roll and yaw trade off (gimbal lock) and one orientation has many
encodings, and roll wraps at +-pi: nearby grasps can be far apart in that input. With
``pose_encoding="rotation"`` the branch instead reads xyz and the 9 entries of the rotation matrix
(continuous and unique; 12 numbers), computed inside the network so that callers still pass the
6-number pose and gradients still flow to it. ``"rpy"`` is Lu's input.

Beyond Lu (``object_dropout`` > 0; ``train-classifiers`` trains with 0.3 by default, this
module's default 0 is Lu's network): dropout on the object branch's input (latent and size)
and on its output while training, against the 100-number latent's overfitting (measured on a
selection split: docs/experiments/2026-12-25-recollection-half.md).

Every hidden layer is Linear -> LayerNorm -> ReLU. The inputs are standardised by
:class:`AffineNormaliser` buffers (fitted once from the training set, saved in the state dict),
so the preshape planner can pass raw metres and radians and differentiate through them.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from stages.models.voxel_autoencoder import LATENT_DIM

SIZE_DIM = 3
"""Object size: box dimensions (m) along the object-frame axes."""

PALM_POSE_DIM = 6
"""Palm pose in the object frame: x, y, z (m) then roll, pitch, yaw (rad)."""

PRESHAPE_JOINTS = 8
"""Joints h_p sees: joints 0 and 1 of index, middle, ring and thumb (rad)."""

ALL_JOINTS = 16
"""Joints h_c sees: all 16 Allegro joints in Allegro order (rad)."""

_STD_FLOOR = 1e-6
POSE_ENCODINGS = ("rpy", "rotation")


def rpy_matrix(rpy: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) rotation of URDF roll-pitch-yaw (B, 3) rad: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy.unbind(-1)
    cr, sr, cp, sp, cy, sy = r.cos(), r.sin(), p.cos(), p.sin(), y.cos(), y.sin()
    return torch.stack(
        [
            torch.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1),
            torch.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1),
            torch.stack([-sp, cp * sr, cp * cr], -1),
        ],
        dim=-2,
    )


class AffineNormaliser(nn.Module):
    """Per-feature standardisation ``(x - mean) / std`` with buffers fitted from data.

    Before :meth:`fit` it is the identity (mean 0, std 1). The buffers live in the state dict,
    so a checkpoint restores the normalisation with the weights.

    Args:
        dim: number of features.
    """

    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    @torch.no_grad()
    def fit(self, batch: torch.Tensor, min_std: float = _STD_FLOOR) -> None:
        """Set mean and std from a data set.

        Args:
            batch: (N, dim) samples, N >= 2.
            min_std: floor on the std (a constant feature is centred, not blown up).
        """
        if batch.ndim != 2 or batch.shape[1] != self.dim or batch.shape[0] < 2:
            raise ValueError(f"expected (N >= 2, {self.dim}) samples, got {tuple(batch.shape)}")
        batch = batch.to(self.mean.dtype)
        self.mean.copy_(batch.mean(dim=0))
        self.std.copy_(batch.std(dim=0).clamp(min=min_std))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Standardise (..., dim) features."""
        return (x - self.mean) / self.std

    def inverse(self, z: torch.Tensor) -> torch.Tensor:
        """Undo :meth:`forward` on (..., dim) standardised features."""
        return z * self.std + self.mean

    def log_scale(self) -> torch.Tensor:
        """() sum of log std: the log-Jacobian of :meth:`inverse` (for densities)."""
        return self.std.log().sum()


def mlp_layer(n_in: int, n_out: int) -> nn.Sequential:
    """One hidden layer: Linear -> LayerNorm -> ReLU."""
    return nn.Sequential(nn.Linear(n_in, n_out), nn.LayerNorm(n_out), nn.ReLU())


class GraspClassifier(nn.Module):
    """Grasp success classifier over (shape latent, object size, palm pose, joints).

    Args:
        n_joints: 8 for the preshape classifier h_p, 16 for the in-contact classifier h_c.
        latent_dim: size of the voxel-encoder latent (100).
    """

    def __init__(
        self,
        n_joints: int,
        latent_dim: int = LATENT_DIM,
        pose_encoding: str = "rpy",
        object_dropout: float = 0.0,
    ):
        super().__init__()
        if n_joints not in (PRESHAPE_JOINTS, ALL_JOINTS):
            raise ValueError(f"n_joints must be {PRESHAPE_JOINTS} (h_p) or {ALL_JOINTS} (h_c)")
        if pose_encoding not in POSE_ENCODINGS:
            raise ValueError(f"pose_encoding must be one of {POSE_ENCODINGS}")
        if not 0.0 <= object_dropout < 1.0:
            raise ValueError(f"object_dropout must be in [0, 1), got {object_dropout}")
        self.n_joints = n_joints
        self.latent_dim = latent_dim
        self.pose_encoding = pose_encoding
        pose_dim = PALM_POSE_DIM if pose_encoding == "rpy" else 12
        self.config_dim = pose_dim + n_joints
        self.size_normaliser = AffineNormaliser(SIZE_DIM)
        self.config_normaliser = AffineNormaliser(self.config_dim)
        self.object_branch = nn.Sequential(
            mlp_layer(latent_dim + SIZE_DIM, 128), mlp_layer(128, 64)
        )
        # beyond Lu (opt-in): dropout on the object branch's input and output while training;
        # no parameters, so the state dict is Lu's either way, and 0 draws no random numbers
        self.object_dropout = object_dropout
        self.object_in = nn.Dropout(object_dropout) if object_dropout > 0 else nn.Identity()
        self.object_out = nn.Dropout(object_dropout) if object_dropout > 0 else nn.Identity()
        self.config_branch = nn.Sequential(mlp_layer(self.config_dim, 14), mlp_layer(14, 8))
        self.head = nn.Sequential(mlp_layer(64 + 8, 64), mlp_layer(64, 32), nn.Linear(32, 1))

    def fit_normaliser(
        self, config_batch: torch.Tensor, size_batch: torch.Tensor | None = None
    ) -> None:
        """Fit the input standardisation from a training set.

        Args:
            config_batch: (N, 6 + n_joints) palm poses (m, rad) and joints (rad).
            size_batch: optional (N, 3) object sizes (m); left as the identity when omitted.
        """
        n = config_batch.shape[1] - self.n_joints
        features = self._config_features(config_batch[:, :n], config_batch[:, n:])
        # a floor of 0.01 (m, rad, or unit rotation entries): an input that barely varies in
        # the training set (a rotation entry of nearly fixed grasps) must not be blown up
        self.config_normaliser.fit(features, min_std=1e-2)
        if size_batch is not None:
            self.size_normaliser.fit(size_batch)

    def _config_features(self, palm_pose: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
        """(B, config_dim) branch input from (B, 6) palm poses and (B, n_joints) joints."""
        if self.pose_encoding == "rpy":
            return torch.cat([palm_pose, joints], dim=1)
        rotation = rpy_matrix(palm_pose[:, 3:]).flatten(1)
        return torch.cat([palm_pose[:, :3], rotation, joints], dim=1)

    def _check(
        self,
        latent: torch.Tensor,
        size: torch.Tensor,
        palm_pose: torch.Tensor,
        joints: torch.Tensor,
    ) -> None:
        b = latent.shape[0]
        expected = {
            "latent": (latent, self.latent_dim),
            "size": (size, SIZE_DIM),
            "palm_pose": (palm_pose, PALM_POSE_DIM),
            "joints": (joints, self.n_joints),
        }
        for name, (t, d) in expected.items():
            if t.ndim != 2 or t.shape != (b, d):
                raise ValueError(f"{name} must have shape ({b}, {d}), got {tuple(t.shape)}")

    def forward(
        self,
        latent: torch.Tensor,
        size: torch.Tensor,
        palm_pose: torch.Tensor,
        joints: torch.Tensor,
    ) -> torch.Tensor:
        """Logit of grasp success.

        Args:
            latent: (B, 100) voxel-encoder latent.
            size: (B, 3) object size (m).
            palm_pose: (B, 6) palm pose in the object frame: xyz (m), rpy (rad).
            joints: (B, n_joints) joint angles (rad).

        Returns:
            (B,) logits; sigmoid is the success probability.
        """
        self._check(latent, size, palm_pose, joints)
        obj = torch.cat([latent, self.size_normaliser(size)], dim=1)
        obj = self.object_out(self.object_branch(self.object_in(obj)))
        cfg = self.config_branch(self.config_normaliser(self._config_features(palm_pose, joints)))
        return self.head(torch.cat([obj, cfg], dim=1)).squeeze(1)

    def log_probability(
        self,
        latent: torch.Tensor,
        size: torch.Tensor,
        palm_pose: torch.Tensor,
        joints: torch.Tensor,
    ) -> torch.Tensor:
        """log h(.) = log sigmoid(logit), differentiable w.r.t. every input.

        Args: as :meth:`forward`.

        Returns:
            (B,) log success probability (<= 0).
        """
        return F.logsigmoid(self.forward(latent, size, palm_pose, joints))

    def probability(
        self,
        latent: torch.Tensor,
        size: torch.Tensor,
        palm_pose: torch.Tensor,
        joints: torch.Tensor,
    ) -> torch.Tensor:
        """(B,) success probability in [0, 1]; arguments as :meth:`forward`."""
        return torch.sigmoid(self.forward(latent, size, palm_pose, joints))

    def loss(
        self,
        latent: torch.Tensor,
        size: torch.Tensor,
        palm_pose: torch.Tensor,
        joints: torch.Tensor,
        label: torch.Tensor,
    ) -> torch.Tensor:
        """() mean binary cross-entropy against (B,) labels in {0, 1} (1 = success)."""
        logits = self.forward(latent, size, palm_pose, joints)
        return F.binary_cross_entropy_with_logits(logits, label.to(logits.dtype))
