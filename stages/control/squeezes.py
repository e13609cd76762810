"""The squeezes by name: the one table the episode, ``execute``, ``evaluate`` and the CLI read.

A squeeze takes the hand over at the end of closing (paper §IV-C: "increase the grasp force")
and keeps it through the lift and the hold. Each entry of :data:`SQUEEZES` says how it takes
over (:attr:`SqueezeSpec.take_over`: from a :class:`SqueezeStart` to a :class:`SqueezeDriver`)
and what it needs; adding one means writing its module and one line here (or one
:func:`register` call, e.g. from a plug-in or a test). Light at import (no torch, PyBullet or
scipy): the command line reads the names from here.

A driver's :meth:`SqueezeDriver.command` gives, for control step k = 1, 2, ..., a
:class:`HandCommand` in one of the hand's two drives: position targets
(:class:`PositionCommand`) or torques on the Allegro's joint PD (:class:`TorqueCommand`).
Units: rad, N*m, N, s; frames: palm unless named.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from stages.control.squeeze import (
    PositionSqueeze,
    SqueezeConfig,
    joint_increment_target,
    normal_push_target,
)
from stages.errors import InputError

SENSING_STREAM = 1
"""The BioTacs' contact-location noise drawn when the ``sensed`` grip takes over comes from
the stream ``(world seed, SENSING_STREAM)``: it varies with the episode's seed and is
independent of the skins' pressure noise (seeded with the world seed alone)."""


def sensing_rng(world_seed: int) -> np.random.Generator:
    """The generator of the sensed contacts' noise in a world seeded with ``world_seed``."""
    return np.random.default_rng([world_seed, SENSING_STREAM])


# ----------------------------------------------------------------------------- commands


@dataclass(frozen=True)
class PositionCommand:
    """Hand position targets ``q`` (16,) rad under the motors' configured caps."""

    q: np.ndarray

    def send(self, world, q_arm=None, arm_next=None) -> None:
        """Command ``world``'s hand (and arm (7,) rad, with its next row ``arm_next``)."""
        world.command_positions(self.q, q_arm, arm_next=arm_next)


@dataclass(frozen=True)
class TorqueCommand:
    """The joint PD's targets ``q`` (16,) rad, a feedforward ``torque`` (16,) N*m and its
    gains ``(stiffness, damping)``, each (16, 16) N*m/rad and N*m*s/rad."""

    q: np.ndarray
    torque: np.ndarray
    gains: tuple[np.ndarray, np.ndarray]

    def send(self, world, q_arm=None, arm_next=None) -> None:
        world.command_torques(self.q, self.torque, self.gains, q_arm, arm_next=arm_next)


HandCommand = PositionCommand | TorqueCommand


# ----------------------------------------------------------------------------- the switch


@dataclass(frozen=True)
class SqueezeStart:
    """Where a squeeze takes over from closing.

    ``world``: the simulated world (its hand still on the closing's position drive);
    ``bodies``: the object's body ids; ``q_command`` (16,) rad the closing controller's last
    command; ``in_contact`` (4,) bool the tactile classifier's flags at the end of closing;
    ``T_world_palm`` (4, 4) the palm's pose measured before closing; ``config`` the squeeze;
    ``kinematics`` a :class:`stages.robot.kinematics.HandKinematics`; ``sdf`` SDF^ in the world
    frame along whose normals a grip may push (None: the pad normals); ``perceived_centre``
    (3,) m world and ``perceived_volume`` m^3 what the camera saw of the object (None: not
    known)."""

    world: Any
    bodies: list[int]
    q_command: np.ndarray
    in_contact: np.ndarray
    T_world_palm: np.ndarray
    config: SqueezeConfig
    kinematics: Any
    sdf: Any = None
    perceived_centre: np.ndarray | None = None
    perceived_volume: float | None = None

    @property
    def rate_hz(self) -> float:
        return self.world.config.control_rate_hz

    @property
    def effort_cap(self) -> float:
        """N*m, the hand motors' torque cap (the physics config's)."""
        return self.world.config.drive.hand_effort


class SqueezeDriver(Protocol):
    """A squeeze at work: ``steps`` control steps of squeeze before the lift, then kept."""

    steps: int

    def command(self, k: int, q_measured: np.ndarray, force: np.ndarray) -> HandCommand:
        """The hand's command for step ``k`` >= 1 from the joints measured now (16,) rad and
        the BioTacs' force estimates (4,) N from the last sample."""
        ...

    def record(self) -> dict[str, Any]:
        """Keys for the episode's outcome (JSON-ready; empty: nothing to record)."""
        ...


@dataclass(frozen=True)
class SqueezeSpec:
    """One registered squeeze."""

    take_over: Callable[[SqueezeStart], SqueezeDriver]
    """Builds the driver at the switch (a torque grip switches the hand to its joint PD)."""
    torque_drive: bool
    """The hand is driven by torques on its joint PD from the switch on."""
    needs_sdf: bool
    """Pushes along SDF^'s normals (the stage builds SDF^ for it)."""
    reaches_first: bool
    """Digits that closing left off the object first reach it (grips solved on sensed
    contacts only)."""
    summary: str


# ----------------------------------------------------------------------------- drivers


@dataclass
class _PositionDriver:
    squeeze: Any  # a stages.control.squeeze.PositionSqueeze
    steps: int = field(init=False)

    def __post_init__(self) -> None:
        self.steps = self.squeeze.steps

    def command(self, k: int, q_measured: np.ndarray, force: np.ndarray) -> HandCommand:
        return PositionCommand(self.squeeze.command(k))

    def record(self) -> dict[str, Any]:
        return {}


@dataclass
class _TorqueDriver:
    grip: Any  # a stages.control.centroid_grip.CentroidGrip or subclass
    recorded: dict[str, Any] = field(default_factory=dict)
    steps: int = field(init=False)

    def __post_init__(self) -> None:
        self.steps = self.grip.steps

    def command(self, k: int, q_measured: np.ndarray, force: np.ndarray) -> HandCommand:
        return TorqueCommand(*self.grip.command(k, q_measured, force))

    def record(self) -> dict[str, Any]:
        return self.recorded


def _position(
    target: Callable[[np.ndarray, SqueezeConfig], np.ndarray],
) -> Callable[[SqueezeStart], SqueezeDriver]:
    """The take-over of a position squeeze towards ``target(q_command, config)``."""

    def take_over(start: SqueezeStart) -> SqueezeDriver:
        q_command = np.asarray(start.q_command, float).copy()
        return _PositionDriver(PositionSqueeze(q_command, target, start.rate_hz, start.config))

    return take_over


def _grip_arguments(start: SqueezeStart) -> tuple:
    """``(servo torques (16,) N*m at the switch, rate, config, kinematics, cap, PD gains)``,
    the arguments every torque grip shares after its first."""
    world = start.world
    return (
        world.hand_joint_torques(),
        start.rate_hz,
        start.config,
        start.kinematics,
        start.effort_cap,
        world.hand_pd_gains(),
    )


def inward_normals(q_hand, T_world_palm, sdf, kinematics) -> np.ndarray:
    """(4, 3) unit contact normals into the object at the fingertip points of hand joints
    ``q_hand`` (16,) rad, palm frame: SDF^'s negated gradient there (``sdf``, world frame), or
    without an SDF^ the fingertips' outward pad normals."""
    import torch

    q_t = torch.as_tensor(np.asarray(q_hand, float), dtype=kinematics.dtype)
    tips = kinematics.fingertips(q_t)
    if sdf is None:
        return tips.normals[0].numpy()
    R, t = T_world_palm[:3, :3], T_world_palm[:3, 3]
    gradients = sdf.query(tips.points[0].numpy() @ R.T + t).gradients  # (4, 3) world
    return -(gradients @ R)


def _balanced(start: SqueezeStart) -> SqueezeDriver:
    from stages.control.balanced_grip import BalancedGrip

    args = _grip_arguments(start)
    q_switch = start.world.hand_joint_positions()
    inward = inward_normals(q_switch, start.T_world_palm, start.sdf, start.kinematics)
    grip = BalancedGrip(q_switch, np.ones(4, bool), *args, inward=inward)
    start.world.use_hand_joint_pd()
    return _TorqueDriver(grip, {"grip_friction_needed": grip.friction_used})


def _sensed(start: SqueezeStart) -> SqueezeDriver:
    """The :class:`stages.control.sensed_grip.SensedGrip`: the skins' contacts as the BioTacs
    sense them (:mod:`stages.sim.contact_sensing`), in the palm frame; gravity in the palm
    frame; the mass bounded from the perceived box; the perceived centre (the sensed points'
    mean when none was perceived)."""
    from stages.control.sensed_grip import SensedGrip, object_mass_bound
    from stages.sim.contact_sensing import sense_contacts, simulated_contacts

    world, T_world_palm = start.world, start.T_world_palm
    args = _grip_arguments(start)
    q_switch = world.hand_joint_positions()
    rng = sensing_rng(world.seed)
    T_palm_world = np.linalg.inv(T_world_palm)
    sensed = sense_contacts(simulated_contacts(world, start.bodies), rng)
    sensed = sensed.in_frame(T_palm_world, "palm")
    volume = start.perceived_volume if start.perceived_volume is not None else float("nan")
    centre = (
        np.asarray(start.perceived_centre, float)
        if start.perceived_centre is not None
        else np.nanmean(sensed.points, axis=0) @ T_world_palm[:3, :3].T + T_world_palm[:3, 3]
    )
    grip = SensedGrip(
        q_switch,
        sensed,
        *args,
        gravity_palm=T_palm_world[:3, :3] @ np.array([0.0, 0.0, -1.0]),
        mass_bound=object_mass_bound(volume, start.config),
        centre_palm=T_palm_world[:3, :3] @ centre + T_palm_world[:3, 3],
    )
    world.use_hand_joint_pd()
    return _TorqueDriver(grip, {"sensed_grip": grip.record()})


SQUEEZES: dict[str, SqueezeSpec] = {
    "normal": SqueezeSpec(
        _position(normal_push_target), False, False, False, "tips 2 cm along their pad normals"
    ),
    "joints": SqueezeSpec(
        _position(joint_increment_target), False, False, False, "the paper's +0.7/+0.5 rad"
    ),
    "balanced": SqueezeSpec(
        _balanced, True, True, False, "balanced forces inside the contacts' friction cones"
    ),
    "sensed": SqueezeSpec(
        _sensed, True, False, True, "forces that hold the weight on the sensed contacts"
    ),
}


SQUEEZE_MODES: tuple[str, ...] = tuple(SQUEEZES)
"""The built-in squeezes' names, in :data:`SQUEEZES`' order (the CLI's choices)."""


def squeeze_spec(name: str) -> SqueezeSpec:
    """The registered squeeze ``name``; an unknown name is an InputError (one line)."""
    try:
        return SQUEEZES[name]
    except KeyError:
        raise InputError(f"--squeeze must be one of {', '.join(SQUEEZES)}, got {name!r}") from None


def register(name: str, spec: SqueezeSpec) -> None:
    """Add (or replace) a squeeze by name."""
    SQUEEZES[name] = spec
