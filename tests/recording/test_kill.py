"""A writing process killed by SIGKILL leaves a recoverable file; SIGTERM/Ctrl-C a valid one."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from inspector.cli import main
from inspector.errors import InputError, RecordingError, TruncatedRecordingError
from inspector.recording import SequenceReader, SequenceWriter, recover

from .helpers import PERIOD_NS, T0_NS, frame_images, tiny_rig, write_sample

CHILD = textwrap.dedent(
    """
    import signal, sys, time
    # A program started from a shell: Ctrl-C raises KeyboardInterrupt and nothing is blocked,
    # whatever signal state the test process hands down.
    signal.pthread_sigmask(signal.SIG_SETMASK, [])
    signal.signal(signal.SIGINT, signal.default_int_handler)
    sys.path.insert(0, {tests!r})
    from recording.helpers import frame_images, pose, tiny_rig, T0_NS, PERIOD_NS
    from inspector.recording import SequenceWriter
    from inspector.recording._signals import closing_writers_on_signals

    def run(w):
        i = 0
        while True:
            ts = T0_NS + i * PERIOD_NS
            w.write_images(i, ts, *frame_images(i))
            for j in range(16):
                w.write_pose("/vicon/headset", ts + j * 2_000_000, pose(i * 16 + j))
            print(i, flush=True)
            i += 1
            time.sleep(0.002)

    mode = sys.argv[2]
    kw = dict(kind="raw", rig=tiny_rig(), chunk_size=20_000, flush_interval_s=0.05)
    with closing_writers_on_signals():  # what the CLI's entry point does
        if mode == "with":
            with SequenceWriter(sys.argv[1], **kw) as w:
                run(w)
        elif mode == "with-catch":
            try:
                with SequenceWriter(sys.argv[1], **kw) as w:
                    run(w)
            except KeyboardInterrupt:
                sys.exit(130)
        else:  # never closed explicitly: atexit must do it
            run(SequenceWriter(sys.argv[1], **kw))
    """
)


def run_child(path: Path, mode: str, sig: int, after_frames: int) -> tuple[int, int]:
    """Starts a writer, sends ``sig`` once it has written ``after_frames``; (returncode, frames)."""
    tests = str(Path(__file__).resolve().parents[1])
    code = CHILD.format(tests=tests)
    proc = subprocess.Popen(
        [sys.executable, "-c", code, str(path), mode],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    written = -1
    try:
        assert proc.stdout is not None
        deadline = time.monotonic() + 60
        while written < after_frames:
            line = proc.stdout.readline()
            if not line:
                pytest.fail(f"writer child died: {proc.stderr.read() if proc.stderr else ''}")
            written = int(line)
            assert time.monotonic() < deadline
        # Keep reading until the child has gone on writing for > 3 flush intervals, so that
        # everything up to `after_frames` has been flushed even on a loaded machine.
        seen = time.monotonic()
        while time.monotonic() - seen < 0.15:
            line = proc.stdout.readline()
            if not line:
                pytest.fail(f"writer child died: {proc.stderr.read() if proc.stderr else ''}")
            written = int(line)
        proc.send_signal(sig)
        proc.wait(timeout=90)  # closing fsyncs: slow on a loaded disk
        for line in proc.stdout:
            written = max(written, int(line))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if proc.stdout:
            proc.stdout.close()
        if proc.stderr:
            proc.stderr.close()
    assert written >= after_frames
    return proc.returncode, written + 1


def check_frames(rd: SequenceReader, n: int) -> None:
    np.testing.assert_array_equal(rd.timestamps_ns, T0_NS + PERIOD_NS * np.arange(n))
    for i in {0, n // 2, n - 1}:
        f = rd.frame(i)
        np.testing.assert_array_equal(f.image0, frame_images(i)[0])
        np.testing.assert_array_equal(f.image1, frame_images(i)[1])


def test_sigkill_then_recover(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "killed.mcap"
    code, written = run_child(target, "with", signal.SIGKILL, after_frames=30)
    assert code == -signal.SIGKILL
    # The writer writes beside its target and renames on close: a SIGKILL leaves the temporary.
    assert not target.exists()
    (path,) = tmp_path.glob(".killed.mcap.*.tmp")
    with pytest.raises(InputError, match=r"no such file; .*\.killed\.mcap\.\d+\.[0-9a-f]+\.tmp"):
        SequenceReader(target)  # says where the killed writer's data is
    with pytest.raises(TruncatedRecordingError):
        SequenceReader(path)
    fixed = tmp_path / "fixed.mcap"
    report = recover(path, fixed)
    assert not report.source_complete and report.error
    assert 31 <= report.frames_saved <= written + 1  # frames 0..30 were flushed before the kill
    assert report.last_good_timestamp_ns == T0_NS + PERIOD_NS * (report.frames_saved - 1)
    with SequenceReader(fixed) as rd:
        assert rd.num_frames == report.frames_saved
        check_frames(rd, rd.num_frames)
        assert rd.metadata["recovery"]["frames_saved"] == report.frames_saved
        t, _ = rd.poses("/vicon/headset")
        assert len(t) >= 16 * (report.frames_saved - 1)
    # The CLI says the same, and refuses to overwrite its input.
    assert main(["recover", str(path), "-o", str(tmp_path / "cli.mcap")]) == 0
    out = capsys.readouterr().out
    assert f"frames saved           {report.frames_saved}" in out
    assert f"last good timestamp    {report.last_good_timestamp_ns} ns" in out
    assert main(["recover", str(path), "-o", str(path)]) == 2
    assert "different file" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("mode", "sig", "expected_code"),
    [
        ("with", signal.SIGTERM, -signal.SIGTERM),
        ("plain", signal.SIGTERM, -signal.SIGTERM),
        ("with-catch", signal.SIGINT, 130),
        # Uncaught KeyboardInterrupt: atexit closes the file, Python exits "killed by SIGINT".
        ("plain", signal.SIGINT, -signal.SIGINT),
    ],
)
def test_sigterm_and_ctrl_c_leave_a_valid_file(
    tmp_path: Path, mode: str, sig: int, expected_code: int
) -> None:
    path = tmp_path / f"{mode}.mcap"
    code, written = run_child(path, mode, sig, after_frames=10)
    assert code == expected_code
    with SequenceReader(path) as rd:  # complete: footer, summary and index
        # The signal may land between a frame's write and its print.
        assert written <= rd.num_frames <= written + 1
        check_frames(rd, rd.num_frames)


def test_recover_complete_and_bad_inputs(sample: Path, tmp_path: Path) -> None:
    report = recover(sample, tmp_path / "again.mcap")
    assert report.source_complete and report.bytes_dropped == 0 and report.frames_saved == 12
    with SequenceReader(tmp_path / "again.mcap") as rd, SequenceReader(sample) as orig:
        assert rd.topics().keys() == orig.topics().keys()
        assert all(rd.topics()[t].count == orig.topics()[t].count for t in orig.topics())
        assert rd.metadata["session"] == orig.metadata["session"]
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x00" * 100)
    with pytest.raises(RecordingError, match="not an MCAP file"):
        recover(junk, tmp_path / "out.mcap")
    with pytest.raises(InputError, match="no such file"):
        recover(tmp_path / "none.mcap", tmp_path / "out.mcap")
    assert not (tmp_path / "out.mcap").exists()


def test_recover_drops_an_unpaired_tail(tmp_path: Path) -> None:
    path = write_sample(tmp_path / "s.mcap", frames=6, chunk_size=1500)
    data = path.read_bytes()
    with SequenceReader(path) as rd:
        loc = rd.mcap.locations("/cam1/image")
        last_cam1_chunk = rd.mcap.chunk_indexes[int(loc.chunk[-1])]
    # Cut inside the chunk holding the last cam1 image: its cam0 twin may survive alone.
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: last_cam1_chunk.chunk_start_offset + 20])
    report = recover(cut, tmp_path / "fixed.mcap")
    assert report.frames_saved == 5
    with SequenceReader(tmp_path / "fixed.mcap") as rd:
        assert rd.num_frames == 5
        check_frames(rd, 5)


def test_opening_a_writer_leaves_the_signal_handlers_alone(tmp_path: Path) -> None:
    """Library code leaves global state as it found it: only the CLI installs handlers."""
    from inspector.recording._signals import closing_writers_on_signals

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with SequenceWriter(tmp_path / "a.mcap", kind="raw", rig=tiny_rig()) as w:
        w.write_images(0, T0_NS, *frame_images(0))
        assert {s: signal.getsignal(s) for s in before} == before
    with closing_writers_on_signals():
        assert signal.getsignal(signal.SIGTERM) is not before[signal.SIGTERM]
    assert {s: signal.getsignal(s) for s in before} == before


OPENING_CHILD = textwrap.dedent(
    """
    import pathlib, signal, sys, time
    signal.pthread_sigmask(signal.SIG_SETMASK, [])
    from inspector.recording import writer
    from inspector.recording._signals import closing_writers_on_signals

    start = writer.McapWriter.start

    def slow_start(self, *args, **kwargs):  # the fault: a writer slow to open (a loaded machine)
        pathlib.Path(sys.argv[2]).touch()
        time.sleep(3)
        return start(self, *args, **kwargs)

    writer.McapWriter.start = slow_start
    with closing_writers_on_signals():
        with writer.SequenceWriter(sys.argv[1], kind="audit", sequence_id="s", keep_partial=False):
            time.sleep(60)
    """
)


def test_sigterm_while_a_writer_opens_leaves_no_temporary(tmp_path: Path) -> None:
    """SIGTERM after the temporary exists but before the writer is registered: the signal waits
    for the registration, then ends the writer like any other (``keep_partial=False``: nothing
    is left at -o or beside it)."""
    out, marker = tmp_path / "out" / "x.audit-m.mcap", tmp_path / "opening"
    out.parent.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", OPENING_CHILD, str(out), str(marker)])
    try:
        deadline = time.monotonic() + 120
        while not marker.exists():
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        assert [p.name.endswith(".tmp") for p in out.parent.iterdir()] == [True]
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=120) == -signal.SIGTERM
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert list(out.parent.iterdir()) == []


def test_the_output_probe_holds_signals_until_it_is_gone(tmp_path: Path) -> None:
    """`check_output`'s probe (created, then removed) cannot be left by a signal between the two."""
    from inspector import outputs

    seen: list[list[str]] = []

    def handler(_sig, _frame) -> None:
        seen.append(sorted(p.name for p in tmp_path.iterdir()))

    previous = signal.signal(signal.SIGTERM, handler)
    real_open = outputs.os.open

    def open_then_signal(*args, **kwargs):  # the fault: SIGTERM right after the probe exists
        fd = real_open(*args, **kwargs)
        signal.raise_signal(signal.SIGTERM)
        return fd

    try:
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(outputs.os, "open", open_then_signal)
            outputs.check_output(tmp_path / "x.json")
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert seen == [[]]  # delivered once the probe was removed
    assert list(tmp_path.iterdir()) == []
