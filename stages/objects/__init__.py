"""Object sets: the paper's test objects from primitives, training shapes, real mesh folders.

Every object is an :class:`ObjectModel`: a name, mass, category, true surface mesh (object
frame, metres) and ``spawn(client_id, position_xyz, yaw)`` into a PyBullet client, returning a
:class:`SpawnedObject` handle. Sets are reached through :func:`load_object_set` and
:func:`get_object` (``ycb-like``, ``train``, or a folder). Friction and compliance are not the
objects': they are :class:`ContactParams` of the physics config (``SimConfig.object_contact``).
"""

import importlib

_EXPORTS = {
    "DEFAULT_CONTACT": "stages.objects.contact",
    "ContactParams": "stages.objects.contact",
    "MassProperties": "stages.objects.mass",
    "CATEGORIES": "stages.objects.model",
    "ObjectModel": "stages.objects.model",
    "RigidObject": "stages.objects.model",
    "SpawnedObject": "stages.objects.model",
    "OBJECT_SETS": "stages.objects.registry",
    "get_object": "stages.objects.registry",
    "load_object_set": "stages.objects.registry",
}
"""Each public name and the module that defines it, imported on first use (PEP 562): a module
of this package (``stages.objects.checks``, say) then imports without trimesh and scipy."""


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "CATEGORIES",
    "DEFAULT_CONTACT",
    "OBJECT_SETS",
    "ContactParams",
    "MassProperties",
    "ObjectModel",
    "RigidObject",
    "SpawnedObject",
    "get_object",
    "load_object_set",
]
