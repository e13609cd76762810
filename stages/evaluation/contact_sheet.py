"""A contact sheet per method: one thumbnail per episode, so a reader sees what the outcomes
looked like.

Each tile is the episode's ``grasp.png`` (written by ``execute`` with pictures on): its lower
view, the hand after the lift and hold, when it has two, else the view at the end of closing.
The tile is labelled with the object, the yaw and the outcome (and the phase in which a failed
grasp was lost) and framed green for a lift, red for a failure; an episode without a picture
(not executed, touched on the approach, or run with ``--no-pictures``) gets an empty tile with
its label.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from stages.episode.pictures import SNAPSHOT_SIZE, snapshot_rows

SHEET_FILE = "contact_sheet_{method}.png"
"""File name of a method's sheet in the evaluation folder."""
COLUMNS = 6


def _tile(run_dir: Path) -> np.ndarray | None:
    """(H, W, 3) uint8: the after-lift view of ``run_dir/grasp.png`` (or its only view)."""
    from PIL import Image

    path = run_dir / "grasp.png"
    try:
        with Image.open(path) as image:
            rgb = np.asarray(image.convert("RGB"))
    except (OSError, ValueError):
        return None
    rows = snapshot_rows(rgb)
    return rows[min(1, len(rows) - 1)]


def _label(row: dict[str, Any]) -> str:
    name = row.get("display_name") or row.get("object")
    yaw = row.get("yaw_deg")
    yaw_text = f"{float(yaw):.0f} deg" if isinstance(yaw, int | float) else "?"
    status = row.get("outcome_status") or "?"
    lost = row.get("lost_in")
    return f"{name} {yaw_text}\n{status}" + (f" (lost: {lost})" if lost else "")


def contact_sheet(rows: list[dict[str, Any]], out: Path, method: str) -> bytes | None:
    """PNG bytes of ``method``'s sheet over ``rows`` (results rows; ``run`` relative to the
    evaluation folder ``out``), or None when none of its episodes has a picture."""
    mine = [r for r in rows if r.get("method") == method]
    tiles = [_tile(Path(out) / str(r.get("run", ""))) for r in mine]
    if not any(t is not None for t in tiles):
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_rows = -(-len(mine) // COLUMNS)
    fig, axes = plt.subplots(n_rows, COLUMNS, figsize=(16, 2.2 * n_rows), dpi=80, squeeze=False)
    for ax in axes.flat:
        ax.set_axis_off()
    for ax, row, tile in zip(axes.flat, mine, tiles, strict=False):
        success = bool(row.get("success"))
        colour = "#2a9d2a" if success else "#c0392b"
        if tile is not None:
            ax.imshow(tile)
        else:
            width, height = SNAPSHOT_SIZE
            ax.imshow(np.full((height, 2 * width, 3), 235, np.uint8))
            ax.text(
                width, height / 2, "no picture", ha="center", va="center", color="0.4", fontsize=8
            )
        ax.set_axis_on()
        ax.set_xticks([])
        ax.set_yticks([])
        for spine in ax.spines.values():
            spine.set_edgecolor(colour)
            spine.set_linewidth(3)
        ax.set_title(_label(row), fontsize=8, color=colour)
    fig.suptitle(f"{method}: every episode after the lift (green lifted, red failed)")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    return buffer.getvalue()
