"""`inspector synth` / `synth-dataset` from the command line: outputs, determinism, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from inspector.cli import main
from inspector.recording import SequenceReader

QUICK = ["--size", "320x240", "--handeye-views", "3", "--no-progress"]


@pytest.mark.slow
def test_same_seed_gives_identical_bytes(tmp_path: Path) -> None:
    args = ["--user", "2", "--pattern", "circles", "--controller", "v2", "--frames", "4", *QUICK]
    for name, seed in (("a", "5"), ("b", "5")):
        assert main(["synth", str(tmp_path / f"{name}.mcap"), "--seed", seed, *args]) == 0
    a, b = ((tmp_path / f"{n}.mcap").read_bytes() for n in "ab")
    assert a == b
    # Another seed changes the simulation (checked without writing a third file).
    from inspector.synth import SequenceSimulator, SynthConfig

    cfg = SynthConfig(
        user=2,
        pattern="circles",
        controller="v2",
        frames=4,
        seed=5,
        size=(320, 240),
        handeye_views=3,
    )
    other = SequenceSimulator(SynthConfig(**{**cfg.__dict__, "seed": 6}))
    assert SequenceSimulator(cfg).sequence_id != other.sequence_id
    assert other.clock != SequenceSimulator(cfg).clock
    with SequenceReader(tmp_path / "a.mcap") as r:
        assert r.num_frames == 4
        assert r.metadata["hmd_inspector"]["sequence_id"] != ""


def test_calibration_only(tmp_path: Path) -> None:
    out = tmp_path / "calib.mcap"
    assert main(["synth", str(out), "--calibration-only", "--controller", "v3", *QUICK]) == 0
    with SequenceReader(out) as r:
        assert r.metadata["hmd_inspector"]["kind"] == "calibration"
        topics = set(r.topics())
        assert "/cam0/image" not in topics and "/vicon/controller" not in topics
        assert {"/calib/handeye/cam0/image", "/calib/tip/vicon/tip"} <= topics


def test_list_names_patterns_and_users(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["synth", "--list"]) == 0
    out = capsys.readouterr().out
    from inspector.synth import PATTERNS

    assert len(PATTERNS) == 13
    for name in PATTERNS:
        assert name in out
    assert (
        sum(
            line.strip().startswith(tuple(f"{i} " for i in range(1, 21)))
            for line in out.splitlines()
        )
        == 20
    )


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--pattern", "moonwalk"], "unknown pattern"),
        (["--user", "0"], "user must be"),
        (["--user", "21"], "user must be"),
        (["--frames", "-1"], "frames must be"),
        (["--size", "641x480"], "multiples of 16"),
        (["--controller", "v9"], "unknown controller"),
        (["--lighting", "disco"], "unknown lighting"),
    ],
)
def test_bad_arguments_give_one_line_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    out = tmp_path / "x.mcap"
    assert main(["synth", str(out), *argv, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


@pytest.mark.slow
def test_missing_output_folders_are_created(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The README's `inspector synth data/raw/x.mcap` on a fresh clone: no data/ yet.
    monkeypatch.chdir(tmp_path)
    args = ["--frames", "2", *QUICK]
    assert main(["synth", "data/raw/x.mcap", *args]) == 0
    with SequenceReader(tmp_path / "data" / "raw" / "x.mcap") as r:
        assert r.num_frames == 2
    assert sorted(p.name for p in (tmp_path / "data" / "raw").iterdir()) == ["x.mcap"]


def test_unwritable_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file.txt"
    blocker.write_text("not a folder")
    assert main(["synth", str(blocker / "x.mcap"), "--no-progress"]) == 2
    assert "output folder does not exist" in capsys.readouterr().err
    assert main(["synth", str(tmp_path), "--no-progress"]) == 2
    assert "folder" in capsys.readouterr().err
    assert main(["synth-dataset", str(blocker), "--users", "1", "--no-progress"]) == 2
    assert "error" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--users", "25"], "--users"),
        (["--users", "1,x"], "--users"),
        (["--patterns", "circles,nope"], "--patterns"),
        (["--controllers", "v4"], "--controllers"),
        (["--frames-per-sequence", "-5"], "frames-per-sequence"),
        (["--workers", "0"], "--workers"),
    ],
)
def test_dataset_bad_arguments(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    assert main(["synth-dataset", str(tmp_path / "ds"), *argv, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1


def _dataset_cmd(folder: Path) -> list[str]:
    return [
        sys.executable,
        "-m",
        "inspector.cli",
        "synth-dataset",
        str(folder),
        "--users",
        "1",
        "--patterns",
        "rest,circles,figure_eight",
        "--controllers",
        "v1",
        "--frames-per-sequence",
        "6",
        "--workers",
        "2",
        *QUICK,
    ]


@pytest.mark.slow
def test_dataset_resumes_after_sigkill(tmp_path: Path) -> None:
    folder = tmp_path / "ds"
    names = {f"u01_{p}_v1.mcap" for p in ("rest", "circles", "figure_eight")}
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    proc = subprocess.Popen(
        _dataset_cmd(folder),
        env=env,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if folder.is_dir() and any(p.name in names for p in folder.iterdir()):
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the run finished before it could be killed"
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the run and its workers (own session)
        proc.wait()
    from inspector.synth.dataset import is_complete

    first = {p.name: p.stat().st_mtime_ns for p in folder.iterdir() if p.name in names}
    assert 1 <= len(first) < 3
    assert all(is_complete(folder / n) for n in first)  # no half file under a final name
    (folder / ".u01_rest_v1.mcap.partial-99999").write_bytes(b"stale")
    done = subprocess.run(
        _dataset_cmd(folder), env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    files = {p.name for p in folder.iterdir()}
    assert names <= files
    assert not [f for f in files if ".partial-" in f]
    for n, mtime in first.items():
        assert (folder / n).stat().st_mtime_ns == mtime  # complete files were skipped
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["complete"] and {f["file"] for f in manifest["files"]} == names
    for n in names:
        with SequenceReader(folder / n) as r:
            assert r.num_frames == 6
