"""The classifiers' learning curve: h_p and h_c on unseen objects against training-set size.

``make curves`` trains the classifiers on the first N grasps of one dataset for several N
(``train-classifiers --train-grasps N``, the validation objects those of the whole file, so
every point is scored on the same unseen objects) into ``DIR/nN/classifiers.pt``; this module
gathers their ``classifiers.metrics.json`` into ``DIR/curves.json`` (rows sorted by N):
``grasps`` (N asked), ``train_rows`` / ``val_rows`` (the classifiers' rows on each side) and,
for ``h_p`` and ``h_c``, ``roc_auc``, ``accuracy``, ``majority_accuracy`` and
``average_precision``.

Run ``python -m stages.evaluation.learning_curve DIR``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from stages.errors import InputError

METRICS = ("roc_auc", "accuracy", "majority_accuracy", "average_precision")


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
        except (OSError, ValueError, KeyError, TypeError) as err:
            raise InputError(f"{path}: not a classifiers metrics file ({err})") from None
        rows.append(row)
    if not rows:
        raise InputError(f"{folder}: no n*/classifiers.metrics.json (run make curves)")
    return sorted(rows, key=lambda r: r["grasps"])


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
        print(
            f"{r['grasps']:>6} grasps ({r['train_rows']} train rows): "
            f"h_p ROC-AUC {r['h_p']['roc_auc']:.3f}, h_c ROC-AUC {r['h_c']['roc_auc']:.3f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
