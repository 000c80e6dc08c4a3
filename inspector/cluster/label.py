"""``inspector label RAW_DIR -o OUT_DIR --ray``: one Ray task per capture.

Each task labels one capture and writes its labelled file itself (temporary name, rename:
``inspector.labelling.folder.label_job``, the local command's function), so the files equal a
local run's; the driver plans the folder, skips complete outputs and collects the reports. A
task whose worker dies is re-run (``max_retries``); its temporary is removed at the end.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

from inspector.labelling.folder import FolderJob, FolderRunner, label_job
from inspector.progress import Progress

from .progress import counted, reporter
from .runtime import MAX_RETRIES, wait_all


def _label_task(job: FolderJob, handeye_method: str, counter: Any) -> dict[str, Any]:
    report = reporter(counter, job.raw.name)
    res = label_job(job, handeye_method=handeye_method, progress=lambda d, _t: report(d))
    report(job.frames, final=True)
    return res


def ray_label_runner(
    ray: ModuleType, *, handeye_method: str = "auto", bar: Progress | None = None
) -> FolderRunner:
    """A ``label_folder`` runner: one task (1 CPU) per capture on ``ray``.

    Args:
        bar: a ``Progress`` over the frames of the captures to label (its total set here).
    """
    task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(_label_task)

    def run(
        jobs: Sequence[FolderJob], on_result: Callable[[FolderJob, dict[str, Any]], None]
    ) -> None:
        with counted(ray, bar, sum(j.frames for j in jobs)) as (counter, poll):
            refs = [task.remote(job, handeye_method, counter) for job in jobs]
            wait_all(ray, refs, on_result=lambda k, res: on_result(jobs[k], res), poll=poll)

    return run
