"""Both engines' worlds implement :class:`stages.sim.protocol.SimWorld`: the type checker
(``make lint``'s mypy, configured in pyproject.toml) fails a world that drifts from it, and
each world has every member at run time with the protocol's parameters."""

from __future__ import annotations

import inspect
from pathlib import Path

import pytest

from stages.sim.config import SimConfig
from stages.sim.mujoco_world import MujocoWorld
from stages.sim.protocol import SimWorld
from stages.sim.world import World

ROOT = Path(__file__).resolve().parents[2]
PYPROJECT = ROOT / "pyproject.toml"

PLANTED = {
    "missing_member": """
from stages.sim.protocol import SimWorld
from stages.sim.world import World


class Forgetful(World):
    command_torques = None  # type: ignore[assignment]


def _conforms(world: Forgetful) -> SimWorld:
    return world
""",
    "wrong_signature": """
from stages.sim.protocol import SimWorld
from stages.sim.world import World


class Drifted(World):
    def command_torques(self, q_hand: object) -> None:  # type: ignore[override]
        pass


def _conforms(world: Drifted) -> SimWorld:
    return world
""",
    "not_a_world": """
from stages.sim.protocol import SimWorld


class Table:
    def physics_step(self) -> None:
        pass


world: SimWorld = Table()
""",
}


def _mypy(*args: str) -> tuple[str, int]:
    """mypy's report and exit status with the project's config (and its cache, in the repo)."""
    from mypy import api

    out, err, status = api.run(["--config-file", str(PYPROJECT), *args])
    return out + err, status


@pytest.mark.parametrize("case", sorted(PLANTED))
def test_mypy_rejects_a_world_that_breaks_the_protocol(case, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    planted = tmp_path / f"planted_{case}.py"
    planted.write_text(PLANTED[case], encoding="utf-8")
    report, status = _mypy(str(planted))
    assert status == 1, report
    assert f"{planted.name}:" in report and "SimWorld" in report, report


@pytest.mark.slow
def test_mypy_passes_on_the_sim_and_episode_packages(monkeypatch):
    monkeypatch.chdir(ROOT)
    report, status = _mypy()  # the config's files: stages/sim, stages/episode
    assert status == 0, report


def _protocol_members() -> list[str]:
    """The protocol's public members and its context-manager methods."""
    return sorted(
        name
        for name in vars(SimWorld)
        if not name.startswith("_") or name in ("__enter__", "__exit__")
    )


def test_the_protocol_lists_the_worlds_interface():
    members = _protocol_members()
    assert {"command_positions", "command_torques", "contact_points"} <= set(members)
    assert "command" not in members  # the overloaded call is not part of it


@pytest.mark.parametrize("make", [World, MujocoWorld], ids=["pybullet", "mujoco"])
def test_each_world_has_every_protocol_member(make):
    with make(SimConfig(), robot="hand") as world:
        for name in _protocol_members():
            assert hasattr(world, name), f"{type(world).__name__} lacks {name}"
            wanted = inspect.getattr_static(SimWorld, name)
            if isinstance(wanted, property):
                assert not callable(inspect.getattr_static(type(world), name, None)), name
                continue
            got = inspect.signature(getattr(world, name))
            expected = inspect.signature(getattr(SimWorld, name))
            params = list(expected.parameters.values())[1:]  # without self
            assert [(p.name, p.kind, p.default) for p in got.parameters.values()] == [
                (p.name, p.kind, p.default) for p in params
            ], f"{type(world).__name__}.{name}{got} is not SimWorld.{name}{expected}"
