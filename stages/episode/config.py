"""How an episode executes a plan (:class:`EpisodeConfig`): names and numbers only.

Light on purpose (no torch, PyBullet or scipy at import): the command line reads its defaults
from here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from stages.control.squeeze import SqueezeConfig
from stages.control.trajectory import FingerLimits
from stages.errors import InputError

LIFT_HEIGHT = 0.15
"""m, the paper's lift straight up (§V-D)."""
SNAPSHOTS = ("closed", "lifted")


@dataclass(frozen=True)
class EpisodeConfig:
    """How a plan is executed: names and numbers only (the CLI reads its defaults here)."""

    controller: str = "ours"
    """A name of :data:`stages.control.registry.CONTROLLERS`: ``ours`` (pi, Eq. 6), ``b1``,
    ``b2`` or ``b5`` (paper §V-B)."""
    controller_options: dict[str, Any] = field(default_factory=dict)
    """Fields of the controller's config over its defaults (e.g. ``{"gamma": 0.5}``)."""
    limits: FingerLimits = field(default_factory=FingerLimits)
    """Speed / acceleration bounds of planned finger trajectories (ours, b5)."""
    squeeze: SqueezeConfig = field(default_factory=SqueezeConfig)
    hc_threshold: float = 0.5
    """Lift only if h_c(q) >= this (when a gate is given)."""
    lift_height: float = LIFT_HEIGHT
    """m, straight up (paper §V-D)."""
    lift_time: float = 1.5
    """s."""
    hold_time: float = 1.0
    """s held at the top before judging."""
    success_height: float = 0.05
    """m; success if the object's lowest point is this far above the table after the hold."""
    tilt_threshold_deg: float = 10.0
    """An object tilted more than this during closing counts as tilted ..."""
    fell_threshold_deg: float = 45.0
    """... and more than this as knocked over."""
    arm_speed: float = 0.5
    """rad/s, mean speed of the fastest arm joint along ``arm_path``."""
    arm_settle_time: float = 0.3
    """s held at the preshape before taring."""
    tare_samples: int = 20
    """P_DC samples (100 Hz) averaged for the tare before closing."""
    approach_contact: str = "fail"
    """A robot link touching the object while the arm approaches the preshape: ``fail`` ends
    the episode there (status ``approach_contact``: the plan was not collision-free), ``record``
    only notes it and closes anyway (the behaviour before the check)."""
    snapshots: tuple[str, ...] = ()
    """Pictures to render into ``EpisodeResult.pictures``: ``closed`` (the hand on the object
    at the end of closing) and / or ``lifted`` (after the hold)."""

    def validate(self) -> EpisodeConfig:
        """InputError (one line) for an unknown controller or squeeze, or a bad number."""
        from stages.control.registry import get_controller
        from stages.control.squeezes import squeeze_spec

        spec = get_controller(self.controller)
        spec.make_config(self.controller_options)
        squeeze_spec(self.squeeze.mode)
        if not 0.0 <= self.hc_threshold <= 1.0:
            raise InputError(f"hc_threshold must be in [0, 1], got {self.hc_threshold}")
        if self.approach_contact not in ("fail", "record"):
            raise InputError(
                f"approach_contact must be 'fail' or 'record', got {self.approach_contact!r}"
            )
        unknown = sorted(set(self.snapshots) - set(SNAPSHOTS))
        if unknown:
            raise InputError(f"unknown snapshot(s) {', '.join(unknown)}; closed or lifted")
        if not (self.lift_height >= 0 and self.lift_time > 0 and self.hold_time >= 0):
            raise InputError("lift height, lift and hold times must be non-negative")
        self.limits.validate()
        return self
