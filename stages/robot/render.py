"""Offscreen pictures of the robot (PyBullet DIRECT, TinyRenderer), for people to look at.

:func:`render_robot` returns two views side by side: the whole arm and a close-up of the hand
seen from its palmar side, where the four BioTac skins (amber) are visible.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from stages.resources import data_path
from stages.robot.description import ARM_JOINTS, HAND_JOINTS, PALM_LINK, ROBOT_URDF


def _camera_image(client: int, eye, target, up, width: int, height: int, fov_deg: float):
    view = p.computeViewMatrix(eye, target, up, physicsClientId=client)
    projection = p.computeProjectionMatrixFOV(
        fov_deg, width / height, 0.02, 10.0, physicsClientId=client
    )
    _, _, rgba, _, _ = p.getCameraImage(
        width,
        height,
        view,
        projection,
        lightDirection=[0.4, -0.6, 1.0],
        shadow=0,
        renderer=p.ER_TINY_RENDERER,
        physicsClientId=client,
    )
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3]


def render_robot(
    q_arm: np.ndarray, q_hand: np.ndarray, width: int = 640, height: int = 600
) -> np.ndarray:
    """RGB picture (height, 2 * width, 3) uint8 of the robot at ``q_arm`` (7,) and ``q_hand``
    (16,) rad: left the whole robot, right the hand close-up."""
    client = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(
            str(data_path("robots", ROBOT_URDF)), useFixedBase=True, physicsClientId=client
        )
        index = {}
        for i in range(p.getNumJoints(body, physicsClientId=client)):
            info = p.getJointInfo(body, i, physicsClientId=client)
            index[info[1].decode()] = i
            index[info[12].decode()] = i
        for name, value in zip(
            ARM_JOINTS + HAND_JOINTS, np.concatenate([q_arm, q_hand]), strict=True
        ):
            p.resetJointState(body, index[name], float(value), physicsClientId=client)
        state = p.getLinkState(
            body, index[PALM_LINK], computeForwardKinematics=True, physicsClientId=client
        )
        palm_position = np.asarray(state[4])
        R_world_palm = np.asarray(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        # whole robot: framed on the middle of the base-to-palm span, from the front-right
        middle = 0.5 * (palm_position + np.array([0.0, 0.0, 0.6]))
        whole = _camera_image(
            client,
            (middle + [1.3, -1.1, 0.45]).tolist(),
            middle.tolist(),
            [0, 0, 1],
            width,
            height,
            45.0,
        )
        # hand close-up: from the palmar side (+x of the palm), a little to the thumb side
        target = palm_position + R_world_palm @ np.array([0.03, 0.03, 0.03])
        eye = target + R_world_palm @ np.array([0.40, 0.20, 0.10])
        up = R_world_palm @ np.array([0.0, 0.0, 1.0])
        close = _camera_image(
            client, eye.tolist(), target.tolist(), up.tolist(), width, height, 45.0
        )
    finally:
        p.disconnect(client)
    return np.concatenate([whole, close], axis=1)
