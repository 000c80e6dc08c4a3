"""Progress without a terminal: plain lines every N s / N %, a last line at 100 %; commands."""

from __future__ import annotations

import io
import shutil
from pathlib import Path

import pytest

from inspector.cli import main
from inspector.progress import Progress

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "recordings"
CKPT = ROOT / "model" / "weights" / "ssdaf-stereo3d.pt"
ONE = ["--threads", "1"]


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_plain_lines_every_ten_percent_and_a_last_line() -> None:
    out, clock = io.StringIO(), Clock()
    with Progress(200, desc="predict", stream=out, every_s=1e9, clock=clock) as bar:
        assert bar.plain
        for _ in range(200):
            clock.t += 0.5
            bar.update()
    lines = out.getvalue().splitlines()
    assert len(lines) == 10  # 10 %, 20 %, ... 90 %, then the last line
    assert lines[0] == "predict: 20/200 frames (10 %), 2.0 frames/s, 90 s left"
    assert lines[-1] == "predict: 200/200 frames (100 %) in 100.0 s"
    assert "\r" not in out.getvalue()


def test_plain_lines_every_n_seconds_with_a_total_given_late() -> None:
    out, clock = io.StringIO(), Clock()
    bar = Progress(None, desc="score", stream=out, every_s=10, every_pct=101, clock=clock)
    bar.set_total(1000)
    for _ in range(1000):
        clock.t += 0.1
        bar.update()
    bar.close()
    lines = out.getvalue().splitlines()
    assert len(lines) == 10  # every 10 s over 100 s, the 100th second being the last line
    assert lines[-1] == "score: 1000/1000 frames (100 %) in 100.0 s"


def test_a_resumed_count_and_a_note() -> None:
    out, clock = io.StringIO(), Clock()
    with Progress(100, desc="train", unit="step", stream=out, initial=50, clock=clock) as bar:
        for _ in range(50):
            clock.t += 1.0
            bar.update(note="loss 0.500")
    lines = out.getvalue().splitlines()
    assert lines[0] == "train: 60/100 steps (60 %), 1.0 steps/s, 40 s left, loss 0.500"
    assert lines[-1] == "train: 100/100 steps (100 %) in 50.0 s, loss 0.500"


def test_a_result_line_goes_to_its_own_stream_between_the_progress_lines() -> None:
    err, out, clock = io.StringIO(), io.StringIO(), Clock()
    with Progress(4, desc="score", stream=err, every_pct=50, clock=clock) as bar:
        bar.update(2)
        bar.write("seq-0: 2 kept frames", file=out)
        clock.t += 1.0
        bar.update(2)
    assert out.getvalue() == "seq-0: 2 kept frames\n"
    assert err.getvalue().splitlines() == [
        "score: 2/4 frames (50 %), 0.0 frames/s",
        "score: 4/4 frames (100 %) in 1.0 s",
    ]


def test_disabled_and_interrupted_show_nothing_more() -> None:
    out = io.StringIO()
    with Progress(10, desc="x", stream=out, enabled=False) as bar:
        bar.update(10)
    assert out.getvalue() == ""
    with pytest.raises(KeyboardInterrupt), Progress(10, desc="x", stream=out, every_pct=50) as bar:
        bar.update(6)
        raise KeyboardInterrupt
    lines = out.getvalue().splitlines()
    assert len(lines) == 1 and lines[0].startswith("x: 6/10 frames (60 %), ")  # no last line


@pytest.mark.slow
def test_predict_and_score_print_plain_progress_to_a_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = tmp_path / "sample.mcap"
    shutil.copyfile(SAMPLES / "sample.mcap", rec)
    assert main(["predict", str(rec), "--threads", "1"]) == 0
    err = capsys.readouterr().err  # pytest's capture is not a terminal
    assert "predict: 60/60 frames (100 %) in" in err and "\r" not in err
    db = tmp_path / "review.sqlite"
    assert main(["score", str(tmp_path), "--db", str(db), "--ckpt", str(CKPT), *ONE]) == 0
    captured = capsys.readouterr()
    kept = int(captured.out.split(": ", 1)[1].split(" kept frames")[0])
    assert kept < 60  # frames the labeller dropped are not scored, nor counted
    assert f"score sample.mcap: {kept}/{kept} frames (100 %) in" in captured.err
    assert main(["score", str(tmp_path), "--db", str(db), "--ckpt", str(CKPT), *ONE]) == 0
    assert "score sample.mcap:" not in capsys.readouterr().err  # nothing left to predict
