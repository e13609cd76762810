"""A picture of data-collection grasps (``docs/grasps.png``): each row one trial, after closing
(left) and after the lift and hold (right), labelled success or failure.

``python -m stages.grasp_gallery OUT.png [N]`` (``make docs-pictures``) runs the first trials of
``collect``'s schedule for the ``train`` set with seed 0 until it has N executed grasps.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from stages.collect import trial_specs
from stages.collection.trial import TrialConfig, run_trial
from stages.io.atomic import atomic_path


def gallery(object_set: str = "train", n: int = 6, seed: int = 0) -> np.ndarray:
    """(n * 240, 640, 3) uint8 picture of the first ``n`` executed trials."""
    from stages.objects.registry import load_object_set

    names = list(load_object_set(object_set))
    rows, index = [], 0
    while len(rows) < n:
        spec = trial_specs(object_set, names, seed, index, 1)[0]
        index += 1
        record = run_trial(
            spec.object_set, spec.object_name, spec.yaw, spec.seed, TrialConfig(snapshots=True)
        )
        if "snapshots" not in record:
            continue
        row = Image.fromarray(
            np.concatenate([record["snapshots"]["closed"], record["snapshots"]["lifted"]], axis=1)
        )
        text = (
            f"trial {spec.index}: {spec.object_name}  {record['approach']}  "
            f"{'SUCCESS' if record['label'] else 'failure'}  "
            f"tips in contact {record['tips_in_contact']}"
        )
        ImageDraw.Draw(row).text((6, 4), text, fill=(0, 0, 0))
        rows.append(np.asarray(row))
    return np.concatenate(rows, axis=0)


if __name__ == "__main__":
    import torch

    torch.set_num_threads(1)
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/grasps.png")
    with atomic_path(out) as tmp:
        Image.fromarray(gallery(n=int(sys.argv[2]) if len(sys.argv) > 2 else 6)).save(
            tmp, format="PNG"
        )
    print(out)
