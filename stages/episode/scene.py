"""The scene rebuild: one object put on the table in front of the robot and let settle.

The arm stands straight up (out of the camera's view) while the object settles, as in
``vtgrasp scene``; ``execute`` rebuilds exactly this from ``scene.json`` and checks the settled
pose against the pose it recorded. World frame: z up, table top at ``config.table.top_z``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from stages.errors import InputError

if TYPE_CHECKING:
    from stages.objects.model import ObjectModel, SpawnedObject
    from stages.sim.protocol import SimWorld

SETTLE_TIME = 3.0
"""s; the most simulated time an object gets to come to rest."""


@dataclass(frozen=True)
class SceneCheck:
    """Settled pose against the recorded one: position error m, rotation error deg."""

    position_error_m: float
    rotation_error_deg: float

    @property
    def matches(self) -> bool:
        """Within 1 mm and 0.5 deg."""
        return self.position_error_m <= 1e-3 and self.rotation_error_deg <= 0.5


def place_object(
    world: SimWorld, model: ObjectModel, yaw: float, settle_time: float = SETTLE_TIME
) -> tuple[SpawnedObject, float]:
    """Spawn ``model`` resting at the world's object location, rotated ``yaw`` rad about world
    z, with its contact from the world's physics config and the arm straight up; step until it
    rests. Returns ``(spawned, settle seconds)``."""
    world.reset_joints(q_hand=None, q_arm=np.zeros(7))
    spawned = world.spawn_object(model, yaw)
    return spawned, world.settle(spawned.body_id, max_time=settle_time)


def rebuild_scene(
    world: SimWorld,
    scene: dict[str, Any],
    settle_time: float = SETTLE_TIME,
    where: str = "scene.json",
) -> tuple[ObjectModel, SpawnedObject, SceneCheck]:
    """The scene of a ``scene.json`` record in ``world``: ``(model, spawned, check)``.

    InputError (naming ``where``) when the record's object or truth is malformed or unknown.
    """
    from stages.objects.registry import get_object

    try:
        obj = scene["object"]
        model = get_object(obj["set"], obj["name"])
        yaw = math.radians(float(obj.get("yaw_deg", 0.0)))
        T_truth = np.asarray(scene["truth"]["T_world_object"], float)
    except (KeyError, TypeError, ValueError) as err:
        raise InputError(f"{where}: malformed object or truth ({err})") from None
    spawned, _ = place_object(world, model, yaw, settle_time)
    T = spawned.pose_world_obj()
    R_err = T_truth[:3, :3].T @ T[:3, :3]
    angle = math.degrees(math.acos(float(np.clip((np.trace(R_err) - 1) / 2, -1, 1))))
    check = SceneCheck(float(np.linalg.norm(T[:3, 3] - T_truth[:3, 3])), angle)
    return model, spawned, check
