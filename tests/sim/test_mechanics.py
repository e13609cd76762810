"""The physics config's skin contact against answers known on paper (Coulomb friction, the
soft-finger torsional limit, creep), on the two-pad pinch rig :mod:`stages.sim.pinch_rig`, in
both engines (the same tests for PyBullet and MuJoCo, issue 14 item 8)."""

from dataclasses import replace

import pytest

from stages.sim.config import SimConfig
from stages.sim.pinch_rig import pair_friction, pinch

G = 9.81


ENGINES = pytest.mark.parametrize("engine", ["pybullet", "mujoco"])


def _config(skin_friction: float = 0.8, engine: str = "pybullet") -> SimConfig:
    cfg = replace(SimConfig(), engine=engine)
    return replace(
        cfg, robot_contact=replace(cfg.robot_contact, skin_lateral_friction=skin_friction)
    )


def test_pair_friction_is_bullets_combination():
    mu, s = pair_friction(SimConfig())
    assert mu == pytest.approx(0.8 * 1.0)
    assert s == pytest.approx(0.003 * 1.0 + 0.001 * 0.8)


@ENGINES
@pytest.mark.parametrize("mass", [0.1, 0.4])
@pytest.mark.parametrize("skin_friction", [0.5, 0.8])
def test_pinch_holds_at_coulomb_and_slips_20_percent_below(mass, skin_friction, engine):
    cfg = _config(skin_friction, engine)
    mu, _ = pair_friction(cfg)
    at_limit = mass * G / (2 * mu)  # N per pad where mu * 2N = m g
    held = pinch(mass, 1.05 * at_limit, cfg)
    assert held.held, held
    # MuJoCo's soft contact reports up to 2.2 % more than the pads' push at the last step
    tolerance = 0.02 if engine == "pybullet" else 0.04
    assert sum(held.normal_force_n) == pytest.approx(2 * 1.05 * at_limit, rel=tolerance)
    slipped = pinch(mass, 0.8 * at_limit, cfg)
    assert slipped.drop_m > 0.05, slipped


@ENGINES
@pytest.mark.parametrize("mass", [0.1, 0.3])
def test_point_pad_turns_once_gravity_torque_exceeds_the_torsional_limit(mass, engine):
    """A rod pinched at its middle by two point pads, its centre of mass d off the pinch axis:
    it stays while m g d < 2 s N and turns above (the lateral friction has a margin of 3)."""
    cfg = _config(engine=engine)
    mu, s = pair_friction(cfg)
    normal = 3 * mass * G / (2 * mu)
    limit_offset = 2 * s * normal / (mass * G)  # m, where m g d = 2 s N
    rod = (0.02, 0.2, 0.02)
    below = pinch(mass, normal, cfg, pad="tip", box_size=rod, com_offset=0.8 * limit_offset)
    assert below.held, below
    above = pinch(mass, normal, cfg, pad="tip", box_size=rod, com_offset=1.25 * limit_offset)
    assert above.turn_deg > 20.0, above


@ENGINES
def test_skin_pad_resists_at_least_a_point_pads_torque(engine):
    """The skin's capsule touches along a line, so it holds at least what a point pad holds."""
    cfg = _config(engine=engine)
    mu, s = pair_friction(cfg)
    mass = 0.2
    normal = 3 * mass * G / (2 * mu)
    offset = 0.8 * 2 * s * normal / (mass * G)
    result = pinch(mass, normal, cfg, pad="skin", box_size=(0.02, 0.2, 0.02), com_offset=offset)
    assert result.held, result


@ENGINES
def test_held_box_creeps_less_than_2_mm_over_5_s(engine):
    cfg = _config(engine=engine)
    mu, _ = pair_friction(cfg)
    mass = 0.35
    result = pinch(mass, 1.5 * mass * G / (2 * mu), cfg, hold_time=5.0, creep_window=5.0)
    assert result.creep_m < 0.002, result
    assert result.held, result


def test_a_compliant_skin_is_applied_and_still_obeys_coulomb():
    """skin_contact_stiffness / _damping reach every skin link; the pinch still holds at 1.05
    and slips at 0.8 of the Coulomb limit (the spring changes the normal force's path only)."""
    import pybullet as p

    from stages.robot.description import SKIN_LINKS
    from stages.sim.world import World

    cfg = SimConfig()
    soft = replace(
        cfg,
        robot_contact=replace(
            cfg.robot_contact, skin_contact_stiffness=6000.0, skin_contact_damping=30.0
        ),
    )
    with World(soft, robot="hand") as world:
        link = world.link_index[SKIN_LINKS[0]]
        info = p.getDynamicsInfo(world.robot, link, physicsClientId=world.client)
        assert info[9] == pytest.approx(6000.0) and info[8] == pytest.approx(30.0)
    mu, _ = pair_friction(soft)
    mass = 0.3
    at_limit = mass * G / (2 * mu)
    assert pinch(mass, 1.05 * at_limit, soft).held
    assert pinch(mass, 0.8 * at_limit, soft).drop_m > 0.05
