"""The pinhole camera model shared by the simulated camera and perception.

Conventions (OpenCV): the camera frame has x to the right of the image, y down the image and z
along the optical axis, out of the lens. Pixel ``(u, v)`` is column ``u``, row ``v`` of an
image stored row-major with row 0 at the top, and integer coordinates are pixel *centres*.
A point ``p_cam = (x, y, z)`` (m) with ``z > 0`` projects to ``u = fx x / z + cx``,
``v = fy y / z + cy``. Depth images hold ``z`` (not the ray length) in metres, as the Azure
Kinect SDK does; 0 marks a missing pixel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# the exception tree sits below every floor (it imports nothing); see stages.geometry.rigid
from stages.errors import InputError

__all__ = ["CameraIntrinsics"]


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of an undistorted image.

    Attributes:
        width: image width W (pixels).
        height: image height H (pixels).
        fx: focal length along u (pixels).
        fy: focal length along v (pixels).
        cx: principal point, column (pixels; (W - 1) / 2 is the image centre).
        cy: principal point, row (pixels; (H - 1) / 2 is the image centre).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0:
            raise InputError(f"camera image size must be positive, got {self.width}x{self.height}")
        values = (self.fx, self.fy, self.cx, self.cy)
        if not all(math.isfinite(v) for v in values) or self.fx <= 0 or self.fy <= 0:
            raise InputError(f"camera intrinsics must be finite with fx, fy > 0, got {values}")

    @classmethod
    def from_fov(
        cls, width: int, height: int, hfov_deg: float, vfov_deg: float
    ) -> CameraIntrinsics:
        """Intrinsics whose full horizontal and vertical fields of view are the given angles.

        The FOV is measured edge to edge of the image (W and H pixels wide), so
        ``fx = W / (2 tan(hfov / 2))`` and ``fy = H / (2 tan(vfov / 2))``; the principal point is
        the image centre. Pixels are square only when the two FOVs agree with the aspect ratio.
        """
        for name, fov in (("horizontal", hfov_deg), ("vertical", vfov_deg)):
            if not 0.0 < fov < 180.0:
                raise InputError(f"{name} field of view must be in (0, 180) degrees, got {fov}")
        fx = width / (2.0 * math.tan(math.radians(hfov_deg) / 2.0))
        fy = height / (2.0 * math.tan(math.radians(vfov_deg) / 2.0))
        return cls(width, height, fx, fy, (width - 1) / 2.0, (height - 1) / 2.0)

    @property
    def K(self) -> np.ndarray:
        """The 3x3 camera matrix, (3, 3) float64."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fov_deg(self) -> tuple[float, float]:
        """Full (horizontal, vertical) field of view in degrees, computed from fx, fy, W, H."""
        h = 2.0 * math.degrees(math.atan(self.width / (2.0 * self.fx)))
        v = 2.0 * math.degrees(math.atan(self.height / (2.0 * self.fy)))
        return h, v

    def project(self, points_camera: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N, 2) float ``(u, v)`` of camera-frame points (N, 3) m, z > 0."""
        p = np.asarray(points_camera, dtype=float).reshape(-1, 3)
        z = p[:, 2]
        return np.stack([self.fx * p[:, 0] / z + self.cx, self.fy * p[:, 1] / z + self.cy], axis=1)

    def rays(self) -> np.ndarray:
        """Per-pixel ray directions (H, W, 3) in the camera frame, scaled so that z = 1."""
        u = (np.arange(self.width) - self.cx) / self.fx
        v = (np.arange(self.height) - self.cy) / self.fy
        uu, vv = np.meshgrid(u, v)
        return np.stack([uu, vv, np.ones_like(uu)], axis=-1)

    def backproject(self, depth: np.ndarray) -> np.ndarray:
        """Camera-frame points (H, W, 3) m of a depth image (H, W) m; missing pixels give z = 0."""
        depth = np.asarray(depth, dtype=float)
        if depth.shape != (self.height, self.width):
            raise InputError(
                f"depth image has shape {depth.shape}, but the intrinsics are for "
                f"({self.height}, {self.width}) (rows, columns)"
            )
        return self.rays() * depth[..., None]
