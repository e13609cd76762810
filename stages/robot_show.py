"""``vtgrasp robot show``: render the robot at given joints to a PNG (+ manifest)."""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stages.errors import InputError
from stages.io.atomic import write_bytes
from stages.io.manifest import write_manifest
from stages.resources import data_path

# stages.robot (scipy), PyBullet and PIL are imported inside the functions that use them, so
# that importing this module (the CLI reads the config's defaults from it) stays light.


def _hand_open() -> list[float]:
    from stages.robot.joints import HAND_OPEN

    return HAND_OPEN.tolist()


def _arm_home() -> list[float]:
    from stages.robot.joints import ARM_HOME

    return ARM_HOME.tolist()


@dataclass(frozen=True)
class RobotShowConfig:
    """What to render."""

    out: Path
    """PNG to write (two views side by side: whole robot, hand close-up)."""
    hand_joints: list[float] = field(default_factory=_hand_open)
    """16 hand joints, rad, Allegro order (index, middle, ring, thumb); default
    :data:`stages.robot.joints.HAND_OPEN` (open hand, thumb opposed)."""
    arm_joints: list[float] = field(default_factory=_arm_home)
    """7 LBR4 joints, rad; default :data:`stages.robot.joints.ARM_HOME` (hand in front of the
    robot, palm facing down-forward)."""
    width: int = 640
    """Width of each of the two views, pixels."""
    height: int = 600
    """Height of the picture, pixels."""


def run(config: RobotShowConfig) -> Path:
    """Validate the joints (InputError on bad ones), render, write ``config.out``."""
    from PIL import Image

    from stages.robot.description import ROBOT_URDF
    from stages.robot.joints import check_arm_joints, check_hand_joints

    if Path(config.out).suffix.lower() != ".png":
        raise InputError(f"--out {config.out}: robot show writes a PNG; name it *.png")
    if Path(config.out).is_dir():
        raise InputError(f"--out {config.out} is a folder, not a PNG file")
    q_hand = check_hand_joints(config.hand_joints, "--joints (hand)")
    q_arm = check_arm_joints(config.arm_joints, "--arm")
    from stages.robot.render import render_robot  # PyBullet only once the input is known good

    image = render_robot(np.asarray(q_arm), np.asarray(q_hand), config.width, config.height)
    buffer = io.BytesIO()
    Image.fromarray(image).save(buffer, format="PNG")
    out = write_bytes(config.out, buffer.getvalue())
    write_manifest(out, "robot-show", config, inputs={"robot": data_path("robots", ROBOT_URDF)})
    return out
