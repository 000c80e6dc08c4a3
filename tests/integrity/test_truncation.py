"""A recording cut anywhere keeps every stream up to about a second before the cut (12.4)."""

from __future__ import annotations

from pathlib import Path

import pytest

from inspector.cli import main
from inspector.errors import RecordingError
from inspector.recording import SequenceReader, recover
from inspector.recording.mcapfile import McapFile
from inspector.recording.truncation import cut_and_recover, random_cuts

MAX_LOSS_S = 1.0


def _worst(path: Path, tmp_path: Path) -> dict[str, float]:
    worst: dict[str, float] = {}
    for cut in random_cuts(path, 20, seed=0):
        res = cut_and_recover(path, cut, workdir=tmp_path)
        for topic, lost in res.lost_s.items():
            worst[topic] = max(worst.get(topic, 0.0), lost)
    return worst


@pytest.mark.slow
@pytest.mark.parametrize("which", ["synth_raw", "labelled"])
def test_every_stream_survives_a_cut(
    which: str, request: pytest.FixtureRequest, tmp_path: Path
) -> None:
    path: Path = request.getfixturevalue(which)
    worst = _worst(path, tmp_path)
    expected = {"/cam0/image", "/vicon/controller", "/imu/headset", "/calib/tip/vicon/tip"}
    if which == "labelled":
        expected |= {"/labels", "/tf", "/cam0/annotations", "/cam1/annotations"}
    assert expected <= set(worst)
    too_much = {t: round(v, 3) for t, v in worst.items() if v > MAX_LOSS_S + 1e-9}
    assert not too_much, f"streams losing more than {MAX_LOSS_S} s before a cut: {too_much}"


def test_chunks_span_at_most_a_second_and_streams_are_interleaved(labelled: Path) -> None:
    with McapFile(labelled) as f:
        names = {cid: ch.topic for cid, ch in f.channels.items()}
        spans = [c.message_end_time - c.message_start_time for c in f.chunk_indexes]
        assert max(spans) <= 1_000_000_000
        # The labels are spread over the file, not appended in its last chunks.
        label_chunks = [
            i
            for i, c in enumerate(f.chunk_indexes)
            if any(names[cid] == "/labels" for cid in c.message_index_offsets)
        ]
        image_chunks = [
            i
            for i, c in enumerate(f.chunk_indexes)
            if any(names[cid] == "/cam0/image" for cid in c.message_index_offsets)
        ]
        assert len(label_chunks) >= 3
        assert label_chunks[0] <= image_chunks[0] + 1


def test_recover_reports_per_topic_and_refuses_a_foreign_file(
    labelled: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = labelled.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    assert main(["recover", str(cut), "-o", str(tmp_path / "fixed.mcap")]) == 0
    out = capsys.readouterr().out
    assert "labelled recording, truncated" in out
    assert "saved per topic" in out
    for topic in ("/labels", "/vicon/controller", "/imu/headset", "/cam0/image"):
        line = next(ln for ln in out.splitlines() if ln.strip().startswith(topic + " "))
        behind_s = float(line.split()[-2])
        assert behind_s < MAX_LOSS_S
    with SequenceReader(tmp_path / "fixed.mcap") as rd:
        meta = rd.metadata["recovery"]
        assert meta["foreign"] is False
        assert meta["topics"]["/labels"]["messages"] == len(list(rd.json_messages("/labels")))
        assert rd.num_frames == meta["frames_saved"] > 10

    foreign = tmp_path / "foreign.mcap"
    from mcap.writer import Writer

    with open(foreign, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/other", "json", sid)
        for i in range(10):
            w.add_message(cid, i, b"{}", i)
        w.finish()
    with pytest.raises(RecordingError, match="not an hmd-inspector recording"):
        recover(foreign, tmp_path / "f.mcap")
    assert not (tmp_path / "f.mcap").exists()
    assert main(["recover", str(foreign), "-o", str(tmp_path / "f.mcap")]) == 2
    err = capsys.readouterr().err
    assert "not an hmd-inspector recording" in err and len(err.strip().splitlines()) == 1
    assert main(["recover", str(foreign), "-o", str(tmp_path / "f.mcap"), "--foreign"]) == 0
    out = capsys.readouterr().out
    assert "a foreign MCAP file (not an hmd-inspector recording), re-indexed as asked" in out
    assert "/other" in out


def test_import_merges_its_files_in_time_order(synth_raw: Path, tmp_path: Path) -> None:
    from inspector.labelling.importer import export_directory

    folder = tmp_path / "capture"
    with SequenceReader(synth_raw) as rd:
        export_directory(rd, folder)
    out = tmp_path / "imported.mcap"
    assert main(["import", str(folder), "-o", str(out), "--no-progress"]) == 0
    with McapFile(out) as f:
        times = [m.log_time for m in f.iter_file_order()]
        assert times == sorted(times)  # images, Vicon, IMU and calibrations interleaved
        assert max(c.message_end_time - c.message_start_time for c in f.chunk_indexes) <= 1e9
