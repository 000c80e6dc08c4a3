"""``inspector synth-dataset``: many sequences (users x patterns x controller versions), resumable.

Each file is written under a temporary name in the output folder, flushed to disk (fsync) and
renamed to its final name (``u03_figure_eight_v2.mcap``) only when complete (`SequenceWriter`,
`inspector.outputs`), so a final name always holds a complete file. A rerun skips complete files,
discards stale temporaries and continues; ``manifest.json`` lists the files and their summaries at
the end. A run holds an exclusive lock on the folder (``.synth-dataset.lock``, `fcntl.flock`,
released by the kernel when the process dies), so a second run on the same folder refuses with a
clear message instead of removing the first one's temporaries. Workers are separate processes
(spawn context) that share nothing but the job description, and end within a fraction of a
second when the parent process dies (a watchdog thread in each worker).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from inspector.errors import InputError
from inspector.outputs import output_error, temporaries_of, write_text

from .sequence import SequenceSimulator, SynthConfig
from .users import NUM_USERS

log = logging.getLogger(__name__)

TMP_MARK = ".partial-"  # temporaries of earlier versions, removed by a rerun
MANIFEST = "manifest.json"
LOCK = ".synth-dataset.lock"
#: How often a worker checks that its parent still runs, seconds.
PARENT_POLL_S = 0.2
_MCAP_MAGIC = b"\x89MCAP0\r\n"


#: ``runner(folder, todo, on_result)``: runs jobs elsewhere (see :func:`run_dataset`).
Runner = Callable[[Path, Sequence["Job"], Callable[[dict[str, Any]], None]], None]


@dataclass(frozen=True)
class Job:
    """One file of the dataset: its final name and configuration."""

    name: str
    config: SynthConfig


def parse_users(text: str) -> list[int]:
    """'20' -> users 1..20; '3' -> 1..3; '1,4,7-9' -> those users.

    Raises:
        InputError: malformed or out of 1..20.
    """
    text = str(text).strip()
    out: list[int] = []
    try:
        if "," not in text and "-" not in text:
            n = int(text)
            if not 1 <= n <= NUM_USERS:
                raise InputError(
                    f"--users {text}: expected a count in 1..{NUM_USERS}", field="users"
                )
            return list(range(1, n + 1))
        for part in text.split(","):
            if "-" in part:
                a, b = (int(v) for v in part.split("-"))
                out += list(range(a, b + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise InputError(
            f"--users {text!r}: expected a count (20) or a list such as 1,4,7-9", field="users"
        ) from None
    bad = [u for u in out if not 1 <= u <= NUM_USERS]
    if bad or not out:
        raise InputError(f"--users {text!r}: users must be in 1..{NUM_USERS}", field="users")
    return sorted(set(out))


def parse_choice(text: str, allowed: Sequence[str], what: str) -> list[str]:
    """'all' or a comma list of names from ``allowed``.

    Raises:
        InputError: an unknown name.
    """
    if str(text).strip() == "all":
        return list(allowed)
    names = [t.strip() for t in str(text).split(",") if t.strip()]
    bad = [n for n in names if n not in allowed]
    if bad or not names:
        raise InputError(
            f"--{what} {text!r}: unknown {', '.join(bad) or 'empty list'}; expected 'all' or "
            f"a comma list of {', '.join(allowed)}",
            field=what,
        )
    return list(dict.fromkeys(names))


def plan(
    users: Iterable[int],
    patterns: Iterable[str],
    controllers: Iterable[str],
    template: SynthConfig,
) -> list[Job]:
    """Jobs for every user x pattern x controller, with the template's frames, size and seed."""
    jobs = []
    for u in users:
        for p in patterns:
            for c in controllers:
                cfg = replace(template, user=u, pattern=p, controller=c)
                cfg.validate()
                jobs.append(Job(f"u{u:02d}_{p}_{c}.mcap", cfg))
    return jobs


def is_complete(path: Path) -> bool:
    """A final file is complete when it ends with the MCAP magic (written by close())."""
    try:
        with open(path, "rb") as fh:
            fh.seek(-len(_MCAP_MAGIC), os.SEEK_END)
            return fh.read() == _MCAP_MAGIC
    except OSError:
        return False


def run_job(
    out_dir: str, job: Job, *, progress: Callable[[int], None] | None = None
) -> dict[str, Any]:
    """Writes one file (in a worker): temporary name, fsync, rename. Returns its summary.

    Args:
        progress: called with the frames written so far (``SequenceSimulator.write``'s).
    """
    folder = Path(out_dir)
    final = folder / job.name
    t0 = time.monotonic()
    summary = SequenceSimulator(job.config).write(final, keep_partial=False, progress=progress)
    return {
        "file": job.name,
        "sequence_id": summary.sequence_id,
        "user": job.config.user,
        "pattern": job.config.pattern,
        "controller": job.config.controller,
        "frames": summary.frames,
        "lighting": summary.lighting,
        "vicon_states": summary.vicon_states,
        "frames_with_visible_markers": summary.frames_with_visible_markers,
        "bytes": final.stat().st_size,
        "seconds": round(time.monotonic() - t0, 2),
    }


def _run_job_star(args: tuple[str, Job]) -> dict[str, Any]:
    return run_job(*args)


def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent_pid:
            # The run was killed: stop now (the next run removes our temporary).
            os._exit(1)


def _worker_init(parent_pid: int) -> None:
    """In each worker: end when the parent dies, instead of finishing the file it writes."""
    threading.Thread(
        target=_watch_parent, args=(parent_pid,), name="parent-watchdog", daemon=True
    ).start()


@contextlib.contextmanager
def folder_lock(folder: Path) -> Iterator[None]:
    """Holds the exclusive lock of a dataset folder for a run.

    Raises:
        InputError: another run (of this or another process) holds it.
    """
    path = folder / LOCK
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise InputError(f"cannot create the lock file: {exc.strerror}", path=path) from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            other = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            raise InputError(
                f"another synth-dataset run (pid {other}) is writing into this folder; wait "
                "for it to finish or choose another folder",
                path=folder,
            ) from None
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError as exc:
            raise output_error(exc, path) or InputError(
                f"cannot write the lock file: {exc.strerror}", path=path
            ) from None
        yield
    finally:
        os.close(fd)  # releases the lock


@dataclass(frozen=True)
class DatasetReport:
    """Outcome of a dataset run."""

    out_dir: Path
    total: int
    written: int
    skipped: int
    removed_temporaries: int
    manifest: Path


def run_dataset(
    out_dir: str | Path,
    jobs: Sequence[Job],
    *,
    workers: int = 2,
    on_done: Callable[[dict[str, Any]], None] | None = None,
    runner: Runner | None = None,
) -> DatasetReport:
    """Writes every job's file not yet complete in ``out_dir``, then the manifest.

    Args:
        workers: processes of the local pool.
        on_done: called with each written file's summary, as it completes.
        runner: runs the jobs left to do instead of the local pool (``inspector.cluster``'s
            Ray runner): ``runner(folder, todo, on_result)`` calls ``on_result(summary)``
            once per job, in any order.

    Raises:
        InputError: the folder cannot be created or written, or workers < 1.
    """
    folder = Path(out_dir)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"--workers must be a positive integer, got {workers!r}", field="workers")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the output folder: {exc.strerror}", path=folder) from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError("output folder is not writable", path=folder)
    with folder_lock(folder):
        return _run_locked(folder, jobs, workers=workers, on_done=on_done, runner=runner)


def _run_locked(
    folder: Path,
    jobs: Sequence[Job],
    *,
    workers: int,
    on_done: Callable[[dict[str, Any]], None] | None,
    runner: Runner | None = None,
) -> DatasetReport:
    # The lock is ours: every temporary of the dataset's files is a dead run's.
    removed = 0
    stale = list(folder.glob(f".*{TMP_MARK}*"))
    for name in (j.name for j in jobs):
        stale += temporaries_of(folder / name)
    stale += temporaries_of(folder / MANIFEST)
    for path in stale:
        path.unlink(missing_ok=True)
        removed += 1
    old_manifest: dict[str, dict[str, Any]] = {}
    try:
        for entry in json.loads((folder / MANIFEST).read_text()).get("files", []):
            old_manifest[entry["file"]] = entry
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        pass
    done: dict[str, dict[str, Any]] = {}
    todo = []
    for job in jobs:
        path = folder / job.name
        if path.exists() and is_complete(path):
            done[job.name] = old_manifest.get(
                job.name,
                {
                    "file": job.name,
                    "user": job.config.user,
                    "pattern": job.config.pattern,
                    "controller": job.config.controller,
                    "frames": job.config.frames,
                },
            )
        else:
            if path.exists():
                path.unlink()  # not ours to trust: an incomplete file under a final name
            todo.append(job)
    skipped = len(done)
    log.info(
        "%d files to write, %d already complete, %d stale temporaries removed",
        len(todo),
        skipped,
        removed,
    )

    def finished(res: dict[str, Any]) -> None:
        done[res["file"]] = res
        if on_done:
            on_done(res)

    if runner is not None:
        if todo:
            runner(folder, todo, finished)
        # Workers killed mid-file (then re-run by the runner) left their temporaries: the
        # lock is ours, so they are dead runs' and go.
        for name in (j.name for j in jobs):
            for path in temporaries_of(folder / name):
                path.unlink(missing_ok=True)
    elif workers == 1 or len(todo) <= 1:
        for j in todo:
            finished(run_job(str(folder), j))
    else:
        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(
            processes=workers,
            maxtasksperchild=8,
            initializer=_worker_init,
            initargs=(os.getpid(),),
        ) as pool:
            for res in pool.imap_unordered(_run_job_star, [(str(folder), j) for j in todo]):
                finished(res)
    manifest = folder / MANIFEST
    body = {
        "generator": "inspector synth-dataset",
        "files": [done[j.name] for j in jobs if j.name in done],
        "frames_per_sequence": jobs[0].config.frames if jobs else 0,
        "size": f"{jobs[0].config.size[0]}x{jobs[0].config.size[1]}" if jobs else None,
        "seed": jobs[0].config.seed if jobs else None,
        "complete": all(j.name in done for j in jobs),
    }
    write_text(manifest, json.dumps(body, indent=1, sort_keys=True))
    return DatasetReport(folder, len(jobs), len(todo), skipped, removed, manifest)
