"""Batched, differentiable forward kinematics of the hand and the arm (pytorch-kinematics).

The fingertip point phi_p^i(q) of the paper is the BioTac central surface point, the origin of
link ``<finger>_biotac_surface``; its outward skin normal is that frame's +z axis (see
:mod:`stages.robot.description`). Shapes: ``B`` a batch, ``F = 4`` fingers (index, middle, ring,
thumb), hand joints in Allegro order (16), arm joints lbr4_j0..j6 (7). Units m, rad.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
import torch

from stages.resources import data_path
from stages.robot.description import (
    ARM_BASE_LINK,
    ARM_JOINTS,
    FINGERS,
    HAND_JOINTS,
    HAND_URDF,
    PALM_LINK,
    ROBOT_URDF,
    SURFACE_LINKS,
)
from stages.robot.joints import N_FINGERS
from stages.robot.pk_import import pytorch_kinematics

if TYPE_CHECKING:
    import pytorch_kinematics as pk
else:  # without the package's MJCF, SDF and IK parts (and pyplot): stages.robot.pk_import
    pk = pytorch_kinematics()

JOINTS_PER_FINGER = 4


@dataclass(frozen=True)
class Fingertips:
    """BioTac central surface points and their outward normals.

    ``points`` (B, 4, 3) m and ``normals`` (B, 4, 3) unit vectors, in the frame named by
    ``frame`` ("palm" or "world"); finger order index, middle, ring, thumb.
    """

    points: torch.Tensor
    normals: torch.Tensor
    frame: str


def _as_batch(q: torch.Tensor, n: int, dtype, device) -> torch.Tensor:
    q = torch.as_tensor(q, dtype=dtype, device=device)
    if q.ndim == 1:
        q = q.unsqueeze(0)
    if q.ndim != 2 or q.shape[1] != n:
        raise ValueError(f"expected joint values of shape (B, {n}), got {tuple(q.shape)}")
    return q


def transform_points(T: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
    """Apply homogeneous transforms ``T`` (B, 4, 4) to points ``p`` (B, K, 3)."""
    return p @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]


@dataclass(frozen=True)
class LinkPointSet:
    """Points fixed on the four moving links of the fingers, ready for :meth:`HandKinematics.
    link_points` (build with :meth:`HandKinematics.point_set`).

    ``finger`` (K,) int 0-3 (index, middle, ring, thumb), ``link`` (K,) int 0-3 (the finger's
    ``link_<k>`` the point moves with) and ``local`` (K, 3) m, the point in that link's frame.
    ``names`` (K,) are the links the points were given on (a fixed child such as
    ``<finger>_biotac_skin`` is folded into its moving parent).
    """

    finger: torch.Tensor
    link: torch.Tensor
    local: torch.Tensor
    names: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.local.shape[0])

    def subset(self, index) -> LinkPointSet:
        """The points ``index`` (an int array or bool mask over the K points) as a set."""
        index = torch.as_tensor(np.asarray(index), device=self.local.device)
        if index.dtype == torch.bool:
            index = torch.nonzero(index).reshape(-1)
        names = tuple(self.names[i] for i in index.tolist())
        return LinkPointSet(self.finger[index], self.link[index], self.local[index], names)


@dataclass(frozen=True)
class LinkPoints:
    """Link points in the palm frame: ``points`` (B, K, 3) m and, when asked for, their
    Jacobians ``jacobians`` (B, K, 3, 16) m/rad w.r.t. the hand joints (zero outside the
    point's own finger and beyond its link)."""

    points: torch.Tensor
    jacobians: torch.Tensor | None


def _rotation_about(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) about unit ``axis`` (..., 3) by ``angle`` (...) rad."""
    x, y, z = axis.unbind(-1)
    zero = torch.zeros_like(x)
    K = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(*x.shape, 3, 3)
    s, c = torch.sin(angle)[..., None, None], torch.cos(angle)[..., None, None]
    eye = torch.eye(3, dtype=axis.dtype, device=axis.device).expand_as(K)
    return eye + s * K + (1.0 - c) * (K @ K)


class HandKinematics:
    """FK and Jacobians of the Allegro + BioTac hand, in the palm frame.

    Built from ``data/robots/allegro_biotac_hand.urdf``. All methods take hand joints
    ``q`` (B, 16) or (16,) and are differentiable in ``q``.
    """

    joint_names: tuple[str, ...] = HAND_JOINTS

    def __init__(self, dtype: torch.dtype = torch.float64, device: str | torch.device = "cpu"):
        self.dtype, self.device = dtype, torch.device(device)
        urdf = data_path("robots", HAND_URDF).read_text()
        chain32 = pk.build_chain_from_urdf(urdf)  # serial chains must be cut before .to(dtype)
        self.chain = pk.build_chain_from_urdf(urdf).to(dtype=dtype, device=self.device)
        names = tuple(self.chain.get_joint_parameter_names())
        if names != HAND_JOINTS:
            raise RuntimeError(f"hand URDF joint order {names} differs from {HAND_JOINTS}")
        low, high = self.chain.get_joint_limits()
        self.lower = torch.tensor(low, dtype=dtype, device=self.device)
        self.upper = torch.tensor(high, dtype=dtype, device=self.device)
        # one serial chain per finger (palm -> surface frame) for Jacobians
        self._finger_chains = [
            pk.SerialChain(chain32, link, PALM_LINK).to(dtype=dtype, device=self.device)
            for link in SURFACE_LINKS
        ]
        # the four revolute joints of every finger, for the one-pass FK of link_frames:
        # fixed offsets (4 fingers, 4 joints, 4, 4) and unit axes (4, 4, 3) in the child frame
        offsets, axes = [], []
        for f in range(N_FINGERS):
            for j in range(JOINTS_PER_FINGER):
                joint = self.chain.find_frame(_finger_link(f, j)).joint
                offsets.append(joint.offset.get_matrix()[0])
                axes.append(joint.axis / joint.axis.norm())
        shape = (N_FINGERS, JOINTS_PER_FINGER)
        self._joint_offsets = torch.stack(offsets).reshape(*shape, 4, 4)
        self._joint_axes = torch.stack(axes).reshape(*shape, 3)
        # each surface frame rides on its finger's link_3 through fixed joints: (4, 4, 4)
        offsets = []
        for f, link in enumerate(SURFACE_LINKS):
            moving, T = self._rides_on(link)
            if moving != _finger_link(f, 3):
                raise RuntimeError(f"{link} is not fixed to {_finger_link(f, 3)}")
            offsets.append(T.to(self.device))
        self._surface_in_link3 = torch.stack(offsets)

    def _rides_on(self, link: str) -> tuple[str, torch.Tensor]:
        """The link that ``link`` moves with (itself unless it hangs on fixed joints: the
        first moving link or the palm above it) and ``link``'s (4, 4) pose in that link's
        frame (CPU). Raises ValueError for a name the hand does not have."""
        frame, T = self.chain.find_frame(link), torch.eye(4, dtype=self.dtype)
        if frame is None:
            raise ValueError(f"no link {link!r} in the hand")
        while frame.joint.joint_type == "fixed" and frame.name != PALM_LINK:
            T = frame.joint.offset.get_matrix()[0].to(self.dtype).cpu() @ T
            frame = self._parents[frame.name]
        return frame.name, T

    def link_poses(self, q: torch.Tensor) -> dict[str, torch.Tensor]:
        """Pose of every link in the palm frame: name -> (B, 4, 4), in the URDF's link order,
        from one vectorised FK pass (:meth:`link_frames`; links fixed to a finger's link_3
        through their fixed offsets)."""
        frames = self.link_frames(q)
        B = frames.shape[0]
        poses = {}
        for name, (f, k, offset) in self._link_placement.items():
            if f < 0:
                poses[name] = offset.expand(B, 4, 4)
            else:
                poses[name] = frames[:, f, k] if offset is None else frames[:, f, k] @ offset
        return poses

    def link_poses_reference(self, q: torch.Tensor) -> dict[str, torch.Tensor]:
        """:meth:`link_poses` by pytorch-kinematics' tree FK (the slower reference)."""
        q = _as_batch(q, 16, self.dtype, self.device)
        return {name: tf.get_matrix() for name, tf in self.chain.forward_kinematics(q).items()}

    @cached_property
    def _link_placement(self) -> dict[str, tuple[int, int, torch.Tensor | None]]:
        """Link name -> (finger, k, offset): the moving link ``<finger>_link_<k>`` it rides on
        and its fixed (4, 4) offset there (None: the moving link itself); finger -1 for links
        fixed to the palm (offset = their pose in the palm frame)."""
        placement = {}
        for name in self.chain.get_link_names():
            moving, T = self._rides_on(name)
            T = T.to(self.device)
            if moving == PALM_LINK:
                placement[name] = (-1, -1, T)
            else:
                f, k = _finger_and_index(moving)
                placement[name] = (f, k, None if moving == name else T)
        return placement

    def lowest_link_origin(self, q_hand, T_world_palm) -> float:
        """Lowest world z (m) of the link origins (the BioTac surface-point frames among them)
        of the hand at joints ``q_hand`` (16,) rad with its palm at ``T_world_palm`` (4, 4)."""
        T = np.asarray(T_world_palm, dtype=float)
        poses = self.link_poses(torch.as_tensor(np.asarray(q_hand, dtype=float)))
        origins = np.stack([pose[0, :3, 3].detach().cpu().numpy() for pose in poses.values()])
        return float((origins @ T[:3, :3].T + T[:3, 3])[:, 2].min())

    def lowest_link_origins(self, q_hand, T_world_palm) -> np.ndarray:
        """(B,) :meth:`lowest_link_origin` of B hands at joints ``q_hand`` (B, 16) rad with
        palms at ``T_world_palm`` (B, 4, 4), from one batched FK (the same numbers)."""
        poses = self.link_poses(torch.as_tensor(np.asarray(q_hand, dtype=float)))
        origins = np.stack([pose[:, :3, 3].detach().cpu().numpy() for pose in poses.values()], 1)
        return np.array(
            [
                float((o @ T[:3, :3].T + T[:3, 3])[:, 2].min())
                for o, T in zip(origins, np.asarray(T_world_palm, dtype=float), strict=True)
            ]
        )

    def fingertip_frames(self, q: torch.Tensor) -> torch.Tensor:
        """Poses of the four surface frames in the palm frame, (B, 4, 4, 4), from one
        vectorised FK pass (:meth:`link_frames`) and each frame's fixed offset on its link_3."""
        return self.link_frames(q)[:, :, 3] @ self._surface_in_link3

    def fingertip_frames_reference(self, q: torch.Tensor) -> torch.Tensor:
        """:meth:`fingertip_frames` by pytorch-kinematics' serial chains, one finger at a time
        (the slower reference the one-pass FK is tested and benchmarked against)."""
        q = _as_batch(q, 16, self.dtype, self.device)
        frames = []
        for f, chain in enumerate(self._finger_chains):
            q_f = q[:, JOINTS_PER_FINGER * f : JOINTS_PER_FINGER * (f + 1)]
            frames.append(chain.forward_kinematics(q_f).get_matrix())
        return torch.stack(frames, dim=1)

    def fingertips(self, q: torch.Tensor, T_world_palm: torch.Tensor | None = None) -> Fingertips:
        """Fingertip points and normals in the palm frame, or the world frame if ``T_world_palm``
        ((B, 4, 4) or (4, 4)) is given."""
        frames = self.fingertip_frames(q)
        points, normals = frames[..., :3, 3], frames[..., :3, 2]
        if T_world_palm is None:
            return Fingertips(points, normals, "palm")
        T = torch.as_tensor(T_world_palm, dtype=self.dtype, device=self.device)
        T = T.expand(points.shape[0], 4, 4) if T.ndim == 2 else T
        return Fingertips(
            transform_points(T, points), normals @ T[:, :3, :3].transpose(1, 2), "world"
        )

    def fingertip_jacobians(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Jacobians of the fingertip points and normals w.r.t. the 16 hand joints, palm frame.

        Returns ``(J_points, J_normals)``, each (B, 4, 3, 16): entry [b, i, :, j] is
        d(point_i)/dq_j (m/rad) and d(normal_i)/dq_j (1/rad). A fingertip depends only on its own
        finger's four joints; the other columns are zero. Joint j of a finger turns about its
        axis ``a_j`` (palm frame) through the origin ``o_j`` of link j, moving the point by
        ``a_j x (p - o_j)`` and the normal by ``a_j x n`` per radian (one FK pass for all).
        """
        links = self.link_frames(q)  # (B, 4, 4, 4, 4)
        tips = links[:, :, 3] @ self._surface_in_link3  # (B, 4, 4, 4)
        B = links.shape[0]
        axes = (links[..., :3, :3] @ self._joint_axes[None, ..., None])[..., 0]  # (B, 4, 4, 3)
        arms = tips[:, :, None, :3, 3] - links[..., :3, 3]  # (B, 4, 4, 3): p - o_j
        normals = tips[:, :, None, :3, 2].expand_as(axes)
        cols_p = torch.cross(axes, arms, dim=-1).transpose(2, 3)  # (B, 4, 3, 4)
        cols_n = torch.cross(axes, normals, dim=-1).transpose(2, 3)
        J_points = links.new_zeros(B, N_FINGERS, 3, N_FINGERS, JOINTS_PER_FINGER)
        J_normals = torch.zeros_like(J_points)
        fingers = torch.arange(N_FINGERS, device=self.device)
        J_points[:, fingers, :, fingers] = cols_p.permute(1, 0, 2, 3)
        J_normals[:, fingers, :, fingers] = cols_n.permute(1, 0, 2, 3)
        return J_points.reshape(B, N_FINGERS, 3, 16), J_normals.reshape(B, N_FINGERS, 3, 16)

    def fingertip_jacobians_reference(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`fingertip_jacobians` by pytorch-kinematics' per-finger chain Jacobians (the
        slower reference the one-pass version is tested and benchmarked against)."""
        q = _as_batch(q, 16, self.dtype, self.device)
        B = q.shape[0]
        J_points = q.new_zeros(B, N_FINGERS, 3, 16)
        J_normals = q.new_zeros(B, N_FINGERS, 3, 16)
        for f, chain in enumerate(self._finger_chains):
            cols = slice(JOINTS_PER_FINGER * f, JOINTS_PER_FINGER * (f + 1))
            J, pose = chain.jacobian(q[:, cols], ret_eef_pose=True)
            normal = pose[:, :3, 2]
            J_points[:, f, :, cols] = J[:, :3]
            J_normals[:, f, :, cols] = torch.cross(
                J[:, 3:], normal[:, :, None].expand(-1, -1, 4), dim=1
            )
        return J_points, J_normals

    # ------------------------------------------------------------------------------------------
    # points on links

    def link_frames(self, q: torch.Tensor) -> torch.Tensor:
        """Poses of every finger's ``link_0`` .. ``link_3`` in the palm frame, (B, 4, 4, 4, 4)
        (batch, finger, link, 4 x 4), in one vectorised pass over the four fingers."""
        q = _as_batch(q, 16, self.dtype, self.device)
        B = q.shape[0]
        angles = q.reshape(B, N_FINGERS, JOINTS_PER_FINGER)
        motion = torch.zeros(B, N_FINGERS, JOINTS_PER_FINGER, 4, 4, dtype=q.dtype, device=q.device)
        motion[..., :3, :3] = _rotation_about(self._joint_axes.expand(B, -1, -1, -1), angles)
        motion[..., 3, 3] = 1.0
        local = self._joint_offsets @ motion  # parent -> child of every joint
        frames = [local[:, :, 0]]
        for j in range(1, JOINTS_PER_FINGER):
            frames.append(frames[-1] @ local[:, :, j])
        return torch.stack(frames, dim=2)

    def point_set(self, links, local) -> LinkPointSet:
        """A :class:`LinkPointSet` from ``links`` (K,) link names and ``local`` (K, 3) m points
        in those links' frames. A link must be a finger's ``link_<k>`` or a link fixed to one
        (``<finger>_biotac_skin``, ``<finger>_biotac_surface``); its points are moved into the
        frame of the moving link they ride on."""
        links = tuple(links)
        local = torch.as_tensor(np.asarray(local, dtype=float), dtype=self.dtype)
        if local.shape != (len(links), 3):
            raise ValueError(f"expected (K, 3) points for {len(links)} links, got {local.shape}")
        finger, link, moved = [], [], []
        for name, p in zip(links, local, strict=True):
            moving, T = self._rides_on(name)
            f, k = _finger_and_index(moving)
            finger.append(f)
            link.append(k)
            moved.append(T[:3, :3] @ p + T[:3, 3])
        return LinkPointSet(
            torch.tensor(finger, dtype=torch.long, device=self.device),
            torch.tensor(link, dtype=torch.long, device=self.device),
            torch.stack(moved).to(self.device) if moved else local.to(self.device),
            links,
        )

    @cached_property
    def _parents(self) -> dict:
        """Link name -> parent frame (pytorch-kinematics) of the hand tree."""
        parents = {}
        stack = [self.chain._root]
        while stack:
            frame = stack.pop()
            for child in frame.children:
                parents[child.name] = frame
                stack.append(child)
        return parents

    def link_points(
        self, q: torch.Tensor, point_set: LinkPointSet, jacobians: bool = True
    ) -> LinkPoints:
        """Palm-frame positions (B, K, 3) m of the points of ``point_set`` at hand joints ``q``
        (B, 16) and, with ``jacobians``, d(point)/dq (B, K, 3, 16) m/rad: for a point on link k
        of finger f, column 4 f + j (j <= k) is ``a_j x (x - o_j)`` with ``a_j`` the joint's
        axis and ``o_j`` its origin in the palm frame (the frame of link j); other columns
        are zero. One FK pass (:meth:`link_frames`) for the whole batch."""
        frames = self.link_frames(q)  # (B, 4, 4, 4, 4)
        B = frames.shape[0]
        T = frames[:, point_set.finger, point_set.link]  # (B, K, 4, 4)
        p = point_set.local.to(frames.dtype)
        points = (T[..., :3, :3] @ p[None, :, :, None])[..., 0] + T[..., :3, 3]
        if not jacobians:
            return LinkPoints(points, None)
        # joint j of finger f turns about R_(link j) a_j through the origin of link j
        axes = (frames[..., :3, :3] @ self._joint_axes[None, ..., None])[..., 0]  # (B, 4, 4, 3)
        origins = frames[..., :3, 3]
        a = axes[:, point_set.finger]  # (B, K, 4, 3)
        o = origins[:, point_set.finger]
        columns = torch.cross(a, points[:, :, None, :] - o, dim=-1)  # (B, K, 4, 3)
        moves = (
            torch.arange(JOINTS_PER_FINGER, device=self.device)[None, :] <= point_set.link[:, None]
        )  # (K, 4): joint j moves a point on link k when j <= k
        columns = columns * moves[None, :, :, None].to(columns.dtype)
        K = len(point_set)
        J = points.new_zeros(B, K, N_FINGERS, JOINTS_PER_FINGER, 3)
        J[:, torch.arange(K), point_set.finger] = columns
        return LinkPoints(points, J.reshape(B, K, 16, 3).transpose(2, 3))


def _finger_link(finger: int, k: int) -> str:
    return f"{FINGERS[finger]}_link_{k}"


def _finger_and_index(link: str) -> tuple[int, int]:
    """(finger 0-3, k 0-3) of a moving link ``<finger>_link_<k>``."""
    for f in range(N_FINGERS):
        for k in range(JOINTS_PER_FINGER):
            if link == _finger_link(f, k):
                return f, k
    raise ValueError(f"{link!r} does not move with a finger joint")


class RobotKinematics:
    """FK of the LBR4 arm to the palm, and of the whole robot to the fingertips.

    Built from ``data/robots/lbr4_allegro_biotac.urdf``; poses are in the robot base frame
    (``lbr4_base_link``) unless ``T_world_base`` (4, 4) is given, which maps them to the world.
    """

    arm_joint_names: tuple[str, ...] = ARM_JOINTS

    def __init__(
        self,
        T_world_base: torch.Tensor | None = None,
        dtype: torch.dtype = torch.float64,
        device: str | torch.device = "cpu",
    ):
        self.dtype, self.device = dtype, torch.device(device)
        urdf = data_path("robots", ROBOT_URDF).read_text()
        chain = pk.build_chain_from_urdf(urdf)
        self.arm_chain = pk.SerialChain(chain, PALM_LINK, ARM_BASE_LINK).to(
            dtype=dtype, device=self.device
        )
        names = tuple(self.arm_chain.get_joint_parameter_names())
        if names != ARM_JOINTS:
            raise RuntimeError(f"robot URDF arm joint order {names} differs from {ARM_JOINTS}")
        low, high = self.arm_chain.get_joint_limits()
        self.arm_lower = torch.tensor(low, dtype=dtype, device=self.device)
        self.arm_upper = torch.tensor(high, dtype=dtype, device=self.device)
        eye = torch.eye(4, dtype=dtype, device=self.device)
        self.T_world_base = (
            eye
            if T_world_base is None
            else torch.as_tensor(T_world_base, dtype=dtype, device=self.device)
        )

    @cached_property
    def hand(self) -> HandKinematics:
        return HandKinematics(self.dtype, self.device)

    def palm_pose(self, q_arm: torch.Tensor, world: bool = True) -> torch.Tensor:
        """Palm pose (B, 4, 4) for arm joints ``q_arm`` (B, 7): ``T_world_palm`` (or
        ``T_base_palm`` when ``world`` is False)."""
        q_arm = _as_batch(q_arm, 7, self.dtype, self.device)
        T_base_palm = self.arm_chain.forward_kinematics(q_arm).get_matrix()
        return self.T_world_base @ T_base_palm if world else T_base_palm

    def fingertips(self, q_arm: torch.Tensor, q_hand: torch.Tensor) -> Fingertips:
        """Fingertip points and normals in the world frame, (B, 4, 3) each."""
        return self.hand.fingertips(q_hand, self.palm_pose(q_arm))


@functools.cache
def shared_robot_kinematics() -> RobotKinematics:
    """One robot model per process (float64, CPU, robot base = world), shared by every stage
    that is not given one. It is read-only; building one costs about 0.13 s (a sixth of a
    collection trial's planning when it was rebuilt per trial)."""
    return RobotKinematics()


def shared_hand_kinematics() -> HandKinematics:
    """The hand of :func:`shared_robot_kinematics` (one per process)."""
    return shared_robot_kinematics().hand
