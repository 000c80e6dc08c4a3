from __future__ import annotations

import cv2
import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from inspector.audit.inpaint import inpaint_disks
from inspector.audit.io import AuditReader
from inspector.recording import SequenceReader
from inspector.views.audit_rerun import log_audit_frame, log_audit_static, verdict_markdown
from inspector.views.audit_viser import AuditLayerData, AuditViserPanel, blend_heatmap


def test_rerun_layer_read_back(audit_file, audit_fixture, tmp_path):
    rrd = tmp_path / "audit.rrd"
    rec = rr.RecordingStream("audit-test")
    rec.save(rrd)
    with AuditReader(audit_file) as r, SequenceReader(audit_fixture.seq) as seq:
        t0 = int(seq.timestamps_ns[0])
        log_audit_static(rec, r.meta, r.result)
        records = r.records
        images = {}
        for x in records:
            fr = seq.frame(x.frame_index)
            images[x.frame_index] = fr.image0
            log_audit_frame(
                rec, x, r.maps(x.timestamp_ns).maps, t0_ns=t0,
                images={0: fr.image0, 1: fr.image1}, image_size=r.meta.image_size,
            )  # fmt: skip
        verdict = r.result
    rec.flush()
    rec.disconnect()
    store = RrdReader(rrd).stream().collect()
    table = store.reader("frame").to_arrow_table()
    frames = table.column("frame").to_pylist()

    def rows(col):
        return {f: v for f, v in zip(frames, table.column(col).to_pylist(), strict=True) if v}

    # The heatmap of each target over each camera, at the recording's resolution.
    for cam in ("cam0", "cam1"):
        blobs = rows(f"/{cam}/ig/score:EncodedImage:blob")
        assert sorted(blobs) == [0, 1, 2, 3]
        png = cv2.imdecode(np.frombuffer(bytes(blobs[2][0]), np.uint8), cv2.IMREAD_UNCHANGED)
        assert png.shape == (240, 320, 4)
    # The effect against its null, per tested frame.
    eff = rows("/audit/effect/tip_uv_px/markers:Scalars:scalars")
    med = rows("/audit/effect/tip_uv_px/null_median:Scalars:scalars")
    assert sorted(eff) == [0, 1, 2, 3] and sorted(med) == [0, 1, 2, 3]
    for x in records:
        t = x.counterfactual.tests["tip_uv_px"]
        assert eff[x.frame_index][0] == pytest.approx(t.effect)
        assert med[x.frame_index][0] == pytest.approx(t.null_median)
    # The image with the markers painted out: what the model was run on.
    painted = rows("/cam0/inpainted:EncodedImage:blob")
    assert sorted(painted) == [0, 1, 2, 3]
    got = cv2.imdecode(np.frombuffer(bytes(painted[1][0]), np.uint8), cv2.IMREAD_UNCHANGED)
    s = records[1].counterfactual.marker_disks[0]
    assert np.array_equal(got, inpaint_disks(images[1], s.centres_uv, s.radii_px))
    assert not np.array_equal(got, images[1])
    strips = rows("/cam0/ig/markers:LineStrips2D:strips")
    centre = np.mean(np.asarray(strips[1][0]), axis=0)
    assert np.linalg.norm(centre - s.centres_uv[0]) < 0.5
    # The verdict, static, in words.
    static = store.reader("frame").to_arrow_table()  # static rows appear on every timeline
    docs = [v for v in static.column("/audit/verdict:TextDocument:text").to_pylist() if v]
    assert docs and verdict.verdict in docs[0][0]


def test_audit_markdown_escapes_file_strings(audit_file):
    """The checkpoint name and variant come from the audit file: shown escaped (safe_text)."""
    import dataclasses

    hostile = "<img src=x onerror=alert(1)> [a](http://x) `c` |t|"
    with AuditReader(audit_file) as r:
        meta = dataclasses.replace(r.meta, checkpoint=hostile, variant="<script>x</script>")
        md = verdict_markdown(r.result, meta)
    assert "<img" not in md and "<script" not in md and "](http" not in md and "|t|" not in md


def test_blend_heatmap_colours_and_outline():
    img = np.full((48, 64), 100, np.uint8)
    a = np.zeros((24, 32), np.float32)
    a[4:7, 4:7], a[19:22, 27:30] = 1.0, -1.0
    out = blend_heatmap(img, a, 1.0, disks=[(40, 10, 3)], null_disks=[(10, 40, 3)])
    assert out.shape == (48, 64, 3)
    r, g, b = out[11, 11].astype(int)  # upsampled positive peak: red
    assert r > 150 and b < 100
    r, g, b = out[41, 57].astype(int)  # negative: blue
    assert b > 150 and r < 100
    r, g, b = out[10, 43].astype(int)  # on the marker circle (anti-aliased yellow)
    assert r > 200 and g > 150 and b < 60
    r, g, b = out[40, 13].astype(int)  # on a null disk (grey)
    assert abs(r - g) < 10 and abs(g - b) < 10 and r > 120
    assert tuple(out[30, 5]) == (100, 100, 100)  # zero attribution leaves the image


def test_viser_panel(audit_file, audit_fixture):
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        with AuditReader(audit_file) as r, SequenceReader(audit_fixture.seq) as seq:
            data = AuditLayerData(r.records, lambda ts: r.maps(ts).maps, r.meta, r.result)
            jumped: list[int] = []
            panel = AuditViserPanel(server, data, on_jump=jumped.append)
            assert data.verdict is not None and data.verdict.verdict in panel.g_verdict.content
            img = seq.frame(2).image0
            out = panel.overlay(0, 2, img)
            assert out.shape == (240, 320, 3) and not np.array_equal(out[..., 0], img)
            assert panel.overlay(0, 5, img) is img  # frame 5 was not audited
            # The painted-out toggle changes the image the overlays are drawn on.
            assert panel.source_image(0, 2, img) is img
            panel.g_painted.value = True
            painted = panel.source_image(0, 2, img)
            s = data.by_frame[2].counterfactual.marker_disks[0]
            assert np.array_equal(painted, inpaint_disks(img, s.centres_uv, s.radii_px))
            panel.set_frame(2)
            assert (
                "tip_uv_px" in panel.g_frame_md.content
                and "null median" in panel.g_frame_md.content
            )
            panel.set_frame(5)
            assert "not audited" in panel.g_frame_md.content
            panel.g_target.value = "t_z0"
            assert not np.array_equal(panel.overlay(0, 2, img), out)
            panel.g_show.value = False
            panel.g_null.value = False
            assert not np.array_equal(panel.overlay(0, 2, img), out)  # the marker disks remain
    finally:
        server.stop()
