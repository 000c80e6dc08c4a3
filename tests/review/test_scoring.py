"""Scoring on an in-memory source with a deterministic predictor (the model is a collaborator)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from inspector.errors import RecordingError
from inspector.recording.records import FrameLabel
from inspector.review.calibration import FEATURES, SUBSETS, Calibration, SubsetModel
from inspector.review.scoring import (
    PredictionBatch,
    TipPredictor,
    label_arrays,
    score_recording,
)
from inspector.review.sources import RecordingSource
from inspector.review.store import ReviewStore, ScoreDetail

from .recordings import BlobModel, write_labelled

FRAME_NS = 33_333_333


def label_dicts(n: int, *, drop: tuple[int, ...] = ()) -> list[dict]:
    """``/labels`` messages as the writer puts them (no camera sees the tip)."""
    out = []
    for i in range(n):
        T = np.eye(4)
        T[:3, 3] = [0.05 * np.sin(i / 10), 0.1, 0.45 + 0.001 * i]
        out.append(
            {
                "frame_index": i,
                "timestamp_ns": 5_000 + FRAME_NS * i,
                "kept": i not in drop,
                "reasons": [] if i not in drop else ["vicon_lost"],
                "T_cam0_tip": T.ravel().tolist(),
                "T_vicon_cam0": np.eye(4).ravel().tolist(),
                "cams": [{"tip_uv": None, "tip_z": None}, {"tip_uv": None, "tip_z": None}],
            }
        )
    return out


def make_labels(n: int, *, drop: tuple[int, ...] = ()) -> list[FrameLabel]:
    return [FrameLabel.from_json(d) for d in label_dicts(n, drop=drop)]


class ArraySource:
    """A recording held in memory: images encode their frame index in pixel (0, 0)."""

    def __init__(self, path: Path, n: int, *, drop: tuple[int, ...] = ()) -> None:
        self.path = path
        self.sequence_id = f"seq-{path.stem}"
        self._labels = make_labels(n, drop=drop)
        self.decoded: list[int] = []
        path.write_bytes(b"in-memory recording")

    def labels(self) -> list[FrameLabel]:
        return self._labels

    def images(self, frame_indices):
        self.decoded.extend(frame_indices)
        img = np.zeros((len(frame_indices), 2, 4, 4), np.uint8)
        img[:, 0, 0, 0] = np.asarray(frame_indices) % 256
        return img

    def triangulate(self, uv0, uv1):
        raise AssertionError("no 2D labels in this source")


def rule3_calibration() -> Calibration:
    """The paper's rule 3 as a calibration: probability 0.5 at a 30 mm 3D error, near 1 above
    it; the queue mechanics below are tested with it (the fitted one weighs more evidence)."""
    w = 30.0
    models = {}
    for name, sources in SUBSETS.items():
        feats = [f.name for f in FEATURES if f.source in sources]
        weights = [w if f == "tip_error" else 0.0 for f in feats]
        models[name] = SubsetModel(tuple(feats), tuple(weights), -w * np.log(2.0), 0.5)
    return Calibration(30.0, models)


RULE3 = rule3_calibration()


class OffsetModel:
    """Predicts the label plus a planted offset on chosen frames."""

    name = "offset-model"

    def __init__(
        self, labels: list[FrameLabel], bad: dict[int, float], sha: str = "a" * 64
    ) -> None:
        self.checkpoint_sha256 = sha
        self.tip = {lab.frame_index: lab.tip_cam0 for lab in labels}
        self.bad = bad
        self.calls = 0

    def __call__(self, images):
        self.calls += 1
        out = []
        for img in images:
            i = int(img[0, 0, 0])
            out.append(self.tip[i] + [self.bad.get(i, 0.0), 0, 0])
        return np.array(out)


def test_predictor_protocol() -> None:
    assert isinstance(OffsetModel(make_labels(1), {}), TipPredictor)


def test_score_queues_stretches_and_resumes(tmp_path: Path) -> None:
    src = ArraySource(tmp_path / "a.mcap", 100, drop=(50,))
    bad = {10: 0.05, 11: 0.06, 12: 0.04, 70: 0.1, 30: 0.02}
    model = OffsetModel(src.labels(), bad)
    with ReviewStore(tmp_path / "r.sqlite", create=True) as store:
        ticks: list[int] = []
        summary = score_recording(
            store, src, model, batch_size=8, progress=ticks.append, calibration=RULE3
        )
        assert summary.kept == 99 and summary.predicted == 99 and sum(ticks) == 99
        items = sorted(store.items(status="open"), key=lambda i: i.frame_start)
        assert [(i.frame_start, i.frame_end) for i in items] == [(10, 12), (70, 70)]
        assert items[0].rules == ("stretch", "tip_error") and items[0].error_mm == pytest.approx(60)
        assert items[1].priority > items[0].priority  # 100 mm outranks 60 mm
        # a second run predicts nothing again
        src.decoded.clear()
        again = score_recording(store, src, model, batch_size=8, calibration=RULE3)
        assert again.predicted == 0 and again.resumed == 99 and src.decoded == []
        assert again.added == 0 and again.updated == 2


def test_interrupted_scoring_resumes(tmp_path: Path) -> None:
    src = ArraySource(tmp_path / "a.mcap", 64)
    model = OffsetModel(src.labels(), {40: 0.1})

    class Dies(OffsetModel):
        def __call__(self, images):
            if self.calls == 3:
                raise KeyboardInterrupt
            return super().__call__(images)

    with ReviewStore(tmp_path / "r.sqlite", create=True) as store:
        with pytest.raises(KeyboardInterrupt):
            score_recording(
                store, src, Dies(src.labels(), {40: 0.1}), batch_size=8, calibration=RULE3
            )
        rec = store.recording(src.sequence_id)
        mid = store.model_id(model.name, model.checkpoint_sha256)
        assert store.scored_frames(rec.id, mid) == set(range(24))  # 3 committed batches
        out = score_recording(store, src, model, batch_size=8, calibration=RULE3)
        assert out.resumed == 24 and out.predicted == 40
        assert [(i.frame_start, i.frame_end) for i in store.items()] == [(40, 40)]


def test_rescore_with_new_model_keeps_decisions(tmp_path: Path) -> None:
    src = ArraySource(tmp_path / "a.mcap", 60)
    with ReviewStore(tmp_path / "r.sqlite", create=True) as store:
        score_recording(
            store, src, OffsetModel(src.labels(), {5: 0.1, 6: 0.1, 40: 0.1}), calibration=RULE3
        )
        first = store.claim_next("alice", "t")
        assert (first.frame_start, first.frame_end) in {(5, 6), (40, 40)}
        store.decide(first.id, "alice", "invalid", token="t")
        # the new model still disagrees on 5-6 and 40 (and on 20), a decided stretch is not re-asked
        new = OffsetModel(src.labels(), {5: 0.1, 6: 0.1, 20: 0.2, 40: 0.1}, sha="b" * 64)
        out = score_recording(store, src, new, calibration=RULE3)
        assert out.added == 1
        ranges = {(i.frame_start, i.frame_end): i.status for i in store.items()}
        assert ranges[(first.frame_start, first.frame_end)] == "decided"
        assert ranges[(20, 20)] == "open"
        assert len(store.decisions()) == 1


def test_bad_labels_are_named(tmp_path: Path) -> None:
    labels = label_dicts(3)
    del labels[1]["T_cam0_tip"]
    with pytest.raises(RecordingError, match=r"topic /labels, frame 1.*T_cam0_tip"):
        [FrameLabel.from_json(d, path=tmp_path / "x.mcap") for d in labels]
    good = make_labels(3)
    with pytest.raises(RecordingError, match="increasing frame order"):
        label_arrays([good[1], good[0], good[2]], path=tmp_path / "x.mcap")


class BoxModel(OffsetModel):
    """OffsetModel that also reports a score, a box per camera and an orientation."""

    name = "box-model"

    def __call__(self, images):
        tips = super().__call__(images)
        n = len(tips)
        boxes = np.zeros((n, 2, 4))
        for k, img in enumerate(images):
            i = float(img[0, 0, 0])
            boxes[k, 0] = [i, 2 * i, i + 30, 2 * i + 40]
            boxes[k, 1] = [i - 20, 2 * i, i + 10, 2 * i + 40]
        q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        q[::2] = np.nan  # even frames: orientation unknown
        return PredictionBatch(tips, np.full(n, 0.75), boxes, q)


def test_scoring_stores_boxes_score_and_orientation(tmp_path: Path) -> None:
    src = ArraySource(tmp_path / "a.mcap", 12)
    with ReviewStore(tmp_path / "r.sqlite", create=True) as store:
        score_recording(store, src, BoxModel(src.labels(), {3: 0.1}), batch_size=5)
        rec = store.recordings()[0]
        mid = store.model_id("box-model", "a" * 64)
        d3 = store.score_detail(rec.id, mid, 3)
        assert d3 == ScoreDetail(
            score=0.75,
            box_xyxy=((3.0, 6.0, 33.0, 46.0), (-17.0, 6.0, 13.0, 46.0)),
            q_cam0_tip_wxyz=(1.0, 0.0, 0.0, 0.0),
        )
        assert store.score_detail(rec.id, mid, 4).q_cam0_tip_wxyz is None
        # a tip-only predictor (a plain (B, 3) array) stores no box, score or orientation
        score_recording(store, src, OffsetModel(src.labels(), {}, sha="c" * 64))
        mid2 = store.model_id("offset-model", "c" * 64)
        assert store.score_detail(rec.id, mid2, 3) == ScoreDetail()


def test_malformed_prediction_batch_is_named(tmp_path: Path) -> None:
    src = ArraySource(tmp_path / "a.mcap", 4)

    class Bad(OffsetModel):
        def __call__(self, images):
            tips = super().__call__(images)
            return PredictionBatch(tips, np.zeros(len(tips)), np.zeros((len(tips), 4)), tips)

    with ReviewStore(tmp_path / "r.sqlite", create=True) as store:
        with pytest.raises(RecordingError, match=r"box \(4, 2, 4\)"):
            score_recording(store, src, Bad(src.labels(), {}))
        assert store.scored_frames(store.recordings()[0].id, 1) == set()  # nothing half-written


class SplitModel(OffsetModel):
    """An OffsetModel that splits preprocessing (recording its thread) from inference."""

    def __init__(self, *a, **k) -> None:
        super().__init__(*a, **k)
        self.prep_threads: set[str] = set()

    def preprocess(self, images):
        import threading

        self.prep_threads.add(threading.current_thread().name)
        return images.astype(np.float32)

    def infer(self, x):
        return OffsetModel.__call__(self, x.astype(np.uint8))


def test_preprocessing_runs_on_the_decode_thread(tmp_path: Path) -> None:
    src = ArraySource(tmp_path / "a.mcap", 40)
    model = SplitModel(src.labels(), {5: 0.08})
    with ReviewStore(tmp_path / "r.sqlite", create=True) as store:
        s = score_recording(store, src, model, batch_size=8, calibration=RULE3)
        assert s.predicted == 40 and model.calls == 5
        assert model.prep_threads == {"score-decode"}
        assert [(i.frame_start, i.frame_end) for i in store.items(status="open")] == [(5, 5)]


def test_rescoring_keeps_decisions_and_the_evidence_is_replaced(tmp_path: Path) -> None:
    from inspector.review.calibration import Calibration

    rec = tmp_path / "seq.mcap"
    write_labelled(rec, 30, label_offsets_m={12: 0.08, 20: 0.12, 21: 0.12})
    cal = Calibration.load()
    src = RecordingSource(rec)
    try:
        with ReviewStore(tmp_path / "review.sqlite", create=True) as store:
            score_recording(store, src, None, calibration=cal, min_probability=0.0)
            (first,) = [i for i in store.items(status="open") if i.frame_start <= 12 <= i.frame_end]
            store.decide(first.id, "alice", "invalid", note="label off the hand")
            before = store.evidence(first.recording_id)
            # Scored again, now with a model: the decision stands, its frames are not re-queued.
            score_recording(store, src, BlobModel(src.rig), calibration=cal, min_probability=0.0)
            after = store.evidence(first.recording_id)
            assert store.item(first.id).status == "decided"
            (d,) = store.decisions(item_id=first.id)
            assert (d.reviewer, d.verdict, d.note) == ("alice", "invalid", "label off the hand")
            for i in store.items(status="open"):
                assert i.frame_end < first.frame_start or i.frame_start > first.frame_end
            assert before is not None and after is not None
            assert set(before.subset) == {"none"} and set(after.subset) == {"model"}
            assert np.isfinite(after.evidence.model_mahalanobis).sum() > 20
    finally:
        src.close()
