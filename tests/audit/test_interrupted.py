"""A SIGTERM'd `inspector audit` leaves nothing at -o; `info` refuses an unfinished audit file."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from inspector.cli import main
from inspector.recording import SequenceWriter

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "recordings" / "sample.mcap"
CKPT = ROOT / "model" / "weights" / "ssdaf-stereo3d.pt"


@pytest.mark.slow
def test_sigterm_leaves_nothing_at_the_output(tmp_path: Path) -> None:
    out = tmp_path / "u.audit-stereo3d.mcap"
    argv = ["audit", str(SAMPLE), "--ckpt", str(CKPT), "-o", str(out), "--no-ig", "--threads", "1"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "inspector.cli", *argv],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # Wait on the condition (the writer's temporary beside -o), never on a fixed time.
        deadline = time.monotonic() + 240
        while not list(tmp_path.glob(".u.audit-stereo3d.mcap.*.tmp")):
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
            assert time.monotonic() < deadline, "the audit never started writing"
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if proc.stderr:
            proc.stderr.close()
    assert proc.returncode != 0
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # nor a temporary


def test_info_refuses_an_audit_file_without_frames(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # What an interrupted audit of an older version left at -o: the header, no frame.
    path = tmp_path / "x.audit-m.mcap"
    with SequenceWriter(path, kind="audit", sequence_id="s"):
        pass
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "an audit file with no audited frame and no verdict (an interrupted audit)" in err[0]
