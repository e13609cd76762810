"""Temporary re-export: the signed distance sources moved to :mod:`stages.geometry.sdf` and
:func:`as_rigid_transform` to :mod:`stages.geometry.rigid`. Import them from there; this module
goes once its last importers have moved."""

from stages.geometry.rigid import as_rigid_transform
from stages.geometry.sdf import (
    ON_SURFACE,
    WINDING_INSIDE,
    AboveTableSDF,
    DistanceQuery,
    MeshSDF,
    SignedDistance,
    as_query_points,
)

__all__ = [
    "ON_SURFACE",
    "WINDING_INSIDE",
    "AboveTableSDF",
    "DistanceQuery",
    "MeshSDF",
    "SignedDistance",
    "as_query_points",
    "as_rigid_transform",
]
