"""``inspector label RAW_DIR -o OUT_DIR``: every raw capture of a folder, resumable.

Each ``*.mcap`` of kind ``raw`` in ``RAW_DIR`` (not in sub-folders; calibration-only files and
labelled ones are skipped) is labelled into ``OUT_DIR`` under the same name, each capture with
its own hand-eye and tip captures (a simulated capture holds both). An output that is complete
(ends with the MCAP magic: outputs are renamed into place only when complete) is kept, so an
interrupted run resumes where it stopped. The per-file reports (the single-file ``--json``
content) are returned in file-name order, whoever ran them: the local loop below or
``inspector.cluster``'s Ray tasks.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from inspector.errors import InputError
from inspector.outputs import remove_stale_temporaries
from inspector.recording import SequenceReader
from inspector.synth.dataset import is_complete

from .pipeline import label_capture
from .scoring import score_against_truth


@dataclass(frozen=True)
class FolderJob:
    """One capture of the folder and the labelled file it becomes."""

    raw: Path
    out: Path
    frames: int


#: ``runner(jobs, on_result)``: labels the jobs elsewhere, ``on_result(job, result)`` for each.
FolderRunner = Callable[[Sequence[FolderJob], Callable[[FolderJob, dict[str, Any]], None]], None]


@dataclass(frozen=True)
class FolderReport:
    """A folder run: the per-file results (``label_job``'s) in file-name order."""

    results: list[dict[str, Any]]
    labelled: int
    skipped: int
    not_raw: list[str]

    def as_dict(self) -> dict[str, Any]:
        return {"files": self.results, "labelled": self.labelled, "skipped": self.skipped}


def plan_folder(raw_dir: Path, out_dir: Path) -> tuple[list[FolderJob], list[Path], list[str]]:
    """(jobs to do, complete outputs kept, names that are not raw captures).

    Raises:
        InputError: ``raw_dir`` holds no ``.mcap``; ``out_dir`` is a file or is ``raw_dir``.
    """
    raw_dir, out_dir = Path(raw_dir), Path(out_dir)
    names = sorted(p for p in raw_dir.glob("*.mcap") if not p.name.startswith("."))
    if not names:
        raise InputError("no .mcap captures in this folder", path=raw_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("labelling a folder writes a folder: -o must be a folder", path=out_dir)
    if out_dir.resolve() == raw_dir.resolve():
        raise InputError("-o is the folder of the raw captures; give another folder", path=out_dir)
    jobs, kept, not_raw = [], [], []
    for raw in names:
        with SequenceReader(raw) as r:
            if r.kind != "raw":
                not_raw.append(raw.name)
                continue
            frames = int(r.num_frames)
        out = out_dir / raw.name
        if out.exists() and is_complete(out):
            kept.append(out)
        else:
            jobs.append(FolderJob(raw, out, frames))
    return jobs, kept, not_raw


def label_job(
    job: FolderJob,
    *,
    handeye_method: str = "auto",
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """Labels one capture; returns ``{"raw", "output", "labelling", "truth_errors"}``.

    Raises:
        InspectorError: as ``label_capture`` (naming the capture).
    """
    remove_stale_temporaries(job.out)
    report = label_capture(job.raw, job.out, handeye_method=handeye_method, progress=progress)
    with SequenceReader(job.raw) as reader:
        scores = score_against_truth(reader, report)
    return {
        "raw": job.raw.name,
        "output": job.out.name,
        "labelling": report.metadata(),
        "truth_errors": scores.as_dict() if scores else None,
    }


def label_folder(
    raw_dir: Path,
    out_dir: Path,
    *,
    handeye_method: str = "auto",
    runner: FolderRunner | None = None,
    on_done: Callable[[dict[str, Any]], None] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> FolderReport:
    """Labels every raw capture of ``raw_dir`` not yet labelled in ``out_dir``.

    Args:
        runner: runs the jobs elsewhere (Ray); default: one after the other here.
        on_done: called with each file's result as it completes.
        progress: ``progress(done, total)`` frames of the jobs to do (local runs).
    """
    jobs, kept, not_raw = plan_folder(raw_dir, out_dir)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    results: dict[str, dict[str, Any]] = {}

    def finished(job: FolderJob, res: dict[str, Any]) -> None:
        results[job.raw.name] = res
        if on_done is not None:
            on_done(res)

    if runner is not None:
        runner(jobs, finished)
    else:
        total = sum(j.frames for j in jobs)
        before = 0
        for job in jobs:
            step = None
            if progress is not None:
                step = lambda d, _t, b=before: progress(b + d, total)  # noqa: E731
            finished(job, label_job(job, handeye_method=handeye_method, progress=step))
            before += job.frames
    for job in jobs:  # attempts of workers that died (re-run elsewhere) left these
        remove_stale_temporaries(job.out)
    return FolderReport([results[name] for name in sorted(results)], len(jobs), len(kept), not_raw)
