"""How a collection's labels depend on the preshape (issue 16: the preshape must decide the
outcome, or h_p has nothing to learn).

From a ``grasps.h5`` (:mod:`stages.io.grasp_dataset`) it reports:

- success by approach (``top``: the palm's palmar normal, +x, points down in the perceived
  object frame, z within 45 deg of vertical; ``side`` otherwise) and by object family (the
  name's prefix: ``blob``, ``box``, ``tall``, ``low``, ...);
- top grasps by the grasp centre's height above the perceived top face, in the bins of the
  collection's standoffs with their back-offs (6 / 7.5 / 9 / 10.5 cm: the heuristic's 6 cm
  plus 0 / 1.5 / 3 / 4.5 cm); the grasp centre is :data:`GRASP_CENTRE_PALM` in the palm frame;
- success by thirds of the finger spread (std of the three fingers' joint 0, rad) and of the
  thumb's rotation (joint 12, rad);
- ``mixed_objects``: the share of objects with two or more grasps that have both outcomes
  (1: every object can be grasped well and badly, so the preshape decides; 0: the object
  alone decides);
- ``preshape_auc``: the out-of-fold ROC-AUC of gradient-boosted trees (scikit-learn's
  ``HistGradientBoostingClassifier``, fixed seed) that see only the perceived size (3), the
  palm pose in the perceived object frame (position m, rotation matrix) and the 8 preshape
  joints, in 5 folds grouped by object (unseen objects, as h_p is validated). A reference for
  what the preshape alone says about the label; h_p sees the voxel grid as well;
- with ``--with-mass``, ``preshape_and_mass_auc``: the same trees given each object's true
  mass as well (kg, from the object set the file names; the density behind it is drawn per
  object and no sensor sees it). What it adds over ``preshape_auc`` is label spread that the
  hidden mass explains, which no classifier of the observations can.

Run ``python -m stages.collection.label_study FILE [--with-mass] [--out JSON]``; it prints the
summary and writes it as JSON. Rates are ``{"rate": r, "n": n}`` (``rate`` None for an empty group).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from stages.errors import InputError

GRASP_CENTRE_PALM = np.array([0.0113, 0.0, 0.055])
"""m, palm frame: the palmar face (x) and between the finger pads and the thumb (z), the
heuristic's grasp centre (:mod:`stages.planning.heuristic_preshape`)."""
HEIGHT_BIN_EDGES = (0.0675, 0.0825, 0.0975)
"""m; grasp-centre height above the top face between the 6 / 7.5 / 9 / 10.5 cm standoffs."""
FOLDS = 5


def _rate(labels: np.ndarray, mask: np.ndarray) -> dict[str, Any]:
    n = int(mask.sum())
    return {"rate": float(labels[mask].mean()) if n else None, "n": n}


def _thirds(labels: np.ndarray, values: np.ndarray) -> list[dict[str, Any]]:
    edges = np.quantile(values, [1 / 3, 2 / 3])
    bins = np.digitize(values, edges)
    return [_rate(labels, bins == k) for k in range(3)]


def load(path: str | Path, with_mass: bool = False) -> dict[str, np.ndarray]:
    """The committed rows' ``label``, ``T_object_palm``, ``size``, ``preshape_joints`` and
    ``object_name`` of a ``grasps.h5``, plus its ``trials_done`` and ``no_preshape``; with
    ``with_mass``, ``mass`` (N,) kg: each row's object's true mass."""
    from stages.io.grasp_dataset import open_grasps

    with open_grasps(path) as file:
        n = int(file.attrs["committed"])
        arrays = {
            name: file[name][:n]
            for name in ("label", "T_object_palm", "size", "preshape_joints", "object_name")
        }
        arrays["object_name"] = np.array(
            [v.decode() if isinstance(v, bytes) else str(v) for v in arrays["object_name"]]
        )
        arrays["trials_done"] = np.array(int(file.attrs["trials_done"]))
        arrays["no_preshape"] = np.array(int(file.attrs.get("no_preshape", 0)))
        object_set = str(file.attrs.get("object_set", "train"))
    if n == 0:
        raise InputError(f"{path}: no committed grasps")
    if with_mass:
        arrays["mass"] = true_masses(arrays["object_name"], object_set)
    return arrays


def true_masses(names: np.ndarray, object_set: str) -> np.ndarray:
    """(N,) kg: the true mass of each row's object of ``object_set`` (as collected: the
    registry's default seed)."""
    from stages.objects import registry

    mass = {name: registry.get_object(object_set, name).mass for name in sorted(set(names))}
    return np.array([mass[name] for name in names])


def preshape_auc(
    arrays: dict[str, np.ndarray], seed: int = 0, extra: np.ndarray | None = None
) -> float | None:
    """Out-of-fold ROC-AUC of trees on size, palm pose and preshape joints (and ``extra``,
    (N,) or (N, k) more features), folds grouped by object; None when the labels or the
    objects are too few for :data:`FOLDS` folds."""
    from sklearn.ensemble import HistGradientBoostingClassifier
    from sklearn.metrics import roc_auc_score
    from sklearn.model_selection import GroupKFold

    labels, names = arrays["label"].astype(int), arrays["object_name"]
    if len(set(names)) < FOLDS or labels.min() == labels.max():
        return None
    T = arrays["T_object_palm"]
    features = np.concatenate(
        [
            arrays["size"],
            T[:, :3, 3],
            T[:, :3, :3].reshape(len(T), 9),
            arrays["preshape_joints"],
            *([] if extra is None else [extra.reshape(len(T), -1)]),
        ],
        axis=1,
    )
    scores = np.zeros(len(labels))
    for train, test in GroupKFold(n_splits=FOLDS).split(features, labels, names):
        model = HistGradientBoostingClassifier(random_state=seed)
        model.fit(features[train], labels[train])
        scores[test] = model.predict_proba(features[test])[:, 1]
    return float(roc_auc_score(labels, scores))


def study(arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """The summary described in the module docstring."""
    labels = arrays["label"].astype(float)
    names = arrays["object_name"]
    T, size, joints = arrays["T_object_palm"], arrays["size"], arrays["preshape_joints"]
    everything = np.ones(len(labels), bool)
    top = T[:, 2, 0] < -np.cos(np.pi / 4)
    centre = T[:, :3, :3] @ GRASP_CENTRE_PALM + T[:, :3, 3]
    height = centre[:, 2] - size[:, 2] / 2
    height_bin = np.digitize(height, HEIGHT_BIN_EDGES)
    families = np.array([n.split("_")[0] for n in names])
    per_object: dict[str, list[float]] = {}
    for name, label in zip(names, labels, strict=True):
        per_object.setdefault(name, []).append(label)
    repeated = [v for v in per_object.values() if len(v) >= 2]
    mixed = [0.0 < np.mean(v) < 1.0 for v in repeated]
    return {
        "grasps": len(labels),
        "objects": len(per_object),
        "trials_done": int(arrays["trials_done"]),
        "no_preshape": int(arrays["no_preshape"]),
        "success": _rate(labels, everything),
        "by_approach": {"top": _rate(labels, top), "side": _rate(labels, ~top)},
        "by_family": {f: _rate(labels, families == f) for f in sorted(set(families))},
        "top_by_centre_height_m": {
            f"{edge:.3f}": _rate(labels, top & (height_bin == k))
            for k, edge in enumerate((0.06, 0.075, 0.09, 0.105))
        },
        "by_finger_spread_thirds": _thirds(labels, joints[:, [0, 2, 4]].std(axis=1)),
        "by_thumb_rotation_thirds": _thirds(labels, joints[:, 6]),
        "mixed_objects": {
            "share": float(np.mean(mixed)) if mixed else None,
            "objects": len(repeated),
        },
        "preshape_auc": preshape_auc(arrays),
        **(
            {"preshape_and_mass_auc": preshape_auc(arrays, extra=arrays["mass"])}
            if "mass" in arrays
            else {}
        ),
    }


def _line(group: dict[str, Any]) -> str:
    return "-" if group["rate"] is None else f"{group['rate']:.2f} (n={group['n']})"


def summary_lines(result: dict[str, Any]) -> list[str]:
    """The study as a few readable lines."""
    auc = result["preshape_auc"]
    mixed = result["mixed_objects"]["share"]
    return [
        f"{result['grasps']} grasps on {result['objects']} objects from "
        f"{result['trials_done']} trials ({result['no_preshape']} without a preshape); "
        f"success {_line(result['success'])}",
        "by approach: " + ", ".join(f"{k} {_line(v)}" for k, v in result["by_approach"].items()),
        "by family: " + ", ".join(f"{k} {_line(v)}" for k, v in result["by_family"].items()),
        "top grasps by grasp-centre height above the top (m): "
        + ", ".join(f"{k} {_line(v)}" for k, v in result["top_by_centre_height_m"].items()),
        "finger spread thirds: " + ", ".join(_line(v) for v in result["by_finger_spread_thirds"]),
        "thumb rotation thirds: " + ", ".join(_line(v) for v in result["by_thumb_rotation_thirds"]),
        f"objects with both outcomes: {'-' if mixed is None else f'{mixed:.2f}'} of "
        f"{result['mixed_objects']['objects']} with 2+ grasps",
        f"preshape-only trees, ROC-AUC on unseen objects: {_auc(auc)}",
        *(
            [f"the same trees with the true mass: {_auc(result['preshape_and_mass_auc'])}"]
            if "preshape_and_mass_auc" in result
            else []
        ),
    ]


def _auc(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def main(argv: list[str]) -> int:
    from stages.io.atomic import write_text

    args = list(argv)
    out = None
    if "--out" in args:
        k = args.index("--out")
        if k + 1 >= len(args):
            print("error: --out needs a path", file=sys.stderr)
            return 2
        out = Path(args[k + 1])
        del args[k : k + 2]
    with_mass = "--with-mass" in args
    args = [a for a in args if a != "--with-mass"]
    if len(args) != 1:
        print(
            "usage: python -m stages.collection.label_study FILE [--with-mass] [--out JSON]",
            file=sys.stderr,
        )
        return 2
    try:
        result = study(load(args[0], with_mass))
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print("\n".join(summary_lines(result)))
    if out is not None:
        write_text(out, json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
