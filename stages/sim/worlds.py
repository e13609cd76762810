"""The world of an episode on the engine its physics config names (``engine``).

``execute`` builds its world here; the scene, the camera and data collection build PyBullet's
:class:`stages.sim.world.World` directly (only PyBullet renders).
"""

from __future__ import annotations

from typing import Any

from stages.sim.config import SimConfig
from stages.sim.protocol import SimWorld


def make_world(config: SimConfig | None = None, **kwargs: Any) -> SimWorld:
    """The world of ``config`` (:class:`stages.sim.protocol.SimWorld`): a
    :class:`stages.sim.world.World` (``engine = "pybullet"``) or a
    :class:`stages.sim.mujoco_world.MujocoWorld` (``"mujoco"``); ``kwargs`` as theirs
    (``robot``, ``T_world_palm``, ``tactile``, ``seed``)."""
    config = config or SimConfig()
    if config.engine == "mujoco":
        from stages.sim.mujoco_world import MujocoWorld

        return MujocoWorld(config, **kwargs)
    from stages.sim.world import World

    return World(config, **kwargs)
