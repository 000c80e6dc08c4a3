"""Typed /labels and /pred/frame records: round trips, validation, and the reader's use of them."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from inspector.errors import RecordingError
from inspector.geometry.transforms import R_from_ypr, se3
from inspector.recording import SequenceReader, SequenceWriter
from inspector.recording.records import CameraLabel, Detection, FrameLabel, PredictionFrame

from .helpers import frame_images, tiny_rig

SAMPLE = "recordings/sample.mcap"
SAMPLE_PRED = "recordings/sample.pred-ssdaf-stereo3d.mcap"

finite = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)
maybe = st.one_of(st.none(), finite)


@st.composite
def camera_labels(draw) -> dict:
    box = draw(st.one_of(st.none(), st.lists(finite, min_size=4, max_size=4)))
    m = draw(st.integers(0, 4))
    return {
        "tip_uv": draw(st.lists(maybe, min_size=2, max_size=2)),
        "tip_z": draw(finite),
        "tip_in_image": draw(st.booleans()),
        "cube_uv": draw(st.lists(st.lists(maybe, min_size=2, max_size=2), min_size=8, max_size=8)),
        "cube_valid": draw(st.lists(st.booleans(), min_size=8, max_size=8)),
        "box_xyxy": box,
        "box_valid": box is not None,
        "box_clipped": draw(st.booleans()),
        "box_outside_circle": draw(st.booleans()),
        "keypoints_uvz": draw(
            st.lists(st.lists(maybe, min_size=3, max_size=3), min_size=4, max_size=4)
        ),
        "markers_uv": draw(
            st.lists(st.lists(maybe, min_size=2, max_size=2), min_size=m, max_size=m)
        ),
        "markers_valid": draw(st.lists(st.booleans(), min_size=m, max_size=m)),
    }


def _T(yaw: float, t: list[float]) -> list[float]:
    return se3(R_from_ypr(yaw, 0.2, -0.1), t).reshape(16).tolist()


@st.composite
def label_records(draw) -> dict:
    reasons = draw(st.lists(st.sampled_from(["out_of_range", "vicon_lost", "reinit"]), max_size=3))
    return {
        "frame_index": draw(st.integers(0, 10**6)),
        "timestamp_ns": draw(st.integers(0, 2**62)),
        "vicon_timestamp_ns": draw(st.integers(0, 2**62)),
        "kept": not reasons,
        "reasons": reasons,
        "T_cam0_tip": _T(draw(st.floats(-3, 3)), draw(st.lists(finite, min_size=3, max_size=3))),
        "T_vicon_cam0": _T(0.3, [1.0, 2.0, 3.0]),
        "q_cam0_tip_xyzw": [0.0, 0.0, 0.0, 1.0],
        "ypr_cam0_tip_rad": [0.1, 0.2, 0.3],
        "cams": [draw(camera_labels()), draw(camera_labels())],
    }


def _canon(obj: dict) -> str:
    return json.dumps(obj, sort_keys=True)


@settings(max_examples=60, deadline=None)
@given(label_records())
def test_label_round_trip(rec: dict) -> None:
    lab = FrameLabel.from_json(rec)
    back = lab.to_json()
    again = FrameLabel.from_json(json.loads(json.dumps(back)))
    assert _canon(again.to_json()) == _canon(back)
    for c in range(2):
        want = np.array([np.nan if v is None else v for v in rec["cams"][c]["tip_uv"]])
        np.testing.assert_array_equal(lab.cams[c].tip_uv, want)
    assert lab.kept == rec["kept"] and list(lab.reasons) == rec["reasons"]


@st.composite
def detections(draw) -> dict:
    fields = {}
    for c in draw(st.sets(st.sampled_from([0, 1]))):
        fields[f"tip_uv{c}"] = draw(st.lists(finite, min_size=2, max_size=2))
        fields[f"tip_z{c}"] = draw(finite)
    if draw(st.booleans()):
        fields["bin"] = draw(st.integers(0, 20))
    return {
        "score": draw(st.floats(0, 1)),
        "box_xyxy": draw(st.one_of(st.none(), st.lists(finite, min_size=4, max_size=4))),
        "anchor_index": draw(st.one_of(st.none(), st.integers(0, 3000))),
        "anchor_xyxy": draw(st.one_of(st.none(), st.lists(finite, min_size=4, max_size=4))),
        "fields": fields,
        "tip_cam0_xyz": draw(st.one_of(st.none(), st.lists(finite, min_size=3, max_size=3))),
        "q_cam0_tip_xyzw": None,
        "ypr_cam0_tip": None,
    }


@settings(max_examples=60, deadline=None)
@given(st.lists(detections(), max_size=4), st.integers(0, 10**6), st.integers(0, 2**62))
def test_prediction_round_trip(dets: list[dict], index: int, ts: int) -> None:
    rec = {"frame_index": index, "timestamp_ns": ts, "detections": dets}
    pred = PredictionFrame.from_json(rec)
    scores = [d.score for d in pred.detections]
    assert scores == sorted(scores, reverse=True)
    back = pred.to_json()
    assert _canon(PredictionFrame.from_json(back).to_json()) == _canon(back)
    assert back["score"] == (scores[0] if scores else 0.0)
    if dets:
        top = back["detections"][0]
        assert back["tip_uv0"] == top["fields"].get("tip_uv0")
        assert back["tip_cam0_xyz"] == top["tip_cam0_xyz"]


def test_the_committed_sample_reads_back_byte_for_byte() -> None:
    """The records' JSON is the writer's layout exactly (labels by the labeller, predictions by
    `inspector predict`)."""
    with SequenceReader(SAMPLE) as r:
        raw = [o for _, o in r.json_messages("/labels")]
        labels = list(r.labels())
    assert len(labels) == len(raw) == 60
    assert [_canon(lab.to_json()) for lab in labels] == [_canon(o) for o in raw]
    with SequenceReader(SAMPLE_PRED) as p:
        raw = [o for _, o in p.json_messages("/pred/frame")]
        preds = list(p.predictions())
    assert [_canon(x.to_json()) for x in preds] == [_canon(o) for o in raw]
    assert preds[0].best is not None and set(preds[0].best.tip_uv) == {0, 1}


def _good_label() -> dict:
    cam = {"tip_uv": [10.0, 20.0], "tip_z": 0.4, "box_xyxy": [1.0, 2.0, 3.0, 4.0]}
    return {
        "frame_index": 5,
        "timestamp_ns": 1000,
        "kept": True,
        "reasons": [],
        "T_cam0_tip": _T(0.1, [0.0, 0.0, 0.4]),
        "cams": [cam, dict(cam)],
    }


@pytest.mark.parametrize(
    ("edit", "field", "expect"),
    [
        (lambda r: r.pop("T_cam0_tip"), "T_cam0_tip", "missing"),
        (lambda r: r.update(T_cam0_tip=[1.0] * 16), "T_cam0_tip", "rigid"),
        (lambda r: r["T_cam0_tip"].__setitem__(3, float("nan")), "T_cam0_tip[3]", "finite"),
        (lambda r: r["cams"][1].update(tip_z=float("inf")), "cams[1].tip_z", "finite"),
        (lambda r: r["cams"][0].update(tip_uv=[1.0, float("nan")]), "cams[0].tip_uv[1]", "finite"),
        (lambda r: r["cams"][0].update(box_xyxy=[1, 2, None, 4]), "cams[0].box_xyxy[2]", "null"),
        (lambda r: r["cams"][0].update(tip_uv="12,3"), "cams[0].tip_uv", "list"),
        (lambda r: r.update(kept="yes"), "kept", "true or false"),
        (lambda r: r.update(frame_index=-1), "frame_index", ">= 0"),
        (lambda r: r.update(cams=[r["cams"][0]]), "cams", "2 cameras"),
        (lambda r: r.update(reasons="reinit"), "reasons", "list of strings"),
    ],
)
def test_malformed_labels_name_the_field(edit, field: str, expect: str) -> None:
    rec = _good_label()
    edit(rec)
    with pytest.raises(RecordingError, match=expect) as info:
        FrameLabel.from_json(rec, path="seq.mcap")
    assert info.value.field == field
    assert str(info.value).startswith("seq.mcap, topic /labels")


def test_nan_in_a_file_is_refused_by_the_reader(tmp_path) -> None:
    """Python's json reads the token NaN: a file holding one must not give a number back."""
    rig = tiny_rig()
    path = tmp_path / "nan.mcap"
    rec = _good_label()
    with SequenceWriter(path, kind="labelled", rig=rig) as w:
        w.write_images(0, 1000, *frame_images(0))
        w.write_json("/labels", 1000, rec)
    # Patch the payload in place: the writer itself refuses NaN (allow_nan=False).
    data = path.read_bytes()
    needle = b'"tip_z":0.4'
    assert data.count(needle) == 2
    path.write_bytes(data.replace(needle, b'"tip_z":NaN', 1))
    # Patched in place, the chunk fails its CRC; past that check, the value itself is refused.
    with SequenceReader(path) as r:
        with pytest.raises(RecordingError, match="CRC does not match") as info:
            list(r.labels())
    assert info.value.topic == "/labels"
    with SequenceReader(path, verify_crc=False) as r:
        with pytest.raises(RecordingError, match="finite") as info:
            list(r.labels())
    assert info.value.frame == 5 and info.value.field == "cams[0].tip_z"


def test_reader_random_access_and_missing_topic(tmp_path) -> None:
    with SequenceReader(SAMPLE) as r:
        ts = int(r.timestamps_ns[7])
        lab = r.label_at(ts)
        assert lab is not None and lab.frame_index == 7
        assert r.label_at(ts + 1) is None
    with SequenceReader(SAMPLE_PRED) as p:
        with pytest.raises(RecordingError, match="no labels"):
            list(p.labels())
        assert p.label_at(ts) is None
        pred = p.prediction_at(ts)
        assert pred is not None and pred.frame_index == 7


def test_records_build_from_arrays() -> None:
    cam = CameraLabel(tip_uv=np.array([1.0, np.nan]), tip_z=0.5)
    assert not cam.has_tip
    out = cam.to_json()
    assert out["tip_uv"] == [1.0, None] and "markers_uv" not in out
    det = Detection(score=0.5, tip_uv={1: np.array([3.0, 4.0])}, other_fields={"bin": 3})
    assert det.fields_json() == {"tip_uv1": [3.0, 4.0], "bin": 3}
    with pytest.raises(RecordingError, match="probability"):
        PredictionFrame.from_json(
            {"frame_index": 0, "timestamp_ns": 0, "detections": [{"score": 2}]}
        )
