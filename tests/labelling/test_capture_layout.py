"""Calibration captures as MCAP attachments (``calib/<capture>.mcap``), and files in the layout
before them (captures as messages) still read, label and copy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from inspector.cli import main
from inspector.errors import RecordingError
from inspector.labelling.pipeline import label_capture
from inspector.recording import SequenceReader, SequenceWriter, recover
from inspector.recording import schema as s

from ..recording.helpers import frame_images, pose, tiny_rig, write_old_layout
from .fake_capture import write_fake_capture

T0_NS = 1_000_000_000_000
FRAME_NS = 33_333_333
CAPTURES = ["calib/handeye.mcap", "calib/tip.mcap"]


@pytest.fixture(scope="module")
def layouts(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A fake raw capture (hand-eye and tip captures) in today's layout and the old one."""
    d = tmp_path_factory.mktemp("layouts")
    new, old = d / "raw.mcap", d / "old.mcap"
    write_fake_capture(new, seconds=3.0, dropouts=())
    write_old_layout(new, old)
    return new, old


def test_captures_are_attachments_and_read_as_topics(layouts: tuple[Path, Path]) -> None:
    new, old = layouts
    with SequenceReader(new) as r, SequenceReader(old) as o:
        assert sorted(i.name for i, _ in r.capture_attachments()) == CAPTURES
        assert o.capture_attachments() == []
        assert not any(t.startswith("/calib/") for t in r.mcap.topic_channels)
        for index, cap in r.capture_attachments():
            assert cap.kind == "calibration" and cap.sequence_id == r.sequence_id
            assert index.media_type == "application/x-mcap"
            assert index.log_time == min(
                cap.message_times_ns(t)[0] for t in cap.mcap.topic_channels
            )
        rt, ot = r.topics(), o.topics()
        assert set(rt) == set(ot)
        for topic in (s.TOPIC_HANDEYE_HEADSET, s.TOPIC_TIP_TIP, s.TOPIC_HANDEYE_IMAGE):
            assert rt[topic].attachment is not None and ot[topic].attachment is None
            assert (rt[topic].count, rt[topic].first_ns) == (ot[topic].count, ot[topic].first_ns)
            np.testing.assert_array_equal(r.message_times_ns(topic), o.message_times_ns(topic))
        tn, Tn = r.poses(s.TOPIC_TIP_CONTROLLER)
        to, To = o.poses(s.TOPIC_TIP_CONTROLLER)
        np.testing.assert_array_equal(tn, to)
        np.testing.assert_array_equal(Tn, To)
        for (a, ia), (b, ib) in zip(
            r.images(s.TOPIC_HANDEYE_IMAGE), o.images(s.TOPIC_HANDEYE_IMAGE), strict=True
        ):
            assert a == b
            np.testing.assert_array_equal(ia, ib)


def test_both_layouts_label_alike(layouts: tuple[Path, Path], tmp_path: Path) -> None:
    """`label` reads the captures of either layout and writes them as attachments."""
    new, old = layouts
    reports = {}
    for name, src in (("new", new), ("old", old)):
        out = tmp_path / f"{name}.labelled.mcap"
        reports[name] = label_capture(src, out)
        with SequenceReader(out) as lab:
            assert sorted(i.name for i, _ in lab.capture_attachments()) == CAPTURES
            assert lab.mcap.statistics.message_start_time >= lab.timestamps_ns[0] - 300_000_000
    meta = {k: {**r.metadata(), "raw_file": None} for k, r in reports.items()}
    assert meta["new"] == meta["old"]
    assert reports["new"].counts == reports["old"].counts
    # byte for byte: the labelled file's attachments are the raw file's
    with SequenceReader(new) as r, SequenceReader(tmp_path / "new.labelled.mcap") as lab:
        for (i, _), (j, _) in zip(r.capture_attachments(), lab.capture_attachments(), strict=True):
            assert r.mcap.attachment(i, check_crc=True).data == lab.mcap.attachment(j).data


def test_info_names_the_attachments(
    layouts: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    new, _ = layouts
    assert main(["info", str(new), "--verify"]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if s.TOPIC_TIP_TIP in ln)
    assert "calib/tip.mcap" in line


def test_capture_after_the_sequence_is_attached_at_close(tmp_path: Path) -> None:
    path = tmp_path / "after.mcap"
    with SequenceWriter(path, kind="raw", rig=tiny_rig()) as w:
        for i in range(3):
            w.write_images(i, T0_NS + i * FRAME_NS, *frame_images(i))
        for k in range(5):
            w.write_pose(s.TOPIC_TIP_TIP, T0_NS + 10**9 + k * 10**7, pose(k))
    with SequenceReader(path) as r:
        assert [i.name for i, _ in r.capture_attachments()] == ["calib/tip.mcap"]
        assert r.poses(s.TOPIC_TIP_TIP)[0].tolist() == [T0_NS + 10**9 + k * 10**7 for k in range(5)]


def test_a_capture_across_the_first_frame_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "across.mcap"
    with SequenceWriter(path, kind="raw", rig=tiny_rig()) as w:
        w.write_pose(s.TOPIC_TIP_TIP, T0_NS - 10**7, pose(0))
        w.write_images(0, T0_NS, *frame_images(0))
        with pytest.raises(RecordingError, match="tip calibration capture continues after"):
            w.write_pose(s.TOPIC_TIP_TIP, T0_NS + 10**7, pose(1))
        w.write_images(1, T0_NS + FRAME_NS, *frame_images(1))
    with SequenceReader(path) as r:
        assert r.message_times_ns(s.TOPIC_TIP_TIP).tolist() == [T0_NS - 10**7]


def test_a_cut_file_keeps_its_attached_captures(tmp_path: Path) -> None:
    """A writer killed after the first frame: `recover` keeps the captures' attachments."""
    path = tmp_path / "raw.mcap"
    with SequenceWriter(path, kind="raw", rig=tiny_rig()) as w:
        for k in range(50):
            w.write_pose(s.TOPIC_TIP_CONTROLLER, T0_NS - 10**9 + k * 10**7, pose(k))
        for i in range(150):
            w.write_images(i, T0_NS + i * FRAME_NS, *frame_images(i))
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    recover(cut, tmp_path / "fixed.mcap")
    with SequenceReader(tmp_path / "fixed.mcap") as r:
        assert len(r.message_times_ns(s.TOPIC_TIP_CONTROLLER)) == 50
        assert 0 < r.num_frames < 150


def test_an_attachment_saved_as_a_file_is_a_calibration_file(
    layouts: tuple[Path, Path], tmp_path: Path
) -> None:
    """What an MCAP tool extracts (the attachment's bytes) is what `label --handeye/--tip` take."""
    new, _ = layouts
    paths = {}
    with SequenceReader(new) as r:
        for index, _cap in r.capture_attachments():
            p = tmp_path / index.name.replace("calib/", "")
            p.write_bytes(r.mcap.attachment(index, check_crc=True).data)
            paths[index.name] = p
    out = tmp_path / "lab.mcap"
    args = ["label", str(new), "-o", str(out)]
    args += ["--handeye", str(paths["calib/handeye.mcap"]), "--tip", str(paths["calib/tip.mcap"])]
    assert main(args) == 0
    with SequenceReader(paths["calib/tip.mcap"]) as c:
        assert c.kind == "calibration" and c.has_topic(s.TOPIC_TIP_TIP)
