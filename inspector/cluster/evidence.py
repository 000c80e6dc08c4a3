"""``inspector score --ray --pred FILES`` and ``score --ray --no-model``: scoring without a
network to run.

Without a network the work of scoring is reading each recording (its labels, IMU streams and,
with ``--pred``, its predictions file) and computing every kept frame's evidence; the driver
remains the only writer of the review database. Per recording, in the order given:

1. the driver registers the recording (and the predictions' model) and finds the frames left
   to score (``scoring.plan_recording``: an interrupted run resumes);
2. ``--pred``: a task checks the predictions file against the recording and reads the
   stored predictions of those frames, in the local command's batches
   (``StoredPredictions.predict_frames``); the driver commits each batch
   (``scoring.store_batch``);
3. a task computes the evidence (``scoring.evidence_of``) from the recording and the model's
   tips as the database now holds them (``scoring.stored_tips``);
4. the driver stores the evidence and updates the queue (``scoring.queue_evidence``), one
   recording after the other in the order given, so the queue's items are made in the local
   command's order.

The numbers are the local command's: the same functions on the same inputs. Tasks whose worker
dies are re-run (``max_retries``); a batch is committed once per result, keyed by (recording,
model, frame), so a re-run task neither loses nor doubles a score.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from inspector.review.calibration import Calibration
from inspector.review.evidence_set import EvidenceSet
from inspector.review.rules import RuleConfig
from inspector.review.scoring import (
    LabelArrays,
    PredictionBatch,
    RecordingEvidence,
    ScoreSummary,
    ScoringPlan,
    check_batch_output,
    evidence_of,
    plan_recording,
    queue_evidence,
    register_recording,
    store_batch,
    stored_tips,
)
from inspector.review.sources import RecordingSource
from inspector.review.store import ReviewStore
from inspector.review.stored import StoredPredictions

from .runtime import MAX_RETRIES, get

#: Seconds between the driver's checks of its tasks (and of Ctrl-C).
POLL_S = 0.5


def predictions_task(
    pred_path: str, recording: str, batches: Sequence[Sequence[int]]
) -> list[PredictionBatch]:
    """In a task: the stored predictions of ``batches`` (frame indices) of ``recording``."""
    predictor = StoredPredictions([pred_path])
    src = RecordingSource(recording)
    try:
        predictor.bind_source(src)
        return [
            check_batch_output(predictor.predict_frames(b), len(b), Path(recording))
            for b in batches
        ]
    finally:
        src.close()


def evidence_task(
    recording: str,
    arrays: LabelArrays,
    tip_pred_m: NDArray[np.float64] | None,
    config: RuleConfig,
) -> EvidenceSet:
    """In a task: every kept frame's evidence (``scoring.evidence_of``)."""
    src = RecordingSource(recording)
    try:
        return evidence_of(src, arrays, tip_pred_m, config)
    finally:
        src.close()


def score_without_network_on_ray(
    ray: ModuleType,
    store: ReviewStore,
    recordings: Sequence[Path],
    predictor: StoredPredictions | None,
    *,
    config: RuleConfig | None = None,
    batch_size: int = 16,
    required_verdicts: int = 1,
    calibration: Calibration | None = None,
    min_probability: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    on_summary: Callable[[Path, ScoreSummary], None] | None = None,
) -> list[ScoreSummary]:
    """Scores ``recordings`` with stored predictions (``--pred``) or none (``--no-model``).

    Args:
        predictor: the predictions files (every recording's sequence must have one:
            ``StoredPredictions.require``), or None for ``--no-model``.
        progress: ``progress(done, total)`` kept frames whose evidence is computed.
        on_summary: called per recording, in order, once its queue is updated.

    Raises:
        InputError, RecordingError: as the local command (a predictions file that does not
            belong to its recording, a recording without labels...).
    """
    config = config or RuleConfig()
    pred_of = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(predictions_task)
    evidence = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(evidence_task)
    sources = [RecordingSource(p) for p in recordings]
    try:
        # 1. Register every recording (and the model), find the frames left to score.
        plans: list[ScoringPlan | None] = []
        registered: list[tuple[int, LabelArrays]] = []
        for src in sources:
            if predictor is None:
                rec_id, arrays, _ = register_recording(store, src)
                plans.append(None)
            else:
                predictor.require(src.sequence_id, src.path)
                plan = plan_recording(store, src, predictor)
                rec_id, arrays = plan.recording_id, plan.arrays
                plans.append(plan)
            registered.append((rec_id, arrays))
        total = sum(len(arrays.frame_index) for _, arrays in registered)
        done = 0
        if progress is not None:
            progress(0, total)

        def model_id(k: int) -> int | None:
            plan = plans[k]
            return None if plan is None else plan.model_id

        def submit_evidence(k: int) -> Any:
            rec_id, arrays = registered[k]
            tips = stored_tips(store, rec_id, model_id(k), arrays)
            return evidence.remote(str(sources[k].path), arrays, tips, config)

        # 2. Predictions read (and checked against their recording, as the local command
        # does also with nothing left to score); without a model, straight to the evidence.
        pending: dict[Any, tuple[str, int]] = {}
        for k, plan in enumerate(plans):
            if plan is not None:
                assert predictor is not None
                batches = plan.batches(batch_size)
                pred_path = str(predictor.paths[sources[k].sequence_id])
                pending[pred_of.remote(pred_path, str(sources[k].path), batches)] = ("pred", k)
            else:
                pending[submit_evidence(k)] = ("evidence", k)
        # 3. Results in any order; the queue updated in recording order (4.).
        evidences: dict[int, EvidenceSet] = {}
        summaries: list[ScoreSummary] = []
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=POLL_S)
            for ref in ready:
                kind, k = pending.pop(ref)
                value = get(ray, ref)
                if kind == "pred":
                    plan = plans[k]
                    assert plan is not None
                    for frames, batch in zip(plan.batches(batch_size), value, strict=True):
                        store_batch(store, plan, frames, batch)
                    pending[submit_evidence(k)] = ("evidence", k)
                else:
                    evidences[k] = value
                    done += len(registered[k][1].frame_index)
                    if progress is not None:
                        progress(done, total)
            while len(summaries) in evidences:
                k = len(summaries)
                plan = plans[k]
                rec_id, arrays = registered[k]
                prep = RecordingEvidence(
                    rec_id,
                    model_id(k),
                    arrays,
                    evidences.pop(k),
                    predicted=0 if plan is None else len(plan.todo),
                    resumed=0 if plan is None else plan.resumed,
                )
                s = queue_evidence(
                    store,
                    sources[k],
                    prep,
                    config=config,
                    calibration=calibration,
                    min_probability=min_probability,
                    required_verdicts=required_verdicts,
                )
                summaries.append(s)
                if on_summary is not None:
                    on_summary(Path(sources[k].path), s)
        return summaries
    finally:
        for src in sources:
            src.close()
