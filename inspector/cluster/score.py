"""``inspector score --ray``: the frames of many recordings scored by an actor pool.

The driver is the only writer of the review database. For each recording it registers the
recording and the model and finds the frames left to score (``scoring.plan_recording``: an
interrupted run resumes), cuts them into the batches the local command would predict
(``ScoringPlan.batches``) and groups consecutive batches into chunks. Per chunk, a decoding actor
(a long-lived CPU worker, one per inference actor, chunks dealt round-robin) decodes the image
pairs and resizes them to the network input (``network_input.resize_pairs``, uint8, no torch:
a quarter of the bytes of the float input through the object store);
an actor of a ``ray.util.ActorPool`` (each loads the checkpoint once) predicts the chunk batch by
batch; the driver commits each batch (``scoring.store_batch``) as it arrives and, once a
recording is complete (and every recording before it, so the queue's items are made in the
local command's order), runs the rules and updates the queue (``scoring.finish_recording``).
The numbers are the local command's: the same batches through the same network and code.

Faults: an actor (decoding or inference) whose process dies is restarted, an inference actor
reloading the checkpoint, and its pending chunks re-run (``max_restarts``,
``max_task_retries``). Scores are keyed by (recording, model, frame) and committed once per
chunk result, so a re-run chunk is neither lost nor counted twice.

Resources: an inference actor asks Ray for half a CPU and runs torch on ``threads`` threads
(default 1), its decoding actor for the other half: W workers take W CPUs. At most two chunks
per worker are decoded ahead (the object store holds no more).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from numpy.typing import NDArray

from inspector.errors import InputError
from inspector.review.calibration import Calibration
from inspector.review.rules import RuleConfig
from inspector.review.scoring import (
    ScoreSummary,
    ScoringPlan,
    check_batch_output,
    finish_recording,
    plan_recording,
    store_batch,
)
from inspector.review.sources import RecordingSource
from inspector.review.store import ReviewStore

from .runtime import MAX_RETRIES, cluster_cpus, get, ray_errors

log = logging.getLogger(__name__)

#: Batches of one chunk (the unit of work of a decode task and an actor call).
CHUNK_BATCHES = 4
#: Chunks decoded ahead of the actors, per actor.
AHEAD_PER_WORKER = 2
ACTOR_CPUS = 0.5
DECODE_CPUS = 0.5


@dataclass(frozen=True)
class Chunk:
    """Consecutive batches of one recording's frames to score.

    Attributes:
        recording: index of the recording in the run.
        path: the recording's file (on storage every node sees).
        batches: frame indices, one list per batch (the local command's batches).
    """

    recording: int
    path: str
    batches: tuple[tuple[int, ...], ...]

    @property
    def frames(self) -> int:
        return sum(len(b) for b in self.batches)


def chunks_of(plans: Sequence[ScoringPlan], *, batch_size: int, chunk_batches: int) -> list[Chunk]:
    """Every plan's batches, ``chunk_batches`` to a chunk, in recording and frame order."""
    out = []
    for k, plan in enumerate(plans):
        batches = [tuple(b) for b in plan.batches(batch_size)]
        for i in range(0, len(batches), chunk_batches):
            out.append(Chunk(k, str(plan.source.path), tuple(batches[i : i + chunk_batches])))
    return out


def decode_chunk(chunk: Chunk, input_size: tuple[int, int], stereo: bool) -> list[NDArray]:
    """In a CPU task: each batch's pairs decoded and resized to the network input,
    (B, C, h, w) uint8 (``network_input.resize_pairs``; the actor scales them). Imports no
    torch: a decoding worker starts in a second, not the several torch's import takes."""
    from inspector.review.network_input import resize_pairs

    src = RecordingSource(chunk.path)
    try:
        return [
            resize_pairs(src.images(list(b)), input_size=input_size, stereo=stereo)
            for b in chunk.batches
        ]
    finally:
        src.close()


class DecodeActor:
    """One decoding worker: a long-lived CPU process running :func:`decode_chunk` (Ray ends
    idle task workers above a node's CPU count within a second, so decoding as plain tasks
    beside inference actors would start a fresh Python for nearly every chunk)."""

    def decode(self, chunk: Chunk, input_size: tuple[int, int], stereo: bool) -> list[NDArray]:
        return decode_chunk(chunk, input_size, stereo)


class ScoreActor:
    """One inference worker: the checkpoint loaded once, bound to each chunk's rig."""

    def __init__(self, ckpt: str, threads: int) -> None:
        from inspector.review.predictor import CheckpointPredictor

        self.predictor = CheckpointPredictor(ckpt, threads=threads)
        self._rigs: dict[str, Any] = {}

    def checkpoint_sha256(self) -> str:
        return self.predictor.checkpoint_sha256

    def predict(self, k: int, chunk: Chunk, inputs: list[NDArray]) -> tuple[int, list[Any]]:
        import torch

        from inspector.recording import SequenceReader
        from inspector.review.network_input import scale_pairs

        rig = self._rigs.get(chunk.path)
        if rig is None:
            with SequenceReader(chunk.path) as r:
                rig = self._rigs[chunk.path] = r.rig
        self.predictor.bind(rig)
        out = []
        for b, x in zip(chunk.batches, inputs, strict=True):
            res = self.predictor.infer(torch.from_numpy(scale_pairs(x)))
            out.append(check_batch_output(res, len(b), Path(chunk.path)))
        return k, out


def score_on_ray(
    ray: ModuleType,
    store: ReviewStore,
    recordings: Sequence[Path],
    ckpt: Path,
    *,
    config: RuleConfig | None = None,
    batch_size: int = 16,
    workers: int | None = None,
    threads: int | None = None,
    chunk_batches: int = CHUNK_BATCHES,
    required_verdicts: int = 1,
    calibration: Calibration | None = None,
    min_probability: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_summary: Callable[[Path, ScoreSummary], None] | None = None,
) -> list[ScoreSummary]:
    """Scores ``recordings`` with checkpoint ``ckpt`` on ``ray``, writing ``store`` here.

    Args:
        workers: inference actors (default: the cluster's CPUs).
        threads: torch threads per actor (default 1).
        calibration, min_probability: the label-error calibration and the queue's threshold,
            as for ``scoring.score_recording``.
        progress: ``progress(done, total)`` frames, after each batch is committed.
        on_summary: called per recording, in order, once its queue is updated.

    Raises:
        InputError: a checkpoint that differs on a worker's node (it must sit on storage every
            node sees, the same file), ``workers`` < 1.
        ModelError, RecordingError: as the local command.
    """
    from inspector.review.predictor import CheckpointPredictor

    predictor = CheckpointPredictor(ckpt)  # here too: name, checksum, input size, checks
    n_workers = workers if workers is not None else cluster_cpus(ray)
    if n_workers < 1:
        raise InputError(f"--workers must be at least 1, got {n_workers}", field="workers")
    sources = [RecordingSource(p) for p in recordings]
    try:
        plans = []
        for src in sources:
            predictor.bind(src.rig)
            plans.append(plan_recording(store, src, predictor))
        chunks = chunks_of(plans, batch_size=batch_size, chunk_batches=chunk_batches)
        remaining = [sum(1 for c in chunks if c.recording == k) for k in range(len(plans))]
        total = sum(c.frames for c in chunks)
        done_frames = 0
        summaries: list[ScoreSummary] = []

        def finish_ready() -> None:
            while len(summaries) < len(plans) and remaining[len(summaries)] == 0:
                k = len(summaries)
                s = finish_recording(
                    store,
                    plans[k],
                    config=config,
                    calibration=calibration,
                    min_probability=min_probability,
                    required_verdicts=required_verdicts,
                )
                summaries.append(s)
                if on_summary is not None:
                    on_summary(Path(plans[k].source.path), s)

        finish_ready()  # recordings with nothing left to predict
        if chunks:
            h, w = predictor.input_size
            n_actors = min(n_workers, len(chunks))  # no actor without a chunk to predict
            decoders = _decoders(ray, n_actors)  # they start while the checkpoints load
            try:
                pool, actors = _actor_pool(
                    ray, ckpt, predictor.checkpoint_sha256, n_actors, threads
                )
            except BaseException:
                for d in decoders:
                    ray.kill(d)
                raise
            actors_all = actors + decoders
            stereo = bool(predictor.parts.stereo)
            ahead = AHEAD_PER_WORKER * len(actors)
            submitted = 0

            def submit() -> None:
                nonlocal submitted
                c = chunks[submitted]
                ref = decoders[submitted % len(decoders)].decode.remote(c, (h, w), stereo)
                pool.submit(lambda a, v: a.predict.remote(*v), (submitted, c, ref))
                submitted += 1

            try:
                while submitted < min(ahead, len(chunks)):
                    submit()
                for _ in range(len(chunks)):
                    k, batches = _next_result(ray, pool)
                    chunk = chunks[k]
                    plan = plans[chunk.recording]
                    for frames, batch in zip(chunk.batches, batches, strict=True):
                        store_batch(store, plan, frames, batch)
                        done_frames += len(frames)
                        if progress is not None:
                            progress(done_frames, total)
                    remaining[chunk.recording] -= 1
                    finish_ready()
                    if submitted < len(chunks):
                        submit()
            finally:
                for a in actors_all:
                    ray.kill(a)
        return summaries
    finally:
        for src in sources:
            src.close()


def _decoders(ray: ModuleType, n: int) -> list[Any]:
    cls = ray.remote(num_cpus=DECODE_CPUS, max_restarts=MAX_RETRIES, max_task_retries=MAX_RETRIES)(
        DecodeActor
    )
    return [cls.remote() for _ in range(n)]


def _actor_pool(
    ray: ModuleType, ckpt: Path, sha256: str, workers: int, threads: int | None
) -> tuple[Any, list[Any]]:
    from ray.util import ActorPool

    cls = ray.remote(num_cpus=ACTOR_CPUS, max_restarts=MAX_RETRIES, max_task_retries=MAX_RETRIES)(
        ScoreActor
    )
    actors = [cls.remote(str(Path(ckpt).resolve()), int(threads or 1)) for _ in range(workers)]
    try:
        for sha in (get(ray, a.checkpoint_sha256.remote()) for a in actors):
            if sha != sha256:
                raise InputError(
                    "a worker's node holds another file at this path (sha256 "
                    f"{sha[:12]}..., here {sha256[:12]}...): put the checkpoint on storage "
                    "every node sees",
                    path=ckpt,
                )
    except BaseException:
        for a in actors:
            ray.kill(a)
        raise
    return ActorPool(actors), actors


def _next_result(ray: ModuleType, pool: Any) -> tuple[int, list[Any]]:
    """The next finished chunk (errors as :func:`runtime.ray_errors` makes them)."""
    with ray_errors(ray):
        return pool.get_next_unordered()
