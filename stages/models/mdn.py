"""The mixture density network g: a prior over grasp preshapes given the object (Lu et al.).

g maps the frozen voxel encoder's latent (100) and the object size (3, m) through two hidden
layers (128 -> 64, Linear -> LayerNorm -> ReLU) to a mixture of K = 2 diagonal Gaussians over
the 14-number preshape: palm pose in the object frame (x, y, z in m; roll, pitch, yaw in rad)
then joints 0 and 1 of index, middle, ring and thumb (rad) (ARCHITECTURE §3, §4). Lu et al.'s
two components stand for overhead and side grasps.

The network works in standardised preshape units (an :class:`AffineNormaliser` fitted from the
training set, saved in the state dict) and reports the mixture in metres and radians: a mean is
``mu_std * std + mean`` and a log-std is ``log_sigma_std + log(std)``, so :meth:`log_prob` is a
density in the preshape's own units. Log-stds are floored smoothly in standardised units
(``log_sigma_std = floor + softplus(raw - floor)``) so the likelihood cannot collapse on a point.

The palm orientation is modelled one of two ways (:mod:`stages.models.palm_orientation`):
``euler`` (Lu's: roll, pitch and yaw Gaussian like the rest, floored at ``min_std`` of the data's
std) or ``von_mises`` (roll and yaw von Mises on the circle, pitch Gaussian, the three floored at
the fixed angle ``angle_floor``). Under ``von_mises`` the normaliser's roll and yaw entries are
the circular mean and 1 (the network's roll and yaw outputs are radians about that direction),
and a circular component's log-std is ``log(kappa ** -0.5)``. Either way a preshape in or out is
the 14 numbers above in metres and radians.

:meth:`MixtureDensityNetwork.sample` honours box bounds by rejection: a draw outside
``[lower, upper]`` is redrawn (component and Gaussian both) for up to ``max_rounds`` rounds, and
whatever is still outside after that is clamped to the box. Draws therefore follow the mixture
truncated to the box wherever the box holds a reasonable share of the mass.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import distributions as D
from torch import nn

from stages.models import palm_orientation as po
from stages.models.grasp_classifier import (
    PALM_POSE_DIM,
    PRESHAPE_JOINTS,
    SIZE_DIM,
    AffineNormaliser,
    mlp_layer,
)
from stages.models.voxel_autoencoder import LATENT_DIM

PRESHAPE_DIM = PALM_POSE_DIM + PRESHAPE_JOINTS
"""Preshape length: palm pose (6) + joints 0 and 1 of each finger (8) = 14."""

N_COMPONENTS = 2
"""Mixture components (Lu et al.: overhead and side grasps)."""


class MixtureDensityNetwork(nn.Module):
    """Diagonal-Gaussian mixture over preshapes conditioned on the object.

    Args:
        latent_dim: size of the voxel-encoder latent (100).
        preshape_dim: length of the modelled vector (14 for the preshape).
        n_components: mixture components K (2).
        hidden: widths of the hidden layers.
        min_std: floor on the component std in standardised units (std of the training data).
        orientation: ``euler`` or ``von_mises`` (module docstring); ``von_mises`` needs the
            14-number preshape.
        angle_floor: rad, floor on the orientation components' std under ``von_mises``.
    """

    def __init__(
        self,
        latent_dim: int = LATENT_DIM,
        preshape_dim: int = PRESHAPE_DIM,
        n_components: int = N_COMPONENTS,
        hidden: tuple[int, ...] = (128, 64),
        min_std: float = 1e-3,
        orientation: str = "euler",
        angle_floor: float = po.ANGLE_FLOOR,
    ):
        super().__init__()
        if min_std <= 0 or angle_floor <= 0:
            raise ValueError("min_std and angle_floor must be positive")
        if orientation not in po.ORIENTATIONS:
            raise ValueError(f"orientation must be one of {po.ORIENTATIONS}, got {orientation!r}")
        if orientation != "euler" and preshape_dim != PRESHAPE_DIM:
            raise ValueError(f"orientation {orientation!r} needs preshape_dim {PRESHAPE_DIM}")
        self.orientation = orientation
        self.angle_floor = angle_floor
        self.latent_dim = latent_dim
        self.preshape_dim = preshape_dim
        self.n_components = n_components
        self.log_std_floor = math.log(min_std)
        self.size_normaliser = AffineNormaliser(SIZE_DIM)
        self.preshape_normaliser = AffineNormaliser(preshape_dim)
        layers, n_in = [], latent_dim + SIZE_DIM
        for width in hidden:
            layers.append(mlp_layer(n_in, width))
            n_in = width
        self.trunk = nn.Sequential(*layers)
        self.logits_head = nn.Linear(n_in, n_components)
        self.mean_head = nn.Linear(n_in, n_components * preshape_dim)
        self.log_std_head = nn.Linear(n_in, n_components * preshape_dim)

    def fit_normaliser(
        self, preshape_batch: torch.Tensor, size_batch: torch.Tensor | None = None
    ) -> None:
        """Fit the standardisation of the preshape (and optionally of the size) from data.

        Args:
            preshape_batch: (N, 14) training preshapes (m, rad).
            size_batch: optional (N, 3) object sizes (m); identity when omitted.
        """
        self.preshape_normaliser.fit(preshape_batch)
        if self.orientation == "von_mises":
            circular = list(po.CIRCULAR)
            with torch.no_grad():
                mean = po.circular_mean(preshape_batch[:, circular].to(torch.float64))
                self.preshape_normaliser.mean[circular] = mean.to(self.preshape_normaliser.mean)
                self.preshape_normaliser.std[circular] = 1.0
        if size_batch is not None:
            self.size_normaliser.fit(size_batch)

    def forward(
        self, latent: torch.Tensor, size: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Mixture parameters in preshape units.

        Args:
            latent: (B, 100) voxel-encoder latent.
            size: (B, 3) object size (m).

        Returns:
            logits: (B, K) unnormalised log mixture weights.
            means: (B, K, 14) component means (m, rad).
            log_stds: (B, K, 14) component log-stds (log m, log rad), floored; for the
                circular angles of ``von_mises``, ``log(kappa ** -0.5)``, and their means in
                ``[-pi, pi)``.
        """
        b = latent.shape[0]
        if latent.shape != (b, self.latent_dim) or size.shape != (b, SIZE_DIM):
            raise ValueError(
                f"latent must be (B, {self.latent_dim}) and size (B, {SIZE_DIM}), got "
                f"{tuple(latent.shape)} and {tuple(size.shape)}"
            )
        h = self.trunk(torch.cat([latent, self.size_normaliser(size)], dim=1))
        k, d = self.n_components, self.preshape_dim
        logits = self.logits_head(h)
        means_std = self.mean_head(h).view(b, k, d)
        raw = self.log_std_head(h).view(b, k, d)
        norm = self.preshape_normaliser
        if self.orientation == "euler":
            log_stds_std = self.log_std_floor + F.softplus(raw - self.log_std_floor)
            return logits, norm.inverse(means_std), log_stds_std + norm.std.log()
        floor = self.log_std_floors()
        log_stds = floor + F.softplus(raw + norm.std.log() - floor)
        means = norm.inverse(means_std)
        return logits, torch.where(self._circular_mask(), po.wrap(means), means), log_stds

    def _circular_mask(self) -> torch.Tensor:
        """(14,) bool: the coordinates on the circle (roll and yaw under ``von_mises``)."""
        mask = torch.zeros(self.preshape_dim, dtype=torch.bool)
        if self.orientation == "von_mises":
            mask[list(po.CIRCULAR)] = True
        return mask

    def log_std_floors(self) -> torch.Tensor:
        """(14,) floor of each coordinate's log-std in preshape units (log m, log rad):
        ``min_std`` times the data's std, or under ``von_mises`` at least ``angle_floor`` on
        roll, pitch and yaw."""
        floor = self.log_std_floor + self.preshape_normaliser.std.log()
        if self.orientation == "euler":
            return floor
        angles = [po.ROLL, po.PITCH, po.YAW]
        floor = floor.clone()
        floor[angles] = floor[angles].clamp(min=math.log(self.angle_floor))
        return floor

    def mixture(self, latent: torch.Tensor, size: torch.Tensor) -> D.MixtureSameFamily:
        """The ``euler`` mixture as a ``torch.distributions`` object, batch (B,), event (14,)."""
        if self.orientation != "euler":
            raise ValueError("only the euler mixture is a torch.distributions Normal mixture")
        logits, means, log_stds = self.forward(latent, size)
        components = D.Independent(D.Normal(means, log_stds.exp()), 1)
        return D.MixtureSameFamily(D.Categorical(logits=logits), components)

    def log_prob(
        self, latent: torch.Tensor, size: torch.Tensor, preshape: torch.Tensor
    ) -> torch.Tensor:
        """Log-density of preshapes, differentiable w.r.t. ``preshape`` (and the inputs).

        Args:
            latent: (B, 100) latent; size: (B, 3) object size (m).
            preshape: (B, 14) preshapes (m, rad).

        Returns:
            (B,) log-density in the preshape's units (per m^3 rad^11), either orientation.
        """
        if preshape.shape != (latent.shape[0], self.preshape_dim):
            raise ValueError(
                f"preshape must be ({latent.shape[0]}, {self.preshape_dim}), "
                f"got {tuple(preshape.shape)}"
            )
        if self.orientation == "euler":
            return self.mixture(latent, size).log_prob(preshape)
        logits, means, log_stds = self.forward(latent, size)
        per_dim = self._log_prob_per_dim(means, log_stds, preshape.unsqueeze(1))
        return torch.logsumexp(torch.log_softmax(logits, dim=1) + per_dim.sum(dim=-1), dim=1)

    def _log_prob_per_dim(
        self, means: torch.Tensor, log_stds: torch.Tensor, x: torch.Tensor
    ) -> torch.Tensor:
        """(B, K, 14) per-coordinate log-densities of ``x`` (B, 1, 14) under ``von_mises``
        components (B, K, 14): Gaussian, von Mises on the circular angles."""
        z = (x - means) * torch.exp(-log_stds)
        gaussian = -0.5 * z**2 - log_stds - 0.5 * po.LOG_2PI
        circular = self._circular_mask()
        safe = torch.where(circular, log_stds, torch.zeros_like(log_stds))  # kappa 1 off-circle
        return torch.where(circular, po.von_mises_log_prob(x, means, safe), gaussian)

    def nll_loss(
        self, latent: torch.Tensor, size: torch.Tensor, preshape: torch.Tensor
    ) -> torch.Tensor:
        """() mean negative log-likelihood of (B, 14) preshapes (the training loss).

        It is reported in standardised units (the preshape units' log-Jacobian added back), so
        its value does not depend on the scale of the data; the gradients are those of the NLL.
        Under ``von_mises`` the roll and yaw entries of that Jacobian are 0 (radians as they
        are).
        """
        nll = -self.log_prob(latent, size, preshape)
        return nll.mean() - self.preshape_normaliser.log_scale()

    @torch.no_grad()
    def sample(
        self,
        latent: torch.Tensor,
        size: torch.Tensor,
        n: int,
        generator: torch.Generator | None = None,
        lower: torch.Tensor | None = None,
        upper: torch.Tensor | None = None,
        max_rounds: int = 64,
    ) -> torch.Tensor:
        """Draw preshapes from the mixture, inside optional box bounds.

        Out-of-bounds draws are redrawn up to ``max_rounds`` times, then clamped (module
        docstring). Under ``von_mises`` roll and yaw are von Mises draws in ``[-pi, pi)``. All
        randomness comes from ``generator``, so a seeded generator gives the same draws every
        time.

        Args:
            latent: (B, 100) latent; size: (B, 3) object size (m).
            n: draws per object.
            generator: torch RNG (the default global one when None).
            lower, upper: (14,) or (B, 14) bounds (m, rad); either may be None.
            max_rounds: rejection rounds before clamping.

        Returns:
            (B, n, 14) preshapes (m, rad).
        """
        logits, means, log_stds = self.forward(latent, size)
        b, d = latent.shape[0], self.preshape_dim
        lo = self._bound(lower, b, d, means, -math.inf)
        hi = self._bound(upper, b, d, means, math.inf)
        if bool((lo > hi).any()):
            raise ValueError("lower bound above upper bound")
        probs = torch.softmax(logits, dim=1)
        stds = log_stds.exp()
        circular = list(po.CIRCULAR)

        def draw(count_per_row: int) -> torch.Tensor:
            comp = torch.multinomial(probs, count_per_row, replacement=True, generator=generator)
            idx = comp.unsqueeze(-1).expand(b, count_per_row, d)
            mu, sd = means.gather(1, idx), stds.gather(1, idx)
            eps = torch.randn(
                (b, count_per_row, d), generator=generator, dtype=means.dtype, device=means.device
            )
            out = mu + sd * eps
            if self.orientation == "von_mises":
                log_sd = log_stds.gather(1, idx)[..., circular]
                out[..., circular] = po.sample_von_mises(mu[..., circular], log_sd, generator)
            return out

        out = draw(n)
        lo_b, hi_b = lo.unsqueeze(1), hi.unsqueeze(1)
        for _ in range(max_rounds):
            bad = ((out < lo_b) | (out > hi_b)).any(dim=-1)
            if not bool(bad.any()):
                break
            fresh = draw(n)
            out = torch.where(bad.unsqueeze(-1), fresh, out)
        return torch.maximum(torch.minimum(out, hi_b), lo_b)

    @staticmethod
    def _bound(
        bound: torch.Tensor | None, b: int, d: int, like: torch.Tensor, fill: float
    ) -> torch.Tensor:
        if bound is None:
            return torch.full((b, d), fill, dtype=like.dtype, device=like.device)
        bound = torch.as_tensor(bound, dtype=like.dtype, device=like.device)
        if bound.shape not in ((d,), (b, d)):
            raise ValueError(f"bounds must be ({d},) or ({b}, {d}), got {tuple(bound.shape)}")
        return bound.expand(b, d)
