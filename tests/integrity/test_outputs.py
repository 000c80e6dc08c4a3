"""`inspector.outputs`: an input refused as output (by inode), temp, fsync, rename, clean errors."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from inspector.errors import InputError, InspectorError, OutputError
from inspector.outputs import (
    AtomicOutput,
    atomic_output,
    check_output,
    check_outputs,
    remove_stale_temporaries,
    write_bytes,
    write_json,
    write_text,
)

from .diskfull import fill, inject_enospc, read_only_folder, small_filesystem


def _temps(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_writes_atomically_and_keeps_permissions(tmp_path: Path) -> None:
    target = tmp_path / "out.txt"
    assert write_text(target, "one") == target
    assert target.read_text() == "one"
    os.chmod(target, 0o640)
    write_bytes(target, b"two")
    assert target.read_bytes() == b"two"
    assert (target.stat().st_mode & 0o777) == 0o640  # the old file's permissions are kept
    new = tmp_path / "new.json"
    old_umask = os.umask(0o022)
    try:
        write_json(new, {"a": float("nan"), "b": [1.5, float("inf")]})
    finally:
        os.umask(old_umask)
    assert new.read_text().split() == ["{", '"a":', "null,", '"b":', "[", "1.5,", "null", "]", "}"]
    assert (new.stat().st_mode & 0o777) == 0o644  # 0666 & ~umask, not mkstemp's 0600
    assert _temps(tmp_path) == []


def test_symlink_target_is_followed(tmp_path: Path) -> None:
    real = tmp_path / "real.txt"
    real.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    write_text(link, "new")
    assert link.is_symlink() and real.read_text() == "new"


def test_failure_keeps_the_old_file(tmp_path: Path) -> None:
    target = tmp_path / "out.bin"
    target.write_bytes(b"precious")

    class Boom(Exception):
        pass

    with pytest.raises(Boom), atomic_output(target) as tmp:
        tmp.write_bytes(b"half")
        raise Boom
    assert target.read_bytes() == b"precious"
    assert _temps(tmp_path) == []
    with pytest.raises(KeyboardInterrupt), atomic_output(target) as tmp:
        tmp.write_bytes(b"half")
        raise KeyboardInterrupt
    assert target.read_bytes() == b"precious"
    assert _temps(tmp_path) == []


def test_refuses_an_input_by_name_and_by_hard_link(tmp_path: Path) -> None:
    src = tmp_path / "in.mcap"
    src.write_bytes(b"input data")
    link = tmp_path / "link.mcap"
    os.link(src, link)
    with pytest.raises(InputError, match="would overwrite the input .*in.mcap: choose") as e:
        check_output(src, inputs=[src])
    assert "hard link" not in str(e.value)
    with pytest.raises(InputError, match="a hard link or another path to it"):
        check_output(link, inputs=[src])
    with pytest.raises(InputError, match="would overwrite the input"):
        check_output(tmp_path / "." / "in.mcap", inputs=[src])
    with pytest.raises(InputError, match="would overwrite the input"):
        write_bytes(link, b"x", inputs=[src])
    folder = tmp_path / "capture"
    folder.mkdir()
    (folder / "vicon_headset.csv").write_text("t\n")
    with pytest.raises(InputError, match="vicon_headset.csv"):
        check_output(folder / "vicon_headset.csv", inputs=[folder])
    with pytest.raises(InputError, match="two outputs name the same file"):
        check_outputs([tmp_path / "a.json", tmp_path / "a.json"])
    assert src.read_bytes() == b"input data" and link.read_bytes() == b"input data"
    check_output(tmp_path / "other.mcap", inputs=[src, None])  # a new name is fine


def test_refuses_unusable_targets(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="is a folder"):
        check_output(tmp_path)
    with pytest.raises(InputError, match="output folder does not exist"):
        check_output(tmp_path / "missing" / "x.json", parents=False)
    assert not (tmp_path / "missing").exists()
    check_output(tmp_path / "made" / "deep" / "x.json")  # mkdir -p by default
    assert (tmp_path / "made" / "deep").is_dir()
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="output folder does not exist \\(that path is a file\\)"):
        check_output(tmp_path / "file" / "x.json")
    ro = tmp_path / "ro.json"
    ro.write_text("keep")
    ro.chmod(0o444)
    with pytest.raises(InputError, match="read-only; not replaced"):
        write_text(ro, "x")
    assert ro.read_text() == "keep"
    with pytest.raises(InputError, match="not a regular file"):
        check_output("/dev/null")
    with pytest.raises((InputError, OutputError)):
        write_text("/proc/hmd-inspector-test.json", "x")


def test_read_only_file_system(tmp_path: Path) -> None:
    with read_only_folder(tmp_path / "ro") as ro:
        with pytest.raises(InspectorError, match="read-only file system") as e:
            write_text(ro / "x.json", "x")
        assert str(ro) in str(e.value)


def test_disk_full_on_a_real_small_file_system(tmp_path: Path) -> None:
    with small_filesystem(tmp_path / "small", 256) as small:
        target = small / "out.bin"
        target.write_bytes(b"old contents")
        with pytest.raises(OutputError, match=r"disk full \(\d+ KiB free\)") as e:
            write_bytes(target, b"\1" * 400_000)
        assert str(target) in str(e.value)
        assert target.read_bytes() == b"old contents"
        assert _temps(small) == []
        # A library that hides the errno: the free space tells.
        fill(small)
        with pytest.raises(OutputError, match="disk full"), atomic_output(target) as tmp:
            try:
                tmp.write_bytes(b"\1" * 10_000)
            except OSError:
                raise RuntimeError("file write failed") from None
        assert target.read_bytes() == b"old contents"


def test_disk_full_injected_at_fsync(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    inject_enospc(monkeypatch)
    with pytest.raises(OutputError, match="disk full"):
        write_bytes(target, b"new")
    assert target.read_bytes() == b"old" and _temps(tmp_path) == []


def test_errors_of_inputs_are_not_blamed_on_the_output(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError), atomic_output(tmp_path / "out.txt"):
        open(tmp_path / "missing-input.txt").read()


def test_stale_temporaries_of_dead_processes_are_removed(tmp_path: Path) -> None:
    target = tmp_path / "lab.mcap"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".lab.mcap.{dead.pid}.tmp"  # the old label's name
    stale.write_bytes(b"x")
    stale2 = tmp_path / f".lab.mcap.{dead.pid}.abcdef.tmp"
    stale2.write_bytes(b"x")
    alive = tmp_path / f".lab.mcap.{os.getpid()}.123456.tmp"
    alive.write_bytes(b"x")
    other = tmp_path / f".other.mcap.{dead.pid}.tmp"
    other.write_bytes(b"x")
    assert sorted(remove_stale_temporaries(target)) == sorted([stale, stale2])
    assert alive.exists() and other.exists()


KILLED = textwrap.dedent(
    """
    import sys, time
    from inspector.outputs import atomic_output
    with atomic_output(sys.argv[1]) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(b"partial")
            fh.flush()
            print("writing", flush=True)
            time.sleep(60)
    """
)


def test_kill_mid_replace_keeps_the_old_file(tmp_path: Path) -> None:
    target = tmp_path / "pred.mcap"
    target.write_bytes(b"the old predictions")
    proc = subprocess.Popen(
        [sys.executable, "-c", KILLED, str(target)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "writing"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    proc.stdout.close()
    assert target.read_bytes() == b"the old predictions"
    assert len(_temps(tmp_path)) == 1  # the killed writer's temporary, until the next run
    deadline = time.monotonic() + 10
    while remove_stale_temporaries(target) == [] and time.monotonic() < deadline:
        time.sleep(0.05)  # the pid may linger a moment as a zombie of nobody
    assert _temps(tmp_path) == []


def test_commit_and_discard_by_hand(tmp_path: Path) -> None:
    out = AtomicOutput(tmp_path / "x.bin")
    out.tmp.write_bytes(b"abc")
    assert not (tmp_path / "x.bin").exists()
    out.commit()
    out.commit()  # idempotent
    assert (tmp_path / "x.bin").read_bytes() == b"abc"
    out2 = AtomicOutput(tmp_path / "x.bin")
    out2.tmp.write_bytes(b"zzz")
    out2.discard()
    assert (tmp_path / "x.bin").read_bytes() == b"abc" and _temps(tmp_path) == []


def test_a_temporary_whose_token_is_all_digits_is_still_the_targets(tmp_path: Path) -> None:
    """A writer's temporary is ``.<name>.<pid>.<6 hex>.tmp``; 6 % of tokens are all digits
    (``.x.mcap.32066.699929.tmp``): still a temporary of x.mcap, of process 32066."""
    from inspector.outputs import remove_stale_temporaries, temporaries_of

    target = tmp_path / "x.mcap"
    dead = 2**22 + 12345  # above pid_max: no such process
    names = [f".x.mcap.{dead}.699929.tmp", f".x.mcap.{dead}.0a1b2c.tmp", f".x.mcap.{dead}.tmp"]
    for name in names:
        (tmp_path / name).write_bytes(b"partial")
    (tmp_path / f".x.mcap.9.{dead}.123456.tmp").write_bytes(b"another target's")
    assert sorted(p.name for p in temporaries_of(target)) == sorted(names)
    assert sorted(p.name for p in remove_stale_temporaries(target)) == sorted(names)
    assert [p.name for p in tmp_path.iterdir()] == [f".x.mcap.9.{dead}.123456.tmp"]
