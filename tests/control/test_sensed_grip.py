"""The sensed grip on real physics: a 0.1 kg box pinched by the thumb against the index and
middle fingers of the hand alone (PyBullet), held up by a pin while the grip ramps in on the
contacts the skins sense (with the BioTac's location noise), then let go: the grip's forces
hold it for 1.5 s; with no grip torques it falls. The forces are small against the caps, and
the integral law brings each skin's reported force to its target."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
import torch

from stages.control.centroid_grip import CentroidGrip
from stages.control.sensed_grip import SensedGrip, object_mass_bound
from stages.control.squeeze import SqueezeConfig
from stages.sim.contact_sensing import SensedContacts, sense_contacts, simulated_contacts
from stages.sim.world import World

RATE = 100.0
CAP = 0.7
MASS = 0.1  # kg
# a pinch found on the hand's kinematics: the thumb's pad across from the index's and middle's
Q_PINCH = np.array(
    [-0.076, 0.017, 0.886, 0.553, 0.177, 0.27, 0.31, 1.12, 0.0, 0.3, 0.3, 0.3]
    + [1.434, 0.249, 0.801, 0.218]
)
GRIPPING = np.array([True, True, False, True])
SKINS = ("index_biotac_skin", "middle_biotac_skin", "ring_biotac_skin", "thumb_biotac_skin")


@pytest.fixture(scope="module")
def kinematics():
    from stages.robot.kinematics import HandKinematics

    torch.set_num_threads(1)
    return HandKinematics()


def _pinch_pose(kinematics):
    """The palm's world pose (4, 4) that lays the thumb-to-fingers axis along world x (gravity
    tangential to every pad), the box's centre (3,) palm and its half extents (3,) m."""
    tips = kinematics.fingertips(torch.as_tensor(Q_PINCH)).points[0].numpy()
    fingers = 0.5 * (tips[0] + tips[1])
    axis = tips[3] - fingers
    gap = float(np.linalg.norm(axis))
    ex = axis / gap
    ey = np.cross([0.0, 0.0, 1.0], ex)
    ey /= np.linalg.norm(ey)
    T = np.eye(4)
    T[:3, :3] = np.stack([ex, ey, np.cross(ex, ey)])  # world rows in the palm frame
    T[:3, 3] = [0.0, 0.0, 0.5]
    half = np.array([gap / 2 - 0.008, 0.025, 0.025])  # 8 mm short of each pad: closed on
    return T, 0.5 * (fingers + tips[3]), half


def _run(kinematics, grip_on: bool, noise_seed: int = 0):
    """The box pinned at the pinch, the fingers closed onto it (the centroid grip at 1 N),
    the sensed grip switched on and ramped in, the pin's strength ramped to zero over 0.3 s and
    the pin removed, then 1.5 s held. Returns (grip, drop m, reported forces after the ramp
    (4,) N, at the end (4,) N, true normal forces at the end (4,) N, touching at the end)."""
    from stages.objects.contact import apply_contact

    T, centre_palm, half = _pinch_pose(kinematics)
    centre = T[:3, :3] @ centre_palm + T[:3, 3]
    with World(robot="hand", T_world_palm=T) as world:
        c = world.client
        world.reset_joints(Q_PINCH)
        world.tactile.set_tare(np.array([world.control_step() for _ in range(20)]))
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
        box = p.createMultiBody(MASS, shape, -1, centre.tolist(), physicsClientId=c)
        apply_contact(world.config.object_contact.default, c, box, -1)
        pin = p.createConstraint(
            box, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0], centre.tolist(),
            physicsClientId=c,
        )  # fmt: skip
        world.use_hand_joint_pd()
        gains = world.hand_pd_gains()
        close_cfg = SqueezeConfig(mode="balanced", force=1.0)
        q0 = world.hand_joint_positions()
        close = CentroidGrip(q0, GRIPPING, np.zeros(16), RATE, close_cfg, kinematics, CAP, gains)
        for k in range(1, 61):
            world.command_torques(*close.command(k, world.hand_joint_positions()))
            world.control_step()
        T_palm_world = np.linalg.inv(T)
        true = simulated_contacts(world, [box])
        sensed = sense_contacts(true, np.random.default_rng(noise_seed)).in_frame(
            T_palm_world, "palm"
        )
        cfg = SqueezeConfig(mode="sensed")
        q_switch = world.hand_joint_positions()
        grip = SensedGrip(
            q_switch,
            sensed,
            close.command(61, q_switch)[1],
            RATE,
            cfg,
            kinematics,
            CAP,
            gains,
            gravity_palm=T_palm_world[:3, :3] @ [0.0, 0.0, -1.0],
            mass_bound=object_mass_bound(float(np.prod(2 * half)), cfg),
            centre_palm=centre_palm,
        )
        biotac = world.tactile.config
        per_count = biotac.pascal_per_count / biotac.gain_pa_per_newton
        raw = world.control_step()
        step = 0

        def tick() -> None:
            nonlocal raw, step
            step += 1
            reported = np.clip(world.tactile.tared(raw), 0.0, None) * per_count
            q, torque, gains_now = grip.command(step, world.hand_joint_positions(), reported)
            if not grip_on:
                torque = np.zeros(16)
            world.command_torques(q, torque, gains_now)
            raw = world.control_step()

        for _ in range(grip.ramp_steps):
            tick()
        after_ramp = np.clip(world.tactile.tared(raw), 0.0, None) * per_count
        z0 = p.getBasePositionAndOrientation(box, physicsClientId=c)[0][2]
        for j in range(30):  # the pin lets go over 0.3 s
            p.changeConstraint(pin, maxForce=50.0 * (1 - (j + 1) / 30), physicsClientId=c)
            tick()
        p.removeConstraint(pin, physicsClientId=c)
        for _ in range(150):
            tick()
        z1 = p.getBasePositionAndOrientation(box, physicsClientId=c)[0][2]
        end = np.clip(world.tactile.tared(raw), 0.0, None) * per_count
        normal = np.array(
            [sum(h.normal_force for h in world.contact_points([box], link=s)) for s in SKINS]
        )
        touching = simulated_contacts(world, [box]).touching
    return grip, z0 - z1, after_ramp, end, normal, touching


@pytest.fixture(scope="module")
def held(kinematics):
    return _run(kinematics, grip_on=True)


def test_the_grip_holds_the_box_against_gravity_alone(held):
    grip, drop, _, _, _, touching = held
    assert grip.record()["feasible"] and grip.fallback is None
    assert abs(drop) < 0.005  # m, over 1.8 s without the pin
    assert touching[GRIPPING].all()


def test_without_the_grip_torques_the_box_falls(kinematics):
    _, drop, _, _, _, _ = _run(kinematics, grip_on=False)
    assert drop > 0.03


def test_the_holding_forces_are_far_below_the_caps_and_the_squeeze_fits_them(held):
    grip = held[0]
    record = grip.record()
    assert not record["strength_limited"] and record["scale"] == 1.0
    assert grip.holding.largest < 2.0  # N, for a ~0.12 kg bound (2 N: ~0.1 N*m)
    assert record["friction_used"] == pytest.approx(0.8 / 2.0)
    # the internal squeeze on top: mean normal `force` N unless a joint reaches the margin
    assert record["internal_scale"] > 0
    _, torque, _ = grip._forces(grip.q_hold, 1.0)
    assert np.abs(torque).max() <= grip.config.cap_margin * CAP + 1e-9
    # the internal forces add nothing: the forces' sum is the weight they hold
    forces = np.array([f for f in record["forces_n"] if f is not None])
    weight = record["mass_bound_kg"] * 9.81
    assert np.linalg.norm(forces.sum(axis=0)) == pytest.approx(weight, rel=1e-6)


def test_the_regulation_brings_the_reported_forces_to_their_targets(held):
    grip, _, after_ramp, end, normal, _ = held
    target = grip.target_normal[GRIPPING]
    before = np.abs(after_ramp[GRIPPING] - target)
    after = np.abs(end[GRIPPING] - target)
    assert after.max() < 0.05 * target.max() + 0.02  # N
    assert after.sum() < before.sum()
    np.testing.assert_allclose(normal[GRIPPING], target, rtol=0.1, atol=0.05)


def _synthetic(kinematics, rate=RATE):
    """A grip on a synthetic pinch between the index's and the thumb's fingertip points."""
    tips = kinematics.fingertips(torch.as_tensor(Q_PINCH))
    points = tips.points[0].numpy()
    touching = np.array([True, False, False, True])
    axis = points[3] - points[0]
    axis /= np.linalg.norm(axis)
    inward = np.full((4, 3), np.nan)
    inward[0], inward[3] = axis, -axis
    pts = np.where(touching[:, None], points, np.nan)
    sensed = SensedContacts(touching, pts, inward, "palm")
    down = np.cross(axis, [1.0, 0.0, 0.0])
    down /= np.linalg.norm(down)  # gravity across the pinch axis
    gains = (np.full(16, 0.5), np.full(16, 0.0125))
    return SensedGrip(
        Q_PINCH,
        sensed,
        np.zeros(16),
        rate,
        SqueezeConfig(mode="sensed"),
        kinematics,
        CAP,
        gains,
        gravity_palm=down,
        mass_bound=0.1,
        centre_palm=0.5 * (points[0] + points[3]),
    )


def test_the_integral_law_on_a_weak_finger_and_no_wind_up(kinematics):
    grip = _synthetic(kinematics)
    target = grip.target_normal.copy()
    holding = grip.holding.normal
    pinch = 0.1 * 9.81 / (2 * 0.4)  # N, a pinch: mg / (2 mu'), up to the pyramid's inscription
    assert pinch - 1e-9 <= holding[0] <= pinch / np.cos(np.pi / 8) + 1e-9
    assert target[3] == pytest.approx(target[0], rel=1e-6)
    assert target[0] > holding[0]  # the internal squeeze on top of the holding forces
    # a plant whose skins report 90 % of the commanded normal force: the law raises the command
    # by 1/0.9 (within the ceiling: the full cap over the cap margin the grip was sized to)
    for k in range(1, grip.steps + 400):
        reported = 0.9 * grip.gain * target
        grip.command(k, Q_PINCH, reported)
    np.testing.assert_allclose((0.9 * grip.gain * target)[[0, 3]], target[[0, 3]], rtol=0.02)
    # a skin that feels nothing: its integral stands still
    still = _synthetic(kinematics)
    for k in range(1, still.steps + 50):
        still.command(k, Q_PINCH, np.zeros(4))
    np.testing.assert_array_equal(still.gain, np.ones(4))


def test_the_mass_bound_is_the_volume_at_density_capped_by_the_payload():
    cfg = SqueezeConfig(mode="sensed")
    assert object_mass_bound(1e-4, cfg) == pytest.approx(0.1)  # 100 cm^3 of water
    assert object_mass_bound(0.01, cfg) == cfg.payload
    assert object_mass_bound(float("nan"), cfg) == cfg.payload
    assert cfg.torque_grip and not cfg.needs_sdf


def test_the_sensed_contacts_noise_follows_the_worlds_seed():
    """Episodes with different seeds draw different location noise (one fixed stream for every
    episode would correlate their errors), the same seed the same, and the stream is not the
    skins' pressure-noise stream of the same world."""
    from stages.control.squeezes import sensing_rng

    def draws(seed):
        return sensing_rng(seed).normal(size=8)

    assert np.array_equal(draws(3), draws(3))
    assert not np.allclose(draws(3), draws(4))
    assert not np.allclose(draws(3), np.random.default_rng(3).normal(size=8))
    with World(robot=None, seed=5) as world:
        assert world.seed == 5
