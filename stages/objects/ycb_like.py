"""The ``ycb-like`` set: the paper's 18 test objects built from primitives.

Sizes and masses come from ``data/objects/ycb_like.yaml`` (YCB listing, reference
``shared/reference/biotac_ycb_contact_facts.md`` §2). Each shape kind has one builder returning
an :class:`~stages.objects.model.ObjectModel` whose object frame has its origin at the centre of
the bottom face, +z up, in the upright rest pose; collision is made of exact PyBullet primitives
and the surface is one closed mesh per solid (see ``stages.objects.surfaces``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import trimesh

from stages.errors import InputError
from stages.objects.chain import ChainLayout, ChainObject
from stages.objects.model import ObjectModel, RigidObject
from stages.objects.parts import Part
from stages.objects.shell import RevolvedShell
from stages.objects.spec import ObjectSpec, load_spec
from stages.objects.surfaces import (
    box_corner_angles,
    box_radii,
    extrude,
    loft,
    ring_angles,
    stadium_junction_angles,
    stadium_radii,
)

SET_NAME = "ycb-like"
RING_COUNT = 96
"""Angles per ring of round surfaces (a multiple of 4: +-x, +-y extremes are vertices)."""
SHELL_SEGMENTS = 24
"""Wall boxes around a cup, bowl or pitcher (corners stand out < 1 mm at r < 0.1 m)."""


def ycb_like_specs() -> tuple[ObjectSpec, ...]:
    """The 18 object specs, in the paper's order (tall first)."""
    return load_spec("ycb_like.yaml")[1]


def ycb_like_names() -> list[str]:
    """CLI slugs of the 18 objects (``soft_scrub``, ``master_chef``, ...)."""
    return [spec.name for spec in ycb_like_specs()]


def ycb_like_object(name: str) -> ObjectModel:
    """The ycb-like object named ``name`` (slug, display name or alias; case-insensitive)."""
    key = normalise_name(name)
    for spec in ycb_like_specs():
        keys = {spec.name, spec.display_name, spec.ycb_id, *spec.aliases}
        if key in {normalise_name(k) for k in keys}:
            return build(spec)
    raise InputError(
        f"unknown object {name!r} in set {SET_NAME}; expected one of: "
        + ", ".join(ycb_like_names())
    )


def normalise_name(name: str) -> str:
    """Lower-case slug form of a name: spaces and hyphens to ``_``, apostrophes dropped."""
    return name.strip().lower().replace("'", "").replace(" ", "_").replace("-", "_")


def build(spec: ObjectSpec) -> ObjectModel:
    """Build one object from its spec (dispatch on ``spec.shape``)."""
    builder = _BUILDERS[spec.shape]
    return builder(spec)


# ------------------------------------------------------------------------------ helpers


def _meta(spec: ObjectSpec) -> dict:
    return {
        "ycb_id": spec.ycb_id,
        "shape": spec.shape,
        "source": "data/objects/ycb_like.yaml; shared/reference/biotac_ycb_contact_facts.md §2",
        "estimates": spec.estimates,
    }


def _rigid(
    spec: ObjectSpec, collision: list[Part], surface: Callable[[], trimesh.Trimesh]
) -> RigidObject:
    return RigidObject(
        spec.name,
        SET_NAME,
        mass=spec.mass,
        collision=collision,
        surface=surface,
        display_name=spec.display_name,
        category=spec.category,
        rgba=spec.rgba,
        meta=_meta(spec),
    )


def _box_rings(sx: float, sy: float, z0: float, z1: float, angles: np.ndarray) -> list:
    r = box_radii(angles, sx, sy)
    return [(r, z0), (r, z1)]


def _circle_rings(radius: float, z0: float, z1: float, angles: np.ndarray) -> list:
    r = np.full(len(angles), radius)
    return [(r, z0), (r, z1)]


# ------------------------------------------------------------------------------ builders


def _box(spec: ObjectSpec) -> ObjectModel:
    sx, sy, sz = spec.size
    collision = [Part("box", (sx, sy, sz), (0.0, 0.0, 0.5 * sz))]

    def surface() -> trimesh.Trimesh:
        angles = ring_angles(4, box_corner_angles(sx, sy))
        return loft(_box_rings(sx, sy, 0.0, sz, angles), angles)

    return _rigid(spec, collision, surface)


def _cylinder(spec: ObjectSpec) -> ObjectModel:
    radius, height = 0.5 * spec.size["diameter"], spec.size["height"]
    collision = [Part("cylinder", (radius, height), (0.0, 0.0, 0.5 * height))]

    def surface() -> trimesh.Trimesh:
        angles = ring_angles(RING_COUNT)
        return loft(_circle_rings(radius, 0.0, height, angles), angles)

    return _rigid(spec, collision, surface)


def _bottle(spec: ObjectSpec) -> ObjectModel:
    sx, sy, body_h = spec.size["body"]
    cap_r, cap_h = 0.5 * spec.size["cap_diameter"], spec.size["cap_height"]
    collision = [
        Part("box", (sx, sy, body_h), (0.0, 0.0, 0.5 * body_h)),
        Part("cylinder", (cap_r, cap_h), (0.0, 0.0, body_h + 0.5 * cap_h)),
    ]

    def surface() -> trimesh.Trimesh:
        angles = ring_angles(RING_COUNT, box_corner_angles(sx, sy))
        rings = _box_rings(sx, sy, 0.0, body_h, angles)
        rings += _circle_rings(cap_r, body_h, body_h + cap_h, angles)
        return loft(rings, angles)

    return _rigid(spec, collision, surface)


def _oval_bottle(spec: ObjectSpec) -> ObjectModel:
    length, width, body_h = spec.size["body"]
    straight = length - width  # the flat part of the stadium, between the round ends
    cap_r, cap_h = 0.5 * spec.size["cap_diameter"], spec.size["cap_height"]
    collision = [
        Part("box", (straight, width, body_h), (0.0, 0.0, 0.5 * body_h)),
        Part("cylinder", (0.5 * width, body_h), (0.5 * straight, 0.0, 0.5 * body_h)),
        Part("cylinder", (0.5 * width, body_h), (-0.5 * straight, 0.0, 0.5 * body_h)),
        Part("cylinder", (cap_r, cap_h), (0.0, 0.0, body_h + 0.5 * cap_h)),
    ]

    def surface() -> trimesh.Trimesh:
        angles = ring_angles(RING_COUNT, stadium_junction_angles(straight, width))
        r_body = stadium_radii(angles, straight, width)
        rings = [(r_body, 0.0), (r_body, body_h)]
        rings += _circle_rings(cap_r, body_h, body_h + cap_h, angles)
        return loft(rings, angles)

    return _rigid(spec, collision, surface)


def _shell_object(spec: ObjectSpec, shell: RevolvedShell) -> ObjectModel:
    return _rigid(spec, shell.parts(), lambda: shell.surface(RING_COUNT))


def _cup(spec: ObjectSpec) -> ObjectModel:
    s = spec.size
    rim = 0.5 * s["rim_diameter"]
    bottom = rim * float(s["bottom_ratio"])
    shell = RevolvedShell.with_height(
        ((bottom, 0.0), (rim, s["height"])), s["height"], s["wall"], s["base"], SHELL_SEGMENTS
    )
    return _shell_object(spec, shell)


def _bowl(spec: ObjectSpec) -> ObjectModel:
    s = spec.size
    profile = tuple((float(r), float(z)) for r, z in s["profile"])
    shell = RevolvedShell.with_height(profile, s["height"], s["wall"], s["base"], SHELL_SEGMENTS)
    return _shell_object(spec, shell)


def _pitcher(spec: ObjectSpec) -> ObjectModel:
    s, h = spec.size, spec.size["handle"]
    radius, height = 0.5 * s["diameter"], s["height"]
    shell = RevolvedShell.with_height(
        ((radius, 0.0), (radius, height)), height, s["wall"], s["base"], SHELL_SEGMENTS
    )
    # handle: a C in the x-z plane on +x, its arms ending on the wall's tangent plane x = radius
    x0, x2 = radius, radius + h["reach"]
    x1 = x2 - h["bar"]
    z0, z1 = h["z_low"] - 0.5 * h["arm"], h["z_low"] + 0.5 * h["arm"]
    z2, z3 = h["z_high"] - 0.5 * h["arm"], h["z_high"] + 0.5 * h["arm"]
    width = h["width"]
    handle_parts = [
        Part("box", (x2 - x0, width, h["arm"]), (0.5 * (x0 + x2), 0.0, h["z_low"])),
        Part("box", (x2 - x0, width, h["arm"]), (0.5 * (x0 + x2), 0.0, h["z_high"])),
        Part("box", (h["bar"], width, z2 - z1), (0.5 * (x1 + x2), 0.0, 0.5 * (z1 + z2))),
    ]
    polygon = np.array(
        [
            [x0, z0],
            [x2, z0],
            [x2, z1],
            [x2, z2],
            [x2, z3],
            [x0, z3],
            [x0, z2],
            [x1, z2],
            [x1, z1],
            [x0, z1],
        ]
    )
    triangles = np.array(
        [[0, 1, 2], [0, 2, 8], [0, 8, 9], [8, 2, 3], [8, 3, 7], [7, 3, 4], [7, 4, 5], [7, 5, 6]]
    )
    T_obj_poly = np.eye(4)
    T_obj_poly[:3, :3] = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # u=x, v=z

    def surface() -> trimesh.Trimesh:
        # two closed shells that touch along the arms' end faces (no overlap)
        body = shell.surface(RING_COUNT)
        handle = extrude(polygon, triangles, width, T_obj_poly)
        return trimesh.util.concatenate([body, handle])

    return _rigid(spec, shell.parts() + handle_parts, surface)


def _chain(spec: ObjectSpec) -> ObjectModel:
    s = spec.size
    layout = ChainLayout(
        links=int(s["links"]),
        pitch=s["pitch"],
        radius=s["link_radius"],
        end_gap=s["end_gap"],
        inner_radius=s["inner_radius"],
        spacing=s["spacing"],
    )
    return ChainObject(
        spec.name,
        SET_NAME,
        mass=spec.mass,
        layout=layout,
        display_name=spec.display_name,
        category=spec.category,
        rgba=spec.rgba,
        meta=_meta(spec),
    )


_BUILDERS: dict[str, Callable[[ObjectSpec], ObjectModel]] = {
    "box": _box,
    "cylinder": _cylinder,
    "bottle": _bottle,
    "oval_bottle": _oval_bottle,
    "cup": _cup,
    "bowl": _bowl,
    "pitcher": _pitcher,
    "chain": _chain,
}
