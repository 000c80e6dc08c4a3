"""`inspector demo` end to end in a fresh folder: simulate, label, predict, view (--save)."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest

from inspector.cli import main
from inspector.recording import SequenceReader
from inspector.views.demo import BUNDLED_CHECKPOINT, SAMPLE

from .rrd import Rrd


@pytest.mark.slow
def test_demo_in_a_fresh_folder(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    monkeypatch.chdir(tmp_path)
    caplog.set_level(logging.INFO)
    assert main(["demo", "--simulate", "--frames", "8", "--save", "demo.rrd"]) == 0
    captured = capsys.readouterr()
    out = captured.out
    assert "simulating 8 frames" in out and "labelling" in out
    # Each stage's progress, as plain lines (stderr is not a terminal here).
    for stage in ("simulate", "label"):
        assert f"{stage}: 8/8 frames (100 %) in" in captured.err, stage
    if BUNDLED_CHECKPOINT.is_file():
        assert "predict: 8/8 frames (100 %) in" in captured.err
    # No line names a temporary as if it were the output.
    said = out + captured.err + caplog.text
    assert ".partial" not in said and ".tmp" not in said
    hidden = [p.name for p in (tmp_path / "recordings").iterdir() if p.name.startswith(".")]
    assert hidden == []
    seq = tmp_path / "recordings" / "demo-8f.mcap"
    with SequenceReader(seq) as r:
        assert r.kind == "labelled" and r.num_frames == 8
    rrd = Rrd(tmp_path / "demo.rrd")
    assert sorted(rrd.rows("/cam0/image:EncodedImage:blob")) == list(range(8))
    assert "/cam0/gt/cube" in rrd.entities and "/world/cam0/tip" in rrd.entities
    if BUNDLED_CHECKPOINT.is_file():
        preds = list((tmp_path / "recordings").glob("demo-8f.pred-*.mcap"))
        assert len(preds) == 1
        assert any(e.startswith("/cam0/pred_") for e in rrd.entities)
    # A second run reuses everything it made.
    assert main(["demo", "--simulate", "--frames", "8", "--save", "again.rrd"]) == 0
    assert "simulating" not in capsys.readouterr().out


@pytest.mark.skipif(not SAMPLE.is_file(), reason="the committed sample is not there yet")
@pytest.mark.slow
def test_demo_uses_the_committed_sample(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--save", "sample.rrd"]) == 0
    out = capsys.readouterr().out
    assert "using the committed sample" in out
    # Stereo3D predicts no orientation: the summary says so rather than "nan", and names the
    # pixel grid of the uv errors (the sample's images are 320x240, not the paper's 640x480).
    assert "not predicted by this variant" in out and "nan" not in out
    assert "uv errors are in pixels of this recording's 320×240 images" in out
    rrd = Rrd(tmp_path / "sample.rrd")
    with SequenceReader(SAMPLE) as r:
        n = r.num_frames
    assert sorted(rrd.rows("/cam0/image:EncodedImage:blob")) == list(range(n))
    assert not (tmp_path / "recordings").exists()
    if list(SAMPLE.parent.glob("sample.pred-*.mcap")):
        assert any(e.startswith("/cam0/pred_") for e in rrd.entities)
