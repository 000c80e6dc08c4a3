"""`inspector view --web` ends its `rerun --serve-web` child on every way out, at any moment.

A real `inspector` process is signalled as soon as its viewer child exists (before it serves:
the inputs are still being opened); the test then waits, with a deadline, until no process it
started is left.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from inspector.views.net import free_port

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "recordings" / "sample.mcap"
DEADLINE_S = 60.0


def _children(pid: int) -> list[int]:
    """Live (not zombie) processes whose parent is ``pid``, from /proc."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(entry))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _start_and_signal(argv: list[str], sig: int | None) -> tuple[subprocess.Popen[str], int]:
    """Starts ``argv``; once its viewer child exists sends ``sig`` (None: none). Returns the
    process and the child's pid."""
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + DEADLINE_S
    child = None
    try:
        while child is None:
            kids = _children(proc.pid)
            if kids:
                child = kids[0]
                break
            assert proc.poll() is None, "inspector ended before it started the viewer"
            assert time.monotonic() < deadline, "no viewer child appeared"
            time.sleep(0.005)
        if sig is not None:
            proc.send_signal(sig)
        _, err = proc.communicate(timeout=DEADLINE_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, err, child


def _wait_gone(pid: int) -> None:
    deadline = time.monotonic() + DEADLINE_S
    while _alive(pid):
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            pytest.fail(f"the rerun viewer ({pid}) outlived inspector by {DEADLINE_S} s")
        time.sleep(0.05)


@pytest.mark.slow
@pytest.mark.parametrize(
    "sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL], ids=["SIGTERM", "SIGINT", "SIGKILL"]
)
def test_a_signal_before_serving_stops_the_viewer(sig: int, cli_argv) -> None:
    web = free_port("127.0.0.1")
    args = ["view", str(SAMPLE), "--web", "--port", str(web), "--no-wait"]
    code, _, child = _start_and_signal(cli_argv(*args), sig)
    assert code in (-sig, 130), code
    _wait_gone(child)


@pytest.mark.slow
def test_an_error_after_the_viewer_started_stops_it(cli_argv) -> None:
    web = free_port("127.0.0.1")
    args = ["view", str(SAMPLE), "--web", "--port", str(web), "--frames", "500:600"]
    code, err, child = _start_and_signal(cli_argv(*args), None)
    assert code == 2 and "frames" in err, err
    _wait_gone(child)
