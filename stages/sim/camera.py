"""A fixed depth camera modelled on the Azure Kinect DK (NFOV unbinned mode), rendered by PyBullet.

The paper observes the object once with a Microsoft Azure Kinect (RA-L 2022, Sec. V; in
simulation a Gazebo Kinect stood in for it). This module renders the same view in PyBullet with
``ER_TINY_RENDERER`` and turns the nonlinear depth buffer into metric depth, then optionally adds
the sensor's noise and missing pixels.

Sensor facts (Microsoft Learn, "Azure Kinect DK hardware specifications",
https://learn.microsoft.com/azure/kinect-dk/hardware-specification, depth modes table):
NFOV unbinned is 640x576 pixels, field of interest 75 deg x 65 deg (H x V), operating range
0.5-3.86 m, exposure 12.8 ms. Depth is reported per pixel as z in millimetres (Microsoft Learn,
"Azure Kinect DK depth camera", https://learn.microsoft.com/azure/kinect-dk/depth-camera), which
also states the random error as a standard deviation <= 17 mm and the systematic error as
< 11 mm + 0.1 % of the distance, and lists invalidated pixels (low signal, saturation, multi-path,
mixed pixels at edges). Tolgyessy et al., "Evaluation of the Azure Kinect and its comparison to
Kinect V1 and Kinect V2", Sensors 21(2):413, 2021, confirm both bounds up to 3.5 m.

Frames: ``T_world_camera`` (4, 4) maps camera-frame points to the world, camera frame in the
OpenCV convention of :mod:`stages.geometry.pinhole` (x right, y down, z forward). PyBullet's
view matrix is the OpenGL one (y up, looking down -z); :func:`view_matrix` converts.

PyBullet quirks handled here:

- ``computeProjectionMatrixFOV`` takes only the vertical FOV and an aspect ratio, i.e. square
  pixels; 75 x 65 deg over 640x576 is not square (fx ~ 417 px, fy ~ 452 px), so the projection
  matrix is built from fx, fy, cx, cy (:func:`projection_matrix`).
- TinyRenderer samples pixel column ``u`` at window x = u (not u + 0.5) and row ``v`` (from the
  top) at window y = H - 1 - v; the principal-point terms of the projection matrix account for
  this, so that a point projected with the intrinsics lands on the pixel PyBullet draws it in
  (tested to a fraction of a pixel).
- The depth buffer is OpenGL's nonlinear window depth d in [0, 1];
  ``z = n f / (f - (f - n) d)`` (:func:`depth_buffer_to_metric`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from stages.errors import InputError
from stages.geometry.pinhole import CameraIntrinsics
from stages.geometry.rigid import as_rigid_transform

__all__ = [
    "CameraConfig",
    "CameraFrame",
    "CameraIntrinsics",
    "DepthNoiseModel",
    "default_camera_pose",
    "depth_buffer_to_metric",
    "incidence_angles",
    "look_at",
    "projection_matrix",
    "render",
    "surface_normals",
    "view_matrix",
]

log = logging.getLogger(__name__)

# Azure Kinect DK, NFOV unbinned (hardware specification, see the module docstring).
AZURE_NFOV_WIDTH = 640
AZURE_NFOV_HEIGHT = 576
AZURE_NFOV_HFOV_DEG = 75.0
AZURE_NFOV_VFOV_DEG = 65.0
AZURE_NFOV_MIN_RANGE = 0.5
AZURE_NFOV_MAX_RANGE = 3.86

# Clip planes of the render itself, wider than the operating range so that geometry just
# outside the range is seen (and then marked missing) instead of clipped away (which would let
# the background show through). Window depth is float32; at 1.2 m with these planes one float32
# step of it is ~4 micrometres of depth, far below the sensor noise.
RENDER_NEAR = 0.02
RENDER_FAR = 6.0


@dataclass(frozen=True)
class DepthNoiseModel:
    """Depth noise and missing pixels of a time-of-flight camera (defaults: Azure Kinect NFOV).

    Applied to the clean metric depth z (m) in this order, all draws from one numpy Generator so
    that a seed fixes the result:

    1. Missing pixels at grazing incidence: a pixel whose surface is seen at incidence angle
       theta (between the surface normal and the viewing ray, from the clean depth) is dropped
       with probability ``1 / (1 + exp(-(theta - grazing_angle_deg) / grazing_width_deg))``.
       Little light returns from grazing surfaces, so ToF pixels there fail the signal test
       (the SDK's low-signal invalidation); Nguyen, Izadi & Lovell (3DIMPVT 2012) measure the
       Kinect's axial noise rising steeply as the angle nears 90 deg. Threshold and width:
       ESTIMATES (2 % of pixels dropped at 70 deg, 50 % at 78 deg, 98 % at 86 deg).
    2. Missing pixels at depth discontinuities (mixed / flying pixels, which the SDK
       invalidates): a pixel whose 4-neighbour depth jump exceeds
       ``edge_jump + edge_jump_per_metre * z`` (a missing neighbour counts as a jump) is dropped
       with probability ``edge_dropout``. Off by default (0.0): small objects 1-1.3 m away are
       only ~20-40 pixels wide, and with ``edge_dropout=1`` a 6 x 6 x 12 cm box loses 6 % and
       a 6 cm sphere 15 % of its points (measured at 1.2 m).
    3. Gaussian noise along z with ``sigma(z) = sigma_base + sigma_quad * z**2``. Defaults
       (ESTIMATES, consistent with the documented sigma <= 17 mm over the range and the
       quadratic growth with range measured for Kinect sensors): 1.5 mm at 1 m, 6.75 mm at
       2.5 m, 15.4 mm at 3.86 m.
    4. Quantisation to ``quantization`` m (the SDK reports whole millimetres); 0 disables it.

    Attributes:
        sigma_base: a in sigma(z) = a + b z^2 (m).
        sigma_quad: b in sigma(z) = a + b z^2 (1/m).
        grazing_angle_deg: incidence angle at which half the pixels are dropped (deg).
        grazing_width_deg: softness of the grazing dropout (deg); 0 makes it a hard threshold.
        edge_dropout: probability of dropping a pixel at a depth discontinuity, in [0, 1].
        edge_jump: depth jump to a neighbour that marks a discontinuity, constant part (m).
        edge_jump_per_metre: depth jump, part proportional to z (m per m).
        quantization: output depth step (m); 0 keeps float depth.
    """

    sigma_base: float = 0.0005
    sigma_quad: float = 0.0010
    grazing_angle_deg: float = 78.0
    grazing_width_deg: float = 2.0
    edge_dropout: float = 0.0
    edge_jump: float = 0.01
    edge_jump_per_metre: float = 0.01
    quantization: float = 0.001

    def __post_init__(self) -> None:
        if self.sigma_base < 0 or self.sigma_quad < 0:
            raise InputError(
                f"depth noise sigma terms must be >= 0, got {self.sigma_base}, {self.sigma_quad}"
            )
        if not 0.0 <= self.edge_dropout <= 1.0:
            raise InputError(f"edge_dropout must be a probability, got {self.edge_dropout}")
        if self.grazing_width_deg < 0 or self.quantization < 0:
            raise InputError("grazing_width_deg and quantization must be >= 0")

    def sigma(self, z: np.ndarray | float) -> np.ndarray:
        """Standard deviation (m) of the depth noise at depth ``z`` (m), same shape as ``z``."""
        z = np.asarray(z, dtype=float)
        return self.sigma_base + self.sigma_quad * z**2

    def apply(
        self, depth: np.ndarray, intrinsics: CameraIntrinsics, rng: np.random.Generator
    ) -> np.ndarray:
        """Noisy depth (H, W) float32 m from clean depth (H, W) m; 0 stays 0 (missing)."""
        depth = np.asarray(depth, dtype=float)
        valid = depth > 0
        # Draw every random field up front, in a fixed order, so results depend on the seed only.
        u_grazing = rng.random(depth.shape)
        u_edge = rng.random(depth.shape)
        gauss = rng.standard_normal(depth.shape)

        # everything below is computed at the valid pixels only (a missing pixel stays 0 whatever
        # its draws are), with the same per-pixel arithmetic as on the whole image
        pixels = np.flatnonzero(valid)
        z = depth.reshape(-1)[pixels]
        theta = _incidence_at(depth, intrinsics, pixels)
        with np.errstate(invalid="ignore", over="ignore"):
            if self.grazing_width_deg > 0:
                arg = -(np.degrees(theta) - self.grazing_angle_deg) / self.grazing_width_deg
                p_drop = 1.0 / (1.0 + np.exp(arg))
            else:
                p_drop = (np.degrees(theta) > self.grazing_angle_deg).astype(float)
        p_drop = np.where(np.isfinite(p_drop), p_drop, 0.0)
        keep = u_grazing.reshape(-1)[pixels] >= p_drop

        if self.edge_dropout > 0:
            edge = _discontinuities(depth, self.edge_jump, self.edge_jump_per_metre)
            keep &= ~(edge.reshape(-1)[pixels] & (u_edge.reshape(-1)[pixels] < self.edge_dropout))

        noisy = z + gauss.reshape(-1)[pixels] * self.sigma(z)
        if self.quantization > 0:
            noisy = np.round(noisy / self.quantization) * self.quantization
        out = np.zeros(depth.size, dtype=np.float32)
        out[pixels] = np.where(keep & (noisy > 0), noisy, 0.0)
        return out.reshape(depth.shape)


@dataclass(frozen=True)
class CameraConfig:
    """The depth camera: image size, field of view, range, pose and noise.

    Attributes:
        width: image width (pixels); Azure Kinect NFOV unbinned 640.
        height: image height (pixels); 576.
        hfov_deg: full horizontal field of view (deg); 75.
        vfov_deg: full vertical field of view (deg); 65.
        min_range: nearest valid depth (m); closer pixels are missing (0). 0.5.
        max_range: farthest valid depth (m); farther pixels (and empty background) are
            missing. 3.86.
        eye: camera position in the world (m); used with ``target`` and ``up`` when
            ``T_world_camera`` is not given.
        target: world point (m) the optical axis passes through.
        up: world direction that appears up in the image (need not be orthogonal to the axis).
        T_world_camera: camera pose, row-major 4x4 nested tuple (OpenCV camera frame); wins over
            eye/target. See :func:`default_camera_pose` for the default set-up.
        noise: add the sensor noise of ``noise_model``; False renders the clean depth.
        noise_model: the noise and missing-pixel model.
        seed: seed of the noise when :func:`render` is not given a Generator.
    """

    width: int = AZURE_NFOV_WIDTH
    height: int = AZURE_NFOV_HEIGHT
    hfov_deg: float = AZURE_NFOV_HFOV_DEG
    vfov_deg: float = AZURE_NFOV_VFOV_DEG
    min_range: float = AZURE_NFOV_MIN_RANGE
    max_range: float = AZURE_NFOV_MAX_RANGE
    eye: tuple[float, float, float] | None = None
    target: tuple[float, float, float] | None = None
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    T_world_camera: tuple[tuple[float, ...], ...] | None = None
    noise: bool = True
    noise_model: DepthNoiseModel = field(default_factory=DepthNoiseModel)
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0 < self.min_range < self.max_range:
            raise InputError(
                f"camera range must satisfy 0 < min_range < max_range, got "
                f"{self.min_range}, {self.max_range}"
            )
        if self.max_range >= RENDER_FAR:
            raise InputError(f"camera max_range must be below {RENDER_FAR} m")

    @classmethod
    def looking_at(cls, target_world_xyz: np.ndarray, **overrides: object) -> CameraConfig:
        """A config with the default pose of :func:`default_camera_pose` for a table-top point."""
        T = default_camera_pose(target_world_xyz)
        return cls(T_world_camera=_as_nested_tuple(T), **overrides)  # type: ignore[arg-type]

    @property
    def intrinsics(self) -> CameraIntrinsics:
        """Pinhole intrinsics with the configured FOVs (non-square pixels in general)."""
        return CameraIntrinsics.from_fov(self.width, self.height, self.hfov_deg, self.vfov_deg)

    def pose(self) -> np.ndarray:
        """T_world_camera (4, 4) float64 from ``T_world_camera`` or else eye/target/up."""
        if self.T_world_camera is not None:
            T = np.asarray(self.T_world_camera, dtype=float)
            as_rigid_transform(T, "camera T_world_camera")
            return T
        if self.eye is None or self.target is None:
            raise InputError(
                "camera pose missing: give T_world_camera or eye and target "
                "(e.g. CameraConfig.looking_at(table_top_point))"
            )
        return look_at(self.eye, self.target, self.up)


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """One rendered camera frame.

    Attributes:
        depth: (H, W) float32, z in metres along the optical axis; 0 = missing pixel.
        rgb: (H, W, 3) uint8 colour image (same viewpoint and intrinsics as the depth).
        segmentation: (H, W) int32 PyBullet body unique id seen by each pixel; -1 = background.
            Taken from the clean render: it marks what is visible, not which depth survived.
        intrinsics: the pinhole intrinsics of the images.
        T_world_camera: (4, 4) float64 camera pose (OpenCV camera frame).
    """

    depth: np.ndarray
    rgb: np.ndarray
    segmentation: np.ndarray
    intrinsics: CameraIntrinsics
    T_world_camera: np.ndarray


def look_at(
    eye: np.ndarray | tuple[float, float, float],
    target: np.ndarray | tuple[float, float, float],
    up: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 1.0),
) -> np.ndarray:
    """T_world_camera (4, 4) of a camera at ``eye`` looking at ``target`` (world, m).

    The camera z axis points from eye to target, x is to the right of the image and y down,
    with ``up`` appearing up in the image. If ``up`` is parallel to the viewing direction,
    world +y (or +x) is used instead.
    """
    eye = np.asarray(eye, dtype=float).reshape(3)
    target = np.asarray(target, dtype=float).reshape(3)
    up = np.asarray(up, dtype=float).reshape(3)
    if not (np.all(np.isfinite(eye)) and np.all(np.isfinite(target)) and np.all(np.isfinite(up))):
        raise InputError("camera eye, target and up must be finite")
    z = target - eye
    if np.linalg.norm(z) < 1e-9:
        raise InputError("camera eye and target coincide")
    z /= np.linalg.norm(z)
    for candidate in (up, np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])):
        x = np.cross(z, candidate)
        if np.linalg.norm(x) > 1e-6:
            break
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def default_camera_pose(
    target_world_xyz: np.ndarray | tuple[float, float, float],
    distance: float = 1.2,
    elevation_deg: float = 45.0,
    azimuth_deg: float = 0.0,
) -> np.ndarray:
    """The default fixed camera pose T_world_camera (4, 4), looking at a table-top point.

    The camera sits ``distance`` m from ``target_world_xyz`` (e.g. where the object stands on
    the table top), ``elevation_deg`` above the table plane, looking down at it with world up
    appearing up in the image. ``azimuth_deg`` is the direction from the target to the camera
    about world z, measured from world +x: with the robot base at the world origin and the table
    in front of it along +x (the world module's layout), the default 0 puts the camera across
    the table, facing the robot, so that the arm does not block the view of the object.
    1.2 m keeps the object well inside the 0.5-3.86 m range, where sigma(z) ~ 2 mm.
    """
    target = np.asarray(target_world_xyz, dtype=float).reshape(3)
    if distance <= 0:
        raise InputError(f"camera distance must be positive, got {distance}")
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    offset = distance * np.array(
        [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)]
    )
    return look_at(target + offset, target, (0.0, 0.0, 1.0))


def view_matrix(T_world_camera: np.ndarray) -> list[float]:
    """PyBullet view matrix (16 floats, column-major OpenGL) of an OpenCV-frame camera pose."""
    T = np.asarray(T_world_camera, dtype=float)
    as_rigid_transform(T, "camera T_world_camera")
    T_gl = T @ np.diag([1.0, -1.0, -1.0, 1.0])  # OpenGL camera: y up, looking along -z
    return np.linalg.inv(T_gl).flatten(order="F").tolist()


def projection_matrix(
    intrinsics: CameraIntrinsics, near: float = RENDER_NEAR, far: float = RENDER_FAR
) -> list[float]:
    """PyBullet projection matrix (16 floats, column-major OpenGL) reproducing ``intrinsics``.

    Both focal lengths and the principal point are honoured, so a 75 x 65 deg FOV over 640x576
    holds in both directions. The principal-point terms include TinyRenderer's pixel sampling
    (column u at window x = u, row v at window y = H - 1 - v; see the module docstring).
    """
    if not 0 < near < far:
        raise InputError(f"clip planes must satisfy 0 < near < far, got {near}, {far}")
    W, H = intrinsics.width, intrinsics.height
    P = np.zeros((4, 4))
    P[0, 0] = 2.0 * intrinsics.fx / W
    P[0, 2] = 1.0 - 2.0 * intrinsics.cx / W
    P[1, 1] = 2.0 * intrinsics.fy / H
    P[1, 2] = 2.0 * (intrinsics.cy + 1.0) / H - 1.0
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return P.flatten(order="F").tolist()


def depth_buffer_to_metric(
    buffer: np.ndarray, near: float = RENDER_NEAR, far: float = RENDER_FAR
) -> np.ndarray:
    """Metric depth z (m) from OpenGL window depth d in [0, 1] of a perspective projection."""
    d = np.asarray(buffer, dtype=float)
    return near * far / (far - (far - near) * d)


def surface_normals(depth: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Unit surface normals (H, W, 3) in the camera frame, estimated from a depth image (m).

    Tangents are finite differences to the left/right and up/down neighbours; on each axis the
    side with the smaller depth change is used, so pixels on an object's rim get the normal of
    their own surface rather than of the jump to the background. Normals face the camera.
    NaN where a pixel or both neighbours on an axis are missing.
    """
    height, width = intrinsics.height, intrinsics.width
    points = _PaddedPoints(depth, intrinsics)
    n = _normals_at(points, np.arange(height * width))
    return np.stack(n, axis=-1).reshape(height, width, 3)


def incidence_angles(depth: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Angle (H, W) rad between each pixel's surface normal and its viewing ray; NaN if unknown."""
    theta = np.full(np.shape(depth), np.nan)
    valid = np.flatnonzero(np.asarray(depth) > 0)  # a missing pixel has no normal
    theta.reshape(-1)[valid] = _incidence_at(depth, intrinsics, valid)
    return theta


class _PaddedPoints:
    """The back-projected points of a depth image (m, camera frame) as three flat coordinate
    arrays over the image padded by one NaN pixel on every side (missing pixels NaN too), so
    that a pixel's four neighbours are plain offsets: ``+-1`` (columns) and ``+-stride``
    (rows). The same numbers as ``intrinsics.backproject(depth)``."""

    def __init__(self, depth: np.ndarray, intrinsics: CameraIntrinsics):
        z = np.asarray(depth, dtype=float)
        if z.shape != (intrinsics.height, intrinsics.width):
            intrinsics.backproject(z)  # raises the shape error
        u, v = _ray_slopes(intrinsics)
        missing = z <= 0
        self.stride = intrinsics.width + 2
        self.coords = []
        for c in (u[None, :] * z, v[:, None] * z, z):  # rays (u, v, 1) times z
            padded = np.full((z.shape[0] + 2, z.shape[1] + 2), np.nan)
            inner = padded[1:-1, 1:-1]
            inner[...] = c
            inner[missing] = np.nan
            self.coords.append(padded.reshape(-1))

    def padded_index(self, flat: np.ndarray) -> np.ndarray:
        """Padded flat indices of unpadded flat pixel indices (row * W + column)."""
        width = self.stride - 2
        padded: np.ndarray = (flat // width + 1) * self.stride + flat % width + 1
        return padded


def _normals_at(points: _PaddedPoints, flat: np.ndarray) -> tuple[np.ndarray, ...]:
    """Normals (x, y, z components, each (N,)) at the pixels ``flat`` (N,) of
    :func:`surface_normals`, by the same per-pixel arithmetic, only at those pixels."""
    k = points.padded_index(flat)
    centre = [c[k] for c in points.coords]

    def tangent(step: int) -> list[np.ndarray]:
        fwd = [c[k + step] - o for c, o in zip(points.coords, centre, strict=True)]
        bwd = [o - c[k - step] for c, o in zip(points.coords, centre, strict=True)]
        jump_fwd, jump_bwd = np.abs(fwd[2]), np.abs(bwd[2])
        use_bwd = np.isnan(jump_fwd) | (jump_bwd < jump_fwd)
        return [np.where(use_bwd, b, f) for f, b in zip(fwd, bwd, strict=True)]

    (ux, uy, uz), (vx, vy, vz) = tangent(1), tangent(points.stride)
    n = [uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx]  # t_u x t_v
    with np.errstate(invalid="ignore", divide="ignore"):
        norm = np.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
        n = [c / norm for c in n]
        # make normals point back towards the camera
        flip = n[0] * centre[0] + n[1] * centre[1] + n[2] * centre[2] > 0
    return tuple(np.where(flip, -c, c) for c in n)


def _incidence_at(depth: np.ndarray, intrinsics: CameraIntrinsics, flat: np.ndarray) -> np.ndarray:
    """Incidence angles (N,) rad of :func:`incidence_angles` at the pixels ``flat`` (N,)."""
    nx, ny, nz = _normals_at(_PaddedPoints(depth, intrinsics), flat)
    u, v = _ray_slopes(intrinsics)
    row, col = np.divmod(flat, intrinsics.width)
    ru, rv = u[col], v[row]
    length = np.sqrt(ru * ru + rv * rv + 1.0)  # |(u, v, 1)|, the unit viewing ray's scale
    with np.errstate(invalid="ignore"):
        cos = np.clip(-(nx * (ru / length) + ny * (rv / length) + nz * (1.0 / length)), -1.0, 1.0)
    angle: np.ndarray = np.arccos(cos)
    return angle


def _ray_slopes(intrinsics: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    """``(u (W,), v (H,))``: the x and y of each column's and row's viewing ray scaled to z = 1
    (the components of ``intrinsics.rays()``, computed the same way)."""
    u = (np.arange(intrinsics.width) - intrinsics.cx) / intrinsics.fx
    v = (np.arange(intrinsics.height) - intrinsics.cy) / intrinsics.fy
    return u, v


def render(
    client_id: int, config: CameraConfig, rng: np.random.Generator | None = None
) -> CameraFrame:
    """Render one frame of the scene in PyBullet client ``client_id``.

    Args:
        client_id: the PyBullet physics client to render (DIRECT or GUI).
        config: camera model and pose.
        rng: source of the depth noise; default ``np.random.default_rng(config.seed)``.

    Returns:
        The frame: metric depth (noisy unless ``config.noise`` is False), RGB, segmentation.
    """
    intr = config.intrinsics
    T = config.pose()
    _, _, rgba, buffer, seg = p.getCameraImage(
        intr.width,
        intr.height,
        viewMatrix=view_matrix(T),
        projectionMatrix=projection_matrix(intr),
        shadow=0,
        renderer=p.ER_TINY_RENDERER,
        physicsClientId=client_id,
    )
    shape = (intr.height, intr.width)
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(*shape, 4)[..., :3].copy()
    seg = np.asarray(seg, dtype=np.int32).reshape(shape)
    z = depth_buffer_to_metric(np.asarray(buffer, dtype=np.float64).reshape(shape))
    z = np.where((z >= config.min_range) & (z <= config.max_range), z, 0.0)
    if config.noise:
        rng = rng if rng is not None else np.random.default_rng(config.seed)
        depth = config.noise_model.apply(z, intr, rng)
        depth[(depth < config.min_range) | (depth > config.max_range)] = 0.0
    else:
        depth = z.astype(np.float32)
    log.debug(
        "rendered %dx%d depth: %d valid pixels (noise %s)",
        intr.width,
        intr.height,
        int(np.count_nonzero(depth)),
        "on" if config.noise else "off",
    )
    return CameraFrame(depth=depth, rgb=rgb, segmentation=seg, intrinsics=intr, T_world_camera=T)


def _discontinuities(depth: np.ndarray, jump: float, jump_per_metre: float) -> np.ndarray:
    """(H, W) bool: valid pixels with a 4-neighbour depth jump (or a missing neighbour)."""
    z = np.where(depth > 0, depth, np.nan)
    pad = np.pad(z, 1, constant_values=np.nan)
    neighbours = np.stack([pad[1:-1, 2:], pad[1:-1, :-2], pad[2:, 1:-1], pad[:-2, 1:-1]])
    with np.errstate(invalid="ignore"):
        diff = np.abs(neighbours - z[None])
    diff = np.where(np.isnan(diff), np.inf, diff)
    edges: np.ndarray = (depth > 0) & (diff.max(axis=0) > jump + jump_per_metre * depth)
    return edges


def _as_nested_tuple(T: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in np.asarray(T, dtype=float))
