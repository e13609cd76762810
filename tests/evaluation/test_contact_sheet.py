"""The per-method contact sheet of report.md: one labelled tile per episode."""

from __future__ import annotations

import io

import numpy as np
from PIL import Image

from stages.episode.pictures import SNAPSHOT_SIZE, png_bytes
from stages.evaluation.contact_sheet import _tile, contact_sheet
from stages.evaluation.report import write_report

VIEW_HEIGHT_PX = SNAPSHOT_SIZE[1]


def _rows(tmp_path, pictures=True):
    rows = []
    for k, (name, success) in enumerate((("mustard", True), ("spam", False), ("bowl", False))):
        run = tmp_path / "runs" / name / "yaw000" / "ours"
        run.mkdir(parents=True)
        if pictures and k < 2:  # the bowl: touched on the approach, no picture
            closed = np.full((VIEW_HEIGHT_PX, 640, 3), 40, np.uint8)
            lifted = np.full((VIEW_HEIGHT_PX, 640, 3), 200, np.uint8)
            (run / "grasp.png").write_bytes(png_bytes(np.concatenate([closed, lifted])))
        rows.append(
            {
                "method": "ours",
                "object": name,
                "display_name": name,
                "yaw_deg": 0.0,
                "success": success,
                "executed": True,
                "outcome_status": "lifted" if success else "dropped",
                "lost_in": None if success else "lift",
                "run": str(run.relative_to(tmp_path)),
            }
        )
    return rows


def test_tile_is_the_view_after_the_lift(tmp_path):
    rows = _rows(tmp_path)
    tile = _tile(tmp_path / rows[0]["run"])
    assert tile.shape == (VIEW_HEIGHT_PX, 640, 3) and int(tile.mean()) == 200
    assert _tile(tmp_path / rows[2]["run"]) is None


def test_sheet_has_a_tile_per_episode_and_the_report_links_it(tmp_path):
    rows = _rows(tmp_path)
    data = contact_sheet(rows, tmp_path, "ours")
    image = Image.open(io.BytesIO(data))
    assert image.width >= 1200
    written = write_report(rows, tmp_path, {"experiment": "grasping"})
    names = {p.name for p in written}
    assert "contact_sheet_ours.png" in names
    report = (tmp_path / "report.md").read_text()
    assert "## Every episode at a glance" in report
    assert "![ours episodes](contact_sheet_ours.png)" in report


def test_no_sheet_without_pictures(tmp_path):
    rows = _rows(tmp_path, pictures=False)
    assert contact_sheet(rows, tmp_path, "ours") is None
    write_report(rows, tmp_path, {"experiment": "grasping"})
    assert "at a glance" not in (tmp_path / "report.md").read_text()
