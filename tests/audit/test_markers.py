from __future__ import annotations

import numpy as np
import pytest

from inspector.audit.markers import detect_blob, frame_markers
from inspector.errors import RecordingError
from inspector.recording.records import FrameLabel


def _label(uvs0, uvs1, z=0.5, *, frame_index=7):
    cams = [
        {"markers_uv": uvs0, "tip_z": z, "markers_valid": [True] * len(uvs0)},
        {"markers_uv": uvs1, "tip_z": z},
    ]
    return _record(frame_index, cams)


def _record(frame_index, cams):
    return FrameLabel.from_json(
        {
            "frame_index": frame_index,
            "timestamp_ns": 0,
            "kept": True,
            "reasons": [],
            "T_cam0_tip": np.eye(4).reshape(16).tolist(),
            "cams": cams,
        }
    )


def test_truth_visibility_and_projected_radius():
    label = _label([[100, 100], [700, 100]], [[90, 100], [200, 200]])
    truth = {
        "markers": [{"visible0": True, "visible1": False}, {"visible0": True, "visible1": True}]
    }
    ms = frame_markers(
        label,
        truth=truth,
        images=None,
        focal_px=[200.0, 250.0],
        image_size=(640, 480),
        marker_radius_m=0.005,
    )
    vis = {(m.cam, m.index): m.visible for m in ms}
    # Marker 1 in cam0 is "visible" in the truth but projects outside the image: not counted.
    assert vis == {(0, 0): True, (0, 1): False, (1, 0): False, (1, 1): True}
    assert {m.source for m in ms} == {"truth"}
    assert ms[0].radius_px == pytest.approx(200.0 * 0.005 / 0.5)
    assert ms[2].radius_px == pytest.approx(250.0 * 0.005 / 0.5)


def test_detected_visibility_from_bright_blobs():
    img = np.full((480, 640), 50, np.uint8)
    img[99:102, 99:102] = 250  # a marker blob at (100, 100)
    assert detect_blob(img, (101.5, 100.0)) and not detect_blob(img, (300, 300))
    label = _label([[101, 101], [300, 300]], [[0, 0], [1, 1]])
    ms = frame_markers(
        label,
        truth=None,
        images={0: img, 1: img},
        focal_px=[200, 200],
        image_size=(640, 480),
        cams=(0,),
    )
    assert [m.visible for m in ms] == [True, False] and ms[0].source == "detected"
    ms = frame_markers(
        label,
        truth=None,
        images=None,
        focal_px=[200, 200],
        image_size=(640, 480),
        policy="all",
        cams=(0,),
    )
    assert [m.visible for m in ms] == [True, True]


def test_bad_labels():
    with pytest.raises(RecordingError, match="markers_uv"):
        frame_markers(
            _record(3, [{}, {}]),
            truth=None,
            images=None,
            focal_px=[1, 1],
            image_size=(640, 480),
            cams=(0,),
        )
    with pytest.raises(RecordingError, match="2 in /labels"):
        frame_markers(
            _label([[1, 1], [2, 2]], []),
            truth={"markers": [{}]},
            images=None,
            focal_px=[1, 1],
            image_size=(640, 480),
            cams=(0,),
        )
    with pytest.raises(RecordingError, match="no /truth/frame"):
        frame_markers(
            _label([], []),
            truth=None,
            images=None,
            focal_px=[1, 1],
            image_size=(640, 480),
            policy="truth",
        )
