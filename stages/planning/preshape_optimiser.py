"""Grasp-preshape inference (paper §IV-A; Lu et al. RAM 2020): maximise log h_p + w·log g.

The variable is the 14-number preshape ``x = [palm xyz (m), palm rpy (rad, URDF convention),
joints 0 and 1 of each finger (rad)]`` in the perceived object frame. The objective, for a fixed
object (latent, size), is

    J(x) = log h_p(x) + prior_weight · log g(x) − w · Σ_k relu(z_min − z_k(x))²
                                              − w · Σ_m relu(margin − d_box(p_m(x)))²

where ``z_k`` are world heights of the hand's link origins (the BioTac surface-point frames
among them) at the preshape, ``z_min`` the table top plus a margin, and ``d_box(p_m)`` the
signed distance of the palm box's corners and the proximal finger links to the *perceived*
bounding box of the object. The two penalties are vtgrasp's *table-aware* addition (off with
``table_aware=False``, the paper's objective): the paper could not execute 72 of 150
low-profile attempts because the preshape hit the table, which h_p never learned about (data
collection discards such preshapes before labelling); the box term likewise keeps the palm out
of objects larger than those h_p was trained on (a 21 cm cracker box got no executable preshape
without it, 3 of 3 yaws).

All starting points (MDN samples) are optimised together by one bound-constrained L-BFGS-B
(SciPy) on the sum of their objectives; the terms are independent, so the sum's gradient is the
stack of each sample's gradient, computed by torch autograd.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.optimize import minimize

from stages.models.grasp_classifier import rpy_matrix

PRESHAPE_DIM = 14
PROXIMAL_LINKS = (
    "index_link_0",
    "index_link_1",
    "middle_link_0",
    "middle_link_1",
    "ring_link_0",
    "ring_link_1",
    "thumb_link_0",
    "thumb_link_1",
    "thumb_link_2",
)
"""Links whose origins the obstacle-aware term keeps out of the perceived box."""
PALM_CORNERS = torch.tensor(
    [[x, y, z] for x in (-0.0297, 0.0111) for y in (-0.0565, 0.0565) for z in (-0.095, 0.0)]
)
"""(8, 3) m, palm frame: corners of the palm collision box (``description.py``: 40.8 x 113 x
95 mm centred at (-9.3, 0, -47.5) mm)."""
DISTAL_JOINTS = 0.15
"""rad; joints 2 and 3 of every finger at a preshape (the middle of the data's 0.05-0.25)."""


def pose_matrix(palm_pose: torch.Tensor) -> torch.Tensor:
    """(B, 4, 4) transform of (B, 6) xyz + rpy."""
    T = torch.zeros(palm_pose.shape[0], 4, 4, dtype=palm_pose.dtype)
    T[:, :3, :3] = rpy_matrix(palm_pose[:, 3:])
    T[:, :3, 3] = palm_pose[:, :3]
    T[:, 3, 3] = 1.0
    return T


def within_joint_limits(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The preshape box ``[lower, upper]`` (14,) (palm pose m / rad, then joints 0 and 1 of
    each finger, rad) with its joint bounds narrowed to the hand's URDF limits: a box learned
    from preshapes outside them (synthetic data, say) would let the planner command joints the
    hand cannot take. A box inside the limits is returned unchanged, value for value."""
    from stages.robot.description import hand_joint_limits

    limits = hand_joint_limits()[[4 * f + j for f in range(4) for j in (0, 1)]]  # (8, 2)
    lower, upper = np.array(lower, dtype=float), np.array(upper, dtype=float)
    lower[6:] = np.maximum(lower[6:], limits[:, 0])
    upper[6:] = np.minimum(upper[6:], limits[:, 1])
    return lower, upper


def hand_joints(preshape_joints: torch.Tensor, distal: float = DISTAL_JOINTS) -> torch.Tensor:
    """(B, 16) hand joints from (B, 8) preshape joints (0 and 1 of each finger), distal fixed."""
    b = preshape_joints.shape[0]
    q = torch.full((b, 4, 4), distal, dtype=preshape_joints.dtype)
    q[:, :, :2] = preshape_joints.view(b, 4, 2)
    return q.view(b, 16)


@dataclass
class ObjectContext:
    """What the objective knows about the object (all perceived; never the true mesh).

    Attributes:
        latent: (1, 100) voxel-encoder latent of the partial view.
        size: (1, 3) m, perceived extents.
        T_world_object: (4, 4) perceived object frame, world.
        table_z: m, world height of the table top.
    """

    latent: torch.Tensor
    size: torch.Tensor
    T_world_object: np.ndarray
    table_z: float


@dataclass(frozen=True)
class ObjectiveWeights:
    """Weights of :class:`PreshapeObjective`."""

    prior: float = 0.5
    """w on log g (paper: 0.5)."""
    classifier: float = 1.0
    """Weight on log h_p (paper: 1); 0 leaves the prior and the table terms alone (the
    ablation of h_p's term)."""
    table_aware: bool = True
    table: float = 1e5
    """per m² of height violation (1 cm under the margin costs 10, as much as e^-10 in h_p)."""
    table_margin: float = 0.025
    """m above the table every hand link origin and fingertip point must stay (link radii)."""
    box_margin: float = 0.025
    """m outside the perceived bounding box the palm box corners and the proximal finger link
    origins keep (link radii ~12 mm plus the path planner's clearance)."""


class PreshapeObjective:
    """J(x) for a batch of preshapes, with its parts.

    Args:
        h_p: preshape classifier; g: MDN prior; hand_kinematics: HandKinematics (float64);
        context: the object; weights: the objective's weights.
    """

    def __init__(
        self,
        h_p,
        g,
        hand_kinematics,
        context: ObjectContext,
        weights: ObjectiveWeights | None = None,
    ):
        self.h_p, self.g, self.kin = h_p, g, hand_kinematics
        self.ctx = context
        self.w = weights or ObjectiveWeights()
        self._T_wo = torch.as_tensor(context.T_world_object, dtype=torch.float64)

    def _hand_points(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Hand points of preshapes x (B, 14) in the palm frame, without gradient.

        Returns ``(all_origins (B, L, 3), palm_and_proximal (B, M, 3))``: every link origin (the
        BioTac surface-point frames among them), and the palm box's corners with the origins of
        the links that must not enter the object's box (finger links 0 and 1, thumb 0 to 2).
        """
        with torch.no_grad():
            q = hand_joints(x[:, 6:].to(torch.float64))
            poses = self.kin.link_poses(q)
            origins = torch.stack([T[:, :3, 3] for T in poses.values()], dim=1)
            proximal = torch.stack([poses[n][:, :3, 3] for n in PROXIMAL_LINKS if n in poses], 1)
            corners = PALM_CORNERS.to(origins.dtype).expand(x.shape[0], -1, -1)
        return origins, torch.cat([corners, proximal], dim=1)

    def box_penetration(self, x: torch.Tensor, hand_points=None) -> torch.Tensor:
        """(B, M) m by which palm corners and proximal links of preshapes x (B, 14) come closer
        than ``box_margin`` to the perceived object box (0 where they keep out), object frame.

        Differentiated through the palm pose only (as :meth:`hand_heights`); ``hand_points``:
        :meth:`_hand_points` of ``x`` when already computed.
        """
        _, points = hand_points if hand_points is not None else self._hand_points(x)
        T_op = pose_matrix(x[:, :6].to(torch.float64))
        p_obj = points @ T_op[:, :3, :3].transpose(1, 2) + T_op[:, None, :3, 3]
        half = 0.5 * self.ctx.size[0].to(torch.float64)
        q = p_obj.abs() - half  # box signed distance: outside part + inside part
        sdf = torch.relu(q).norm(dim=-1) + torch.clamp(q.max(dim=-1).values, max=0.0)
        return torch.relu(self.w.box_margin - sdf)

    def hand_heights(self, x: torch.Tensor, hand_points=None) -> torch.Tensor:
        """(B, L) world z (m) of hand link origins and fingertip points at preshapes (B, 14).

        The points are differentiated through the palm pose only: their positions in the palm
        frame come from forward kinematics without gradient (the backward pass through FK cost
        4x the rest of the objective), so the table term moves the palm, not the fingers. The
        exact robot-table check after the optimisation catches what this misses.
        ``hand_points``: :meth:`_hand_points` of ``x`` when already computed.
        """
        points, _ = hand_points if hand_points is not None else self._hand_points(x)
        T_wp = self._T_wo @ pose_matrix(x[:, :6].to(torch.float64))
        return (points @ T_wp[:, :3, :3].transpose(1, 2) + T_wp[:, None, :3, 3])[..., 2]

    def terms(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """(B,) ``log_hp``, ``log_g``, penalties ``table`` and ``box`` (>= 0), ``total``."""
        b = x.shape[0]
        latent = self.ctx.latent.expand(b, -1)
        size = self.ctx.size.expand(b, -1)
        xf = x.to(torch.float32)
        log_hp = self.h_p.log_probability(latent, size, xf[:, :6], xf[:, 6:]).to(x.dtype)
        log_g = self.g.log_prob(latent, size, xf).to(x.dtype)
        total = self.w.classifier * log_hp + self.w.prior * log_g
        table = torch.zeros_like(total)
        box = torch.zeros_like(total)
        if self.w.table_aware:
            points = self._hand_points(x)  # one FK pass for both penalties
            low = torch.relu(self.ctx.table_z + self.w.table_margin - self.hand_heights(x, points))
            table = self.w.table * (low**2).sum(dim=1).to(x.dtype)
            box = self.w.table * (self.box_penetration(x, points) ** 2).sum(dim=1).to(x.dtype)
            total = total - table - box
        return {"log_hp": log_hp, "log_g": log_g, "table": table, "box": box, "total": total}


@dataclass
class OptimisationResult:
    """Optimised preshapes and their objective.

    Attributes:
        x0, x: (B, 14) starts and results (within the bounds).
        total0, total: (B,) objective J at the starts and results.
        terms: name -> (B,) parts of J at the results.
        iterations: L-BFGS-B iterations; evaluations: objective evaluations.
        message: SciPy's termination message.
    """

    x0: np.ndarray
    x: np.ndarray
    total0: np.ndarray
    total: np.ndarray
    terms: dict[str, np.ndarray]
    iterations: int
    evaluations: int
    message: str


def evaluate(objective: PreshapeObjective, x: np.ndarray) -> dict[str, np.ndarray]:
    with torch.no_grad():
        t = objective.terms(torch.as_tensor(x, dtype=torch.float64))
    return {k: v.numpy() for k, v in t.items()}


def optimise(
    objective: PreshapeObjective,
    x0: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    max_iterations: int = 60,
) -> OptimisationResult:
    """Maximise J from each row of ``x0`` (B, 14) within ``[lower, upper]`` (14,) by L-BFGS-B."""
    x0 = np.clip(np.asarray(x0, dtype=np.float64), lower, upper)
    b = x0.shape[0]
    evaluations = 0

    def f_and_grad(flat: np.ndarray) -> tuple[float, np.ndarray]:
        nonlocal evaluations
        evaluations += 1
        x = torch.as_tensor(flat.reshape(b, PRESHAPE_DIM)).requires_grad_(True)
        loss = -objective.terms(x)["total"].sum()
        (grad,) = torch.autograd.grad(loss, x)
        return loss.item(), grad.numpy().ravel()

    bounds = list(zip(np.tile(lower, b), np.tile(upper, b), strict=True))
    res = minimize(
        f_and_grad,
        x0.ravel(),
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        options={"maxiter": max_iterations},
    )
    x = np.clip(res.x.reshape(b, PRESHAPE_DIM), lower, upper)
    terms = evaluate(objective, x)
    return OptimisationResult(
        x0=x0,
        x=x,
        total0=evaluate(objective, x0)["total"],
        total=terms["total"],
        terms=terms,
        iterations=int(res.nit),
        evaluations=evaluations,
        message=str(res.message),
    )
