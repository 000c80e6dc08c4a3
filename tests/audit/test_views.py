from __future__ import annotations

import cv2
import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from inspector.audit.io import AuditReader
from inspector.views.audit_rerun import log_audit_frame, log_audit_static
from inspector.views.audit_viser import AuditLayerData, AuditViserPanel, blend_heatmap

from .conftest import FRAME_NS, HIDDEN_FRAME, T0_NS


def test_heatmap_logged_under_the_image_at_the_frame_time(audit_file, tmp_path):
    rrd = tmp_path / "audit.rrd"
    rec = rr.RecordingStream("audit-test")
    rec.save(rrd)
    with AuditReader(audit_file) as r:
        log_audit_static(rec, r.targets, threshold=-1.0, meta=r.meta)
        records = r.records
        for x in records:
            log_audit_frame(rec, x, r.maps(x["timestamp_ns"]).maps, t0_ns=T0_NS, threshold=-1.0)
    rec.flush()
    rec.disconnect()
    table = RrdReader(rrd).stream().collect().reader("frame").to_arrow_table()
    frames = table.column("frame").to_pylist()
    times = table.column("time").to_pylist()

    def rows(col):
        return {f: v for f, v in zip(frames, table.column(col).to_pylist(), strict=True) if v}

    for cam in ("cam0", "cam1"):
        blobs = rows(f"/{cam}/ig/score:EncodedImage:blob")
        assert sorted(blobs) == [1, 2, 3]
        png = cv2.imdecode(np.frombuffer(bytes(blobs[2][0]), np.uint8), cv2.IMREAD_UNCHANGED)
        assert png.shape == (480, 640, 4)  # full resolution, RGBA, over the 640x480 image
    for f, t in zip(frames, times, strict=True):
        assert int(t.total_seconds() * 1e9 + 0.5) // 1000 == (f * FRAME_NS) // 1000
    shares = rows("/audit/marker_share/score:Scalars:scalars")
    want = {x["frame_index"]: x["targets"][0]["share"]["all"]["value"] for x in records}
    assert set(shares) == {f for f, v in want.items() if v is not None}
    assert HIDDEN_FRAME not in shares
    for f, v in shares.items():
        assert v[0] == pytest.approx(want[f])
    strips = rows("/cam0/ig/markers:LineStrips2D:strips")
    assert set(strips) == {1, 2}  # the hidden frame clears them
    centre = np.mean(np.asarray(strips[1][0]), axis=0)
    vis = [m for m in records[0]["markers"] if m["cam"] == 0 and m["visible"]]
    assert np.linalg.norm(centre - np.asarray(vis[0]["uv"])) < 0.5
    flags = rows("/audit/flags:TextLog:text")
    assert set(flags) == {1, 2}  # every frame with a share above -1, none for the hidden one


def test_blend_heatmap_colours_and_outline():
    img = np.full((48, 64), 100, np.uint8)
    a = np.zeros((24, 32), np.float32)
    a[4:7, 4:7], a[19:22, 27:30] = 1.0, -1.0
    out = blend_heatmap(img, a, 1.0, markers=[{"uv": [40, 10], "radius_px": 3, "visible": True}])
    assert out.shape == (48, 64, 3)
    r, g, b = out[11, 11].astype(int)  # upsampled positive peak: red
    assert r > 150 and b < 100
    r, g, b = out[41, 57].astype(int)  # negative: blue
    assert b > 150 and r < 100
    r, g, b = out[10, 43].astype(int)  # on the marker circle (anti-aliased yellow)
    assert r > 200 and g > 150 and b < 60
    assert tuple(out[30, 5]) == (100, 100, 100)  # zero attribution leaves the image


def test_viser_panel(audit_file):
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        with AuditReader(audit_file) as r:
            data = AuditLayerData(r.records, lambda ts: r.maps(ts).maps, r.meta)
            jumped = []
            panel = AuditViserPanel(server, data, threshold=-1.0, on_jump=jumped.append)
            assert [f for f, _, _ in panel.flagged()] == [1, 2]
            img = np.full((480, 640), 60, np.uint8)
            out = panel.overlay(0, 2, img)
            assert out.shape == (480, 640, 3) and not np.array_equal(out[..., 0], img)
            assert panel.overlay(0, 0, img) is img  # frame 0 was not audited
            panel.set_frame(HIDDEN_FRAME)
            assert "no visible marker" in panel.g_frame_md.content
            panel.g_target.value = "t_z1"
            assert not np.array_equal(panel.overlay(1, 2, img), out)
            panel.g_show.value = False
            assert panel.overlay(0, 2, img) is img
    finally:
        server.stop()


@pytest.mark.browser
def test_viser_panel_in_chromium(audit_file, browser):  # noqa: ANN001
    """The panel renders in a real headless Chromium: folder, target choice, flagged frames."""
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        with AuditReader(audit_file) as r:
            data = AuditLayerData(r.records, lambda ts: r.maps(ts).maps, r.meta)
            panel = AuditViserPanel(server, data, threshold=-1.0)
            panel.set_frame(2)
            url = f"http://127.0.0.1:{server.get_port()}/"
            page = browser.new_page()
            try:
                page.goto(url)
                page.get_by_text("Integrated gradients").first.wait_for(timeout=30_000)
                page.get_by_text("marker share (pooled over cameras)").first.wait_for(
                    timeout=30_000
                )
                page.get_by_text("frame 2", exact=False).first.wait_for(timeout=30_000)
                assert page.get_by_text("t_z1").count() >= 1
            finally:
                page.close()
    finally:
        server.stop()
