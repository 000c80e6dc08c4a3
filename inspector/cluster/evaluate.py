"""``inspector eval --ray``: recordings decoded in CPU tasks, detections from an actor pool.

Loading (decode, resize, targets) is one Ray task per recording
(``model.data.load_one`` through ``load_frames(map_sequences=...)``); the driver joins the
sequences in the order given, as the local command does. Inference cuts the frames into chunks
of whole batches (the local command's batches: ``model.inference.run_frames`` on each chunk) and
runs them on actors that load the checkpoint once; the driver puts the detections back in frame
order and computes the tables (``model.evaluate``) itself, so the JSON equals the local one.
``--runtime onnx``: every actor exports the network (the local command's export) and runs
it through onnxruntime; ``--triangulate``: the actors detect in cam0's, then
cam1's images, and the driver triangulates (``model.triangulation.triangulate_frames``).
Tasks re-run after a dead worker (``max_retries``), actors restart (``max_restarts``).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from inspector.progress import Progress

from .runtime import MAX_RETRIES, cluster_cpus, ray_errors, wait_all

#: Batches of frames per actor call.
CHUNK_BATCHES = 4


def sequence_map(ray: ModuleType, *, progress: Progress | None = None) -> Any:
    """A ``model.data.SequenceMap`` running each recording's loading as a Ray task (1 CPU).

    Args:
        progress: counts the recordings loaded (its total set here).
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
            progress.set_total(len(refs))
        wait_all(ray, refs, on_result=got)
        return out

    return run


def _call(fn: Callable[[Path], Any], arg: Path) -> Any:
    return fn(arg)


class EvalActor:
    """One inference worker of ``eval``: the checkpoint's network, loaded once, run by torch
    or (``runtime="onnx"``) exported to ONNX here, as the local command does, and run by
    onnxruntime (a restarted actor exports again: nothing to fetch from the driver)."""

    def __init__(self, ckpt: str, threads: int, runtime: str = "torch") -> None:
        import torch

        from model.checkpoint import load_parts

        torch.set_num_threads(threads)  # a worker process of its own: Ray's, not the user's
        self.parts, _ = load_parts(ckpt)
        self.runtime = None
        if runtime == "onnx":
            from model.onnx_export import OnnxRuntime, export_onnx

            self._dir = tempfile.TemporaryDirectory(prefix="inspector-eval-")
            path = export_onnx(self.parts, Path(self._dir.name) / "model.onnx")
            self.runtime = OnnxRuntime(path)  # 1 intra-op thread, as the local command's

    def detect(self, k: int, frames: Any, batch_size: int, cam: int) -> tuple[int, list[Any]]:
        from model.inference import run_frames

        dets = run_frames(self.parts, frames, runtime=self.runtime, batch_size=batch_size, cam=cam)
        return k, dets


class DetectionsRunner:
    """``runner(parts, frames, batch_size, cam=0)`` -> one ``Detections`` per frame, from an
    actor pool (the drop-in for ``model.inference.run_frames`` in
    ``model.pipeline.run_evaluation``); a context manager ending the actors.

    The actors start on the first call and serve every later one (``--triangulate`` calls it
    for cam0, then cam1).

    Args:
        ray: the ray module.
        ckpt: the checkpoint (on storage every node sees).
        runtime: "torch", or "onnx": each actor exports the network and runs it through
            onnxruntime.
        workers: actors (default: the cluster's CPUs; never more than chunks of frames).
        threads: torch threads per actor (default 1).
        progress: counts the frames detected (its total set on the first call).
        passes: calls expected over the same frames (2 with ``--triangulate``), for the total.
    """

    def __init__(
        self,
        ray: ModuleType,
        ckpt: Path,
        *,
        runtime: str = "torch",
        workers: int | None = None,
        threads: int | None = None,
        progress: Progress | None = None,
        passes: int = 1,
    ) -> None:
        self.ray, self.ckpt, self.runtime = ray, Path(ckpt), runtime
        self.workers, self.threads = workers, int(threads or 1)
        self.progress, self.passes = progress, passes
        self.actors: list[Any] = []

    def __enter__(self) -> DetectionsRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _start(self, chunks: int) -> None:
        ray = self.ray
        n_workers = max(1, min(self.workers or cluster_cpus(ray), chunks))
        cls = ray.remote(num_cpus=1, max_restarts=MAX_RETRIES, max_task_retries=MAX_RETRIES)(
            EvalActor
        )
        path = str(self.ckpt.resolve())
        self.actors.extend(cls.remote(path, self.threads, self.runtime) for _ in range(n_workers))

    def __call__(self, parts: Any, frames: Any, batch_size: int, *, cam: int = 0) -> list[Any]:
        from ray.util import ActorPool

        n = len(frames)
        step = batch_size * CHUNK_BATCHES
        starts = list(range(0, n, step))
        if not self.actors:
            self._start(len(starts) or 1)
            if self.progress is not None:
                self.progress.set_total(n * self.passes)
        out: list[Any] = [None] * len(starts)
        pool = ActorPool(self.actors)
        submitted = 0

        def submit() -> None:
            nonlocal submitted
            a = starts[submitted]
            sub = frames.subset(np.arange(a, min(n, a + step)))
            pool.submit(lambda actor, v: actor.detect.remote(*v), (submitted, sub, batch_size, cam))
            submitted += 1

        while submitted < min(len(starts), 2 * len(self.actors)):
            submit()
        for _ in starts:
            with ray_errors(self.ray):
                k, dets = pool.get_next_unordered()
            out[k] = dets
            if self.progress is not None:
                self.progress.update(len(dets))
            if submitted < len(starts):
                submit()
        return [d for chunk in out for d in chunk]

    def close(self) -> None:
        """Ends the actors."""
        for a in self.actors:
            self.ray.kill(a)
        self.actors.clear()
