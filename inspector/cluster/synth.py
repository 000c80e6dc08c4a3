"""``inspector synth-dataset --ray``: one Ray task per file of the dataset.

Each task simulates one sequence and writes it where every node sees the folder (shared
storage), under a temporary name renamed when complete, exactly as a local worker does
(:func:`inspector.synth.dataset.run_job`): the files are byte-identical to a local run's. The
driver holds the folder's lock, skips complete files, collects the summaries and writes the
manifest (:func:`inspector.synth.dataset.run_dataset` with this runner). A task whose worker
dies is re-run by Ray (``max_retries``); the dead attempt's temporary is removed at the end.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

from inspector.progress import Progress
from inspector.synth.dataset import Job, Runner, run_job

from .progress import counted, reporter
from .runtime import MAX_RETRIES, wait_all


def _job_task(out_dir: str, job: Job, counter: Any) -> dict[str, Any]:
    report = reporter(counter, job.name)
    res = run_job(out_dir, job, progress=report)
    report(job.config.frames, final=True)
    return res


def ray_runner(ray: ModuleType, *, bar: Progress | None = None) -> Runner:
    """A ``run_dataset`` runner submitting one task (1 CPU) per job to ``ray``.

    Args:
        bar: a ``Progress`` over the frames of the jobs to do (its total set here).
    """
    task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(_job_task)

    def run(folder: Path, todo: Sequence[Job], on_result: Callable[[dict[str, Any]], None]) -> None:
        with counted(ray, bar, sum(j.config.frames for j in todo)) as (counter, poll):
            refs = [task.remote(str(folder), job, counter) for job in todo]
            wait_all(ray, refs, on_result=lambda _k, res: on_result(res), poll=poll)

    return run
