"""Validation splits by object, so validation measures generalisation to unseen objects.

An object's side of the split depends only on its name and the split seed (a hash), never on
which other objects a dataset holds: a dataset that grows by collection keeps every earlier
object on the same side, and the train and validation sets never share an object.
"""

from __future__ import annotations

import hashlib

import numpy as np

from stages.errors import InputError


def is_validation_object(name: str, fraction: float, seed: int) -> bool:
    """True when object ``name`` falls in the validation share ``fraction`` for ``seed``."""
    digest = hashlib.sha256(f"{seed}:{name}".encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2**64 < fraction


def split_by_object(names, fraction: float = 0.1, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Row indices (train, validation) for rows whose object is ``names[i]``.

    Args:
        names: (N,) object name per row.
        fraction: share of *objects* held out (Lu et al. hold out 10 %).
        seed: split seed.

    Returns:
        two sorted int arrays of row indices; every object's rows are on one side.
    """
    if not 0.0 < fraction < 1.0:
        raise InputError(f"validation fraction must be in (0, 1), got {fraction}")
    names = [n.decode() if isinstance(n, bytes) else str(n) for n in names]
    side = {n: is_validation_object(n, fraction, seed) for n in set(names)}
    val = np.array([i for i, n in enumerate(names) if side[n]], dtype=np.int64)
    train = np.array([i for i, n in enumerate(names) if not side[n]], dtype=np.int64)
    if len(val) == 0 or len(train) == 0:
        raise InputError(
            f"a {fraction:.0%} split by object of {len(side)} objects leaves one side empty; "
            "collect more objects or change --val-fraction"
        )
    return train, val
