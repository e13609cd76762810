"""The episode engine: a controller or a squeeze added by one registry line runs in a real
episode; the record has every phase's keys; the same inputs give the same episode."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch

from stages.control.base import FingerState, HandController, Observation
from stages.control.registry import CONTROLLERS, ControllerSpec, get_controller, register
from stages.control.squeeze import SqueezeConfig
from stages.episode.config import EpisodeConfig
from stages.errors import InputError
from stages.robot.joints import ARM_HOME, HAND_OPEN


@dataclass(frozen=True)
class HoldConfig:
    steps: int = 30
    """Control steps to hold the preshape before finishing."""


class HoldController(HandController):
    """A newcomer's controller: keeps the preshape for ``steps`` steps (one module ...)."""

    name = "hold"

    def __init__(self, q_start: np.ndarray, config: HoldConfig):
        super().__init__()
        self.q_start, self.config = np.asarray(q_start, float), config

    @classmethod
    def from_setup(cls, setup, config: HoldConfig) -> HoldController:
        return cls(setup.q_start, config)

    def reset(self, q_measured: np.ndarray) -> None:
        self.k = 0
        self.command = self.q_start.copy()

    def step(self, obs: Observation) -> np.ndarray:
        self.k = obs.k
        if self.k >= self.config.steps:
            self.states[:] = FingerState.DONE
        return self.command.copy()

    @property
    def finished(self) -> bool:
        return self.k >= self.config.steps


@pytest.fixture
def hold_registered():
    # ... and one registry line
    register(
        "test-hold", ControllerSpec(HoldController.from_setup, HoldConfig, False, False, "hold")
    )
    yield
    CONTROLLERS.pop("test-hold")


def _episode(controller: str, options: dict | None = None, seed: int = 0, squeeze: str = "normal"):
    from stages.episode.engine import EpisodePlan, run_episode
    from stages.episode.scene import place_object
    from stages.objects.registry import get_object
    from stages.sim.world import World

    torch.set_num_threads(1)
    from stages.control.squeeze import SqueezeConfig

    config = EpisodeConfig(
        controller=controller,
        controller_options=options or {},
        lift_time=0.3,
        hold_time=0.2,
        squeeze=SqueezeConfig(mode=squeeze),
    )
    plan = EpisodePlan(HAND_OPEN, ARM_HOME[None, :], HAND_OPEN)
    with World(robot="full", seed=seed) as world:
        spawned, _ = place_object(world, get_object("ycb-like", "spam"), 0.0)
        return run_episode(world, spawned, plan, config.validate())


def test_a_registered_controller_runs_in_an_episode(hold_registered):
    result = _episode("test-hold", {"steps": 25})
    record = result.record
    assert record["closing"]["steps"] == 25
    assert record["closing"]["planned_steps"] is None  # it plans no trajectory
    assert record["fingertips_in_contact"]["true"] == 0  # the hand is nowhere near the spam
    assert record["status"] in ("dropped", "lift_unreachable") and record["success"] is False
    assert record["hc_probability"] is None  # no gate given
    phases = set(np.asarray(result.log.arrays(result.tare_counts)["phase"]).tolist())
    assert phases == {0, 1, 2, 3, 4, 5}  # approach, tare, close, squeeze, lift, hold


class StillSqueeze:
    """A newcomer's squeeze: holds the closing's last command for ``steps`` steps, then
    through the lift and the hold (one module ...)."""

    steps = 7

    def __init__(self, start):
        self.q = np.asarray(start.q_command, float).copy()

    def command(self, k, q_measured, force):
        from stages.control.squeezes import PositionCommand

        return PositionCommand(self.q)

    def record(self):
        return {"still_squeeze": True}


def test_a_registered_squeeze_runs_in_an_episode(hold_registered):
    from stages.control.squeezes import SQUEEZES, SqueezeSpec
    from stages.control.squeezes import register as register_squeeze

    # ... and one registry line
    register_squeeze("test-still", SqueezeSpec(StillSqueeze, False, False, False, "hold still"))
    try:
        result = _episode("test-hold", {"steps": 25}, squeeze="test-still")
    finally:
        SQUEEZES.pop("test-still")
    assert result.record["still_squeeze"] is True
    arrays = result.log.arrays(result.tare_counts)
    squeezed = np.asarray(arrays["phase"]) == 3
    assert squeezed.sum() == StillSqueeze.steps
    np.testing.assert_array_equal(np.asarray(arrays["q_command"])[squeezed][-1], HAND_OPEN)
    with pytest.raises(InputError, match="--squeeze must be one of"):
        EpisodeConfig(squeeze=SqueezeConfig(mode="test-still")).validate()


def test_episodes_repeat_exactly(hold_registered):
    a, b = _episode("test-hold", seed=3), _episode("test-hold", seed=3)
    for key, value in a.log.arrays(a.tare_counts).items():
        np.testing.assert_array_equal(value, b.log.arrays(b.tare_counts)[key])
    assert a.record["object_final_position"] == b.record["object_final_position"]


@pytest.mark.parametrize("grip", ["balanced"])
def test_the_torque_grips_run_on_the_joint_pd_and_repeat_exactly(hold_registered, grip):
    a = _episode("test-hold", {"steps": 25}, seed=2, squeeze=grip)
    b = _episode("test-hold", {"steps": 25}, seed=2, squeeze=grip)
    assert a.record["status"] in ("dropped", "lift_unreachable")
    arrays = a.log.arrays(a.tare_counts)
    squeezed = np.asarray(arrays["phase"]) == 3
    # the hand, gripping nothing, is pulled together: its joints leave the preshape
    assert np.abs(np.asarray(arrays["q_measured"])[squeezed][-1] - HAND_OPEN).max() > 0.01
    for key, value in arrays.items():
        np.testing.assert_array_equal(value, b.log.arrays(b.tare_counts)[key])


def test_unknown_controllers_and_options_are_input_errors(hold_registered):
    with pytest.raises(InputError, match="unknown controller 'b9'"):
        EpisodeConfig(controller="b9").validate()
    with pytest.raises(InputError, match="unknown controller option"):
        EpisodeConfig(controller="test-hold", controller_options={"gamma": 1}).validate()
    assert get_controller("ours").needs_sdf and get_controller("ours").hc_default
    assert not any(get_controller(n).hc_default for n in ("b1", "b2", "b5"))


def test_logged_object_poses_equal_the_per_step_conversion():
    """The log's object_pose rows, converted in one batch, are exactly what converting
    ``pose_world_obj`` at every step gives (here for a box tumbling onto the table)."""
    from scipy.spatial.transform import Rotation

    from stages.episode.state import ObjectPoseTrace
    from stages.io.episode import EpisodeLog
    from stages.objects.registry import get_object
    from stages.sim.world import World

    with World(robot=None) as world:
        spawned = world.spawn_object(get_object("ycb-like", "cheezeit"), yaw=0.4)
        spawned.reset_pose(spawned.pose_world_obj() @ _tilted(0.1, 0.2, 0.05))
        trace, log, expected = ObjectPoseTrace(spawned), EpisodeLog(), []
        for _ in range(60):
            world.physics_step()
            trace.sample()
            log.append(0.0, "hold", HAND_OPEN, HAND_OPEN, ARM_HOME, np.zeros(4), [0] * 4, [0] * 7)
            T = spawned.pose_world_obj()
            expected.append(np.concatenate([T[:3, 3], Rotation.from_matrix(T[:3, :3]).as_quat()]))
        trace.fill(log)
    poses = log.arrays(np.zeros(4))["object_pose"]
    assert np.ptp(poses[:, 2]) > 0.01  # it moved
    np.testing.assert_array_equal(poses, np.array(expected))


def _tilted(x: float, y: float, dz: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([x, y, 0.0]).as_matrix()
    T[2, 3] = dz
    return T
