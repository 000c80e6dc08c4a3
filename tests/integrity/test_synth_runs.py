"""synth, synth-dataset (12.8): --handeye-views honoured, a folder lock, workers end with a run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from inspector.cli import main
from inspector.recording import SequenceReader
from inspector.synth.dataset import folder_lock

ROOT = Path(__file__).resolve().parents[2]


def test_handeye_views_is_honoured_and_zero_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "c.mcap"
    args = ["--calibration-only", "--size", "160x128", "--no-progress"]
    assert main(["synth", str(out), "--handeye-views", "5", *args]) == 0
    with SequenceReader(out) as rd:
        assert rd.mcap.message_count("/calib/handeye/cam0/image") == 5
    for bad in ("0", "2", "-1"):
        assert main(["synth", str(tmp_path / "x.mcap"), "--handeye-views", bad, *args]) == 2
        err = capsys.readouterr().err.strip()
        assert "handeye views must be an integer in 3..200" in err
        assert len(err.splitlines()) == 1
    assert not (tmp_path / "x.mcap").exists()
    ds = ["synth-dataset", str(tmp_path / "ds"), "--users", "1", "--no-progress"]
    assert main([*ds, "--handeye-views", "0"]) == 2
    assert "handeye views" in capsys.readouterr().err


def test_a_second_dataset_run_on_the_folder_refuses(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "ds"
    folder.mkdir()
    stale_of_running = folder / f".u01_rest_v1.mcap.{os.getpid()}.abcdef.tmp"
    stale_of_running.write_bytes(b"the running run's temporary")
    with folder_lock(folder):
        code = main(
            [
                "synth-dataset",
                str(folder),
                "--users",
                "1",
                "--patterns",
                "rest",
                "--controllers",
                "v1",
                "--frames-per-sequence",
                "2",
                "--no-progress",
            ]
        )
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert f"another synth-dataset run (pid {os.getpid()}) is writing into this folder" in err
    assert stale_of_running.read_bytes() == b"the running run's temporary"  # not deleted
    assert not (folder / "u01_rest_v1.mcap").exists()


def _children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            cmd = Path(f"/proc/{entry}/cmdline").read_bytes()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid and b"spawn_main" in cmd:
            out.append(int(entry))
    return out


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.slow
def test_workers_end_soon_after_the_run_is_killed(tmp_path: Path) -> None:
    folder = tmp_path / "ds"
    cmd = [
        sys.executable,
        "-m",
        "inspector.cli",
        "synth-dataset",
        str(folder),
        "--users",
        "1",
        "--patterns",
        "rest,circles",
        "--controllers",
        "v1",
        "--frames-per-sequence",
        "200",
        "--workers",
        "2",
        "--size",
        "320x240",
        "--handeye-views",
        "3",
        "--no-progress",
    ]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        cmd,
        env=env,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            workers = _children(proc.pid)
            temps = list(folder.glob(".*.tmp")) if folder.is_dir() else []
            if len(workers) == 2 and len(temps) == 2:
                break
            time.sleep(0.05)
        assert proc.poll() is None and len(workers) == 2, "workers never started writing"
        proc.send_signal(signal.SIGKILL)  # the parent only
        proc.wait()
        t0 = time.monotonic()
        while any(_running(w) for w in workers) and time.monotonic() - t0 < 30:
            time.sleep(0.05)
        ended_after_s = time.monotonic() - t0
        assert ended_after_s < 5.0, f"workers ran on {ended_after_s:.1f} s after their parent"
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        for w in workers:
            try:
                os.kill(w, signal.SIGKILL)
            except ProcessLookupError:
                pass
    assert not [p for p in folder.iterdir() if p.name.endswith(".mcap")]  # nothing half-named
