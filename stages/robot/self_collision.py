"""Self-collision of the hand: ``self_coll(q)`` of the paper (number of links in collision) and a
signed clearance for line searches.

Geometry is the primitive collision model of ``allegro_biotac_hand.urdf``; distances come from
Bullet's GJK/EPA (``getClosestPoints``) in a private DIRECT client, as the paper checks
self-collision with GJK. Pairs that are never checked:

- parent-child links (they touch at their joint by construction);
- the pairs of :data:`stages.robot.description.ALLOWED_COLLISIONS` (``palm_link`` /
  ``thumb_link_1``: boxes that overlap by construction).

A cheap exact cull comes first: every link carries a bounding sphere (fixed in its frame, holding
its collision AABB at construction), and a pair whose spheres are more than the query radius
plus :data:`CULL_GUARD` apart cannot come within the query radius, so Bullet would return no
points for it and it is not asked (``cull=False`` asks every pair; same answers, for tests and
benchmarks).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from stages.resources import data_path
from stages.robot.description import (
    ALLOWED_COLLISIONS,
    FINGERS,
    HAND_JOINTS,
    HAND_URDF,
    PALM_LINK,
)

PENETRATION_TOLERANCE = 1e-5
"""m; a pair counts as colliding when its signed distance is below minus this."""
QUERY_DISTANCE = 0.02
"""m; radius of the clearance query (distances beyond it are reported as this value)."""
CULL_GUARD = 0.005
"""m; extra room before a pair is culled (Bullet's contact margins stay well inside it)."""
CACHE_SIZE = 100_000
"""Finger-group answers remembered at most (then forgotten all at once)."""


@dataclass(frozen=True)
class SelfCollision:
    """Result of one check: ``n_links`` in collision (0 = free), the smallest signed distance
    over checked pairs (m; negative = penetration depth, capped at the query radius), the
    colliding pairs by link name, and the pair that gives ``min_distance`` (None when no pair
    is within the query radius)."""

    n_links: int
    min_distance: float
    pairs: tuple[tuple[str, str], ...]
    closest: tuple[str, str] | None = None

    @property
    def free(self) -> bool:
        return self.n_links == 0


def _finger_of(link: str) -> int:
    """Index 0-3 of the finger a hand link moves with (-1: the palm)."""
    for f, finger in enumerate(FINGERS):
        if link.startswith(f"{finger}_"):
            return f
    return -1


class HandSelfCollision:
    """Self-collision checker with its own PyBullet client. Use as a context manager or call
    :meth:`close`. Joint vectors are (16,) in Allegro order, rad.

    Args:
        cull: skip pairs whose bounding spheres are out of the query's reach (exact: see the
            module docstring); False queries all pairs.
    """

    def __init__(self, cull: bool = True):
        self._client = p.connect(p.DIRECT)
        self._body = p.loadURDF(
            str(data_path("robots", HAND_URDF)),
            useFixedBase=True,
            flags=p.URDF_USE_SELF_COLLISION,
            physicsClientId=self._client,
        )
        n = p.getNumJoints(self._body, physicsClientId=self._client)
        infos = [p.getJointInfo(self._body, i, physicsClientId=self._client) for i in range(n)]
        self.link_names = {-1: PALM_LINK} | {i: info[12].decode() for i, info in enumerate(infos)}
        self._link_index = {name: i for i, name in self.link_names.items()}
        index_of = {info[1].decode(): i for i, info in enumerate(infos)}
        self._joint_indices = [index_of[name] for name in HAND_JOINTS]
        parent = {i: info[16] for i, info in enumerate(infos)}
        with_geometry = [
            i
            for i in self.link_names
            if p.getCollisionShapeData(self._body, i, physicsClientId=self._client)
        ]
        self.pairs: list[tuple[int, int]] = [
            (a, b)
            for a, b in itertools.combinations(with_geometry, 2)
            if parent.get(b) != a
            and parent.get(a) != b
            and frozenset({self.link_names[a], self.link_names[b]}) not in ALLOWED_COLLISIONS
        ]
        self.cull = cull
        # pairs grouped by the fingers (-1: the palm) whose joints move their two links
        finger_of = {i: _finger_of(name) for i, name in self.link_names.items()}
        groups: dict[tuple[int, int], list[tuple[int, int]]] = {}
        for a, b in self.pairs:
            groups.setdefault(tuple(sorted((finger_of[a], finger_of[b]))), []).append((a, b))
        self._group_fingers = list(groups)
        self._group_pairs = list(groups.values())
        self._answers: dict = {}
        self._moving = sorted(i for i in with_geometry if i >= 0)
        self._slot = {i: k for k, i in enumerate(self._moving)}
        centre, radius = self._bounding_spheres(with_geometry)
        self._local_centres = np.array([centre[i] for i in self._moving]).reshape(-1, 3)
        self._base_centre = centre.get(-1, np.zeros(3))
        row = {i: (self._slot[i] if i >= 0 else len(self._moving)) for i in with_geometry}
        self._row_a = np.array([row[a] for a, _ in self.pairs], dtype=int)
        self._row_b = np.array([row[b] for _, b in self.pairs], dtype=int)
        self._radii = np.array([radius[a] + radius[b] for a, b in self.pairs])

    def _link_frames(self, links: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """World positions (L, 3) and rotations (L, 3, 3) of the URDF frames of ``links``
        (-1 is the base, at the origin) at the current joints."""
        states = p.getLinkStates(
            self._body, links, computeForwardKinematics=1, physicsClientId=self._client
        )
        pos = np.array([s[4] for s in states])
        R = Rotation.from_quat([s[5] for s in states]).as_matrix()  # quaternions x, y, z, w
        return pos, R

    def _bounding_spheres(self, links: list[int]) -> tuple[dict, dict]:
        """Per link with geometry: a sphere (centre in the link's frame, m; radius m) holding
        its collision AABB at the initial joints (the AABB holds the shapes and their margins;
        the base's frame is the world's)."""
        p.performCollisionDetection(physicsClientId=self._client)
        pos, R = self._link_frames(self._moving)
        centres, radii = {}, {}
        for i in links:
            low, high = (
                np.asarray(v) for v in p.getAABB(self._body, i, physicsClientId=self._client)
            )
            centre, radius = 0.5 * (low + high), 0.5 * float(np.linalg.norm(high - low))
            if i >= 0:
                k = self._slot[i]
                centre = R[k].T @ (centre - pos[k])
            centres[i], radii[i] = centre, radius
        return centres, radii

    def _near_pairs(self, max_distance: float) -> list[tuple[int, int]]:
        """The pairs whose bounding spheres are within ``max_distance + CULL_GUARD`` (m) at the
        current joints (all pairs when culling is off)."""
        if not self.cull:
            return self.pairs
        pos, R = self._link_frames(self._moving)
        centres = np.einsum("lij,lj->li", R, self._local_centres) + pos  # (L, 3) moving links
        centres = np.vstack([centres, self._base_centre])  # row -1: the base
        gap = np.linalg.norm(centres[self._row_a] - centres[self._row_b], axis=1) - self._radii
        return [self.pairs[k] for k in np.flatnonzero(gap <= max_distance + CULL_GUARD)]

    def close(self) -> None:
        if self._client is not None and p.isConnected(self._client):
            p.disconnect(self._client)
        self._client = None

    def __enter__(self) -> HandSelfCollision:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _set(self, q) -> None:
        q = np.asarray(q, dtype=float).reshape(16)
        p.resetJointStatesMultiDof(
            self._body,
            self._joint_indices,
            targetValues=[[v] for v in q],
            physicsClientId=self._client,
        )

    def check(self, q, max_distance: float = QUERY_DISTANCE) -> SelfCollision:
        """Check joint vector ``q`` (16,); distances beyond ``max_distance`` (m) are capped.

        Keep ``max_distance`` at its default when comparing results: Bullet's penetration
        depths for shallow (< 3 mm) overlaps depend slightly on the query radius.

        A pair's distance depends only on the joints of the (at most two) fingers its links
        ride on, so the pairs are answered per group of fingers and each group's answer is
        remembered for those fingers' joint values (exactly: keyed by their bytes): a line
        search or a finite difference that moves one finger asks Bullet only about the pairs
        that finger is in.
        """
        q = np.asarray(q, dtype=float).reshape(16)
        fingers = [q[4 * f : 4 * f + 4].tobytes() for f in range(4)]
        answers, missing = [], []
        for g, (fa, fb) in enumerate(self._group_fingers):
            key = (max_distance, g, fingers[fa] if fa >= 0 else b"", fingers[fb])
            answer = self._answers.get(key)
            if answer is None:
                missing.append((g, key))
            else:
                answers.append(answer)
        if missing:
            self._set(q)
            near = set(self._near_pairs(max_distance))
            if len(self._answers) > CACHE_SIZE:
                self._answers.clear()
            for g, key in missing:
                answer = tuple(
                    (a, b, d)
                    for a, b in self._group_pairs[g]
                    if (a, b) in near and (d := self._distance(a, b, max_distance)) is not None
                )
                self._answers[key] = answer
                answers.append(answer)
        min_distance, closest = max_distance, None
        colliding: list[tuple[str, str]] = []
        for a, b, d in sorted(x for answer in answers for x in answer):
            if d < min_distance:
                min_distance, closest = d, (self.link_names[a], self.link_names[b])
            if d < -PENETRATION_TOLERANCE:
                colliding.append((self.link_names[a], self.link_names[b]))
        n_links = len({name for pair in colliding for name in pair})
        return SelfCollision(n_links, float(min_distance), tuple(colliding), closest)

    def pair_distance(
        self, q, pair: tuple[str, str], max_distance: float = QUERY_DISTANCE
    ) -> float:
        """Bullet's signed distance (m) between the two links of ``pair`` (names) at joints
        ``q`` (16,), capped at ``max_distance``: one query, no cull, no memory. It is the
        distance :meth:`check` reports for that pair at the same joints, bit for bit."""
        try:
            a, b = (self._link_index[name] for name in pair)
        except KeyError:
            raise ValueError(f"not a pair of hand links: {pair}") from None
        self._set(q)
        d = self._distance(a, b, max_distance)
        return max_distance if d is None else d

    def _distance(self, a: int, b: int, max_distance: float) -> float | None:
        """Bullet's smallest signed distance (m) between links ``a`` and ``b`` at the current
        joints, None when they are farther apart than ``max_distance``."""
        points = p.getClosestPoints(
            self._body,
            self._body,
            max_distance,
            linkIndexA=a,
            linkIndexB=b,
            physicsClientId=self._client,
        )
        return min(pt[8] for pt in points) if points else None

    def count(self, q) -> int:
        """``self_coll(q)``: the number of hand links in collision for ``q`` (16,)."""
        return self.check(q).n_links

    def count_batch(self, q) -> np.ndarray:
        """``self_coll`` for each row of ``q`` (B, 16); returns (B,) int."""
        return np.array([self.count(row) for row in np.asarray(q, dtype=float)], dtype=int)
