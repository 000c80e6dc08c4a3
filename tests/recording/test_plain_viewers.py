"""What a plain MCAP viewer's timeline holds of our files (Rerun's MCAP loader, as `rerun FILE`).

Rerun's loader (and Foxglove) put every message on a timeline of its MCAP log time. The
once-only topics (``/cam*/calibration``, ``/tf_static``) are logged at the first camera frame,
and the calibration captures (``/calib/*``, recorded tens of seconds before the sequence) are
MCAP attachments, not messages: the timeline of a raw capture, or of a labelled file, is the
sequence (its frames and the 0.2 s of Vicon and IMU around them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from inspector.recording import SequenceReader, SequenceWriter
from inspector.recording import schema as s

from .helpers import frame_images, pose, tiny_rig

FRAME_NS = 33_333_333
T0_NS = 1_600_000_000_000_000_000
CALIB_LEAD_S = 40.0
VICON_LEAD_NS = 200_000_000
FRAMES = 30


def _write_capture(path: Path, *, calibration_captures: bool) -> None:
    """A raw capture: optional calibration captures 40 s before, Vicon from 0.2 s before."""
    with SequenceWriter(path, kind="raw", rig=tiny_rig()) as w:
        if calibration_captures:
            t_cal = T0_NS - int(CALIB_LEAD_S * 1e9)
            for k in range(200):  # 10 s of the tip capture at 20 Hz
                t = t_cal + k * 50_000_000
                w.write_pose(s.TOPIC_TIP_CONTROLLER, t, pose(k))
                w.write_pose(s.TOPIC_TIP_TIP, t, pose(k + 1))
        for k in range(VICON_LEAD_NS // 10_000_000):
            w.write_pose("/vicon/headset", T0_NS - VICON_LEAD_NS + k * 10_000_000, pose(k))
        for i in range(FRAMES):
            t = T0_NS + i * FRAME_NS
            w.write_images(i, t, *frame_images(i))
            w.write_pose("/vicon/headset", t, pose(i))


def _log_time_ranges(path: Path, **loader: object) -> dict[str, tuple[int, int]]:
    """Per entity, (first, last) ``message_log_time`` in Rerun's MCAP loader, ns."""
    from rerun.chunk import McapReader

    out: dict[str, tuple[int, int]] = {}
    for chunk in McapReader(path, timeline_type="timestamp_ns", **loader).stream():
        if chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        if "message_log_time" not in rb.schema.names:
            continue
        t = np.asarray(rb.column("message_log_time").cast(pa.int64()).to_pylist(), np.int64)
        lo, hi = out.get(chunk.entity_path, (int(t.min()), int(t.max())))
        out[chunk.entity_path] = (min(lo, int(t.min())), max(hi, int(t.max())))
    return out


def test_once_only_topics_sit_at_the_first_frame(tmp_path: Path) -> None:
    path = tmp_path / "capture.mcap"
    _write_capture(path, calibration_captures=True)
    with SequenceReader(path) as r:
        for topic in (s.TOPIC_CAM0_CALIBRATION, s.TOPIC_CAM1_CALIBRATION, s.TOPIC_TF_STATIC):
            assert r.message_times_ns(topic).tolist() == [T0_NS]
        assert r.rig.to_dict() == tiny_rig().to_dict()
    # A copy without the captures (as the sample's recipe makes) keeps that: the writer
    # logs its own once-only topics, at the first copied frame.
    copy = tmp_path / "copy.mcap"
    with SequenceReader(path) as r, SequenceWriter(copy, kind="raw", rig=r.rig) as w:
        w.copy_metadata(r)
        w.copy_messages(r, topics=[t for t in r.topics() if not t.startswith("/calib/")])
    with SequenceReader(copy) as r:
        assert r.message_times_ns(s.TOPIC_TF_STATIC).tolist() == [T0_NS]


def test_rerun_timeline_spans_the_sequence(tmp_path: Path) -> None:
    """Without calibration captures the whole timeline is the sequence (and its 0.2 s lead)."""
    path = tmp_path / "sequence.mcap"
    _write_capture(path, calibration_captures=False)
    ranges = _log_time_ranges(path)
    first = min(lo for lo, _ in ranges.values())
    last = max(hi for _, hi in ranges.values())
    img_lo, img_hi = ranges["/cam0/image"]
    assert (img_lo, img_hi) == (T0_NS, T0_NS + (FRAMES - 1) * FRAME_NS)
    assert ranges["/cam0/calibration"] == (T0_NS, T0_NS)
    # The frames cover almost all of the timeline, not its last few percent.
    assert first == T0_NS - VICON_LEAD_NS and last == img_hi
    assert (img_hi - img_lo) / (last - first) > 0.75


def test_capture_timeline_spans_the_sequence(tmp_path: Path) -> None:
    """A raw capture's calibration captures are attachments: Rerun's timeline is the sequence,
    the captures arrive as static attachment data, and our reader keeps their real times."""
    path = tmp_path / "capture.mcap"
    _write_capture(path, calibration_captures=True)
    ranges = _log_time_ranges(path)
    assert not any(e.startswith("/calib/") for e in ranges)
    first = min(lo for lo, _ in ranges.values())
    last = max(hi for _, hi in ranges.values())
    assert (first, last) == (T0_NS - VICON_LEAD_NS, T0_NS + (FRAMES - 1) * FRAME_NS)
    img_lo, img_hi = ranges["/cam0/image"]
    assert (img_hi - img_lo) / (last - first) > 0.75
    assert _attachment_names(path) == ["calib/tip.mcap"]
    t_cal = T0_NS - int(CALIB_LEAD_S * 1e9)
    with SequenceReader(path) as r:
        times, T = r.poses(s.TOPIC_TIP_TIP)
        assert times.tolist() == [t_cal + k * 50_000_000 for k in range(200)]
        np.testing.assert_allclose(T[3], pose(4), atol=1e-12)
        info = r.topics()[s.TOPIC_TIP_CONTROLLER]
        assert (info.count, info.first_ns, info.attachment) == (200, t_cal, "calib/tip.mcap")
        assert r.mcap.statistics.message_start_time == T0_NS - VICON_LEAD_NS


def _attachment_names(path: Path) -> list[str]:
    """The attachments Rerun's MCAP loader finds (static, under ``/__mcap_attachments``)."""
    from rerun.chunk import McapReader

    names = []
    for chunk in McapReader(path, timeline_type="timestamp_ns").stream():
        if chunk.entity_path == "/__mcap_attachments":
            assert chunk.is_static
            meta = chunk.to_record_batch().column("metadata").to_pylist()
            names.extend(str(x) for x in meta)
    return [n for n in ("calib/handeye.mcap", "calib/tip.mcap") if any(n in x for x in names)]


def test_a_simulated_capture_opens_on_its_sequence(shared_capture: Path) -> None:
    """The simulator's raw capture (hand-eye and tip captures 40-50 s before the sequence):
    Rerun's timeline is the sequence and the 0.2 s of Vicon and IMU either side."""
    ranges = _log_time_ranges(shared_capture)
    first = min(lo for lo, _ in ranges.values())
    last = max(hi for _, hi in ranges.values())
    img_lo, img_hi = ranges["/cam0/image"]
    # 0.2 s, plus the Vicon clock's offset from the camera clock (tens of ms)
    assert img_lo - first <= 400_000_000 and last - img_hi <= 400_000_000
    assert (img_hi - img_lo) / (last - first) > 0.8
    assert _attachment_names(shared_capture) == ["calib/handeye.mcap", "calib/tip.mcap"]
    with SequenceReader(shared_capture) as r:
        assert r.topics()[s.TOPIC_HANDEYE_IMAGE].count == 20
        assert r.topics()[s.TOPIC_HANDEYE_IMAGE].last_ns < img_lo - 10**10  # its real times
