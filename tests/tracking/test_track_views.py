"""The views draw a track beside the per-frame predictions: its trajectory, orientation and
uncertainty (the .rrd of ``inspector view`` read back, and the viser app's scene state)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from inspector.cli import main
from inspector.geometry.transforms import R_from_q_xyzw
from inspector.recording import SequenceReader

from .conftest import TrackFiles

TRACK = "pred_track_fake"


class Rrd:
    """An .rrd read back: per-frame rows of each column (as tests/views/rrd.py does)."""

    def __init__(self, path: Path) -> None:
        self.table = RrdReader(path).stream().collect().reader("frame").to_arrow_table()
        self.entities = {c.split(":", 1)[0] for c in self.table.column_names if c[:1] == "/"}

    def rows(self, name: str) -> dict[int, object]:
        if name not in self.table.column_names:
            return {}
        frames = self.table.column("frame").to_pylist()
        values = self.table.column(name).to_pylist()
        return {f: v for f, v in zip(frames, values, strict=True) if v is not None}


def as_array(value: object) -> np.ndarray:
    return np.asarray(value, dtype=np.float64)


@pytest.fixture(scope="module")
def track(track_files: TrackFiles, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("trackview") / "capture.track-fake.mcap"
    f = track_files
    assert main(["track", str(f.sequence), "--pred", str(f.pred), "-o", str(out)]) == 0
    return out


def test_rerun_shows_the_track_and_its_uncertainty(
    track_files: TrackFiles, track: Path, tmp_path: Path
) -> None:
    f = track_files
    rrd_path = tmp_path / "v.rrd"
    args = ["view", str(f.sequence), "--pred", str(f.pred), "--pred", str(track)]
    assert main([*args, "--save", str(rrd_path), "--no-rectified"]) == 0
    rrd = Rrd(rrd_path)
    with SequenceReader(track) as r:
        recs = {p.frame_index: p for p in r.predictions()}
    centers = rrd.rows(f"/world/cam0/{TRACK}/uncertainty:Ellipsoids3D:centers")
    halves = rrd.rows(f"/world/cam0/{TRACK}/uncertainty:Ellipsoids3D:half_sizes")
    assert len(centers) == len(recs) == 120
    for i in (10, 60, 119):
        d = recs[i].best
        np.testing.assert_allclose(as_array(centers[i])[0], d.tip_cam0_xyz, atol=1e-6)
        expect = 2.0 * np.sqrt(np.sort(np.linalg.eigvalsh(d.tip_cov_cam0)))
        np.testing.assert_allclose(np.sort(as_array(halves[i])[0]), expect, rtol=1e-4)
    # The per-frame model has no covariance, so no ellipsoid.
    assert "/world/cam0/pred_fake/uncertainty" not in rrd.entities
    ellipse = rrd.rows(f"/cam0/{TRACK}/uncertainty:LineStrips2D:strips")
    tip2d = rrd.rows(f"/cam0/{TRACK}/tip:Points2D:positions")
    strip = np.asarray(ellipse[60][0])
    assert strip.shape == (33, 2)
    np.testing.assert_allclose(strip.mean(axis=0), as_array(tip2d[60])[0], atol=1.0)
    # Orientation is drawn for the track (the per-frame Stereo3D predicts none).
    assert f"/world/cam0/{TRACK}/tip_frame" in rrd.entities
    assert "/world/cam0/pred_fake/tip_frame" not in rrd.entities
    orient = rrd.rows(f"/metrics/orient_err_deg/{TRACK}:Scalars:scalars")
    assert orient == {} or all(np.isfinite(v[0]) for v in orient.values())
    sigma = rrd.rows(f"/metrics/track_sigma_mm/{TRACK}:Scalars:scalars")
    assert len(sigma) == 120 and all(0.1 < v[0] < 100 for v in sigma.values())
    status = rrd.rows(f"/flags/{TRACK}/track:StateChange:state")
    assert status[0] == ["initialised"] and status[1] == ["updated"]
    q = recs[60].best.q_cam0_tip_xyzw
    assert np.allclose(np.linalg.det(R_from_q_xyzw(q)), 1.0)


def test_viser_draws_the_tracks_ellipsoid_and_frame(track_files: TrackFiles, track: Path) -> None:
    from inspector.views.source import SequenceSource
    from inspector.views.viser_app import ViserApp

    f = track_files
    with (
        SequenceReader(f.sequence) as seq,
        SequenceReader(f.pred) as pred,
        SequenceReader(track) as tr,
    ):
        app = ViserApp(SequenceSource(seq, [pred, tr]), port=0)
        try:
            app.jump(50)
            assert app.wait_rendered(50)
            k = [s.name for s in app.sources].index("track-fake")
            u = app.last_scene.predictions[k].uncertainty
            assert app.h_uncertainty[k].visible and not app.h_uncertainty[1 - k].visible
            np.testing.assert_allclose(app.h_uncertainty[k].position, u.center_cam0)
            np.testing.assert_allclose(app.h_uncertainty[k].scale, u.half_axes_m, rtol=1e-6)
            assert app.h_pred_frame[k].visible and not app.h_pred_frame[1 - k].visible
            assert "track `updated`" in app.g_frame_md.content
        finally:
            app.stop()


@pytest.mark.browser
def test_serve_page_shows_the_track(
    track_files: TrackFiles, track: Path, browser, inspector_server, image_of
) -> None:
    """In headless Chromium: the frame panel says the track's status and uncertainty, and the
    cam0 panel draws the track (box, tip and uncertainty ellipse in its colour)."""
    import re

    from inspector.views.net import free_port
    from inspector.views.style import prediction_style

    f = track_files
    port = free_port()
    server = inspector_server(
        ["serve", str(f.sequence), "--pred", str(f.pred), "--pred", str(track),
         "--port", str(port)]
    )  # fmt: skip
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        page.goto(server.url)
        page.wait_for_selector("canvas", timeout=60_000)
        status = page.get_by_text(re.compile(r"track-fake: .* track initialised, sigma"))
        status.first.wait_for(timeout=60_000)
        step = page.get_by_role("button", name="step ▶")
        for k in range(1, 4):
            step.click(timeout=60_000)
            page.get_by_text(re.compile(rf"frame {k} / 119")).first.wait_for(timeout=60_000)
        page.get_by_text(re.compile(r"track updated, sigma \d+\.\d mm")).first.wait_for(
            timeout=60_000
        )
        # The track is the second source: sky blue, the only layer with more blue than red (the
        # labels are green, the per-frame model orange); thin lines come back darkened.
        assert prediction_style(1, "track-fake").color == (86, 180, 233)
        for _ in range(50):  # the image follows the text
            img = image_of(page, "cam0 (fisheye)").astype(int)  # BGR
            if ((img[..., 0] - img[..., 2] > 50) & (img[..., 0] > 90)).sum() > 20:
                break
            page.wait_for_timeout(200)
        else:
            cols, counts = np.unique((img // 32).reshape(-1, 3), axis=0, return_counts=True)
            top = [(tuple(cols[o] * 32), int(counts[o])) for o in np.argsort(-counts)[:15]]
            raise AssertionError(
                f"the track's overlays are not in the cam0 panel {img.shape} {top}"
            )
        page.close()
    finally:
        assert server.stop() == 0
