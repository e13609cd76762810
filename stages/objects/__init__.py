"""Object sets: the paper's test objects from primitives, training shapes, real mesh folders.

Every object is an :class:`ObjectModel`: a name, mass, category, true surface mesh (object
frame, metres) and ``spawn(client_id, position_xyz, yaw)`` into a PyBullet client, returning a
:class:`SpawnedObject` handle. Sets are reached through :func:`load_object_set` and
:func:`get_object` (``ycb-like``, ``train``, or a folder). Friction and compliance are not the
objects': they are :class:`ContactParams` of the physics config (``SimConfig.object_contact``).
"""

from stages.objects.contact import DEFAULT_CONTACT, ContactParams
from stages.objects.mass import MassProperties
from stages.objects.model import CATEGORIES, ObjectModel, RigidObject, SpawnedObject
from stages.objects.registry import OBJECT_SETS, get_object, load_object_set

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
