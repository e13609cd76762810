"""Pictures of an episode: the hand on the object (two rendered views) and the tactile trace."""

from __future__ import annotations

import io
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from stages.sim.protocol import SimWorld

SNAPSHOT_EYES = ((0.22, 0.22, 0.12), (0.22, -0.22, 0.12))
"""m, camera positions relative to the aim point: front-left and front-right, above."""
SNAPSHOT_SIZE = (320, 240)
"""px, width and height of each view of a snapshot."""


def snapshot(world: SimWorld, aim: np.ndarray) -> np.ndarray:
    """(240, 640, 3) uint8: two views (TinyRenderer, no noise) of the region around ``aim``
    (3,) m, world, side by side (each :data:`SNAPSHOT_SIZE`)."""
    from stages.sim.camera import CameraConfig, look_at, render

    client = world.client
    if client is None:
        raise ValueError("only a PyBullet world renders: this world has no camera client")
    views = []
    for eye in SNAPSHOT_EYES:
        T = look_at(aim + np.array(eye), aim)
        config = CameraConfig(
            width=SNAPSHOT_SIZE[0],
            height=SNAPSHOT_SIZE[1],
            T_world_camera=tuple(map(tuple, T)),
            noise=False,
        )
        views.append(render(client, config).rgb)
    return np.concatenate(views, axis=1)


def snapshot_rows(picture: np.ndarray) -> list[np.ndarray]:
    """The snapshots stacked in ``picture`` (``grasp.png``: the end of closing, then after the
    lift and hold when taken), each (240, W, 3); the whole picture when it is shorter."""
    height = SNAPSHOT_SIZE[1]
    rows = [picture[k : k + height] for k in range(0, picture.shape[0] - height + 1, height)]
    return rows or [picture]


def png_bytes(array: np.ndarray) -> bytes:
    """PNG encoding of an (H, W, 3) uint8 image."""
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(array).save(buffer, format="PNG")
    return buffer.getvalue()


def tactile_png(
    arrays: dict[str, Any], pascal_per_count: float, threshold_counts: int, title: str
) -> bytes:
    """The tared P_DC of the four tips over time (Pa), with the classifier threshold, the
    moment each classifier fired and the phases; ``arrays`` as :meth:`EpisodeLog.arrays`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stages.io.episode import PHASES
    from stages.robot.joints import FINGER_NAMES

    t, pa = arrays["t"], arrays["pdc_tared"] * pascal_per_count
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=100)
    for f, name in enumerate(FINGER_NAMES):
        (line,) = ax.plot(t, pa[:, f], lw=1.0, label=name)
        fired = np.flatnonzero(arrays["contact"][:, f])
        if fired.size:
            ax.axvline(t[fired[0]], color=line.get_color(), ls=":", lw=0.8)
    ax.axhline(
        threshold_counts * pascal_per_count,
        color="k",
        ls="--",
        lw=0.8,
        label=f"p_c = {threshold_counts * pascal_per_count:.0f} Pa",
    )
    phases = arrays["phase"]
    for i in np.flatnonzero(np.diff(phases)) + 1:
        ax.axvline(t[i], color="0.7", lw=0.6)
        ax.text(t[i], ax.get_ylim()[1], PHASES[phases[i]], fontsize=7, va="top", color="0.4")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("tared P_DC [Pa]")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    return buffer.getvalue()
