"""Score labelled recordings with a model and fill the review queue.

Streaming and resumable: the kept frames of one recording are decoded (and, for a predictor with
``preprocess`` / ``infer``, resized into network inputs) in batches on a background thread while
the model predicts the previous batch; each batch's predictions are committed to the
review database (``frame_scores``) before the next one starts, so an interrupted run resumes at
the first frame that model has not scored. When every frame is scored, each kept frame's evidence
(:mod:`inspector.review.evidence`: controller IMU, temporal consistency, the model's
disagreement, the rules of :mod:`inspector.review.rules`) and its calibrated label-error
probability (:mod:`inspector.review.calibration`) are stored (``frame_evidence``), and
:meth:`ReviewStore.sync_items` makes the queue the frames at or above the threshold, likeliest
first; frames a reviewer already decided are not queued again, so re-scoring with a new model adds
and updates items and never loses a decision. Without a model (``predictor=None``) only the
model-free evidence counts.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, cast, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from inspector.errors import RecordingError
from inspector.recording.records import FrameLabel

from .calibration import Calibration
from .evidence_set import EvidenceSet, compute_evidence
from .probability_queue import probability_stretches
from .rules import RuleConfig
from .store import ReviewStore, ScoreDetail

if TYPE_CHECKING:
    from inspector.tracking.inputs import ImuSeries

log = logging.getLogger(__name__)


@runtime_checkable
class TipPredictor(Protocol):
    """What scoring needs from a model: stereo image pairs in, 3D tip in cam0 out.

    Attributes:
        name: model / variant name stored with every score.
        checkpoint_sha256: identifies the weights; a new checkpoint is a new model.
    """

    name: str
    checkpoint_sha256: str

    def __call__(self, images: NDArray[np.uint8]) -> NDArray[np.float64] | PredictionBatch:
        """images: (B, 2, H, W) uint8 (cam0, cam1). Returns (B, 3) float64 metres in cam0, NaN
        rows where the model found no controller, or a :class:`PredictionBatch` that also holds
        the predicted box, score and orientation (stored so the review page can draw them).

        A predictor may also offer ``preprocess(images) -> inputs`` and ``infer(inputs)`` with
        ``infer(preprocess(x)) == self(x)``; scoring then preprocesses on its decode thread. A
        predictor of stored predictions (``stored.StoredPredictions``) offers
        ``bind_source(source)`` and ``predict_frames(frame_indices)`` instead: no image is
        decoded."""
        ...


@dataclass(frozen=True)
class PredictionBatch:
    """A batch of predictions with what the review page draws besides the tip.

    Attributes:
        tip_cam0_m: (B, 3) float64 predicted tip in cam0, metres (NaN rows: no detection).
        score: (B,) float64 top detection's class probability (NaN: none).
        box_xyxy: (B, 2, 4) float64 predicted box per camera (cam0, cam1), ``x0, y0, x1, y1``
            in the recording's pixels, pixel-centre convention (NaN: none in that camera).
        q_cam0_tip_wxyz: (B, 4) float64 predicted orientation of the tip in cam0 (NaN rows:
            the variant predicts position only).
    """

    tip_cam0_m: NDArray[np.float64]
    score: NDArray[np.float64]
    box_xyxy: NDArray[np.float64]
    q_cam0_tip_wxyz: NDArray[np.float64]

    @classmethod
    def tips_only(cls, tip_cam0_m: NDArray[np.floating]) -> PredictionBatch:
        tip = np.asarray(tip_cam0_m, dtype=np.float64).reshape(-1, 3)
        b = len(tip)
        return cls(tip, np.full(b, np.nan), np.full((b, 2, 4), np.nan), np.full((b, 4), np.nan))

    def __len__(self) -> int:
        return len(self.tip_cam0_m)

    def detail(self, k: int) -> ScoreDetail:
        """Row ``k`` as stored in ``frame_scores`` (NaN becomes None)."""

        def four(a: NDArray) -> tuple[float, float, float, float] | None:
            if not np.isfinite(a).all():
                return None
            v0, v1, v2, v3 = (float(v) for v in a)
            return v0, v1, v2, v3

        s = float(self.score[k])
        return ScoreDetail(
            score=s if np.isfinite(s) else None,
            box_xyxy=(four(self.box_xyxy[k, 0]), four(self.box_xyxy[k, 1])),
            q_cam0_tip_wxyz=four(self.q_cam0_tip_wxyz[k]),
        )


def as_prediction_batch(out: NDArray | PredictionBatch, n: int, path: Path) -> PredictionBatch:
    """A predictor's output as a :class:`PredictionBatch` of ``n`` rows (RecordingError if not)."""
    batch = out if isinstance(out, PredictionBatch) else PredictionBatch.tips_only(out)
    shapes = (
        batch.tip_cam0_m.shape,
        batch.score.shape,
        batch.box_xyxy.shape,
        batch.q_cam0_tip_wxyz.shape,
    )
    if shapes != ((n, 3), (n,), (n, 2, 4), (n, 4)):
        raise RecordingError(
            f"the model returned predictions of shapes {shapes} for {n} frames (expected "
            f"tip ({n}, 3), score ({n},), box ({n}, 2, 4), q ({n}, 4))",
            path=path,
        )
    return batch


@dataclass(frozen=True)
class LabelArrays:
    """The labels of a recording's kept frames as arrays (what the rules consume).

    Attributes:
        frame_index: (N,) int64.
        timestamps_ns: (N,) int64, camera clock.
        tip_cam0_m: (N, 3) float64, labelled tip in cam0, metres.
        T_vicon_tip: (N, 4, 4) float64, labelled tip in the Vicon frame (NaN if unknown).
        T_vicon_cam0: (N, 4, 4) float64, the headset's cam0 in the Vicon frame (NaN if unknown).
        tip_triangulated_m: (N, 3) float64, the two 2D tip labels triangulated with the rig in
            cam0 (NaN where the tip is outside either image or no rig is given).
    """

    frame_index: NDArray[np.int64]
    timestamps_ns: NDArray[np.int64]
    tip_cam0_m: NDArray[np.float64]
    T_vicon_tip: NDArray[np.float64]
    tip_triangulated_m: NDArray[np.float64]
    T_vicon_cam0: NDArray[np.float64] | None = None


def label_arrays(
    labels: Sequence[FrameLabel],
    *,
    triangulate: Callable[[NDArray, NDArray], NDArray] | None = None,
    path: str | Path | None = None,
) -> LabelArrays:
    """Arrays of the kept frames from ``/labels`` messages (see recordings/README.md).

    Args:
        labels: the ``/labels`` records in frame order (validated by ``FrameLabel.from_json``).
        triangulate: ``rig.triangulate(uv0 (N,2), uv1 (N,2)) -> (N,3)`` metres in cam0.
    """
    kept = [lab for lab in labels if lab.kept]
    n = len(kept)
    fi = np.empty(n, np.int64)
    ts = np.empty(n, np.int64)
    tip = np.full((n, 3), np.nan)
    Tvt = np.full((n, 4, 4), np.nan)
    Tvc = np.full((n, 4, 4), np.nan)
    uv0 = np.full((n, 2), np.nan)
    uv1 = np.full((n, 2), np.nan)
    for k, lab in enumerate(kept):
        fi[k] = lab.frame_index
        ts[k] = lab.timestamp_ns
        tip[k] = lab.tip_cam0
        if lab.T_vicon_cam0 is not None:
            Tvt[k] = lab.T_vicon_cam0 @ lab.T_cam0_tip
            Tvc[k] = lab.T_vicon_cam0
        c0, c1 = lab.cam(0), lab.cam(1)
        if c0 is not None and c1 is not None and c0.tip_in_image and c1.tip_in_image:
            uv0[k] = c0.tip_uv
            uv1[k] = c1.tip_uv
    tri = np.full((n, 3), np.nan)
    ok = np.isfinite(uv0).all(1) & np.isfinite(uv1).all(1)
    if triangulate is not None and ok.any():
        tri[ok] = np.asarray(triangulate(uv0[ok], uv1[ok]), dtype=np.float64).reshape(-1, 3)
    if n > 1 and np.any(np.diff(fi) <= 0):
        raise RecordingError("labels are not in increasing frame order", path=path, topic="/labels")
    return LabelArrays(fi, ts, tip, Tvt, tri, Tvc)


class ScoringSource(Protocol):
    """One labelled recording as scoring reads it."""

    path: Path
    sequence_id: str

    def labels(self) -> list[FrameLabel]:
        """Every ``/labels`` record, in frame order."""
        ...

    def images(self, frame_indices: Sequence[int]) -> NDArray[np.uint8]:
        """(B, 2, H, W) uint8 image pairs of those frames."""
        ...

    def triangulate(self, uv0: NDArray, uv1: NDArray) -> NDArray:
        """The rig's triangulation, (N, 2) x 2 pixels -> (N, 3) metres in cam0."""
        ...


@dataclass
class ScoreSummary:
    """What one scoring did.

    Attributes:
        subset: the evidence combination the probability came from (``imu+model``, ``imu``,
            ``model``, ``none``).
        min_probability: the threshold frames were queued at.
        missing: the evidence sources this recording lacked (``imu``, ``model``).
    """

    sequence_id: str
    kept: int
    predicted: int
    resumed: int
    added: int
    updated: int
    retired: int
    queued: int
    subset: str = "none"
    min_probability: float = 0.5
    missing: tuple[str, ...] = ()


def _prefetch(
    source: ScoringSource,
    batches: list[list[int]],
    depth: int = 2,
    prepare: Callable[[NDArray[np.uint8]], Any] | None = None,
) -> Iterator[tuple[list[int], Any]]:
    """Decode batches on a thread, ``depth`` ahead of the consumer (decoding releases the GIL).

    ``prepare`` (the predictor's ``preprocess``: resize, scale) runs on the same thread, so the
    consumer only runs the network.
    """
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def work() -> None:
        try:
            for b in batches:
                if stop.is_set():
                    return
                images = source.images(b)
                q.put((b, prepare(images) if prepare is not None else images))
        except BaseException as exc:  # handed to the consumer, re-raised there
            q.put(exc)
            return
        q.put(None)

    t = threading.Thread(target=work, name="score-decode", daemon=True)
    t.start()
    try:
        while True:
            got = q.get()
            if got is None:
                return
            if isinstance(got, BaseException):
                raise got
            yield got
    finally:
        stop.set()
        while t.is_alive():
            try:
                q.get_nowait()
            except queue.Empty:
                t.join(0.05)


@dataclass(frozen=True)
class ScoringPlan:
    """One recording registered in the review database, and the frames a model must still score.

    Attributes:
        source: the recording.
        arrays: its kept frames' labels.
        recording_id, model_id: the database's ids of the recording and of the model.
        num_labels: ``/labels`` records (kept or not).
        todo: kept frame indices this model has not scored, increasing.
        resumed: kept frames already scored (an interrupted run's).
    """

    source: ScoringSource
    arrays: LabelArrays
    recording_id: int
    model_id: int
    num_labels: int
    todo: tuple[int, ...]
    resumed: int

    def batches(self, batch_size: int) -> list[list[int]]:
        """``todo`` cut into batches of ``batch_size`` (the last one shorter): every runner, local
        or on a cluster, predicts these same batches, so its numbers are the same."""
        t = list(self.todo)
        return [t[i : i + batch_size] for i in range(0, len(t), batch_size)]


def register_recording(store: ReviewStore, source: ScoringSource) -> tuple[int, LabelArrays, int]:
    """Registers ``source`` and its kept frames: (recording id, label arrays, ``/labels`` count)."""
    labels = source.labels()
    arrays = label_arrays(labels, triangulate=source.triangulate, path=source.path)
    rec = store.add_recording(source.sequence_id, source.path, num_frames=len(labels))
    store.put_frames(rec.id, arrays.frame_index.tolist(), arrays.timestamps_ns.tolist())
    return rec.id, arrays, len(labels)


def plan_recording(
    store: ReviewStore, source: ScoringSource, predictor: TipPredictor
) -> ScoringPlan:
    """Registers ``source`` (recording, kept frames, model) and finds the frames left to score."""
    rec_id, arrays, num_labels = register_recording(store, source)
    model_id = store.model_id(predictor.name, predictor.checkpoint_sha256)
    done = store.scored_frames(rec_id, model_id)
    todo = tuple(int(f) for f in arrays.frame_index if int(f) not in done)
    return ScoringPlan(source, arrays, rec_id, model_id, num_labels, todo, len(done))


def check_batch_output(out: Any, n: int, path: Path) -> PredictionBatch:
    """A predictor's output for ``n`` frames as a :class:`PredictionBatch` (RecordingError if
    its shape is wrong)."""
    if not isinstance(out, PredictionBatch):
        out = np.asarray(out, dtype=np.float64).reshape(-1, 3)
        if len(out) != n:
            raise RecordingError(
                f"the model returned {len(out)} predictions for {n} frames", path=path
            )
    return as_prediction_batch(out, n, path)


def store_batch(
    store: ReviewStore, plan: ScoringPlan, frames: Sequence[int], batch: PredictionBatch
) -> None:
    """Commits one batch's predictions and 3D tip errors to ``frame_scores`` (one transaction)."""
    pos = {int(f): k for k, f in enumerate(plan.arrays.frame_index)}
    pred = batch.tip_cam0_m
    gt = plan.arrays.tip_cam0_m[[pos[int(f)] for f in frames]]
    err = np.linalg.norm(gt - pred, axis=1) * 1000.0
    store.put_scores(
        plan.recording_id,
        plan.model_id,
        [
            (
                int(f),
                None if not np.isfinite(e) else float(e),
                None if not np.isfinite(p).all() else p,
                batch.detail(k),
            )
            for k, (f, e, p) in enumerate(zip(frames, err, pred, strict=True))
        ],
    )


@dataclass(frozen=True, eq=False)
class RecordingEvidence:
    """One recording, registered in the store, with every kept frame's evidence.

    Attributes:
        recording_id, model_id: its ids in the store (model None: no model ran).
        arrays: its kept frames' labels.
        evidence: the evidence of those frames.
        predicted, resumed: frames the model predicted now / had predicted before.
    """

    recording_id: int
    model_id: int | None
    arrays: LabelArrays
    evidence: EvidenceSet
    predicted: int
    resumed: int


def recording_evidence(
    store: ReviewStore,
    source: ScoringSource,
    predictor: TipPredictor | None,
    *,
    config: RuleConfig | None = None,
    batch_size: int = 16,
    progress: Callable[[int], object] | None = None,
    on_total: Callable[[int], None] | None = None,
) -> RecordingEvidence:
    """Register the recording, predict the frames the model has not scored yet (resumable) and
    compute every kept frame's evidence (nothing is queued; ``score-calibrate`` fits on this).

    Args:
        progress: called with the number of frames just predicted (e.g. ``tqdm.update``).
        on_total: called once, before the first prediction, with the number of frames this
            run predicts (kept frames not yet scored), the total ``progress`` counts up to.
    """
    config = config or RuleConfig()
    if predictor is None:
        rec_id, arrays, _ = register_recording(store, source)
        if on_total is not None:
            on_total(0)
        return _evidence(store, source, rec_id, None, arrays, config, predicted=0, resumed=0)
    _bind(predictor, source)
    plan = plan_recording(store, source, predictor)
    if on_total is not None:
        on_total(len(plan.todo))
    _predict(store, source, predictor, plan, batch_size, progress)
    return _evidence(
        store,
        source,
        plan.recording_id,
        plan.model_id,
        plan.arrays,
        config,
        predicted=len(plan.todo),
        resumed=plan.resumed,
    )


def _evidence(
    store: ReviewStore,
    source: ScoringSource,
    recording_id: int,
    model_id: int | None,
    arrays: LabelArrays,
    config: RuleConfig,
    *,
    predicted: int,
    resumed: int,
) -> RecordingEvidence:
    """Every kept frame's evidence, with the model's stored predictions (``model_id``)."""
    pred_all = stored_tips(store, recording_id, model_id, arrays)
    ev = evidence_of(source, arrays, pred_all, config)
    return RecordingEvidence(recording_id, model_id, arrays, ev, predicted, resumed)


def stored_tips(
    store: ReviewStore, recording_id: int, model_id: int | None, arrays: LabelArrays
) -> NDArray[np.float64] | None:
    """The model's stored tips of the kept frames: (N, 3) float64, metres in cam0, NaN where
    it found none or has not scored the frame; None without a model."""
    if model_id is None:
        return None
    pos = {int(f): k for k, f in enumerate(arrays.frame_index)}
    pred_all = np.full((len(arrays.frame_index), 3), np.nan)
    for f, _err, xyz in store.scores(recording_id, model_id):
        if xyz is not None and f in pos:
            pred_all[pos[f]] = xyz
    return pred_all


def evidence_of(
    source: ScoringSource,
    arrays: LabelArrays,
    tip_pred_m: NDArray[np.float64] | None,
    config: RuleConfig,
) -> EvidenceSet:
    """Every kept frame's evidence from the recording (its IMU streams, rig) and the model's
    tips (:func:`stored_tips`; None: model-free). Reads no database: runs on any worker."""
    imu_of = getattr(source, "imu", None)
    imu = cast("ImuSeries | None", imu_of() if callable(imu_of) else None)
    head_of = getattr(source, "imu_headset", None)
    imu_head = cast("ImuSeries | None", head_of() if callable(head_of) else None)
    rig = getattr(source, "rig", None)
    return compute_evidence(
        arrays.frame_index,
        arrays.timestamps_ns,
        tip_cam0_m=arrays.tip_cam0_m,
        T_vicon_tip=arrays.T_vicon_tip,
        tip_triangulated_m=arrays.tip_triangulated_m,
        imu=imu,
        T_vicon_cam0=arrays.T_vicon_cam0,
        imu_headset=imu_head,
        tip_pred_m=tip_pred_m,
        rig=rig if tip_pred_m is not None else None,
        stereo_threshold_mm=config.stereo_threshold_mm,
        limits=config.limits,
    )


def score_recording(
    store: ReviewStore,
    source: ScoringSource,
    predictor: TipPredictor | None,
    *,
    config: RuleConfig | None = None,
    calibration: Calibration | None = None,
    min_probability: float | None = None,
    batch_size: int = 16,
    required_verdicts: int = 1,
    progress: Callable[[int], object] | None = None,
    on_total: Callable[[int], None] | None = None,
) -> ScoreSummary:
    """Predict every kept frame not yet scored by this model, weigh the evidence, update the queue.

    Every kept frame's evidence (:func:`~.evidence_set.compute_evidence`: controller IMU,
    temporal consistency, the model's disagreement, the label rules) and its label-error
    probability (``calibration``, default the bundled one) are stored in ``frame_evidence``; the
    frames at or above ``min_probability`` (default: the calibration's operating point for the
    evidence this recording has) become the open queue, ordered by probability.

    Args:
        predictor: the model, or None (``score --no-model``): model-free evidence only.
        progress: called with the number of frames just predicted (e.g. ``tqdm.update``).
        on_total: called once, before the first prediction, with the number of frames to predict.
    """
    config = config or RuleConfig()
    prep = recording_evidence(
        store,
        source,
        predictor,
        config=config,
        batch_size=batch_size,
        progress=progress,
        on_total=on_total,
    )
    return queue_evidence(
        store,
        source,
        prep,
        config=config,
        calibration=calibration,
        min_probability=min_probability,
        required_verdicts=required_verdicts,
    )


def finish_recording(
    store: ReviewStore,
    plan: ScoringPlan,
    *,
    config: RuleConfig | None = None,
    calibration: Calibration | None = None,
    min_probability: float | None = None,
    required_verdicts: int = 1,
) -> ScoreSummary:
    """Once every kept frame of ``plan`` is scored (by any runner: ``inspector.cluster``): the
    evidence, the label-error probability and the queue, as :func:`score_recording` does."""
    config = config or RuleConfig()
    prep = _evidence(
        store,
        plan.source,
        plan.recording_id,
        plan.model_id,
        plan.arrays,
        config,
        predicted=len(plan.todo),
        resumed=plan.resumed,
    )
    return queue_evidence(
        store,
        plan.source,
        prep,
        config=config,
        calibration=calibration,
        min_probability=min_probability,
        required_verdicts=required_verdicts,
    )


def queue_evidence(
    store: ReviewStore,
    source: ScoringSource,
    prep: RecordingEvidence,
    *,
    config: RuleConfig,
    calibration: Calibration | None,
    min_probability: float | None,
    required_verdicts: int,
) -> ScoreSummary:
    """Stores the evidence and probabilities of ``prep`` and syncs the recording's queue."""
    calibration = calibration or Calibration.load()
    rec_id, model_id, arrays, ev = prep.recording_id, prep.model_id, prep.arrays, prep.evidence
    n = len(arrays.frame_index)
    fp = calibration.probability(ev)
    store.put_evidence(rec_id, model_id, ev, fp.probability, fp.subset)
    threshold = fp.min_probability if min_probability is None else float(min_probability)
    exclude = np.zeros(n, bool)
    for lo, hi in store.decided_frame_ranges(rec_id):
        exclude |= (arrays.frame_index >= lo) & (arrays.frame_index <= hi)
    stretches = probability_stretches(
        arrays.frame_index,
        arrays.timestamps_ns,
        fp.probability,
        fp.contributions,
        min_probability=threshold,
        err_mm=ev.tip_error_mm,
        join_gap=config.join_gap,
        max_stretch=config.max_stretch,
        exclude=exclude,
    )
    counts = store.sync_items(
        rec_id,
        [s.as_dict() for s in stretches],
        model_id=model_id,
        required_verdicts=required_verdicts,
    )
    missing = [] if ev.has_imu else ["imu"]
    if prep.model_id is None:
        missing.append("model")
    log.info(
        "%s: %d kept frames, %d predicted, %d queued at p >= %.3f (%s; evidence %s)",
        source.sequence_id,
        n,
        prep.predicted,
        len(stretches),
        threshold,
        counts,
        fp.subset,
    )
    return ScoreSummary(
        sequence_id=source.sequence_id,
        kept=n,
        predicted=prep.predicted,
        resumed=prep.resumed,
        queued=len(stretches),
        subset=fp.subset,
        min_probability=threshold,
        missing=tuple(missing),
        **counts,
    )


def _bind(predictor: TipPredictor, source: ScoringSource) -> None:
    """The optional capabilities TipPredictor's docstring lists, looked up by name."""
    bind, rig = getattr(predictor, "bind", None), getattr(source, "rig", None)
    if callable(bind) and rig is not None:
        bind(rig)  # models that lift pixels to 3D need the recording's rig
    if callable(getattr(predictor, "predict_frames", None)):
        bind_source = getattr(predictor, "bind_source", None)
        assert callable(bind_source), "a predictor of stored predictions has bind_source"
        bind_source(source)


def _predict(
    store: ReviewStore,
    source: ScoringSource,
    predictor: TipPredictor,
    plan: ScoringPlan,
    batch_size: int,
    progress: Callable[[int], object] | None,
) -> None:
    """Predict the plan's frames in its batches, committing each batch's scores."""
    stored = getattr(predictor, "predict_frames", None)
    batches = plan.batches(batch_size)
    # A predictor that splits preprocessing from inference gets it done on the decode thread.
    prepare = getattr(predictor, "preprocess", None)
    infer = getattr(predictor, "infer", None)
    split = callable(prepare) and callable(infer)
    pairs = (
        ((b, None) for b in batches)
        if callable(stored)
        else _prefetch(source, batches, prepare=prepare if split else None)
    )
    for frames, inputs in pairs:
        if callable(stored):
            out = stored(frames)
        else:
            assert inputs is not None, "_prefetch decodes every batch"
            out = infer(inputs) if split and callable(infer) else predictor(inputs)
        store_batch(store, plan, frames, check_batch_output(out, len(frames), source.path))
        if progress is not None:
            progress(len(frames))
