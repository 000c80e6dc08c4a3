"""The optional track fields of /pred/frame (``inspector track``): covariances and TrackInfo."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from inspector.errors import RecordingError
from inspector.recording.records import (
    TRACK_MODES,
    TRACK_MOTIONS,
    TRACK_STATUSES,
    Detection,
    PredictionFrame,
    TrackInfo,
)


def _cov(rng: np.random.Generator) -> np.ndarray:
    A = rng.normal(size=(3, 3)) * 0.01
    return A @ A.T


@st.composite
def track_frames(draw) -> PredictionFrame:
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    pose = draw(st.booleans())
    info = TrackInfo(
        status=draw(st.sampled_from(TRACK_STATUSES)),
        mode=draw(st.sampled_from(TRACK_MODES)),
        motion=draw(st.sampled_from(TRACK_MOTIONS)),
        detection_index=draw(st.one_of(st.none(), st.integers(0, 4))),
        mahalanobis_d2=draw(st.one_of(st.none(), st.floats(0, 1e3))),
        since_update_s=draw(st.one_of(st.none(), st.floats(0, 10))),
    )
    dets = ()
    if pose:
        dets = (
            Detection(
                score=draw(st.floats(0, 1)),
                box_xyxy=np.array([10.0, 20.0, 60.0, 90.0]),
                tip_uv={0: np.array([30.0, 40.0]), 1: np.array([20.0, 41.0])},
                tip_z={0: 0.4, 1: 0.41},
                tip_cam0_xyz=rng.normal(size=3),
                q_cam0_tip_xyzw=np.array([0.0, 0.0, 0.0, 1.0]),
                ypr_cam0_tip=np.zeros(3),
                tip_cov_cam0=_cov(rng),
                rot_cov_cam0=_cov(rng),
            ),
        )
    return PredictionFrame(draw(st.integers(0, 10**5)), draw(st.integers(0, 2**62)), dets, info)


@settings(max_examples=80, deadline=None)
@given(track_frames())
def test_track_records_round_trip_through_json(rec: PredictionFrame) -> None:
    wire = json.loads(json.dumps(rec.to_json(), allow_nan=False))
    back = PredictionFrame.from_json(wire)
    assert back.to_json() == rec.to_json()
    assert back.track is not None and back.track.to_json() == rec.track.to_json()
    if rec.best is not None:
        np.testing.assert_array_equal(back.best.tip_cov_cam0, rec.best.tip_cov_cam0)
        np.testing.assert_array_equal(back.best.rot_cov_cam0, rec.best.rot_cov_cam0)


def test_a_models_record_keeps_the_old_layout() -> None:
    rec = PredictionFrame(3, 100, (Detection(score=0.5, tip_cam0_xyz=np.array([0.0, 0.0, 1.0])),))
    out = rec.to_json()
    assert "track" not in out
    assert "tip_cov_cam0" not in out["detections"][0]
    assert PredictionFrame.from_json(out).track is None


def _record(**changes) -> dict:
    rec = PredictionFrame(
        7,
        100,
        (Detection(score=0.9, tip_cam0_xyz=np.zeros(3), tip_cov_cam0=np.eye(3) * 1e-4),),
        TrackInfo("updated", "causal", "imu", 0, 1.5, 0.0),
    ).to_json()
    for path, value in changes.items():
        obj = rec
        keys = path.split(".")
        for k in keys[:-1]:
            obj = obj[int(k)] if k.isdigit() else obj[k]
        obj[keys[-1]] = value
    return rec


@pytest.mark.parametrize(
    ("changes", "field", "detail"),
    [
        ({"track.status": "flying"}, "track.status", "expected one of waiting, initialised"),
        ({"track.mode": "batch"}, "track.mode", "expected one of causal, smoothed"),
        ({"track.mahalanobis_d2": "big"}, "track.mahalanobis_d2", "expected a number"),
        ({"track.detection_index": -1}, "track.detection_index", "expected an integer >= 0"),
        (
            {"detections.0.tip_cov_cam0": [[1, 2, 0], [0, 1, 0], [0, 0, 1]]},
            "detections[0].tip_cov_cam0",
            "expected a covariance (3x3, symmetric, non-negative diagonal)",
        ),
        (
            {"detections.0.rot_cov_cam0": [[-1, 0, 0], [0, 1, 0], [0, 0, 1]]},
            "detections[0].rot_cov_cam0",
            "expected a covariance",
        ),
        (
            {"detections.0.tip_cov_cam0": [[1, 0], [0, 1]]},
            "detections[0].tip_cov_cam0",
            "expected 3 rows",
        ),
    ],
)
def test_malformed_track_fields_are_refused_naming_the_field(
    changes: dict, field: str, detail: str
) -> None:
    with pytest.raises(RecordingError) as err:
        PredictionFrame.from_json(_record(**changes), path="x.track-m.mcap")
    assert err.value.field == field
    assert err.value.frame == 7
    assert detail in str(err.value)
    assert str(err.value).startswith("x.track-m.mcap, topic /pred/frame, frame 7, field")
