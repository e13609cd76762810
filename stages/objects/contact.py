"""Writing an object's contact settings into PyBullet.

The values are not defined here: :class:`ContactParams` (friction, restitution, damping,
compliance) and the per-object overrides, the foam brick's softened contact among them, are part
of the physics config, :class:`stages.sim.config.SimConfig` (``object_contact``).
``ContactParams`` and ``DEFAULT_CONTACT`` stay importable from here.
"""

from __future__ import annotations

import pybullet as p

from stages.sim.config import ContactParams, SimConfig

DEFAULT_CONTACT: ContactParams = SimConfig().object_contact.default
"""The default config's object contact (rigid, the reference friction values)."""


def default_contact(name: str, mass: float) -> ContactParams:
    """Contact of the object ``name`` of ``mass`` kg under the default :class:`SimConfig`."""
    return SimConfig().object_contact.for_object(name, mass)


def apply_contact(
    params: ContactParams, client_id: int, body_id: int, link_index: int = -1
) -> None:
    """Write ``params`` into link ``link_index`` (-1: the base) of ``body_id``."""
    kwargs = dict(
        lateralFriction=params.lateral_friction,
        spinningFriction=params.spinning_friction,
        rollingFriction=params.rolling_friction,
        restitution=params.restitution,
        linearDamping=params.linear_damping,
        angularDamping=params.angular_damping,
    )
    if params.contact_stiffness is not None:
        kwargs["contactStiffness"] = params.contact_stiffness
        kwargs["contactDamping"] = params.contact_damping
    p.changeDynamics(body_id, link_index, physicsClientId=client_id, **kwargs)


__all__ = ["DEFAULT_CONTACT", "ContactParams", "apply_contact", "default_contact"]
