"""Predictions files (``inspector predict``, ``inspector track``) as a scoring predictor.

``inspector score RECS --pred FILES`` scores recordings with predictions already made, instead
of running a checkpoint: a track (``REC.track-NAME.mcap``) is queued and reviewed like any
model. Each file is matched to its recording by ``prediction.sequence_id`` (and checked with
``inspector.recording.pairing``); a frame's prediction is its best detection: the tip
(``tip_cam0_xyz``), score, cam0 box and orientation. The cam1 box is the cam0 box moved by the
tip's shift between the two images (as ``predictor.CheckpointPredictor`` does).

All files must be of one model (``prediction.model``); the stored model identity combines its
name, the source checkpoint's sha256 and, for tracks, the tracker's parameters, so a track made
with other settings is another model in the review database.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from inspector.errors import InputError
from inspector.geometry.conventions import q_wxyz_from_q_xyzw
from inspector.recording import SequenceReader
from inspector.recording.pairing import check_predictions_for, predictions_by_sequence
from inspector.recording.records import PredictionFrame

from .scoring import PredictionBatch, ScoringSource

__all__ = ["StoredPredictions"]


class StoredPredictions:
    """Predictions files as a ``TipPredictor`` with ``predict_frames`` (no images needed).

    Args:
        paths: predictions files, one per recording to score (any order).

    Raises:
        InputError: a file is not a predictions file, or the files are of different models or
            two are for one sequence.
    """

    def __init__(self, paths: Sequence[str | Path]) -> None:
        index = predictions_by_sequence(paths, field="--pred", action="score")
        self.paths: dict[str, Path] = {sid: info.path for sid, info in index.items()}
        meta0 = next(iter(index.values())).metadata if index else {}
        self.name = str(meta0.get("model") or "predictions")
        identity = {
            "model": self.name,
            "checkpoint_sha256": meta0.get("checkpoint_sha256"),
            "tracker": (meta0.get("tracker") or {}).get("params"),
        }
        self.checkpoint_sha256 = hashlib.sha256(
            json.dumps(identity, sort_keys=True).encode()
        ).hexdigest()
        self._by_frame: dict[int, PredictionFrame] = {}

    def require(self, sequence_id: str, recording: str | Path) -> None:
        """Refuses (``InputError``) a recording whose sequence no file predicts."""
        if sequence_id not in self.paths:
            raise InputError(
                f"no --pred file for sequence {sequence_id}; pass the predictions file made for "
                "this recording",
                path=recording,
            )

    def bind_source(self, source: ScoringSource) -> StoredPredictions:
        """Loads the predictions of ``source``'s sequence (``InputError`` when none was given
        or the file does not belong to it)."""
        self.require(source.sequence_id, source.path)
        path = self.paths[source.sequence_id]
        with SequenceReader(source.path) as seq, SequenceReader(path) as pred:
            check_predictions_for(pred, seq, seq.timestamps_ns)
            self._by_frame = {p.frame_index: p for p in pred.predictions()}
        return self

    def predict_frames(self, frame_indices: Sequence[int]) -> PredictionBatch:
        """The stored best detection of each frame (NaN rows where none)."""
        n = len(frame_indices)
        tip = np.full((n, 3), np.nan)
        score = np.full(n, np.nan)
        box = np.full((n, 2, 4), np.nan)
        q = np.full((n, 4), np.nan)
        for k, f in enumerate(frame_indices):
            p = self._by_frame.get(int(f))
            d = p.best if p is not None else None
            if d is None:
                continue
            score[k] = d.score
            if d.tip_cam0_xyz is not None:
                tip[k] = d.tip_cam0_xyz
            if d.box_xyxy is not None:
                box[k, 0] = d.box_xyxy
                shift = self._cam1_shift(d.tip_uv)
                if shift is not None:
                    box[k, 1] = d.box_xyxy + np.concatenate([shift, shift])
            if d.q_cam0_tip_xyzw is not None:
                q[k] = q_wxyz_from_q_xyzw(d.q_cam0_tip_xyzw)
        return PredictionBatch(tip, score, box, q)

    @staticmethod
    def _cam1_shift(tip_uv: Mapping[int, NDArray[np.float64]]) -> NDArray[np.float64] | None:
        if 0 in tip_uv and 1 in tip_uv:
            return np.asarray(tip_uv[1], np.float64) - np.asarray(tip_uv[0], np.float64)
        return None

    def __call__(self, images: NDArray[np.uint8]) -> PredictionBatch:
        raise TypeError("stored predictions are read by frame: use predict_frames")
