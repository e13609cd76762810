"""A link chain lying flat on the table: capsule links joined by point-to-point constraints.

Each link is its own PyBullet body (a capsule along its local x axis) and consecutive links are
joined at their shared end point by ``JOINT_POINT2POINT`` constraints (a ball joint), with
collisions between neighbours switched off; every other pair of links collides. This measured
5x faster than one 36-link multibody with spherical joints (1.6 vs 8 ms per 1/240 s step) and
settles as well.

Rest layout (the object frame): the joint points lie on an Archimedean spiral in the z = radius
plane around the object-frame origin, which is on the support plane (z = 0); consecutive joints
are one ``pitch`` apart. Constraint pivots are given in each link's centre-of-mass frame, which
here is the link frame (a capsule's principal axes are its own).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p
import trimesh

from stages.geometry.rigid import from_matrix, to_matrix, yaw_quaternion
from stages.objects.contact import ContactParams, apply_contact
from stages.objects.mass import MassProperties
from stages.objects.model import ObjectModel, SpawnedObject
from stages.objects.parts import Part
from stages.objects.urdf import body_urdf, load_body, write_body_urdf

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ChainLayout:
    """Geometry of the chain (metres).

    ``links``: number of links; ``pitch``: distance between a link's two joint points;
    ``radius``: capsule radius; ``end_gap``: clearance between a capsule tip and its joint point
    (keeps bent neighbours' surfaces apart); ``inner_radius``: spiral radius at the first joint;
    ``spacing``: radial distance between spiral turns.
    """

    links: int
    pitch: float
    radius: float
    end_gap: float
    inner_radius: float
    spacing: float

    def __post_init__(self) -> None:
        if self.links < 2 or self.pitch <= 2.0 * (self.radius + self.end_gap):
            raise ValueError("a chain needs >= 2 links, each longer than its two end caps")
        if self.spacing <= 2.0 * self.radius:
            raise ValueError("spiral turns closer than a link's diameter would overlap")

    @property
    def capsule_length(self) -> float:
        """Distance between a capsule's sphere centres, m."""
        return self.pitch - 2.0 * (self.radius + self.end_gap)

    def joint_points(self) -> np.ndarray:
        """(links + 1, 2) joint positions (x, y) in the object frame: successive points one pitch
        apart (chord) along the spiral r = inner_radius + spacing * theta / (2 pi)."""
        b = self.spacing / (2.0 * np.pi)

        def point(theta: float) -> np.ndarray:
            r = self.inner_radius + b * theta
            return np.array([r * np.cos(theta), r * np.sin(theta)])

        points, theta = [point(0.0)], 0.0
        for _ in range(self.links):
            lo, hi = theta, theta + np.pi  # chord grows monotonically over half a turn
            for _ in range(80):
                mid = 0.5 * (lo + hi)
                if np.linalg.norm(point(mid) - points[-1]) < self.pitch:
                    lo = mid
                else:
                    hi = mid
            theta = hi
            points.append(point(theta))
        return np.array(points)

    def T_obj_links(self) -> list[np.ndarray]:
        """(4, 4) pose of each link frame in the object frame: origin at the link's centre,
        +x from its first joint to its second, z up."""
        pts = self.joint_points()
        poses = []
        for k in range(self.links):
            d = pts[k + 1] - pts[k]
            centre = 0.5 * (pts[k] + pts[k + 1])
            yaw = float(np.arctan2(d[1], d[0]))
            poses.append(to_matrix((centre[0], centre[1], self.radius), yaw_quaternion(yaw)))
        return poses


class ChainObject(ObjectModel):
    """The chain: ``layout.links`` capsule bodies of equal mass, total ``mass`` kg."""

    def __init__(
        self,
        name: str,
        set_name: str,
        *,
        mass: float,
        layout: ChainLayout,
        display_name: str | None = None,
        category: str | None = None,
        rgba: Sequence[float] = (0.55, 0.55, 0.6, 1.0),
        meta: dict[str, Any] | None = None,
    ) -> None:
        self.name = name
        self.set_name = set_name
        self.display_name = display_name or name
        self.category = category
        self.mass = float(mass)
        self.meta = dict(meta or {})
        self.layout = layout
        self.rgba = tuple(float(c) for c in rgba)

    def __repr__(self) -> str:
        return f"ChainObject({self.set_name}/{self.name}, {self.layout.links} links)"

    @cached_property
    def _link_part(self) -> Part:
        # capsule along the link's +x: rotate URDF's z-axis capsule by +90 deg about y
        quat = (0.0, float(np.sin(np.pi / 4)), 0.0, float(np.cos(np.pi / 4)))
        return Part("capsule", (self.layout.radius, self.layout.capsule_length), orientation=quat)

    @cached_property
    def _link_mass(self) -> MassProperties:
        return MassProperties.from_mesh(self._link_part.mesh(), self.mass / self.layout.links)

    @cached_property
    def _T_obj_links(self) -> list[np.ndarray]:
        return self.layout.T_obj_links()

    def surface_mesh(self) -> trimesh.Trimesh:
        """Disjoint closed capsules at the rest layout (object frame)."""
        link = self._link_part.mesh(sections=24)
        meshes = [link.copy().apply_transform(T) for T in self._T_obj_links]
        return trimesh.util.concatenate(meshes)

    @cached_property
    def mass_properties(self) -> MassProperties:
        parts = []
        for T in self._T_obj_links:
            link = self._link_mass
            R = T[:3, :3]
            parts.append(
                MassProperties(link.mass, R @ link.com_obj + T[:3, 3], R @ link.inertia_obj @ R.T)
            )
        return MassProperties.combine(parts)

    @cached_property
    def _T_link_com(self) -> np.ndarray:
        return self._link_mass.T_obj_com()

    @property
    def T_obj_com(self) -> np.ndarray:
        return self._T_obj_links[0] @ self._T_link_com

    @cached_property
    def collision_bounds(self) -> np.ndarray:
        return np.asarray(self.surface_mesh().bounds, float)

    def urdf_path(self, visual: bool = True) -> Path:
        """Path of the generated URDF of one link (all links share it)."""
        part = self._link_part
        text = body_urdf(
            f"{self.set_name}-{self.name}-link",
            (part,),
            (part,) if visual else (),
            self._link_mass,
            self.rgba,
        )
        return write_body_urdf(f"{self.set_name}-{self.name}-link", text)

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
        params = self._contact(contact)
        T_world_obj = to_matrix(position_xyz, quat)
        urdf = self.urdf_path(visual)
        bodies = []
        for T_obj_link in self._T_obj_links:
            pos, q = from_matrix(T_world_obj @ T_obj_link)
            body = load_body(client_id, urdf, pos, q)
            apply_contact(params, client_id, body, -1)
            bodies.append(body)
        half = 0.5 * self.layout.pitch
        T_com_link = np.linalg.inv(self._T_link_com)
        pivot_end = (T_com_link @ np.array([half, 0.0, 0.0, 1.0]))[:3]
        pivot_start = (T_com_link @ np.array([-half, 0.0, 0.0, 1.0]))[:3]
        constraints = []
        for a, b in zip(bodies[:-1], bodies[1:], strict=True):
            p.setCollisionFilterPair(a, b, -1, -1, 0, physicsClientId=client_id)
            cid = p.createConstraint(
                a,
                -1,
                b,
                -1,
                p.JOINT_POINT2POINT,
                [0.0, 0.0, 0.0],
                pivot_end.tolist(),
                pivot_start.tolist(),
                physicsClientId=client_id,
            )
            constraints.append(cid)
        log.debug("spawned chain %s: %d links in client %d", self.name, len(bodies), client_id)
        T_obj_com = tuple(T @ self._T_link_com for T in self._T_obj_links)
        hull = self._link_part.mesh(sections=16).vertices
        T_com_l = np.linalg.inv(self._T_link_com)
        hull_com = (T_com_l[:3, :3] @ hull.T).T + T_com_l[:3, 3]
        return SpawnedObject(
            self.name,
            client_id,
            bodies[0],
            tuple(bodies),
            tuple(constraints),
            T_obj_com,
            tuple(hull_com for _ in bodies),
        )
