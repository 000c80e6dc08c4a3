"""SequenceWriter writes beside its target and renames on close; chunks span at most a second."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

from inspector.errors import InputError, OutputError
from inspector.recording import SequenceReader, SequenceWriter
from inspector.recording.mcapfile import McapFile

from .helpers import PERIOD_NS, T0_NS, frame_images, pose, tiny_rig, write_sample


def _temps(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_the_target_appears_only_when_complete(tmp_path: Path) -> None:
    target = tmp_path / "a.mcap"
    target.write_bytes(b"old")
    with SequenceWriter(target, kind="raw", rig=tiny_rig()) as w:
        w.write_images(0, T0_NS, *frame_images(0))
        assert target.read_bytes() == b"old"  # still the old file while writing
        assert w.temp_path.parent == tmp_path and w.temp_path.name.startswith(".a.mcap.")
        assert w.temp_path.exists()
    assert not _temps(tmp_path)
    with SequenceReader(target) as rd:
        assert rd.num_frames == 1


@pytest.mark.parametrize("keep_partial", [True, False])
def test_an_exception_keeps_or_discards_by_choice(tmp_path: Path, keep_partial: bool) -> None:
    target = tmp_path / "a.mcap"
    target.write_bytes(b"old")
    with (
        pytest.raises(RuntimeError),
        SequenceWriter(target, kind="raw", rig=tiny_rig(), keep_partial=keep_partial) as w,
    ):
        w.write_images(0, T0_NS, *frame_images(0))
        raise RuntimeError("the caller failed")
    assert not _temps(tmp_path)
    if keep_partial:  # a recorder: what was captured is closed properly and kept
        with SequenceReader(target) as rd:
            assert rd.num_frames == 1
    else:  # an output that can be made again: the old file stays
        assert target.read_bytes() == b"old"


def test_an_input_is_refused_by_inode(tmp_path: Path) -> None:
    src = write_sample(tmp_path / "src.mcap", frames=2)
    before = src.read_bytes()
    link = tmp_path / "link.mcap"
    os.link(src, link)
    for out in (src, link, tmp_path / "." / "src.mcap"):
        with pytest.raises(InputError, match="would overwrite the input"):
            SequenceWriter(out, kind="raw", rig=tiny_rig(), inputs=[src])
    assert src.read_bytes() == before and not _temps(tmp_path)


def test_a_write_error_is_one_output_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "a.mcap"
    target.write_bytes(b"old")
    w = SequenceWriter(target, kind="raw", rig=tiny_rig(), keep_partial=False, chunk_size=2000)
    real_write = w._fh.write

    def full(data: bytes) -> int:  # the disk fills up after the header
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(w._fh, "write", full)
    with pytest.raises(OutputError, match="disk full") as e:
        for i in range(50):
            w.write_images(i, T0_NS + i * PERIOD_NS, *frame_images(i))
    assert str(target) in str(e.value)
    assert w.closed and target.read_bytes() == b"old" and not _temps(tmp_path)
    del real_write


def test_chunks_close_at_one_second_of_log_time(tmp_path: Path) -> None:
    path = tmp_path / "sparse.mcap"
    with SequenceWriter(path, kind="raw", rig=tiny_rig(), flush_interval_s=1e9) as w:
        # Sparse small messages: 5 s of 100 Hz poses fit in one 1 MiB chunk by size.
        for k in range(500):
            w.write_pose("/vicon/headset", T0_NS + k * 10_000_000, pose(k))
    with McapFile(path) as f:
        spans = [c.message_end_time - c.message_start_time for c in f.chunk_indexes]
    assert len(spans) >= 5 and max(spans) <= 1_000_000_000


def test_copy_is_in_log_time_order_and_interleaves(tmp_path: Path) -> None:
    src = tmp_path / "streams-apart.mcap"
    with SequenceWriter(src, kind="raw", rig=tiny_rig(), chunk_size=5000) as w:
        for i in range(30):  # images first, then every pose: the layout label used to copy
            w.write_images(i, T0_NS + i * PERIOD_NS, *frame_images(i))
        for k in range(500):
            w.write_pose("/vicon/headset", T0_NS + k * 2_000_000, pose(k))
    dst = tmp_path / "copy.mcap"
    marks: list[int] = []

    def mark(t: int):
        return t, lambda w: (marks.append(t), w.write_json("/marks", t, {"t": t}))

    with SequenceReader(src) as rd, SequenceWriter(dst, kind="raw", rig=rd.rig) as w:
        w.copy_metadata(rd)
        w.copy_messages(rd, interleave=[mark(T0_NS + k * 100_000_000) for k in range(10)])
    with McapFile(dst) as f:
        times = [m.log_time for m in f.iter_file_order()]
    assert times == sorted(times)  # file order is log-time order
    assert len(marks) == 10
    with SequenceReader(dst) as rd:
        assert rd.num_frames == 30 and len(list(rd.json_messages("/marks"))) == 10
