"""``inspector eval --ray``: recordings decoded in CPU tasks, detections from an actor pool.

Loading (decode, resize, targets) is one Ray task per recording
(``model.data.load_one`` through ``load_frames(map_sequences=...)``); the driver joins the
sequences in the order given, as the local command does. Inference cuts the frames into chunks
of whole batches (the local command's batches: ``model.inference.run_frames`` on each chunk) and
runs them on actors that load the checkpoint once; the driver puts the detections back in frame
order and computes the tables (``model.evaluate``) itself, so the JSON equals the local one.
Tasks re-run after a dead worker (``max_retries``), actors restart (``max_restarts``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from .runtime import MAX_RETRIES, cluster_cpus, ray_errors, wait_all

#: Batches of frames per actor call.
CHUNK_BATCHES = 4


def sequence_map(ray: ModuleType, *, progress: Any | None = None) -> Any:
    """A ``model.data.SequenceMap`` running each recording's loading as a Ray task (1 CPU).

    Args:
        progress: a ``tqdm`` bar over the recordings (``total`` set here).
    """

    def run(load: Callable[[Path], Any], recordings: list[Path]) -> Iterable[Any]:
        task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(_call)
        refs = [task.remote(load, p) for p in recordings]
        out: list[Any] = [None] * len(refs)

        def got(k: int, value: Any) -> None:
            out[k] = value
            if progress is not None:
                progress.update(1)

        if progress is not None:
            progress.total = len(refs)
            progress.refresh()
        wait_all(ray, refs, on_result=got)
        return out

    return run


def _call(fn: Callable[[Path], Any], arg: Path) -> Any:
    return fn(arg)


class EvalActor:
    """One inference worker of ``eval``: the checkpoint's network, loaded once."""

    def __init__(self, ckpt: str, threads: int) -> None:
        import torch

        from model.checkpoint import load_parts

        torch.set_num_threads(threads)  # a worker process of its own: Ray's, not the user's
        self.parts, _ = load_parts(ckpt)

    def detect(self, k: int, frames: Any, batch_size: int) -> tuple[int, list[Any]]:
        from model.inference import run_frames

        return k, run_frames(self.parts, frames, batch_size=batch_size)


def detections_runner(
    ray: ModuleType,
    ckpt: Path,
    *,
    workers: int | None = None,
    threads: int | None = None,
    progress: Any | None = None,
) -> Callable[..., list[Any]]:
    """``run(parts, frames, batch_size)`` -> one ``Detections`` per frame, from an actor pool
    (the drop-in for ``model.inference.run_frames`` in ``model.pipeline.run_evaluation``).

    Args:
        progress: a ``tqdm`` bar over the frames (``total`` set here).
    """
    from ray.util import ActorPool

    def run(parts: Any, frames: Any, batch_size: int) -> list[Any]:
        n = len(frames)
        step = batch_size * CHUNK_BATCHES
        starts = list(range(0, n, step))
        n_workers = max(1, min(workers or cluster_cpus(ray), len(starts) or 1))
        cls = ray.remote(num_cpus=1, max_restarts=MAX_RETRIES, max_task_retries=MAX_RETRIES)(
            EvalActor
        )
        actors = [
            cls.remote(str(Path(ckpt).resolve()), int(threads or 1)) for _ in range(n_workers)
        ]
        if progress is not None:
            progress.total = n
            progress.refresh()
        out: list[Any] = [None] * len(starts)
        try:
            pool = ActorPool(actors)
            submitted = 0

            def submit() -> None:
                nonlocal submitted
                a = starts[submitted]
                sub = frames.subset(np.arange(a, min(n, a + step)))
                pool.submit(lambda actor, v: actor.detect.remote(*v), (submitted, sub, batch_size))
                submitted += 1

            while submitted < min(len(starts), 2 * n_workers):
                submit()
            for _ in starts:
                with ray_errors(ray):
                    k, dets = pool.get_next_unordered()
                out[k] = dets
                if progress is not None:
                    progress.update(len(dets))
                if submitted < len(starts):
                    submit()
        finally:
            for a in actors:
                ray.kill(a)
        return [d for chunk in out for d in chunk]

    return run
