"""Writing a command's outputs so that nothing written is ever lost.

Every file a command writes goes through `atomic_output` (or `AtomicOutput` where the file's
lifetime is not one ``with`` block, as in `SequenceWriter`):

1. `check_output` refuses, before any work, an output that is a folder, a non-regular file,
   read-only, in a missing or unwritable folder, or **the same file as one of the command's
   inputs** — compared by ``(st_dev, st_ino)``, so a hard link or another spelling of the
   input's path is caught, not only the same name.
2. The data is written to a temporary name beside the target (same folder, so the rename is
   atomic): ``.<name>.<pid>.<6 hex>.tmp``, created exclusively with the target's permission
   bits (or ``0666 & ~umask`` for a new file, never mkstemp's 0600).
3. On success the temporary is fsync'd, renamed over the target and the folder fsync'd; a kill
   at any moment leaves either the old target or the new one, whole.
4. On failure (an exception, Ctrl-C, disk full) the temporary is removed and whatever the target
   held stays. Errors of the file system become one-line `OutputError`s ("disk full", "not
   writable", "is a folder", naming the path); other exceptions pass through unchanged.

A temporary left by a killed process (SIGKILL, power cut) is "stale": `remove_stale_temporaries`
removes those of dead processes beside a target, which commands whose outputs can be made again
from their inputs do before writing.

Only the standard library is used: any package may import this module.
"""

from __future__ import annotations

import errno
import json
import logging
import math
import os
import re
import secrets
import signal
import stat
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from inspector.errors import InputError, InspectorError, OutputError

__all__ = [
    "AtomicOutput",
    "atomic_output",
    "check_output",
    "check_outputs",
    "fsync_dir",
    "output_error",
    "remove_stale_temporaries",
    "same_file",
    "temporaries_of",
    "write_bytes",
    "write_json",
    "write_text",
]

log = logging.getLogger(__name__)

PathLike = str | os.PathLike[str]

#: Free space below which an unexplained failure while writing is reported as a full disk
#: (libraries such as torch or OpenCV hide the errno of a failed write).
LOW_SPACE_BYTES = 64 * 1024


def _temp_pid(entry_name: str, target_name: str) -> int | None:
    """The writer's pid when ``entry_name`` is a temporary of ``target_name``
    (``.<target>.<pid>[.<6 hex>].tmp``), else None.

    Matched against the known target name: a pattern guessing the name could read an
    all-digit hex token (``.x.mcap.32066.699929.tmp``, 6 % of tokens) as the pid and the real
    pid as part of the name.
    """
    m = re.fullmatch(re.escape(f".{target_name}.") + r"(\d+)(?:\.[0-9a-f]{6})?\.tmp", entry_name)
    return None if m is None else int(m[1])


_DISK_FULL = (errno.ENOSPC, errno.EDQUOT)
_DISK_FULL_TEXT = ("no space left on device", "os error 28", "enospc", "disk quota exceeded")


# ------------------------------------------------------------------------------------------------
# Checks


def _stat(path: Path) -> os.stat_result | None:
    try:
        return os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as exc:
        raise InputError(f"cannot examine the output path: {exc.strerror}", path=path) from None


def _read_only_fs(folder: Path) -> bool:
    try:
        return bool(os.statvfs(folder).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def same_file(a: PathLike, b: PathLike) -> bool:
    """True when ``a`` and ``b`` are the same file: same (st_dev, st_ino); symlinks followed."""
    try:
        sa, sb = os.stat(a), os.stat(b)
    except OSError:
        return False
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


def _input_ids(inputs: Iterable[PathLike | None]) -> dict[tuple[int, int], Path]:
    """(st_dev, st_ino) -> path of every existing input file; folders contribute their files."""
    ids: dict[tuple[int, int], Path] = {}
    for p in inputs:
        if p is None:
            continue
        path = Path(p)
        try:
            st = os.stat(path)
        except OSError:
            continue
        if stat.S_ISDIR(st.st_mode):
            for sub in path.rglob("*"):
                try:
                    sst = os.stat(sub)
                except OSError:
                    continue
                if stat.S_ISREG(sst.st_mode):
                    ids.setdefault((sst.st_dev, sst.st_ino), sub)
        else:
            ids.setdefault((st.st_dev, st.st_ino), path)
    return ids


def _resolve_target(target: PathLike) -> Path:
    """The path the data will replace: a symlink is followed, so the link keeps pointing at it."""
    path = Path(target)
    if path.is_symlink():
        return Path(os.path.realpath(path))
    return path


def check_output(
    target: PathLike,
    *,
    inputs: Iterable[PathLike | None] = (),
    parents: bool = True,
    probe: bool = True,
) -> Path:
    """Checks that ``target`` may be written as a file, before any work is done.

    Args:
        target: the output file.
        inputs: the command's input files (or folders: every file in them) that the output must
            not be, compared by inode.
        parents: create missing parent folders, as ``mkdir -p`` (the default: ``inspector synth
            data/raw/x.mcap`` makes ``data/raw``); with False a missing folder is an error.
        probe: also create (and remove) an empty temporary beside the target, which catches
            what permission bits do not tell (``/proc``, a read-only or full file system).

    Returns:
        The path that will be replaced (``target`` with a symlink followed).

    Raises:
        InputError: the target is a folder, not a regular file, read-only, one of the inputs,
            or its folder is missing (with ``parents=False``), not a folder or not writable.
        OutputError: the probe cannot create a file there.
    """
    path = _resolve_target(target)
    st = _stat(path)
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise InputError("the output is a folder; give a file name", path=target)
        if not stat.S_ISREG(st.st_mode):
            raise InputError(
                "the output exists and is not a regular file (a device, pipe or socket); "
                "give a file name",
                path=target,
            )
        if not st.st_mode & 0o222:
            raise InputError(
                "the output exists and is read-only; not replaced (make it writable or choose "
                "another name)",
                path=target,
            )
        hit = _input_ids(inputs).get((st.st_dev, st.st_ino))
        if hit is not None:
            same_name = os.path.abspath(hit) == os.path.abspath(target)
            how = "" if same_name else " (a hard link or another path to it)"
            raise InputError(
                f"the output would overwrite the input {hit}{how}: choose another output name",
                path=target,
            )
    folder = path.parent
    fst = _stat(folder)
    if fst is None:
        if not parents:
            raise InputError("output folder does not exist", path=folder)
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _os_error(exc, folder, creating_folder=True) from None
    elif not stat.S_ISDIR(fst.st_mode):
        raise InputError("output folder does not exist (that path is a file)", path=folder)
    elif not os.access(folder, os.W_OK | os.X_OK):
        if _read_only_fs(folder):
            raise InputError("output folder is on a read-only file system", path=folder)
        raise InputError("output folder is not writable", path=folder)
    if probe:
        # os.access says yes to root everywhere, /proc included: creating a file tells.
        # Ctrl-C / SIGTERM wait until the probe is gone: a process stopped between the two
        # calls (preempted there on a loaded machine) left it behind.
        tmp = _temp_name(path)
        with _signals_held():
            try:
                os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
            except OSError as exc:
                raise _os_error(exc, Path(target)) from None
            os.unlink(tmp)
    return path


@contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM are held for this thread inside (delivered on the way out); the
    thread's signal mask is restored as it was."""
    held = {signal.SIGINT, signal.SIGTERM}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def check_outputs(
    targets: Iterable[PathLike | None],
    *,
    inputs: Iterable[PathLike | None] = (),
    parents: bool = True,
) -> list[Path]:
    """`check_output` for several outputs, which must also differ from each other."""
    inputs = list(inputs)
    seen: dict[tuple[int, int] | str, Path] = {}
    out = []
    for t in targets:
        if t is None:
            continue
        path = check_output(t, inputs=inputs, parents=parents)
        st = _stat(path)
        key: tuple[int, int] | str = (
            (st.st_dev, st.st_ino) if st is not None else os.path.abspath(path)
        )
        if key in seen:
            raise InputError(f"two outputs name the same file ({seen[key]})", path=t)
        seen[key] = Path(t)
        out.append(path)
    return out


# ------------------------------------------------------------------------------------------------
# Errors


def _chain(exc: BaseException | None) -> Iterator[BaseException]:
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        yield exc
        exc = exc.__cause__ or exc.__context__


def _free_bytes(folder: Path) -> int | None:
    try:
        st = os.statvfs(folder)
    except OSError:
        return None
    return int(st.f_bavail) * int(st.f_frsize)


def _disk_full(path: Path) -> OutputError:
    free = _free_bytes(path.parent)
    left = "" if free is None else f" ({free // 1024} KiB free)"
    return OutputError(
        f"disk full{left}: the output could not be written; what was there is unchanged",
        path=path,
    )


def _os_error(exc: OSError, path: Path, *, creating_folder: bool = False) -> InspectorError:
    what = "the output folder" if creating_folder else "the output"
    code = exc.errno
    if code in _DISK_FULL:
        return _disk_full(path)
    if code == errno.EROFS:
        return OutputError(f"{what} is on a read-only file system", path=path)
    if code in (errno.EACCES, errno.EPERM):
        return OutputError(f"{what} is not writable (permission denied)", path=path)
    if code == errno.EISDIR:
        return OutputError(f"{what} is a folder; give a file name", path=path)
    if code in (errno.ENOENT, errno.ENOTDIR):
        if path.parent.is_dir():  # a folder that refuses new files: /proc, /sys
            return OutputError(
                f"{what} cannot be created in {path.parent} ({exc.strerror}): not a folder for "
                "files",
                path=path,
            )
        return OutputError(f"{what}'s folder does not exist or is not a folder", path=path)
    if code == errno.EFBIG:
        return OutputError(f"{what} is too large for its file system", path=path)
    if code == errno.EXDEV:
        return OutputError(f"{what} cannot be renamed into place (another file system)", path=path)
    return OutputError(f"cannot write {what}: {exc.strerror or exc}", path=path)


def output_error(
    exc: BaseException, target: PathLike, *, written: Iterable[PathLike] = ()
) -> InspectorError | None:
    """The one-line error for a failure while writing ``target``, or None if it is not one.

    Args:
        exc: what was raised while writing.
        target: the output being written.
        written: other paths being written for it (its temporary name): an `OSError` naming a
            path that is neither the target nor one of these is somebody else's (an input's).

    A disk-full errno anywhere in the exception's chain, a library's "No space left on device"
    text, or — for an error that hides its cause — less than `LOW_SPACE_BYTES` free beside the
    target, is reported as a full disk.
    """
    path = Path(target)
    if isinstance(exc, InspectorError):
        return None
    ours = {os.path.abspath(path), *(os.path.abspath(p) for p in written)}
    for e in _chain(exc):
        if isinstance(e, OSError) and e.errno is not None:
            if e.errno in _DISK_FULL:
                return _disk_full(path)
            name = getattr(e, "filename", None)
            if name is None or os.path.abspath(os.fsdecode(name)) in ours:
                return _os_error(e, path)
    text = str(exc).lower()
    if any(t in text for t in _DISK_FULL_TEXT):
        return _disk_full(path)
    if isinstance(exc, Exception):
        free = _free_bytes(path.parent)
        if free is not None and free < LOW_SPACE_BYTES:
            return _disk_full(path)
    return None


# ------------------------------------------------------------------------------------------------
# Temporaries


def _temp_name(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(3)}.tmp")


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # another user's process (or nonsense): leave its file alone
    return True


def temporaries_of(target: PathLike) -> list[Path]:
    """Temporaries of ``target`` beside it (of running or killed writers), oldest first."""
    path = Path(target)
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return []
    found = []
    for entry in entries:
        if _temp_pid(entry.name, path.name) is not None:
            try:
                found.append((entry.stat().st_mtime, Path(entry.path)))
            except OSError:
                continue
    return [p for _, p in sorted(found)]


def remove_stale_temporaries(target: PathLike) -> list[Path]:
    """Removes temporaries of ``target`` left beside it by processes that no longer run.

    A temporary (``.<name>.<pid>[.<hex>].tmp``) of a killed writer may hold recoverable data
    (``inspector recover`` reads a truncated recording), so only commands whose output can be
    made again from their inputs call this. Returns the paths removed (each is logged).
    """
    path = _resolve_target(target)
    removed = []
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return removed
    for entry in entries:
        pid = _temp_pid(entry.name, path.name)
        if pid is None or _pid_alive(pid):
            continue
        try:
            os.unlink(entry.path)
        except OSError as exc:
            log.debug("cannot remove stale temporary %s: %s", entry.path, exc)
            continue
        log.info("removed %s, left by process %s that no longer runs", entry.path, pid)
        removed.append(Path(entry.path))
    return removed


def fsync_dir(folder: PathLike) -> None:
    """fsyncs a folder so a rename in it survives a power cut (no-op where unsupported)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError as exc:
        if exc.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF):
            raise
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


# ------------------------------------------------------------------------------------------------
# The atomic output


class AtomicOutput:
    """One output file written under a temporary name and renamed into place by `commit`.

    Args:
        target: the output file.
        inputs: input files (or folders) the output must not be (by inode); checked now and
            again at commit.
        parents: create missing parent folders (the default).
        clean_stale: first remove temporaries of ``target`` left by dead processes.

    Attributes:
        target: the path that is replaced (symlinks followed).
        tmp: the temporary path to write (created empty, with the target's permissions).

    Raises:
        InputError: see `check_output`.
        OutputError: the temporary cannot be created (read-only file system, disk full, ...).

    Use ``with AtomicOutput(t) as tmp:`` (commit on success, discard on an exception; file
    system errors become `OutputError`), or call `commit` / `discard` yourself.
    """

    def __init__(
        self,
        target: PathLike,
        *,
        inputs: Iterable[PathLike | None] = (),
        parents: bool = True,
        clean_stale: bool = True,
    ) -> None:
        self.requested = Path(target)
        self._inputs = [Path(p) for p in inputs if p is not None]
        self.target = check_output(target, inputs=self._inputs, parents=parents, probe=False)
        if clean_stale:
            remove_stale_temporaries(self.target)
        st = _stat(self.target)
        if st is not None:
            mode = stat.S_IMODE(st.st_mode)
        else:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        self.tmp = _temp_name(self.target)
        try:
            fd = os.open(self.tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except OSError as exc:
            raise _os_error(exc, self.requested) from None
        try:
            os.fchmod(fd, mode)
        finally:
            os.close(fd)
        self.done = False

    def __repr__(self) -> str:
        return f"AtomicOutput({str(self.target)!r})"

    def __enter__(self) -> Path:
        return self.tmp

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: Any) -> bool:
        if et is None:
            self.commit()
            return False
        assert ev is not None
        err = self.fail(ev)
        if err is not None:
            raise err from None
        return False

    def error_for(self, exc: BaseException) -> InspectorError | None:
        """The one-line error for ``exc`` raised while writing this output (see `output_error`)."""
        return output_error(exc, self.requested, written=[self.tmp, self.target])

    def fail(self, exc: BaseException) -> InspectorError | None:
        """`discard` after ``exc``; returns its one-line error (None: not a file-system error,
        re-raise ``exc``). A full disk's free space is measured once the temporary is gone."""
        err = self.error_for(exc)
        self.discard()
        if isinstance(err, OutputError) and err.detail.startswith("disk full"):
            err = _disk_full(self.requested)
        return err

    def commit(self) -> Path:
        """fsyncs the temporary, renames it over the target, fsyncs the folder.

        Raises:
            InputError: the target has become one of the inputs meanwhile.
            OutputError: the file system failed (the temporary is then removed).
        """
        if self.done:
            return self.target
        try:
            if not self.tmp.exists():
                raise OutputError(
                    "the temporary output vanished before it could be renamed into place "
                    f"({self.tmp})",
                    path=self.requested,
                )
            check_output(self.target, inputs=self._inputs, probe=False)
            _fsync_file(self.tmp)
            os.replace(self.tmp, self.target)
            self.done = True
            fsync_dir(self.target.parent)
        except OSError as exc:
            self.discard()
            raise _os_error(exc, self.requested) from None
        except BaseException:
            self.discard()
            raise
        return self.target

    def discard(self) -> None:
        """Removes the temporary; the target keeps what it held. Idempotent."""
        if self.done:
            return
        self.done = True
        try:
            os.unlink(self.tmp)
        except FileNotFoundError:
            pass
        except OSError as exc:
            log.warning("cannot remove the temporary %s: %s", self.tmp, exc)


@contextmanager
def atomic_output(
    target: PathLike,
    *,
    inputs: Iterable[PathLike | None] = (),
    parents: bool = True,
    clean_stale: bool = True,
) -> Iterator[Path]:
    """Yields a temporary path beside ``target``; renamed over it when the block succeeds.

    See `AtomicOutput` for the arguments and errors. The block writes the temporary path by
    any means (``open``, ``torch.save``, ``rec.save``, ``savefig``...).
    """
    out = AtomicOutput(target, inputs=inputs, parents=parents, clean_stale=clean_stale)
    with out as tmp:
        yield tmp


def _write_with(
    target: PathLike,
    write: Callable[[Any], None],
    mode: str,
    *,
    inputs: Iterable[PathLike | None],
    parents: bool,
) -> Path:
    out = AtomicOutput(target, inputs=inputs, parents=parents)
    with out as tmp, open(tmp, mode) as fh:
        write(fh)
    return out.target


def write_bytes(
    target: PathLike, data: bytes, *, inputs: Iterable[PathLike | None] = (), parents: bool = True
) -> Path:
    """Writes ``data`` to ``target`` atomically (see `AtomicOutput`). Returns the path written."""
    return _write_with(target, lambda fh: fh.write(data), "wb", inputs=inputs, parents=parents)


def write_text(
    target: PathLike, text: str, *, inputs: Iterable[PathLike | None] = (), parents: bool = True
) -> Path:
    """Writes UTF-8 ``text`` to ``target`` atomically."""
    data = text.encode("utf-8")
    return _write_with(target, lambda fh: fh.write(data), "wb", inputs=inputs, parents=parents)


def _finite(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def write_json(
    target: PathLike,
    obj: Any,
    *,
    inputs: Iterable[PathLike | None] = (),
    parents: bool = True,
    indent: int | None = 2,
    default: Callable[[Any], Any] | None = None,
) -> Path:
    """Writes ``obj`` as JSON atomically; NaN and infinities (not JSON) are written ``null``.

    Args:
        default: as ``json.dumps``'s, for values JSON does not know (numpy scalars...).

    Raises:
        OutputError: a value is not JSON-serializable, or the file cannot be written.
    """
    try:
        text = json.dumps(_finite(obj), indent=indent, allow_nan=False, default=default)
    except (TypeError, ValueError) as exc:
        raise OutputError(f"cannot write JSON: {exc}", path=target) from None
    return write_text(target, text + "\n", inputs=inputs, parents=parents)
