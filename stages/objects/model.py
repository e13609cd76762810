"""The common object interface: :class:`ObjectModel`, its rigid form, and spawned handles.

Frames (ARCHITECTURE §3 naming, ``T_a_b`` = pose of frame b in frame a):

- the *object frame* (``obj``) is the frame of :meth:`ObjectModel.surface_mesh`. For objects built
  from primitives its origin is the centre of the bottom face in the upright rest pose, +z up;
  for mesh files it is the file's (URDF link) frame.
- the *base frame* (``com``) is what PyBullet reports and resets for a body: origin at the centre
  of mass, axes along the principal axes of inertia. ``ObjectModel.T_obj_com`` converts; never
  use a PyBullet base pose as the object pose.

PyBullet's ``getAABB`` of a compound body is the world box around the compound's local box in the
base frame, so it is loose whenever the principal axes are rotated against the geometry (e.g. the
pitcher, whose handle tilts them). :meth:`SpawnedObject.bounds_world` is exact instead.
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p
import trimesh

from stages.geometry.rigid import from_matrix, invert, to_matrix, yaw_quaternion
from stages.objects.contact import ContactParams, apply_contact, default_contact
from stages.objects.mass import MassProperties
from stages.objects.parts import Part, parts_bounds
from stages.objects.urdf import body_urdf, load_body, write_body_urdf

log = logging.getLogger(__name__)

CATEGORIES = ("tall", "low_profile")
"""Paper's object categories (ARCHITECTURE §6): tall, and low profile (< 10 cm tall)."""


BALL_TOLERANCE = 0.05
"""Share by which a ball's hull radii may spread about their mean."""
BALL_FILL = 0.85
"""Share of the ball of its mean radius a ball's hull must fill (a faceted mesh fills less:
an icosphere of 1 / 2 subdivisions 87 / 97 %; a cube 37 %, a cylinder as tall as wide 52 %)."""


@dataclass(frozen=True, eq=False)
class SpawnedObject:
    """An object living in one PyBullet client.

    ``body_id`` is the main body (the only one for rigid objects; the first link of the chain);
    ``body_ids`` are all bodies the object is made of (query contacts against all of them) and
    ``constraint_ids`` the constraints joining them. ``T_obj_com[i]`` is the base frame of
    ``body_ids[i]`` in the object frame at rest, and ``hull_com[i]`` (N_i, 3) points in that base
    frame whose convex hull is the body's collision geometry (for exact world bounds).
    """

    name: str
    client_id: int
    body_id: int
    body_ids: tuple[int, ...]
    constraint_ids: tuple[int, ...]
    T_obj_com: tuple[np.ndarray, ...] = field(repr=False)
    hull_com: tuple[np.ndarray, ...] = field(repr=False)

    @property
    def rolls(self) -> bool:
        """Whether the object is a ball: one body whose collision hull's points lie within
        :data:`BALL_TOLERANCE` of one radius r around its centre of mass and whose hull fills
        :data:`BALL_FILL` of the ball of radius r (a cube's eight corners are equidistant
        too, but its hull fills 37 % of the ball). A ball has no upright to be knocked from
        (its tilt is no evidence of a push)."""
        if len(self.hull_com) != 1 or len(self.hull_com[0]) < 4:
            return False
        from scipy.spatial import ConvexHull, QhullError

        points = np.asarray(self.hull_com[0], float)
        radii = np.linalg.norm(points, axis=1)
        r = float(radii.mean())
        if radii.max() - radii.min() > BALL_TOLERANCE * r:
            return False
        try:
            volume = ConvexHull(points).volume
        except (QhullError, ValueError):
            return False
        return bool(volume >= BALL_FILL * (4.0 / 3.0) * np.pi * r**3)

    def T_world_com(self, index: int = 0) -> np.ndarray:
        """(4, 4) current PyBullet base (centre-of-mass) pose of ``body_ids[index]``."""
        pos, quat = p.getBasePositionAndOrientation(
            self.body_ids[index], physicsClientId=self.client_id
        )
        return to_matrix(pos, quat)

    def base_pose(self, index: int = 0) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The base (centre-of-mass) frame of ``body_ids[index]`` now: position (3,) m and
        quaternion (x, y, z, w), as the engine reports them (the cheapest pose query)."""
        return p.getBasePositionAndOrientation(self.body_ids[index], physicsClientId=self.client_id)

    def pose_world_obj(self) -> np.ndarray:
        """(4, 4) current pose of the object frame in the world, from the main body (for the
        chain: the object frame rigidly attached to its first link)."""
        return self.T_world_com(0) @ invert(self.T_obj_com[0])

    def reset_pose(self, T_world_obj: np.ndarray) -> None:
        """Teleport the object (all its bodies, in their rest arrangement) so its object frame is
        at ``T_world_obj`` (4, 4), with zero velocity."""
        for body, T_obj_com in zip(self.body_ids, self.T_obj_com, strict=True):
            pos, quat = from_matrix(T_world_obj @ T_obj_com)
            p.resetBasePositionAndOrientation(body, pos, quat, physicsClientId=self.client_id)
            p.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client_id)

    def bounds_world(self) -> np.ndarray:
        """(2, 3) exact axis-aligned world bounds of the collision geometry now, m."""
        points = []
        for i, hull in enumerate(self.hull_com):
            T = self.T_world_com(i)
            points.append(hull @ T[:3, :3].T + T[:3, 3])
        stacked = np.concatenate(points, axis=0)
        return np.stack([stacked.min(axis=0), stacked.max(axis=0)])

    def aabb_pybullet(self) -> np.ndarray:
        """(2, 3) union of PyBullet's ``getAABB`` over all bodies (conservative, see module doc)."""
        boxes = np.array([p.getAABB(b, physicsClientId=self.client_id) for b in self.body_ids])
        return np.stack([boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)])

    def speed(self) -> float:
        """Largest linear speed of any of its bodies' centres of mass, m/s."""
        return max(
            float(np.linalg.norm(p.getBaseVelocity(b, physicsClientId=self.client_id)[0]))
            for b in self.body_ids
        )

    def remove(self) -> None:
        """Delete the object's constraints and bodies from the client."""
        for cid in self.constraint_ids:
            p.removeConstraint(cid, physicsClientId=self.client_id)
        for body in self.body_ids:
            p.removeBody(body, physicsClientId=self.client_id)


class ObjectModel(ABC):
    """A graspable object: identity, mass, true surface, and how to put it in a PyBullet world.

    Subclasses set ``name`` (CLI slug), ``set_name``, ``display_name`` (paper's name),
    ``category`` ("tall", "low_profile" or None for training objects), ``mass`` (kg) and
    ``meta`` (provenance: source, YCB id, ...). Friction and compliance are not the model's: they
    come from the physics config (``SimConfig.object_contact``, keyed by ``name``), applied by
    :meth:`stages.sim.world.World.spawn_object` or passed to :meth:`spawn` as ``contact``.
    """

    name: str
    set_name: str
    display_name: str
    category: str | None
    mass: float
    meta: dict[str, Any]

    @abstractmethod
    def surface_mesh(self) -> trimesh.Trimesh:
        """The true surface in the object frame, metres (a fresh copy each call). Closed for
        objects built from primitives; a real scan may be open."""

    @property
    @abstractmethod
    def mass_properties(self) -> MassProperties:
        """Mass, centre of mass and inertia of the whole object at rest, object frame."""

    @property
    @abstractmethod
    def T_obj_com(self) -> np.ndarray:
        """(4, 4) PyBullet base frame of the main body in the object frame (at rest)."""

    @property
    @abstractmethod
    def collision_bounds(self) -> np.ndarray:
        """(2, 3) bounds of the collision geometry in the object frame at rest, m."""

    @abstractmethod
    def spawn(
        self,
        client_id: int,
        position_xyz: Sequence[float],
        yaw: float = 0.0,
        *,
        orientation_xyzw: Sequence[float] | None = None,
        visual: bool = True,
        contact: ContactParams | None = None,
    ) -> SpawnedObject:
        """Create the object in PyBullet client ``client_id``.

        ``position_xyz`` (3,) m: world position of the object-frame origin. The object frame is
        rotated by ``yaw`` rad about world +z (upright), unless ``orientation_xyzw`` gives its
        full world orientation. ``visual=False`` skips visual shapes (faster, nothing to render).
        ``contact``: the friction and compliance of every body; ``None`` takes this object's
        contact under the default :class:`~stages.sim.config.SimConfig` (a world with its own
        config spawns through :meth:`stages.sim.world.World.spawn_object` instead).
        Use :meth:`resting_position` to place it on a support.
        """

    def _contact(self, contact: ContactParams | None) -> ContactParams:
        return default_contact(self.name, self.mass) if contact is None else contact

    @cached_property
    def bounds(self) -> np.ndarray:
        """(2, 3) bounds of :meth:`surface_mesh` in the object frame, m."""
        return np.asarray(self.surface_mesh().bounds, float)

    @property
    def extents(self) -> np.ndarray:
        """(3,) size of :attr:`bounds` along the object axes, m (x, y, z; z is the height)."""
        return self.bounds[1] - self.bounds[0]

    @property
    def height(self) -> float:
        """Height of the object in its upright rest pose, m."""
        return float(self.extents[2])

    @property
    def T_com_obj(self) -> np.ndarray:
        """(4, 4) object frame expressed in the PyBullet base frame of the main body."""
        return invert(self.T_obj_com)

    def resting_position(
        self, xy: Sequence[float] = (0.0, 0.0), support_z: float = 0.0, clearance: float = 1e-3
    ) -> np.ndarray:
        """(3,) object-frame origin that puts the upright object's collision geometry
        ``clearance`` m above a horizontal support at height ``support_z`` m, at ``xy`` (2,)."""
        z = support_z - float(self.collision_bounds[0, 2]) + clearance
        return np.array([float(xy[0]), float(xy[1]), z])

    def info(self) -> dict[str, Any]:
        """JSON-ready summary: names, category, mass (kg), extents (m), centre of mass (m)."""
        return {
            "name": self.name,
            "set": self.set_name,
            "display_name": self.display_name,
            "category": self.category,
            "mass_kg": self.mass,
            "extents_m": [float(v) for v in self.extents],
            "com_obj_m": [float(v) for v in self.mass_properties.com_obj],
            **{k: v for k, v in self.meta.items() if isinstance(v, str | int | float)},
        }


class RigidObject(ObjectModel):
    """A one-body object: collision pieces, visual pieces and a surface, with mass properties
    from a closed mesh of its volume (``mass_mesh``; the surface when not given)."""

    def __init__(
        self,
        name: str,
        set_name: str,
        *,
        mass: float,
        collision: Sequence[Part],
        surface: Callable[[], trimesh.Trimesh],
        visual: Sequence[Part] | None = None,
        mass_mesh: Callable[[], trimesh.Trimesh] | None = None,
        display_name: str | None = None,
        category: str | None = None,
        rgba: Sequence[float] = (0.7, 0.7, 0.7, 1.0),
        meta: dict[str, Any] | None = None,
    ) -> None:
        if category is not None and category not in CATEGORIES:
            raise ValueError(f"category must be one of {CATEGORIES} or None, got {category!r}")
        self.name = name
        self.set_name = set_name
        self.display_name = display_name or name
        self.category = category
        self.mass = float(mass)
        self.meta = dict(meta or {})
        self.collision = tuple(collision)
        self.visual = tuple(visual) if visual is not None else self.collision
        self.rgba = tuple(float(c) for c in rgba)
        self._surface_factory = surface
        self._mass_mesh_factory = mass_mesh

    def __repr__(self) -> str:
        return f"RigidObject({self.set_name}/{self.name}, {self.mass:.3f} kg)"

    @cached_property
    def _surface(self) -> trimesh.Trimesh:
        return self._surface_factory()

    def surface_mesh(self) -> trimesh.Trimesh:
        return self._surface.copy()

    @cached_property
    def mass_properties(self) -> MassProperties:
        mesh = self._mass_mesh_factory() if self._mass_mesh_factory else self._surface
        return MassProperties.from_mesh(mesh, self.mass)

    @cached_property
    def T_obj_com(self) -> np.ndarray:
        return self.mass_properties.T_obj_com()

    @cached_property
    def collision_bounds(self) -> np.ndarray:
        return parts_bounds(self.collision)

    @cached_property
    def _hull_com(self) -> np.ndarray:
        points = np.concatenate([part.mesh().vertices for part in self.collision], axis=0)
        hull = trimesh.convex.convex_hull(points).vertices
        T_com_obj = self.T_com_obj
        return (T_com_obj[:3, :3] @ hull.T).T + T_com_obj[:3, 3]

    def urdf_path(self, visual: bool = True) -> Path:
        """Path of this body's generated URDF (content-addressed cache)."""
        text = body_urdf(
            f"{self.set_name}-{self.name}",
            self.collision,
            self.visual if visual else (),
            self.mass_properties,
            self.rgba,
        )
        return write_body_urdf(_file_stem(self.set_name, self.name), text)

    def spawn(
        self,
        client_id: int,
        position_xyz: Sequence[float],
        yaw: float = 0.0,
        *,
        orientation_xyzw: Sequence[float] | None = None,
        visual: bool = True,
        contact: ContactParams | None = None,
    ) -> SpawnedObject:
        quat = orientation_xyzw if orientation_xyzw is not None else yaw_quaternion(yaw)
        body = load_body(client_id, self.urdf_path(visual), position_xyz, quat)
        apply_contact(self._contact(contact), client_id, body, -1)
        log.debug(
            "spawned %s/%s as body %d in client %d", self.set_name, self.name, body, client_id
        )
        return SpawnedObject(
            self.name, client_id, body, (body,), (), (self.T_obj_com,), (self._hull_com,)
        )


def _file_stem(set_name: str, name: str) -> str:
    """A file-name-safe stem for cache files."""
    raw = f"{set_name}-{name}"
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in raw)[:80]
