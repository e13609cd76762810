"""The ycb-like set: names, masses and sizes against the reference table, settling, frames."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from stages.errors import InputError
from stages.geometry.rigid import from_matrix, to_matrix, yaw_quaternion
from stages.objects import DEFAULT_CONTACT, ContactParams, get_object, load_object_set
from stages.objects.chain import ChainObject
from stages.objects.spec import SHAPES
from stages.objects.ycb_like import _BUILDERS, ycb_like_object

# Independent copy of shared/reference/biotac_ycb_contact_facts.md §2 (YCB list [S11]):
# name -> (listed dimensions in mm, mass in g, category). Cylinders, cups, bowl: D x H.
REFERENCE = {
    "pitcher": ((108, 235), 178, "tall"),
    "soft_scrub": ((250, 98, 65), 1131, "tall"),
    "pringles": ((75, 250), 205, "tall"),
    "wooden_block": ((85, 85, 200), 729, "tall"),
    "cheezeit": ((60, 158, 210), 411, "tall"),
    "master_chef": ((102, 139), 414, "tall"),
    "domino": ((38, 89, 175), 514, "tall"),
    "mustard": ((50, 85, 175), 603, "tall"),
    "bowl": ((159, 53), 147, "low_profile"),
    "red_cup": ((85, 72), 28, "low_profile"),  # 065-g (colour mapping is an ESTIMATE)
    "yellow_cup": ((70, 66), 19, "low_profile"),  # 065-d
    "squishy_brick": ((50, 75, 50), 28, "low_profile"),
    "rubiks_cube": ((57, 57, 57), 94, "low_profile"),
    "tuna_can": ((85, 33), 171, "low_profile"),
    "jello_red": ((28, 85, 73), 97, "low_profile"),
    "spam": ((50, 97, 82), 370, "low_profile"),
    "jello_brown": ((35, 110, 89), 187, "low_profile"),
    "chain": (None, 100, "low_profile"),  # listing ambiguous; see the spec's estimates
}
NAMES = list(REFERENCE)
ROUND = {"pitcher", "pringles", "master_chef", "bowl", "red_cup", "yellow_cup", "tuna_can"}
SIZE_TOL = 0.003  # m
SETTLE_S = 1.5


def expected_extents_mm(name: str) -> np.ndarray | None:
    """Sorted expected bounding-box extents (mm) of the upright object, from the YCB listing."""
    dims, _, _ = REFERENCE[name]
    if dims is None:
        return None
    if name == "pitcher":  # D x H body plus the 40 mm handle reach along x (spec estimate)
        return np.sort([dims[0] + 40.0, dims[0], dims[1]])
    if name in ROUND:
        return np.sort([dims[0], dims[0], dims[1]])
    return np.sort(dims)


def test_names_order_and_categories():
    names = load_object_set("ycb-like")
    assert names == NAMES
    assert sum(REFERENCE[n][2] == "tall" for n in names) == 8
    for name in names:
        model = get_object("ycb-like", name)
        assert model.category == REFERENCE[name][2]
        assert model.set_name == "ycb-like"
        assert name.isidentifier() and name == name.lower()  # CLI-friendly slug
    assert get_object("ycb-like", "master chef").name == "master_chef"
    assert get_object("ycb-like", "Rubik's cube").name == "rubiks_cube"
    assert get_object("ycb-like", "soft-scrub").display_name == "soft scrub"
    assert get_object("ycb-like", "YcbMustardBottle").name == "mustard"


def test_unknown_object_is_one_line_input_error():
    with pytest.raises(InputError) as err:
        get_object("ycb-like", "teapot")
    assert "teapot" in str(err.value) and "\n" not in str(err.value)


def test_every_shape_kind_has_a_builder():
    assert set(_BUILDERS) == set(SHAPES)


@pytest.mark.parametrize("name", NAMES)
def test_mass_matches_reference_and_pybullet(name, world):
    model = ycb_like_object(name)
    assert model.mass == pytest.approx(REFERENCE[name][1] * 1e-3, abs=1e-9)
    spawned = model.spawn(world, model.resting_position(), visual=False)
    total = sum(p.getDynamicsInfo(b, -1, physicsClientId=world)[0] for b in spawned.body_ids)
    assert total == pytest.approx(model.mass, rel=1e-9)
    assert model.mass_properties.mass == pytest.approx(model.mass, rel=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_surface_is_closed_and_matches_geometry(name, world):
    model = ycb_like_object(name)
    mesh = model.surface_mesh()
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0.0
    # the surface and the collision pieces span the same box (cup walls: polygon corners < 1 mm)
    assert np.abs(mesh.bounds - model.collision_bounds).max() < 1e-3
    position = np.array([0.3, -0.2, 0.1])
    spawned = model.spawn(world, position, visual=False)
    surface_world = mesh.bounds + position
    assert np.abs(spawned.bounds_world() - surface_world).max() < 1e-3
    aabb = spawned.aabb_pybullet()
    # PyBullet's AABB: tight (<= 2 mm, its margins) when the principal axes are the object axes,
    # otherwise a conservative box around the rotated local box (see stages.objects.model)
    if np.allclose(model.mass_properties.principal()[1], np.eye(3)):
        assert np.abs(aabb - surface_world).max() < 2e-3
    else:
        assert np.all(aabb[0] <= surface_world[0] + 1e-4)
        assert np.all(aabb[1] >= surface_world[1] - 1e-4)


@pytest.mark.parametrize("time_step", [1.0 / 240.0, 1.0 / 300.0])
@pytest.mark.parametrize("name", NAMES)
def test_settles_on_plane_with_ycb_size(name, time_step, make_world, simulate):
    """Spawned 1 mm above a plane and simulated 1.5 s: it comes to rest where it was put, in its
    upright pose, with the YCB bounding box."""
    cid = make_world(time_step)
    model = ycb_like_object(name)
    spawned = model.spawn(cid, model.resting_position((0.1, 0.05)), yaw=0.0, visual=False)
    start = [spawned.T_world_com(i) for i in range(len(spawned.body_ids))]
    simulate(cid, SETTLE_S, time_step)
    end = [spawned.T_world_com(i) for i in range(len(spawned.body_ids))]
    pairs = list(zip(start, end, strict=True))
    moves = np.array([np.linalg.norm(b[:3, 3] - a[:3, 3]) for a, b in pairs])
    xy_moves = np.array([np.linalg.norm(b[:2, 3] - a[:2, 3]) for a, b in pairs])
    if isinstance(model, ChainObject):  # capsules may roll about their axis: check the axis
        tilt = max(math.degrees(math.asin(min(1.0, abs(b[2, 0])))) for b in end)
    else:
        tilt = max(
            math.degrees(math.acos(np.clip(a[:3, 2] @ b[:3, 2], -1.0, 1.0))) for a, b in pairs
        )
    bounds = spawned.bounds_world()
    assert np.all(np.isfinite(bounds))
    assert bounds[0, 2] > -2e-3  # did not sink into or fall through the plane
    assert moves.max() < 5e-3, f"moved {moves.max() * 1e3:.1f} mm"
    assert xy_moves.max() < 3e-3
    assert tilt < 3.0
    assert spawned.speed() < 5e-3
    extents_mm = np.sort(bounds[1] - bounds[0]) * 1e3
    expected = expected_extents_mm(name)
    if expected is None:  # the chain: its design layout, 8 mm tall
        expected = np.sort(model.extents) * 1e3
        assert extents_mm[0] == pytest.approx(8.0, abs=0.5)
    np.testing.assert_allclose(extents_mm, expected, atol=SIZE_TOL * 1e3)


def test_object_pose_accounts_for_centre_of_mass(world):
    """PyBullet's base pose is the inertial frame; the handle converts both ways."""
    model = ycb_like_object("pitcher")
    com = model.mass_properties.com_obj
    assert com[0] > 3e-3  # the handle pulls the centre of mass towards +x
    assert abs(com[1]) < 1e-6
    T_world_obj = to_matrix((0.4, -0.1, 0.2), yaw_quaternion(0.7))
    position, quaternion = from_matrix(T_world_obj)
    spawned = model.spawn(world, position, orientation_xyzw=quaternion)
    np.testing.assert_allclose(spawned.pose_world_obj(), T_world_obj, atol=1e-6)
    base_pos, base_quat = p.getBasePositionAndOrientation(spawned.body_id, physicsClientId=world)
    np.testing.assert_allclose(
        to_matrix(base_pos, base_quat), T_world_obj @ model.T_obj_com, atol=1e-6
    )
    np.testing.assert_allclose(model.T_com_obj @ model.T_obj_com, np.eye(4), atol=1e-12)
    # PyBullet holds the geometry-derived principal inertia and inertial frame
    info = p.getDynamicsInfo(spawned.body_id, -1, physicsClientId=world)
    moments, _ = model.mass_properties.principal()
    np.testing.assert_allclose(info[2], moments, rtol=1e-6)
    np.testing.assert_allclose(info[3], com, atol=1e-7)
    T_new = to_matrix((-0.2, 0.3, 0.5), yaw_quaternion(-1.2))
    spawned.reset_pose(T_new)
    np.testing.assert_allclose(spawned.pose_world_obj(), T_new, atol=1e-6)


def test_inertia_comes_from_geometry(world):
    model = ycb_like_object("wooden_block")
    spawned = model.spawn(world, model.resting_position())
    info = p.getDynamicsInfo(spawned.body_id, -1, physicsClientId=world)
    m, (a, b, c) = 0.729, (0.085, 0.085, 0.200)
    np.testing.assert_allclose(
        info[2],
        [m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12],
        rtol=1e-6,
    )
    np.testing.assert_allclose(info[3], [0.0, 0.0, 0.1], atol=1e-9)  # centre of the box
    # a thin cup's inertia is that of a shell, far below a solid of the same mass and size
    cup = ycb_like_object("red_cup").mass_properties.inertia_obj
    solid = 0.028 * (3 * 0.0425**2 + 0.072**2) / 12
    assert cup[0, 0] > 1.2 * solid


def test_contact_settings_come_from_the_physics_config(world):
    """Without ``contact`` a model spawns with its contact under the default SimConfig (the foam
    brick's softened override); an explicit ``contact`` is applied as given."""
    brick = ycb_like_object("squishy_brick")
    assert not hasattr(brick, "contact")  # the model owns no friction values
    spawned = brick.spawn(world, brick.resting_position())
    info = p.getDynamicsInfo(spawned.body_id, -1, physicsClientId=world)
    assert info[1] == pytest.approx(DEFAULT_CONTACT.lateral_friction)
    assert info[6] == pytest.approx(0.001) and info[7] == pytest.approx(0.001)
    assert info[9] == pytest.approx(3.0e3)  # contact stiffness, N/m
    assert info[8] == pytest.approx(2.0 * math.sqrt(3.0e3 * 0.028))  # critically damped
    can = ycb_like_object("tuna_can")
    can_info = p.getDynamicsInfo(can.spawn(world, (0.5, 0, 0.1)).body_id, -1, physicsClientId=world)
    assert can_info[1] == pytest.approx(1.0) and can_info[9] < 0.0  # rigid contact
    explicit = ContactParams(lateral_friction=0.4, contact_stiffness=1e4, contact_damping=50.0)
    spawned = brick.spawn(world, (0.3, 0.3, 0.1), contact=explicit)
    info = p.getDynamicsInfo(spawned.body_id, -1, physicsClientId=world)
    assert (info[1], info[9], info[8]) == (0.4, 1e4, 50.0)
    chain = ycb_like_object("chain").spawn(world, (0.8, 0, 0.1), contact=explicit, visual=False)
    for body in chain.body_ids:
        assert p.getDynamicsInfo(body, -1, physicsClientId=world)[1] == 0.4


def test_chain_is_linked_capsules(world, simulate):
    chain = ycb_like_object("chain")
    assert isinstance(chain, ChainObject)
    spawned = chain.spawn(world, chain.resting_position((0.2, 0.0)), yaw=0.4, visual=False)
    assert len(spawned.body_ids) == 36 and len(spawned.constraint_ids) == 35
    layout = chain.layout
    assert layout.links * layout.pitch == pytest.approx(1.296)

    def joint_gap() -> float:
        gaps = []
        for k in range(35):
            end = spawned.T_world_com(k) @ np.array([0.5 * layout.pitch, 0, 0, 1])
            start = spawned.T_world_com(k + 1) @ np.array([-0.5 * layout.pitch, 0, 0, 1])
            gaps.append(np.linalg.norm(end - start))
        return max(gaps)

    assert joint_gap() < 1e-6
    simulate(world, 1.0)
    assert joint_gap() < 5e-4
    # lift the first link 10 cm by a constraint: the next links follow, hanging from it
    start = spawned.T_world_com(0)[:3, 3]
    grip = p.createConstraint(
        spawned.body_ids[0],
        -1,
        -1,
        -1,
        p.JOINT_FIXED,
        [0, 0, 0],
        [0, 0, 0],
        start.tolist(),
        physicsClientId=world,
    )
    for k in range(1, 241):
        target = start + np.array([0.0, 0.0, 0.1 * min(1.0, k / 120)])
        p.changeConstraint(grip, target.tolist(), maxForce=50, physicsClientId=world)
        p.stepSimulation(physicsClientId=world)
    z = np.array([spawned.T_world_com(k)[2, 3] for k in range(36)])
    assert z[0] == pytest.approx(start[2] + 0.1, abs=2e-3)
    assert z[1] > 0.07 and np.all(np.diff(z[:3]) < 0.0)
    assert (z > 0.01).sum() >= 3 and joint_gap() < 2e-3
