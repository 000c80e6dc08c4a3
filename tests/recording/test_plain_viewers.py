"""What a plain MCAP viewer's timeline holds of our files (Rerun's MCAP loader, as `rerun FILE`).

Rerun's loader (and Foxglove) put every message on a timeline of its MCAP log time. The
once-only topics (``/cam*/calibration``, ``/tf_static``) are logged at the first camera frame,
so a sequence without calibration captures (the committed sample; a labelled copy without
``/calib/*``) spans the sequence only. The calibration captures themselves precede the sequence
by tens of seconds in a raw capture: excluding ``/calib/*`` (Rerun's ``exclude_topic_regex``,
``rerun mcap convert -n '^/calib/'``) gives the sequence's own timeline.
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


def test_calibration_captures_excluded_by_topic(tmp_path: Path) -> None:
    """A raw capture's calibration captures come first; Rerun's topic filter leaves them out."""
    path = tmp_path / "capture.mcap"
    _write_capture(path, calibration_captures=True)
    ranges = _log_time_ranges(path)
    first = min(lo for lo, _ in ranges.values())
    assert first == T0_NS - int(CALIB_LEAD_S * 1e9)  # all of them, on one timeline
    assert ranges["/cam0/calibration"] == (T0_NS, T0_NS)  # not at the captures' start
    seq = _log_time_ranges(path, exclude_topic_regex=["^/calib/"])
    assert not any(e.startswith("/calib/") for e in seq)
    assert min(lo for lo, _ in seq.values()) == T0_NS - VICON_LEAD_NS
