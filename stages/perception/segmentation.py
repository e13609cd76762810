"""Table-top segmentation: remove the table plane (open3d RANSAC), keep the object cluster
(open3d DBSCAN).

Input and output clouds are world-frame (N, 3) float64 in metres. The table plane is
``(a, b, c, d)`` with a unit normal ``(a, b, c)`` pointing up (world +z side), so that
``a x + b y + c z + d`` is a point's height above the table (m).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from stages.errors import PerceptionFailure
from stages.perception.cloud import check_points

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SegmentationConfig:
    """Parameters of table removal and object clustering.

    Attributes:
        plane_distance: RANSAC inlier distance of the table plane (m). About 2.5 sigma of the
            depth noise at 1.2 m, so that nearly all table points are inliers.
        plane_iterations: RANSAC iterations.
        plane_max_tilt_deg: largest angle between the fitted plane's normal and world up for it
            to count as the table (deg); steeper planes (a large box side) are skipped.
        plane_attempts: planes tried before giving up on finding a horizontal one.
        min_height: points lower than this above the table plane are table (m); also removes
            everything under the table.
        cluster_eps: DBSCAN neighbourhood radius (m); several pixel spacings at 1-1.3 m
            (~3 mm), small enough to keep objects 2 cm apart separate.
        cluster_min_points: DBSCAN core-point neighbour count.
        search_radius: the object cluster must come within this horizontal distance (m) of the
            expected object location, when one is given.
        min_object_points: fewest points an object cluster may have.
        stack_overlap: another cluster joins the object when at least this share of its points
            lies over (or under) the object's horizontal footprint: the parts of one tall
            object whose middle the camera cannot see (a drill's battery under its body) come
            out as separate clusters stacked on the same footprint. None: no merging.
        seed: seed of open3d's RANSAC sampler.
    """

    plane_distance: float = 0.005
    plane_iterations: int = 1000
    plane_max_tilt_deg: float = 15.0
    plane_attempts: int = 3
    min_height: float = 0.005
    cluster_eps: float = 0.012
    cluster_min_points: int = 10
    search_radius: float = 0.15
    min_object_points: int = 30
    stack_overlap: float | None = 0.5
    seed: int = 0


@dataclass(frozen=True, eq=False)
class Segmentation:
    """Result of :func:`segment_object`.

    Attributes:
        object_indices: (M,) int64 indices of the object's points in the input cloud.
        table_plane: (4,) float64 plane (a, b, c, d), unit normal up; height = n . p + d.
        table_inliers: number of RANSAC inliers of the table plane.
        n_clusters: number of DBSCAN clusters found above the table.
    """

    object_indices: np.ndarray
    table_plane: np.ndarray
    table_inliers: int
    n_clusters: int


def height_above_plane(points: np.ndarray, plane: np.ndarray) -> np.ndarray:
    """Signed height (N,) m of world points (N, 3) above a plane (a, b, c, d) with unit normal."""
    plane = np.asarray(plane, dtype=float)
    return np.asarray(points, dtype=float) @ plane[:3] + plane[3]


def fit_table_plane(
    points: np.ndarray, config: SegmentationConfig = SegmentationConfig()
) -> tuple[np.ndarray, np.ndarray]:
    """The table plane of a world cloud: the first near-horizontal RANSAC plane.

    RANSAC (open3d ``segment_plane``, seeded) proposes a plane; a plane steeper than
    ``plane_max_tilt_deg`` is set aside and RANSAC runs again on the rest. The accepted plane is
    refined by alternating least-squares fits and inlier selection until the inlier set stops
    changing. open3d's RANSAC is multi-threaded and not repeatable even with a seed; the
    refinement lands on the same inlier set (hence bit-identical results) from any of the
    near-identical planes it returns.

    Args:
        points: (N, 3) world cloud (m).
        config: thresholds and seed.

    Returns:
        ``(plane, inliers)``: (4,) plane with unit normal up, and (K,) int64 inlier indices.
    """
    import open3d as o3d  # here, not at import: a stage that only reads configs skips it

    pts = check_points(points, "cloud for table fitting", min_points=3)
    remaining = np.arange(len(pts))
    o3d.utility.random.seed(config.seed)
    for attempt in range(config.plane_attempts):
        if len(remaining) < 3:
            break
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts[remaining]))
        model, inl = pcd.segment_plane(config.plane_distance, 3, config.plane_iterations)
        inl = remaining[np.asarray(inl, dtype=np.int64)]
        normal = np.asarray(model[:3], dtype=float)
        normal /= np.linalg.norm(normal)
        tilt = math.degrees(math.acos(min(1.0, abs(normal[2]))))
        if tilt <= config.plane_max_tilt_deg:
            plane, inl = _refine_plane(pts, remaining, inl, config.plane_distance)
            log.debug("table plane %s from %d inliers (attempt %d)", plane, len(inl), attempt + 1)
            return plane, inl
        log.debug("plane %d tilted %.1f deg from horizontal: not the table", attempt + 1, tilt)
        remaining = np.setdiff1d(remaining, inl, assume_unique=True)
    raise PerceptionFailure(
        f"no table plane found: no RANSAC plane within {config.plane_max_tilt_deg} deg of "
        f"horizontal in {config.plane_attempts} tries"
    )


def cluster_points(points: np.ndarray, eps: float, min_points: int) -> np.ndarray:
    """DBSCAN labels (N,) int64 of a cloud (N, 3); -1 marks noise (open3d ``cluster_dbscan``)."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=float)))
    return np.asarray(pcd.cluster_dbscan(eps=eps, min_points=min_points), dtype=np.int64)


def segment_object(
    cloud_world: np.ndarray,
    config: SegmentationConfig = SegmentationConfig(),
    expected_object_xyz: np.ndarray | None = None,
) -> Segmentation:
    """Find the object standing on the table in a world cloud.

    Removes the table plane and everything below ``min_height`` above it, clusters the rest
    with DBSCAN and keeps the largest cluster that comes within ``search_radius`` (horizontal
    distance) of ``expected_object_xyz``; without an expected location, the largest cluster.
    Clusters stacked on that cluster's horizontal footprint join it (``stack_overlap``).

    Args:
        cloud_world: (N, 3) world cloud (m), usually cropped to the workspace.
        config: segmentation parameters.
        expected_object_xyz: (3,) rough object location in the world (m), or None.

    Returns:
        The object's point indices and the table plane. Raises InputError when no table or no
        object cluster of at least ``min_object_points`` points is found.
    """
    pts = check_points(cloud_world, "cloud to segment", min_points=3)
    plane, inliers = fit_table_plane(pts, config)
    above = np.flatnonzero(height_above_plane(pts, plane) > config.min_height)
    if len(above) < config.min_object_points:
        raise PerceptionFailure(
            f"no object on the table: only {len(above)} points more than "
            f"{config.min_height * 1000:.0f} mm above the table plane"
        )
    labels = cluster_points(pts[above], config.cluster_eps, config.cluster_min_points)
    n_clusters = int(labels.max()) + 1 if len(labels) else 0
    best, best_size = -1, 0
    for label in range(n_clusters):
        members = labels == label
        size = int(members.sum())
        if size < config.min_object_points or size <= best_size:
            continue
        if expected_object_xyz is not None:
            target = np.asarray(expected_object_xyz, dtype=float).reshape(3)
            d_xy = np.linalg.norm(pts[above[members], :2] - target[:2], axis=1).min()
            if d_xy > config.search_radius:
                continue
        best, best_size = label, size
    if best < 0:
        where = (
            f" within {config.search_radius} m of {np.round(expected_object_xyz, 3).tolist()}"
            if expected_object_xyz is not None
            else ""
        )
        raise PerceptionFailure(
            f"no object cluster of >= {config.min_object_points} points found{where} "
            f"({n_clusters} clusters above the table)"
        )
    members = labels == best
    if config.stack_overlap is not None:
        members = _join_stacked(pts[above], labels, best, config.stack_overlap)
    object_indices = above[members]
    log.debug(
        "object cluster: %d points (%d clusters, %d table inliers)",
        len(object_indices),
        n_clusters,
        len(inliers),
    )
    return Segmentation(object_indices, plane, len(inliers), n_clusters)


def _footprint(points_xy: np.ndarray):
    """The Delaunay triangulation of ``points_xy`` (K, 2), whose union is their convex hull;
    None when they are degenerate (collinear, too few)."""
    from scipy.spatial import Delaunay, QhullError

    try:
        return Delaunay(points_xy)
    except (QhullError, ValueError):
        return None


BOX_MARGIN = 1e-3
"""m; points this far outside a footprint's bounding box are not asked of its triangulation
(far beyond the tolerance of ``find_simplex``, which is of the order of 1e-13 of the
footprint's size, so the answers are the same)."""


def _inside(footprint, points_xy: np.ndarray) -> np.ndarray:
    """(N,) bool: which of ``points_xy`` (N, 2) lie inside ``footprint`` (:func:`_footprint`;
    all False for None). Only the points within :data:`BOX_MARGIN` of its bounding box are
    located in the triangulation."""
    inside = np.zeros(len(points_xy), dtype=bool)
    if footprint is None:
        return inside
    lo, hi = footprint.min_bound - BOX_MARGIN, footprint.max_bound + BOX_MARGIN
    near = np.all((points_xy >= lo) & (points_xy <= hi), axis=1)
    inside[near] = footprint.find_simplex(points_xy[near]) >= 0
    return inside


def _inside_footprint(footprint: np.ndarray, points_xy: np.ndarray) -> np.ndarray:
    """(N,) bool: which of ``points_xy`` (N, 2) lie inside the convex hull of ``footprint``
    (K, 2) (all False when the footprint is degenerate)."""
    return _inside(_footprint(footprint), points_xy)


def _join_stacked(points: np.ndarray, labels: np.ndarray, best: int, overlap: float) -> np.ndarray:
    """(N,) bool: cluster ``best`` of ``points`` (N, 3) with ``labels`` (N,), and every other
    cluster at least ``overlap`` of whose points lie inside its horizontal footprint, or that
    holds ``overlap`` of its points inside its own (parts of one object stacked on one
    footprint, the camera blind to what joins them). The best cluster's footprint is
    triangulated once, not once per other cluster."""
    members = labels == best
    chosen_xy = points[members, :2]
    chosen = _footprint(chosen_xy)
    for label in range(int(labels.max()) + 1):
        other = labels == label
        if label == best or not other.any():
            continue
        other_xy = points[other, :2]
        over = _inside(chosen, other_xy).mean() >= overlap
        if over or _inside_footprint(other_xy, chosen_xy).mean() >= overlap:
            log.info("joined a cluster of %d points stacked on the object's footprint", other.sum())
            members |= other
    return members


def _refine_plane(
    points: np.ndarray, candidates: np.ndarray, inliers: np.ndarray, distance: float
) -> tuple[np.ndarray, np.ndarray]:
    """Alternate a least-squares plane fit and inlier selection (within ``distance`` among
    ``candidates``) until the inliers repeat; returns the plane (4,) and the inliers (K,)."""
    inliers = np.sort(inliers)
    for _ in range(20):
        plane = _refit_plane(points[inliers])
        near = np.abs(height_above_plane(points[candidates], plane)) <= distance
        updated = np.sort(candidates[near])
        if np.array_equal(updated, inliers):
            break
        inliers = updated
    return _refit_plane(points[inliers]), inliers


def _refit_plane(points: np.ndarray) -> np.ndarray:
    """Least-squares plane (4,) through points (K, 3), normal oriented towards world +z."""
    centroid = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centroid, full_matrices=False)
    normal = vt[-1]
    if normal[2] < 0:
        normal = -normal
    return np.append(normal, -normal @ centroid)
