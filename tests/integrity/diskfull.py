"""A real, small, nearly full file system for disk-full tests (a tmpfs mounted in tmp_path).

Mounting needs root (or CAP_SYS_ADMIN); where that is refused the tests that need a real full
disk are skipped and `inject_enospc` (a fault-injection hook, the one allowed use of a mock)
covers the same code paths.
"""

from __future__ import annotations

import contextlib
import errno
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest


def _mount(kind: str, folder: Path, options: str) -> bool:
    folder.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0:
        return False
    res = subprocess.run(
        ["mount", "-t", kind, "-o", options, kind, str(folder)],
        capture_output=True,
        text=True,
        check=False,
    )
    return res.returncode == 0


def _umount(folder: Path) -> None:
    subprocess.run(["umount", "-l", str(folder)], capture_output=True, check=False)


@contextlib.contextmanager
def small_filesystem(folder: Path, size_kib: int, *, fill_to_kib: int = 0) -> Iterator[Path]:
    """Mounts a ``size_kib`` tmpfs on ``folder``; ``fill_to_kib`` of it taken by a filler file.

    Skips the test where mounting is not allowed. Unmounted on exit whatever happened.
    """
    if not _mount("tmpfs", folder, f"size={size_kib}k,mode=0777"):
        pytest.skip("cannot mount a small tmpfs here (needs root): disk-full covered by injection")
    try:
        if fill_to_kib:
            with open(folder / "filler.bin", "wb") as fh:
                fh.write(b"\0" * (fill_to_kib * 1024))
        yield folder
    finally:
        _umount(folder)


def fill(folder: Path) -> None:
    """Takes every free byte of ``folder``'s file system (a file ``filler-all.bin``)."""
    with open(folder / "filler-all.bin", "wb", buffering=0) as fh:
        for size in (65536, 4096, 1):
            try:
                while True:
                    fh.write(b"\0" * size)
            except OSError as exc:
                assert exc.errno == errno.ENOSPC


@contextlib.contextmanager
def read_only_folder(folder: Path) -> Iterator[Path]:
    """Mounts a read-only tmpfs on ``folder`` (EROFS for root too); skips where not allowed."""
    if not _mount("tmpfs", folder, "size=64k,ro"):
        pytest.skip("cannot mount a read-only tmpfs here (needs root)")
    try:
        yield folder
    finally:
        _umount(folder)


def inject_enospc(monkeypatch: pytest.MonkeyPatch) -> None:
    """Makes every commit of `inspector.outputs` fail at fsync with ENOSPC, as ext4's delayed
    allocation does on a full disk."""
    import inspector.outputs as outputs

    def full(path: Path) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(outputs, "_fsync_file", full)
