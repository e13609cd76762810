"""PyBullet fixtures for the robot tests: the shipped URDFs loaded in a private DIRECT client."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from stages.resources import data_path
from stages.robot.description import HAND_URDF, ROBOT_URDF


class LoadedRobot:
    """A URDF in its own DIRECT client with name -> joint/link index maps."""

    def __init__(self, filename: str):
        self.client = p.connect(p.DIRECT)
        self.body = p.loadURDF(
            str(data_path("robots", filename)), useFixedBase=True, physicsClientId=self.client
        )
        self.joint, self.link = {}, {}
        for i in range(p.getNumJoints(self.body, physicsClientId=self.client)):
            info = p.getJointInfo(self.body, i, physicsClientId=self.client)
            self.joint[info[1].decode()] = i
            self.link[info[12].decode()] = i

    def set(self, names, values) -> None:
        for name, value in zip(names, values, strict=True):
            p.resetJointState(
                self.body, self.joint[name], float(value), physicsClientId=self.client
            )

    def link_pose(self, name: str) -> np.ndarray:
        """(4, 4) pose of a link's URDF frame in the body's base/world frame."""
        state = p.getLinkState(
            self.body, self.link[name], computeForwardKinematics=True, physicsClientId=self.client
        )
        T = np.eye(4)
        T[:3, :3] = np.asarray(p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        T[:3, 3] = state[4]
        return T


@pytest.fixture(scope="module")
def bullet_hand():
    robot = LoadedRobot(HAND_URDF)
    yield robot
    p.disconnect(robot.client)


@pytest.fixture(scope="module")
def bullet_robot():
    robot = LoadedRobot(ROBOT_URDF)
    yield robot
    p.disconnect(robot.client)
