"""The review page shows an item's evidence: a bar per source and the IMU-vs-label plot."""

from __future__ import annotations

from pathlib import Path

import pytest

from inspector.review.app import ReviewApp, wait_port
from inspector.review.scoring import score_recording
from inspector.review.sources import RecordingSource
from inspector.review.store import ReviewStore

from .recordings import BlobModel, write_labelled
from .ui import ITEM, current_item

pytestmark = pytest.mark.browser


def _db(tmp_path: Path, *, imu: bool) -> Path:
    rec = tmp_path / "seq.mcap"
    write_labelled(rec, 30, label_offsets_m={12: 0.08}, imu=imu, sequence_id="seq <b>x</b>")
    db = tmp_path / "review.sqlite"
    src = RecordingSource(rec)
    try:
        with ReviewStore(db, create=True) as store:
            # Every frame queued, likeliest first: the page opens on the planted fault's item.
            score_recording(store, src, BlobModel(src.rig), min_probability=0.0)
    finally:
        src.close()
    return db


@pytest.mark.parametrize("imu", [True, False])
def test_evidence_bars_and_imu_plot_render(tmp_path: Path, browser, imu: bool) -> None:
    db = _db(tmp_path, imu=imu)
    app = ReviewApp(db, port=0, reviewer="alice", lease_s=30)
    app.start()
    wait_port(app)
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 1200})
        page.goto(app.url)
        current_item(page)
        page.get_by_text("Label-error probability").first.wait_for(timeout=15000)
        for title in (
            "temporal (robust fit)",
            "label jump",
            "model, in its σ",
            "3D error (rule 3)",
        ):
            page.get_by_text(title, exact=True).first.wait_for(timeout=15000)
        for title in ("IMU gyro vs label", "IMU accel vs label"):
            page.get_by_text(title, exact=True).first.wait_for(timeout=15000)
        panel = page.locator("table", has_text="temporal (robust fit)").first
        text = panel.inner_text()
        # One bar per source: a run of bar cells in every row, filled by the evidence.
        assert text.count("█") + text.count("░") >= 12 * 5
        rows = {r.split("\t")[0].strip(): r for r in text.splitlines() if "\t" in r}
        assert "█" in rows["temporal (robust fit)"]  # the planted 8 cm fault's frame
        if imu:
            assert "missing" not in rows["IMU gyro vs label"]
            page.locator(".uplot").first.wait_for(timeout=15000)
            page.get_by_text("label track vs controller IMU").first.wait_for(timeout=15000)
        else:
            assert "missing" in rows["IMU gyro vs label"]
            assert (
                page.locator(".uplot").count() == 0 or not page.locator(".uplot").first.is_visible()
            )
        # The sequence id is shown as text, never as markup.
        assert page.locator("b", has_text="x").count() == 0
        assert page.get_by_text(ITEM).count() >= 1
        page.close()
    finally:
        app.stop()
