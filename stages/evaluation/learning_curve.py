"""The classifiers' learning curve: h_p and h_c on unseen objects against training-set size.

``make curves`` trains the classifiers on the first N grasps of one dataset for several N
(``train-classifiers --train-grasps N``, the validation objects those of the whole file, so
every point is scored on the same unseen objects) into ``DIR/nN/classifiers.pt``; this module
gathers their ``classifiers.metrics.json`` into ``DIR/curves.json`` (rows sorted by N):
``grasps`` (N asked), ``train_rows`` / ``val_rows`` (the classifiers' rows on each side) and,
for ``h_p`` and ``h_c``, ``roc_auc``, ``accuracy``, ``majority_accuracy`` and
``average_precision``.

Is the curve still rising? Each row after the first also gets ``vs_previous``: for h_p and
h_c, the ROC-AUC gain over the previous size (``gain``) with a 95 % interval (``ci95``) from
a paired bootstrap that resamples the validation *objects* (their grasps are not
independent; :data:`BOOTSTRAP` resamples, seeded), and ``rising``: the interval lies above 0.
It needs the checkpoints' validation predictions (``validation`` in their metrics, written by
``train-classifiers``) on the same rows; older checkpoints have none, and then neither does the row.

Run ``python -m stages.evaluation.learning_curve DIR``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from stages.errors import InputError

METRICS = ("roc_auc", "accuracy", "majority_accuracy", "average_precision")
BOOTSTRAP = 2000
"""Resamples of the validation objects for a step's interval."""
BOOTSTRAP_SEED = 0


def gather(folder: Path) -> list[dict]:
    """The curve's rows from ``folder/n*/classifiers.metrics.json`` (InputError when none)."""
    rows = []
    for path in sorted(Path(folder).glob("n*/classifiers.metrics.json")):
        try:
            record = json.loads(path.read_text())
            grasps = int(path.parent.name[1:])
            split, metrics = record["split"], record["metrics"]
            row = {
                "grasps": grasps,
                "train_rows": split["classifier_rows"][0],
                "val_rows": split["classifier_rows"][1],
                "val_objects": split["val_objects"],
            }
            for name in ("h_p", "h_c"):
                row[name] = {k: metrics[name][k] for k in METRICS}
            validation = metrics.get("validation")
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise InputError(f"{path}: not a classifiers metrics file ({err})") from None
        rows.append((row, validation))
    if not rows:
        raise InputError(f"{folder}: no n*/classifiers.metrics.json (run make curves)")
    rows.sort(key=lambda r: r[0]["grasps"])
    for (_, before), (row, after) in zip(rows, rows[1:], strict=False):
        if before is not None and after is not None and before["rows"] == after["rows"]:
            row["vs_previous"] = {name: step_gain(before, after, name) for name in ("h_p", "h_c")}
    return [row for row, _ in rows]


def step_gain(before: dict, after: dict, name: str) -> dict:
    """ROC-AUC of classifier ``name`` in ``after`` minus in ``before`` (two checkpoints'
    validation predictions on the same rows), with a 95 % interval from a paired bootstrap over
    the validation objects; ``rising``: the interval lies above 0."""
    import numpy as np
    from sklearn.metrics import roc_auc_score

    label = np.asarray(after["label"], int)
    p0, p1 = np.asarray(before[name], float), np.asarray(after[name], float)
    objects = np.asarray(after["objects"])
    names, index = np.unique(objects, return_inverse=True)
    members = [np.flatnonzero(index == k) for k in range(len(names))]
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    gains = []
    for _ in range(BOOTSTRAP):
        rows = np.concatenate([members[k] for k in rng.integers(len(names), size=len(names))])
        y = label[rows]
        if y.min() == y.max():  # one class only: no ROC-AUC
            continue
        gains.append(roc_auc_score(y, p1[rows]) - roc_auc_score(y, p0[rows]))
    if label.min() == label.max() or not gains:
        return {"gain": None, "ci95": None, "rising": False}
    gain = float(roc_auc_score(label, p1) - roc_auc_score(label, p0))
    low, high = (float(v) for v in np.percentile(gains, [2.5, 97.5]))
    return {"gain": gain, "ci95": [low, high], "rising": low > 0.0}


def main(argv: list[str]) -> int:
    from stages.io.atomic import write_text

    if len(argv) != 1:
        print("usage: python -m stages.evaluation.learning_curve DIR", file=sys.stderr)
        return 2
    try:
        rows = gather(Path(argv[0]))
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    write_text(Path(argv[0]) / "curves.json", json.dumps(rows, indent=2) + "\n")
    for r in rows:
        line = (
            f"{r['grasps']:>6} grasps ({r['train_rows']} train rows): "
            f"h_p ROC-AUC {r['h_p']['roc_auc']:.3f}, h_c ROC-AUC {r['h_c']['roc_auc']:.3f}"
        )
        for name, step in r.get("vs_previous", {}).items():
            if step["ci95"] is not None:
                low, high = step["ci95"]
                line += f"; {name} {step['gain']:+.3f} [{low:+.3f}, {high:+.3f}]"
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
