"""Full disks, read-only places and kills (12.7, 12.8): one line, exit 2, the old file kept.

On a real small tmpfs where ``mount`` is allowed (root); elsewhere the same commands run with
ENOSPC injected at the commit's fsync (`diskfull.inject_enospc`).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from inspector.cli import main

from .diskfull import _mount, _umount, fill, inject_enospc

ROOT = Path(__file__).resolve().parents[2]
OLD = b"the old output, which must survive"


@pytest.fixture
def full_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A folder on a full file system (a filled 256 KiB tmpfs), or with ENOSPC injected."""
    folder = tmp_path / "full"
    if _mount("tmpfs", folder, "size=256k,mode=0777"):
        try:
            yield folder
        finally:
            _umount(folder)
    else:
        folder.mkdir(exist_ok=True)
        inject_enospc(monkeypatch)
        yield folder


def _prepare(folder: Path, name: str) -> Path:
    target = folder / name
    target.write_bytes(OLD)
    if os.path.ismount(folder):
        fill(folder)
    return target


def _check(capsys: pytest.CaptureFixture[str], target: Path) -> None:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert "disk full" in err and str(target) in err, err
    assert target.read_bytes() == OLD
    assert not [p for p in target.parent.iterdir() if p.name.endswith(".tmp")]


def test_label_on_a_full_disk(
    synth_raw: Path, full_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = _prepare(full_dir, "lab.mcap")
    assert main(["label", str(synth_raw), "-o", str(target), "--no-progress"]) == 2
    _check(capsys, target)


def test_predict_on_a_full_disk(
    labelled: Path, full_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = _prepare(full_dir, "lab.pred.mcap")
    assert main(["predict", str(labelled), "-o", str(target), "--threads", "1"]) == 2
    _check(capsys, target)


def test_recover_synth_dataset_and_stats_on_a_full_disk(
    labelled: Path, full_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    stats = full_dir / "stats"
    stats.mkdir()
    targets = [full_dir / "fixed.mcap", full_dir / "s.mcap", stats / "heatmap.png"]
    for t in targets:
        t.write_bytes(OLD)
    if os.path.ismount(full_dir):
        fill(full_dir)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(labelled.read_bytes()[:1_500_000])
    assert main(["recover", str(cut), "-o", str(targets[0])]) == 2
    _check(capsys, targets[0])
    quick = ["--frames", "2", "--size", "192x144", "--handeye-views", "3", "--no-progress"]
    assert main(["synth", str(targets[1]), *quick]) == 2
    _check(capsys, targets[1])
    dataset = full_dir / "ds"
    args = ["--users", "1", "--patterns", "rest", "--controllers", "v1"]
    args += ["--frames-per-sequence", "2", "--handeye-views", "3", "--size", "192x144"]
    code = main(["synth-dataset", str(dataset), *args, "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "disk full" in err and len(err.splitlines()) == 1, err
    assert not (dataset / "u01_rest_v1.mcap").exists()
    assert main(["stats", str(labelled), "--out", str(stats)]) == 2
    _check(capsys, targets[2])


def test_view_save_on_a_full_disk_does_not_hang(labelled: Path, tmp_path: Path) -> None:
    """Rerun's own file sink blocks forever once the disk is full; ours says so and exits."""
    folder = tmp_path / "full"
    if not _mount("tmpfs", folder, "size=256k,mode=0777"):
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    try:
        target = _prepare(folder, "v.rrd")
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        t0 = time.monotonic()
        proc = subprocess.run(
            [sys.executable, "-m", "inspector.cli", "view", str(labelled), "--save", str(target)],
            capture_output=True,
            text=True,
            timeout=180,
            env=env,
        )
        assert time.monotonic() - t0 < 180
        errors = [ln for ln in proc.stderr.splitlines() if ": error:" in ln]
        assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
        assert len(errors) == 1 and "disk full" in errors[0] and str(target) in errors[0]
        assert target.read_bytes() == OLD
        assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]
    finally:
        _umount(folder)


@pytest.mark.parametrize(
    "argv",
    [
        ["recover", "{lab}", "-o", "{out}"],
        ["label", "{raw}", "-o", "{out}", "--no-progress"],
        ["stats", "{lab}", "--out", "{dir}", "--rerun", "{out}"],
        ["view", "{lab}", "--save", "{out}"],
        ["export-onnx", "-o", "{out}"],
        ["eval", "--data", "{lab}", "--json", "{out}"],
        ["eval", "--data", "{lab}", "--cache", "{out}"],
    ],
    ids=lambda a: " ".join(x for x in a[:3] if not x.startswith("{")),
)
def test_unwritable_places_give_one_line(
    argv: list[str],
    synth_raw: Path,
    labelled: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A read-only file, a folder, /proc and a read-only file system as the output."""
    from .diskfull import read_only_folder

    ro_file = tmp_path / "ro.out"
    ro_file.write_bytes(OLD)
    ro_file.chmod(0o444)
    folder = tmp_path / "a-folder"
    folder.mkdir()
    places = [
        (ro_file, "read-only"),
        (folder, "folder"),
        (Path("/proc/hmd-out"), ""),
    ]

    def run(out: Path) -> str:
        args = [a.format(raw=synth_raw, lab=labelled, out=out, dir=tmp_path / "st") for a in argv]
        assert main(args) == 2
        err = capsys.readouterr().err
        errors = [ln.rsplit("\r", 1)[-1] for ln in err.splitlines() if ": error:" in ln]
        assert len(errors) == 1 and errors[0].startswith("inspector ") and "Traceback" not in err
        return errors[0]

    for out, needle in places:
        if "--cache" in argv and out == ro_file:
            needle = "not a frame cache"  # an existing --cache file is read, not written
        assert needle in run(out)
    assert ro_file.read_bytes() == OLD
    with read_only_folder(tmp_path / "rofs") as rofs:
        assert "read-only file system" in run(rofs / "x.out")


def test_a_kill_while_predict_replaces_keeps_the_old_file(labelled: Path, tmp_path: Path) -> None:
    target = tmp_path / "lab.pred.mcap"
    target.write_bytes(OLD)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "inspector.cli",
            "predict",
            str(labelled),
            "-o",
            str(target),
            "--threads",
            "1",
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            temps = [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
            if temps and temps[0].stat().st_size > 0:
                break
            time.sleep(0.02)
        assert proc.poll() is None, "predict ended before it could be killed"
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert target.read_bytes() == OLD  # the old predictions, whole
    assert len([p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]) == 1
    # The next run removes the dead run's temporary and replaces the file.
    assert main(["predict", str(labelled), "-o", str(target), "--threads", "1"]) == 0
    assert target.read_bytes()[:8] == b"\x89MCAP0\r\n"
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_label_removes_the_temporary_of_a_killed_run(synth_raw: Path, tmp_path: Path) -> None:
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    out = tmp_path / "lab.mcap"
    stale = [tmp_path / f".lab.mcap.{dead.pid}.tmp", tmp_path / f".lab.mcap.{dead.pid}.0a1b2c.tmp"]
    for p in stale:
        p.write_bytes(b"half a labelled file")
    assert main(["label", str(synth_raw), "-o", str(out), "--no-progress"]) == 0
    assert out.is_file() and not any(p.exists() for p in stale)
