"""How the MDN prior g models the palm orientation of a preshape: ``euler`` or ``von_mises``.

The preshape's orientation is URDF roll, pitch, yaw (rad; ``R = Rz(yaw) Ry(pitch) Rx(roll)``,
scipy's extrinsic ``"xyz"``), the convention of the dataset (``palm_pose_vector``), of the
planner's variable and of its box bounds. Two ways to put a density on it:

- ``euler`` (Lu et al.; the checkpoints written before this module): roll, pitch and yaw are
  three more Gaussian coordinates, floored like every other coordinate at ``min_std`` times the
  training data's std. Collection's heuristic sampler makes the orientations exact: a top grasp
  is ``pitch = pi/2`` exactly (gimbal lock; scipy puts the spin into roll and sets ``yaw = 0``
  exactly), a side grasp is ``pitch = 0`` exactly with ``yaw`` one of ``0, +-pi/2, +-pi`` (the
  face's normal; ``+pi`` and ``-pi`` by the sign of a rounding zero). A component then shrinks
  pitch and yaw onto that floor (a fraction of a milliradian), and an unseen grasp whose angle
  is off the component's by ``d`` costs ``(d / floor)^2 / 2`` nats: a side grasp under a
  top-grasp component, or across the yaw seam, costs thousands, and a few such rows make the
  mean validation NLL explode. Roll, the spin, spreads over the whole circle and is cut at
  +-pi too.
- ``von_mises`` (what the trainer writes now): roll and yaw, the two angles that live on the
  whole circle, get von Mises components ``p(a) = exp(kappa cos(a - mu)) / (2 pi I0(kappa))``,
  a density of the angle itself (per rad, normalised on the circle, so it is compared with the
  ``euler`` density in the same space and units: no Jacobian). It depends on the angle only
  through ``cos(a - mu)``: ``pi - e`` and ``-pi + e`` are neighbours, and the component mean
  ``mu`` may move through the seam without a jump. Pitch, an arcsine in ``[-pi/2, pi/2]``,
  cannot wrap and stays Gaussian. Roll and yaw are sin/cos pairs in disguise: a Gaussian on
  ``(cos a, sin a)`` with isotropic variance ``s^2``, restricted to the unit circle, is the von
  Mises of mean direction ``mu`` and ``kappa = |m| / s^2``; the von Mises form keeps the density
  normalised per rad.

Both orientation floors (pitch's Gaussian std and the circular std ``kappa ** -0.5`` of roll and
yaw, the std of the von Mises' Gaussian limit) are :data:`ANGLE_FLOOR`, the arm IK's rotation
tolerance: the planner accepts any arm configuration whose palm is within that angle of the
preshape's, so two preshapes closer than it are the same grasp to the robot, and a prior
sharper than that tells the planner nothing more. It is a fixed angle, not a fraction of the
data's spread, so a degenerate angle (every top grasp's pitch) ends up at a width the robot can
execute, not at a rounding error. Position and joints keep the ``min_std`` floor.

A preshape in or out is always the 14 numbers ``(x, y, z m; roll, pitch, yaw rad; 8 joints
rad)``; the representation is internal to g and recorded in the checkpoint
(``model_config["mdn"]``; a checkpoint without the record is ``euler``).
"""

from __future__ import annotations

import math

import torch

ORIENTATIONS = ("euler", "von_mises")
"""The palm-orientation models of g (module docstring)."""
ROLL, PITCH, YAW = 3, 4, 5
"""Indices of the orientation angles in the 14-number preshape."""
CIRCULAR = (ROLL, YAW)
"""Angles on the whole circle (von Mises under ``von_mises``)."""
ANGLE_FLOOR = math.radians(1.0)
"""rad; floor on the orientation components' std under ``von_mises``: the arm IK's rotation
tolerance (``stages.robot.arm_ik.ROTATION_TOLERANCE``, read there as the same number)."""
LOG_2PI = math.log(2.0 * math.pi)


def wrap(angle: torch.Tensor) -> torch.Tensor:
    """Angles (any shape, rad) mapped into ``[-pi, pi)``."""
    return torch.remainder(angle + math.pi, 2.0 * math.pi) - math.pi


def to_circle(angle: torch.Tensor) -> torch.Tensor:
    """(..., 2) unit vectors ``(cos a, sin a)`` of angles (..., ) rad: the continuous form."""
    return torch.stack([angle.cos(), angle.sin()], dim=-1)


def from_circle(vector: torch.Tensor) -> torch.Tensor:
    """(...,) angles in ``(-pi, pi]`` rad of (..., 2) vectors ``(cos a, sin a)`` (any length)."""
    return torch.atan2(vector[..., 1], vector[..., 0])


def circular_mean(angle: torch.Tensor) -> torch.Tensor:
    """(D,) mean direction (rad) of (N, D) angles: the angle of the mean unit vector."""
    return from_circle(to_circle(angle).mean(dim=0))


def concentration(log_std: torch.Tensor) -> torch.Tensor:
    """von Mises ``kappa`` (same shape) of a circular log-std: ``kappa = std ** -2``."""
    return torch.exp(-2.0 * log_std)


def von_mises_log_prob(
    angle: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor
) -> torch.Tensor:
    """Log-density (per rad, broadcast shape) of angles under von Mises(mean, std ** -2).

    ``log p = kappa (cos(a - mu) - 1) - log(2 pi) - log(i0e(kappa))`` (``i0e`` the scaled
    Bessel function, so a large ``kappa`` does not overflow); differentiable in all arguments.
    """
    kappa = concentration(log_std)
    return kappa * (torch.cos(angle - mean) - 1.0) - LOG_2PI - torch.special.i0e(kappa).log()


def sample_von_mises(
    mean: torch.Tensor, log_std: torch.Tensor, generator: torch.Generator | None = None
) -> torch.Tensor:
    """One von Mises draw per element of ``mean`` (rad, any shape), wrapped to ``[-pi, pi)``.

    Best and Fisher's (1979) rejection sampler, in float64, every uniform from ``generator``
    (a seeded generator gives the same draws).
    """
    kappa = concentration(log_std.to(torch.float64))
    tau = 1.0 + torch.sqrt(1.0 + 4.0 * kappa**2)
    rho = (tau - torch.sqrt(2.0 * tau)) / (2.0 * kappa)
    r = torch.where(kappa < 1e-5, 1.0 / kappa + kappa, (1.0 + rho**2) / (2.0 * rho))
    offset = torch.zeros_like(kappa)
    done = torch.zeros_like(kappa, dtype=torch.bool)
    while not bool(done.all()):
        u1, u2, u3 = torch.rand((3, *kappa.shape), generator=generator, dtype=torch.float64)
        z = torch.cos(math.pi * u1)
        f = (1.0 + r * z) / (r + z)
        c = kappa * (r - f)
        accept = ((c * (2.0 - c) - u2) > 0) | (torch.log(c / u2) + 1.0 - c >= 0)
        accept &= ~done
        offset = torch.where(accept, torch.sign(u3 - 0.5) * torch.acos(f.clamp(-1.0, 1.0)), offset)
        done |= accept
    return wrap(mean.to(torch.float64) + offset).to(mean.dtype)
