"""Contact queries between the robot and the object's bodies (PyBullet's current contacts)."""

from __future__ import annotations

import pybullet as p

from stages.robot.description import SKIN_LINKS


def skin_contacts(world, bodies) -> list[bool]:
    """(4,) per finger (index, middle, ring, thumb): its BioTac skin link touches any of
    ``bodies`` now."""
    return [
        any(
            p.getContactPoints(
                world.robot,
                body,
                linkIndexA=world.link_index[skin],
                physicsClientId=world.client,
            )
            for body in bodies
        )
        for skin in SKIN_LINKS
    ]


def touching(world, bodies) -> bool:
    """Any robot link touches any of ``bodies`` now."""
    return any(
        p.getContactPoints(world.robot, body, physicsClientId=world.client) for body in bodies
    )
