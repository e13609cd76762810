"""Linearised Coulomb friction cones: a contact force inside the cone of half-angle atan(mu)
about an inward normal as a non-negative combination of a pyramid's edges (the standard
linearisation of grasp analysis, e.g. Kerr & Roth 1986)."""

from __future__ import annotations

import math

import numpy as np

FRICTION_EDGES = 8
"""Sides of the pyramid that linearises each friction cone (it lies inside the cone, its edges
on it: the inscribed radius is cos(pi / 8) = 0.92 of the cone's)."""


def pyramid_edges(normal: np.ndarray, mu: float, edges: int = FRICTION_EDGES) -> np.ndarray:
    """(edges, 3): the edges ``n + mu (cos a t1 + sin a t2)`` of the friction pyramid about the
    unit ``normal`` (3,) (any frame) for friction ``mu``; a force with normal component N is a
    combination of them with weights that sum to N."""
    normal = np.asarray(normal, float)
    normal = normal / np.linalg.norm(normal)
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(normal, helper)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(normal, t1)
    angles = 2.0 * math.pi * np.arange(edges) / edges
    return normal + mu * (np.cos(angles)[:, None] * t1 + np.sin(angles)[:, None] * t2)


def pyramid_wrenches(
    point: np.ndarray, normal: np.ndarray, mu: float, about: np.ndarray, edges: int = FRICTION_EDGES
) -> tuple[np.ndarray, np.ndarray]:
    """The friction pyramid's edges (edges, 3) at contact ``point`` (3,) m and the (6, edges)
    wrenches they exert, force over moment about ``about`` (3,) m: the columns of a grasp
    matrix, whose non-negative combinations are the contact's forces and their wrenches."""
    pyramid = pyramid_edges(normal, mu, edges)
    arm = np.asarray(point, float) - np.asarray(about, float)
    return pyramid, np.concatenate([pyramid.T, np.cross(arm, pyramid).T])
