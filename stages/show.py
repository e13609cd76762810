"""``vtgrasp show``: one figure (PNG, 1600 x 900 px) that explains a run folder.

It shows whatever the stages have written so far (:mod:`stages.io.run_files`):

- the title: object, yaw, preshape method, controller, outcome status and the phase that lost
  the object (``lost_in``), or "planned, not executed" / "scene only";
- the depth view (``depth.png``, mm) and the segmented object cloud (``cloud.ply``, world, m);
- the plan: the cloud with the planned contact points p_i (``contact.json``
  ``contact_points``) and fingertip points phi_p^i(q_target) (``fingertip_points``), one colour
  per finger;
- the rendered hand at the end of closing and, below it, after the lift and hold
  (``grasp.png``), else the camera's ``rgb.png``;
- from ``episode.h5``: tared P_DC per finger (Pa) and the object's height (cm above its start)
  against time, the phases shaded;
- the key numbers of ``outcome.json`` (skins on the object, forces, plan errors, displacement,
  tilt, grip margin, links touching), or of the plan when not executed.

The figure is written atomically to ``RUN/episode.png`` unless told otherwise. Bad input (no
folder, no ``scene.json``, a corrupt file) is an :class:`~stages.errors.InputError`.
"""

from __future__ import annotations

import io
import logging
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stages.errors import InputError

log = logging.getLogger(__name__)

SHOW_FILE = "episode.png"
"""Default figure name inside the run folder."""
FIGSIZE_IN = (16.0, 9.0)
DPI = 100
"""16 x 9 in at 100 dpi: 1600 x 900 px."""
FINGER_COLOURS = ("C0", "C1", "C2", "C3")
"""Matplotlib's first four cycle colours, as in ``tactile.png``: index, middle, ring, thumb."""
PHASE_SHADES = ("0.97", "0.90", "#dbe9f6", "#fde2c8", "#dff2d8", "#eee0f5")
"""Background of each phase of :data:`stages.io.episode.PHASES`, in order."""
MAX_CLOUD_POINTS = 4000
"""Points drawn per cloud panel (a fixed-seed subsample beyond this)."""
TEXT_WIDTH = 46
"""Characters per line of the key-numbers box."""
APPROACH_SHOWN_S = 1.0
"""s of the (long, uneventful) arm approach shown before the tare, unless the object was
touched during the approach."""


@dataclass(frozen=True)
class ShowConfig:
    """What to draw and where."""

    run: Path
    """Run folder (``scene.json`` at least)."""
    out: Path | None = None
    """PNG to write; None: ``RUN/episode.png``."""


@dataclass
class RunFiles:
    """What a run folder holds, read and checked; None for a file that is not there."""

    scene: dict[str, Any]
    depth_mm: np.ndarray | None = None
    """(H, W) uint16 depth image, mm (0: no return)."""
    cloud: np.ndarray | None = None
    """(N, 3) segmented object cloud, world frame, m."""
    preshape: dict[str, Any] | None = None
    contact: dict[str, Any] | None = None
    outcome: dict[str, Any] | None = None
    episode: dict[str, np.ndarray] | None = None
    """Datasets of ``episode.h5`` (:mod:`stages.io.episode`)."""
    episode_attrs: dict[str, Any] | None = None
    grasp_rgb: np.ndarray | None = None
    """(H, W, 3) uint8 rendered hand at the end of closing."""
    camera_rgb: np.ndarray | None = None
    """(H, W, 3) uint8 camera image."""


# ----------------------------------------------------------------------------------- reading


def _read_image(path: Path) -> np.ndarray | None:
    """The image at ``path`` as an array (None when absent); InputError when unreadable."""
    from PIL import Image, UnidentifiedImageError

    if not path.is_file():
        return None
    try:
        with Image.open(path) as image:
            return np.asarray(image)
    except (UnidentifiedImageError, OSError) as err:
        raise InputError(f"{path}: not a readable image ({err})") from None


def _read_outcome(path: Path) -> dict[str, Any] | None:
    from stages.execute import OUTCOME_SCHEMA
    from stages.io.run_files import read_json_file

    if not path.is_file():
        return None
    return read_json_file(path, OUTCOME_SCHEMA, "outcome (run vtgrasp execute)")


def read_run(run: Path) -> RunFiles:
    """Read every file of ``run`` that :func:`render` draws; InputError for bad input."""
    from stages.io.episode import EPISODE_FILE, read_episode
    from stages.io.run_files import (
        CONTACT_FILE,
        PRESHAPE_FILE,
        SCENE_FILE,
        read_cloud,
        read_contact,
        read_preshape,
        read_scene,
    )

    run = Path(run)
    if not run.is_dir():
        raise InputError(f"not a run folder: {run}")
    if not (run / SCENE_FILE).is_file():
        raise InputError(f"no {SCENE_FILE} in {run}: run `vtgrasp scene --run {run}` first")
    files = RunFiles(scene=read_scene(run))
    depth = _read_image(run / "depth.png")
    if depth is not None and depth.ndim == 2:
        files.depth_mm = depth
    if (run / "cloud.ply").is_file():
        files.cloud = read_cloud(run)
    if (run / PRESHAPE_FILE).is_file():
        files.preshape = read_preshape(run)
    if (run / CONTACT_FILE).is_file():
        files.contact = read_contact(run)
    files.outcome = _read_outcome(run / "outcome.json")
    if (run / EPISODE_FILE).is_file():
        files.episode, files.episode_attrs = read_episode(run / EPISODE_FILE)
    files.grasp_rgb = _read_image(run / "grasp.png")
    files.camera_rgb = _read_image(run / "rgb.png")
    return files


# ----------------------------------------------------------------------------------- numbers


def _points(record: dict | None, key: str) -> np.ndarray | None:
    """(4, 3) points of ``record[key]`` (world, m), or None when absent or malformed."""
    if not record or key not in record:
        return None
    try:
        points = np.asarray(record[key], dtype=float)
    except (TypeError, ValueError):
        return None
    if points.shape != (4, 3) or not np.isfinite(points).all():
        return None
    return points


def _fmt(value: Any, scale: float = 1.0, digits: int = 1) -> str:
    """A number scaled and rounded; '-' for None or anything not numeric."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        return "-"
    return f"{value * scale:.{digits}f}"


def _per_finger(values: Any, scale: float = 1.0, digits: int = 1) -> str:
    """``"i 1.0  m 2.0  r -  t 0.5"`` for a 4-list (index, middle, ring, thumb)."""
    if not isinstance(values, list) or len(values) != 4:
        return "-"
    return "  ".join(
        f"{n[0]} {_fmt(v, scale, digits)}" for n, v in zip("imrt", values, strict=True)
    )


def _flags(values: Any) -> str:
    """``"i m r -"``: the fingers flagged in a boolean 4-list."""
    if not isinstance(values, list) or len(values) != 4:
        return "-"
    return " ".join(n if v else "." for n, v in zip("imrt", values, strict=True))


def _skins(grip: dict, key: str) -> str:
    skins = grip.get(key, {}).get("skins")
    return f"{skins}/4" if isinstance(skins, int) else "-"


def outcome_lines(outcome: dict[str, Any]) -> list[str]:
    """The key numbers of an ``outcome.json`` record, one short line each (units in text)."""
    grip = outcome.get("grip") or {}
    closing = grip.get("after_closing") or {}
    squeeze = grip.get("after_squeeze") or {}
    tips = outcome.get("fingertips_in_contact") or {}
    lines = [
        f"status        {outcome.get('status', '?')}  (lost in {outcome.get('lost_in') or '-'})",
    ]
    if outcome.get("reason"):
        wrapped = textwrap.wrap(str(outcome["reason"]), TEXT_WIDTH - 14)
        lines += [("reason        " if i == 0 else " " * 14) + w for i, w in enumerate(wrapped)]
    if outcome.get("hc_probability") is not None:
        lines.append(f"h_c           {_fmt(outcome['hc_probability'], digits=2)}")
    lines += [
        f"skins on obj  closed {_skins(grip, 'after_closing')}  squeezed "
        f"{_skins(grip, 'after_squeeze')}",
        f"              lifted {_skins(grip, 'after_lift')}  held {_skins(grip, 'after_hold')}",
        f"tactile fired {_flags(tips.get('tactile_fingers'))}  (closing)",
        f"skin touching {_flags(tips.get('true_fingers'))}  (after closing)",
        f"plan err [mm] {_per_finger(closing.get('plan_error_mm'))}",
        f"F closed [N]  {_per_finger(closing.get('normal_force_n'), digits=2)}",
        f"F squeeze [N] {_per_finger(squeeze.get('normal_force_n'), digits=2)}",
        f"grip margin   {_fmt(squeeze.get('margin'), digits=2)}",
        f"moved [mm]    closing {_fmt(outcome.get('object_displacement_m'), 1000)}  "
        f"squeeze {_fmt(squeeze.get('object_displacement_m'), 1000)}",
        f"tilt [deg]    closing {_fmt(outcome.get('object_tilt_deg'))}  "
        f"squeeze {_fmt(outcome.get('object_tilt_after_squeeze_deg'))}",
    ]
    links = closing.get("links_touching")
    if isinstance(links, list):
        text = ", ".join(str(link) for link in links) or "none"
        wrapped = textwrap.wrap(text, TEXT_WIDTH - 14) or ["none"]
        lines.append(f"links touching {wrapped[0]}")
        lines += [" " * 14 + part for part in wrapped[1:]]
    return lines


def plan_lines(files: RunFiles) -> list[str]:
    """The key numbers of the scene and the plan (for a run not executed)."""
    perception = files.scene.get("perception") or {}
    size = perception.get("size")
    lines = []
    if isinstance(size, list) and len(size) == 3:
        lines.append("size [cm]     " + " x ".join(_fmt(s, 100) for s in size))
    lines.append(f"object points {perception.get('n_object_points', '-')}")
    if files.preshape is not None:
        lines.append(
            f"preshape      {files.preshape.get('status', '?')}  "
            f"(method {files.preshape.get('method', '-')})"
        )
    if files.contact is not None:
        contact = files.contact
        lines += [
            f"contact       {contact.get('status', '?')}  (SDF {contact.get('sdf', '-')}, "
            f"{contact.get('iterations', '-')} iterations)",
            f"SDF at tips   {_per_finger(contact.get('sdf_at_fingertips'), 1000)} mm",
            f"residual      {_fmt(contact.get('residual'), 1000, 2)} mm",
        ]
    if files.outcome is not None:
        lines.append(f"outcome       {files.outcome.get('status', '?')}")
        if files.outcome.get("reason"):
            lines += ["  " + p for p in textwrap.wrap(str(files.outcome["reason"]), TEXT_WIDTH - 2)]
    return lines


def title_of(files: RunFiles) -> tuple[str, str]:
    """``(title, colour)``: object, yaw, method, controller and what happened."""
    obj = files.scene.get("object") or {}
    name = obj.get("display_name") or obj.get("name") or "?"
    parts = [str(name)]
    yaw = obj.get("yaw_deg")
    if isinstance(yaw, int | float):
        parts.append(f"yaw {yaw:.0f}°")
    if files.preshape is not None and files.preshape.get("method"):
        parts.append(f"preshape {files.preshape['method']}")
    outcome = files.outcome
    if outcome is not None and outcome.get("status") != "not_executed":
        controller = outcome.get("controller")
        if controller:
            parts.append(f"controller {controller}")
        status = str(outcome.get("status", "?"))
        lost = outcome.get("lost_in")
        parts.append(status.upper() + (f" (lost in {lost})" if lost else ""))
        return "  ·  ".join(parts), "tab:green" if outcome.get("success") else "tab:red"
    if outcome is not None:
        parts.append("planned, NOT EXECUTED")
    elif files.contact is not None or files.preshape is not None:
        parts.append("planned, not executed")
    else:
        parts.append("scene only")
    return "  ·  ".join(parts), "0.15"


# ----------------------------------------------------------------------------------- drawing


def _blank(ax, text: str) -> None:
    """An empty panel that says why it is empty."""
    ax.set_axis_off()
    write = getattr(ax, "text2D", ax.text)  # 3-D axes take 2-D text through text2D
    write(
        0.5, 0.5, text, ha="center", va="center", color="0.5", fontsize=11, transform=ax.transAxes
    )


def object_window(files: RunFiles, pad_px: int = 60) -> tuple[int, int, int, int] | None:
    """``(u0, u1, v0, v1)`` pixel window of the depth image around the segmented cloud,
    projected with ``scene.json``'s camera (OpenCV frame, :mod:`stages.geometry.pinhole`) and
    padded by ``pad_px``; None when the cloud, the camera or the image is missing."""
    camera = files.scene.get("camera") or {}
    if files.cloud is None or files.depth_mm is None:
        return None
    try:
        T = np.asarray(camera["T_world_camera"], dtype=float)
        fx, fy, cx, cy = (float(camera[k]) for k in ("fx", "fy", "cx", "cy"))
    except (KeyError, TypeError, ValueError):
        return None
    if T.shape != (4, 4):
        return None
    p_cam = (files.cloud - T[:3, 3]) @ T[:3, :3]  # R^T (p - t), row-wise
    p_cam = p_cam[p_cam[:, 2] > 1e-3]
    if len(p_cam) == 0:
        return None
    u = fx * p_cam[:, 0] / p_cam[:, 2] + cx
    v = fy * p_cam[:, 1] / p_cam[:, 2] + cy
    height, width = files.depth_mm.shape
    half = max(u.max() - u.min(), v.max() - v.min()) / 2 + pad_px
    uc, vc = (u.max() + u.min()) / 2, (v.max() + v.min()) / 2
    u0, u1 = int(max(0, uc - half)), int(min(width, uc + half))
    v0, v1 = int(max(0, vc - half)), int(min(height, vc + half))
    return (u0, u1, v0, v1) if u1 > u0 + 4 and v1 > v0 + 4 else None


def _draw_depth(ax, fig, files: RunFiles) -> None:
    depth_mm = files.depth_mm
    if depth_mm is None:
        _blank(ax, "no depth.png")
        return
    height, width = depth_mm.shape
    window = object_window(files)
    u0, u1, v0, v1 = window or (0, width, 0, height)
    crop = depth_mm[v0:v1, u0:u1]
    valid = crop > 0
    shown = np.ma.masked_where(~valid, crop.astype(float))
    lo, hi = np.percentile(crop[valid], [1, 99]) if valid.any() else (0, 1)
    image = ax.imshow(
        shown, cmap="viridis", vmin=lo, vmax=hi, extent=(u0 - 0.5, u1 - 0.5, v1 - 0.5, v0 - 0.5)
    )
    where = f" (around the object, of {width} x {height} px)" if window else ""
    ax.set_title(f"depth camera{where}", fontsize=10)
    ax.tick_params(labelsize=7)
    bar = fig.colorbar(image, ax=ax, orientation="horizontal", fraction=0.05, pad=0.08)
    bar.set_label("depth [mm]", fontsize=8)
    bar.ax.tick_params(labelsize=7)


def _subsample(cloud: np.ndarray) -> np.ndarray:
    if len(cloud) <= MAX_CLOUD_POINTS:
        return cloud
    keep = np.random.default_rng(0).choice(len(cloud), MAX_CLOUD_POINTS, replace=False)
    return cloud[np.sort(keep)]


def _equal_3d(ax, points: np.ndarray) -> None:
    """Equal scale on the three axes around ``points`` (N, 3)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = (lo + hi) / 2, max((hi - lo).max() / 2, 1e-3) * 1.1
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))


def _style_3d(ax, title: str) -> None:
    ax.set_title(title, fontsize=10)
    for axis, name in zip((ax.xaxis, ax.yaxis, ax.zaxis), "xyz", strict=True):
        axis.set_label_text(f"{name} [cm]", fontsize=8)
        axis.set_tick_params(labelsize=7)
    ax.view_init(elev=25, azim=-150)  # from in front of the object, the camera's side


def _draw_cloud(ax, cloud: np.ndarray | None) -> None:
    if cloud is None:
        _blank(ax, "no cloud.ply")
        return
    cm = _subsample(cloud) * 100
    ax.scatter(cm[:, 0], cm[:, 1], cm[:, 2], c=cm[:, 2], cmap="viridis", s=2, depthshade=False)
    _equal_3d(ax, cm)
    _style_3d(ax, f"segmented cloud ({len(cloud)} points, world)")


def _actual_skin_points(outcome: dict | None) -> list[np.ndarray | None]:
    """(4,) per finger: where its skin touched the object at the end of closing, (3,) m world
    (outcome.json ``grip.after_closing.skin_contact_points``), or None."""
    closing = ((outcome or {}).get("grip") or {}).get("after_closing") or {}
    points = closing.get("skin_contact_points") or [None] * 4
    out: list[np.ndarray | None] = []
    for point in list(points)[:4] + [None] * (4 - len(points)):
        value = None if point is None else np.asarray(point, dtype=float)
        out.append(value if value is not None and value.shape == (3,) else None)
    return out


def _draw_plan(ax, files: RunFiles) -> None:
    from stages.robot.joints import FINGER_NAMES

    contacts = _points(files.contact, "contact_points")
    tips = _points(files.contact, "fingertip_points")
    if contacts is None and tips is None:
        text = "no contact plan" if files.contact is None else "contact plan has no points"
        if files.contact is not None:
            text += f"\n(status {files.contact.get('status', '?')})"
        _blank(ax, text)
        return
    shown = [p for p in (contacts, tips) if p is not None]
    if files.cloud is not None:
        cm = _subsample(files.cloud) * 100
        ax.scatter(cm[:, 0], cm[:, 1], cm[:, 2], c="0.65", s=1, alpha=0.5, depthshade=False)
        shown.append(files.cloud)
    actual = _actual_skin_points(files.outcome)
    for f, name in enumerate(FINGER_NAMES):
        colour = FINGER_COLOURS[f]
        if contacts is not None:
            p = contacts[f] * 100
            ax.scatter(*p, color=colour, s=40, marker="o", edgecolors="k", label=name)
        if tips is not None:
            p = tips[f] * 100
            ax.scatter(*p, color="k", s=130, marker="x", linewidths=1.5)
            if contacts is not None:
                ax.plot(*np.stack([contacts[f], tips[f]]).T * 100, color=colour, lw=1.0)
        if actual[f] is not None:
            ax.scatter(*(actual[f] * 100), color=colour, s=90, marker="^", edgecolors="k")
            shown.append(actual[f][None])
            if contacts is not None:
                segment = np.stack([contacts[f], actual[f]]).T * 100
                ax.plot(*segment, color=colour, lw=1.0, ls=":")
    _equal_3d(ax, np.concatenate(shown) * 100)
    status = files.contact.get("status", "?") if files.contact else "?"
    legend = "o planned contact p_i, x fingertip at q_target"
    if any(a is not None for a in actual):
        legend += ",\n^ where the skin touched after closing"
    _style_3d(ax, f"plan ({status}): {legend}")
    ax.legend(fontsize=8, loc="upper left", markerscale=0.7)


def _draw_picture(ax, files: RunFiles) -> None:
    if files.grasp_rgb is not None:
        ax.imshow(files.grasp_rgb)
        from stages.episode.pictures import snapshot_rows

        two = len(snapshot_rows(files.grasp_rgb)) >= 2
        caption = "closed (top), lifted and held (bottom)" if two else "at the end of closing"
        ax.set_title(f"grasp.png: {caption}", fontsize=10)
    elif files.camera_rgb is not None:
        ax.imshow(files.camera_rgb)
        ax.set_title("camera view (rgb.png)", fontsize=10)
    else:
        _blank(ax, "no grasp.png or rgb.png")
        return
    ax.set_xticks([])
    ax.set_yticks([])


def _shade_phases(axes, t: np.ndarray, phase: np.ndarray, t_left: float) -> None:
    """Shade each phase span on every axis of ``axes`` and label it above the first one;
    labels alternate between two heights so that short phases (tare) do not overlap."""
    from stages.io.episode import PHASES

    starts = np.concatenate([[0], np.flatnonzero(np.diff(phase)) + 1])
    ends = np.concatenate([starts[1:], [len(t)]])
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.01
    for n, (a, b) in enumerate(zip(starts, ends, strict=True)):
        p = int(phase[a])
        name = PHASES[p] if 0 <= p < len(PHASES) else str(p)
        t0, t1 = max(float(t[a]), t_left), float(t[b - 1]) + dt
        if t1 <= t_left:
            continue
        for ax in axes:
            ax.axvspan(t0, t1, color=PHASE_SHADES[p % len(PHASE_SHADES)], lw=0, zorder=0)
            ax.axvline(t0, color="0.6", lw=0.6, zorder=1)
        axes[0].text(
            (t0 + t1) / 2,
            1.02 + 0.09 * (n % 2),
            name,
            ha="center",
            va="bottom",
            fontsize=8,
            color="0.25",
            transform=axes[0].get_xaxis_transform(),
            clip_on=False,
        )


def _draw_series(ax_pdc, ax_height, files: RunFiles) -> None:
    from stages.io.episode import PHASES
    from stages.robot.joints import FINGER_NAMES

    arrays, attrs = files.episode, files.episode_attrs or {}
    if arrays is None or len(arrays.get("t", ())) == 0:
        _blank(ax_pdc, "not executed (no episode.h5)")
        ax_height.set_axis_off()
        return
    t, phase = arrays["t"], arrays["phase"]
    pa_per_count = float(attrs.get("pascal_per_count", 1.0))
    touched_early = (files.outcome or {}).get("status") == "approach_contact"
    t_left = float(t[0])
    tare = np.flatnonzero(phase == PHASES.index("tare"))
    if tare.size and not touched_early:
        t_left = max(t_left, float(t[tare[0]]) - APPROACH_SHOWN_S)
    shown = t >= t_left
    pa = arrays["pdc_tared"] * pa_per_count
    for f, name in enumerate(FINGER_NAMES):
        ax_pdc.plot(t[shown], pa[shown, f], color=FINGER_COLOURS[f], lw=1.1, label=name)
        fired = np.flatnonzero(arrays["contact"][:, f] & shown)
        if fired.size:
            ax_pdc.plot(t[fired[0]], pa[fired[0], f], "v", color=FINGER_COLOURS[f], ms=7)
    threshold = attrs.get("threshold_counts")
    if threshold is not None:
        ax_pdc.axhline(
            float(threshold) * pa_per_count,
            color="k",
            ls="--",
            lw=0.8,
            label=f"p_c {float(threshold) * pa_per_count:.0f} Pa",
        )
    top = max(float(pa[shown].max()) if shown.any() else 0.0, 1.0)
    ax_pdc.set_ylim(top=top * 1.3)  # headroom for the legend
    ax_pdc.set_ylabel("tared P_DC [Pa]", fontsize=9)
    ax_pdc.legend(fontsize=8, loc="upper left", ncol=5, framealpha=0.9)
    ax_pdc.tick_params(labelsize=8, labelbottom=False)
    height_cm = (arrays["object_pose"][:, 2] - arrays["object_pose"][0, 2]) * 100
    ax_height.plot(t[shown], height_cm[shown], color="k", lw=1.2)
    low, high = min(float(height_cm.min()), -0.5), max(float(height_cm.max()), 1.0)
    ax_height.set_ylim(low - 0.05 * (high - low), high + 0.1 * (high - low))  # noise stays flat
    ax_height.set_ylabel("object z [cm]\n(from start)", fontsize=9)
    for ax in (ax_pdc, ax_height):
        ax.yaxis.set_label_coords(-0.04, 0.5)
    ax_height.set_xlabel("t [s] since the start of the approach (▼: tactile contact)", fontsize=9)
    ax_height.tick_params(labelsize=8)
    ax_height.set_xlim(t_left, float(t[-1]))
    _shade_phases([ax_pdc, ax_height], t, phase, t_left)


def render(files: RunFiles) -> bytes:
    """PNG bytes of the figure (:data:`FIGSIZE_IN` at :data:`DPI`) for ``files``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=FIGSIZE_IN, dpi=DPI)
    try:
        grid = fig.add_gridspec(
            2,
            4,
            height_ratios=(1.0, 0.95),
            width_ratios=(1.0, 1.0, 1.0, 1.1),
            hspace=0.28,
            wspace=0.18,
            left=0.06,
            right=0.985,
            top=0.90,
            bottom=0.07,
        )
        title, colour = title_of(files)
        fig.suptitle(title, fontsize=15, color=colour, fontweight="bold")
        _draw_depth(fig.add_subplot(grid[0, 0]), fig, files)
        _draw_cloud(fig.add_subplot(grid[0, 1], projection="3d"), files.cloud)
        _draw_plan(fig.add_subplot(grid[0, 2], projection="3d"), files)
        _draw_picture(fig.add_subplot(grid[0, 3]), files)
        series = grid[1, :3].subgridspec(2, 1, height_ratios=(2.2, 1.0), hspace=0.08)
        ax_pdc = fig.add_subplot(series[0])
        _draw_series(ax_pdc, fig.add_subplot(series[1], sharex=ax_pdc), files)
        ax_text = fig.add_subplot(grid[1, 3])
        ax_text.set_axis_off()
        executed = files.outcome is not None and files.outcome.get("status") != "not_executed"
        lines = outcome_lines(files.outcome) if executed else plan_lines(files)
        ax_text.set_title("outcome.json" if executed else "scene / plan", fontsize=10)
        ax_text.text(
            0.0,
            1.0,
            "\n".join(lines),
            va="top",
            ha="left",
            family="monospace",
            fontsize=8.5,
            transform=ax_text.transAxes,
            bbox={"boxstyle": "round", "facecolor": "0.97", "edgecolor": "0.7"},
        )
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=DPI)
    finally:
        plt.close(fig)
    return buffer.getvalue()


def run(config: ShowConfig) -> Path:
    """Draw the run folder ``config.run`` and write the PNG; returns its path."""
    from stages.io.atomic import write_bytes

    files = read_run(Path(config.run))
    out = Path(config.out) if config.out is not None else Path(config.run) / SHOW_FILE
    png = render(files)
    write_bytes(out, png)
    log.info("wrote %s (%d bytes)", out, len(png))
    return out


__all__ = ["SHOW_FILE", "RunFiles", "ShowConfig", "read_run", "render", "run"]
