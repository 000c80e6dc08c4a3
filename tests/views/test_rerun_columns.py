"""`FrameBlock`: per-frame archetypes sent as columns, first blocks small for a live viewer."""

from __future__ import annotations

from pathlib import Path

import rerun as rr
from rerun.chunk import RrdReader

from inspector.views.rerun_columns import FrameBlock


def test_blocks_start_at_one_frame_and_double(tmp_path: Path) -> None:
    path = tmp_path / "blocks.rrd"
    rec = rr.RecordingStream("test-blocks")
    rec.save(path)
    block = FrameBlock(rec, size=8, first=1)
    for i in range(20):
        block.start_frame(i, i * 1000)
        if i % 3 != 2:  # absent every third frame: an empty row there, not the last value
            block.add("cam0/tip", rr.Points2D([[float(i), 2.0 * i]]))
        if block.full:
            block.flush()
    block.flush()
    rec.flush()
    rec.disconnect()
    rows = []
    frames = []
    sizes = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == "/cam0/tip" and not chunk.is_static:
            rb = chunk.to_record_batch()
            rows.append(rb.num_rows)
            frames += rb.column("frame").to_pylist()
            sizes += [len(v or []) for v in rb.column("Points2D:positions").to_pylist()]
    assert rows == [1, 2, 4, 8, 5]  # frame 0 alone, then 2, 4, 8 (the cap), the rest
    assert frames == list(range(20))
    assert sizes == [0 if i % 3 == 2 else 1 for i in range(20)]
