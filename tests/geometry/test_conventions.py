from __future__ import annotations

import json

import numpy as np
import pytest
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from hypothesis import given, settings
from viser import transforms as vtf

from inspector.geometry import (
    CameraModelError,
    FisheyeCamera,
    PinholeCamera,
    T_from_foxglove_pose,
    T_from_list,
    T_from_rerun,
    T_from_viser,
    T_to_list,
    camera_from_foxglove_calibration,
    default_camera,
    foxglove_calibration_from_camera,
    foxglove_pose_from_T,
    q_wxyz_from_q_xyzw,
    q_xyzw_from_q_wxyz,
    q_xyzw_from_R,
    rerun_from_T,
    se3,
    viser_from_T,
)

from .strategies import quaternions_xyzw, transforms

FAST = settings(max_examples=30, deadline=None)


@FAST
@given(quaternions_xyzw())
def test_quaternion_reorder_round_trip(q_xyzw):
    q_wxyz = q_wxyz_from_q_xyzw(q_xyzw)
    assert q_wxyz[0] == q_xyzw[3]
    np.testing.assert_array_equal(q_xyzw_from_q_wxyz(q_wxyz), q_xyzw)


def test_quaternion_reorder_batched_and_checked():
    q = np.arange(24.0).reshape(2, 3, 4)
    np.testing.assert_array_equal(q_xyzw_from_q_wxyz(q_wxyz_from_q_xyzw(q)), q)
    with pytest.raises(ValueError, match="q_xyzw"):
        q_wxyz_from_q_xyzw(np.zeros(3))


@FAST
@given(transforms())
def test_viser_round_trip_and_agreement_with_viser(T):
    wxyz, position = viser_from_T(T)
    np.testing.assert_allclose(T_from_viser(wxyz, position), T, atol=1e-12)
    # viser's own SO3 reads our wxyz as the same rotation.
    np.testing.assert_allclose(vtf.SO3(wxyz).as_matrix(), T[:3, :3], atol=1e-12)
    np.testing.assert_allclose(position, T[:3, 3])


@FAST
@given(transforms())
def test_rerun_round_trip(T):
    translation, q_xyzw = rerun_from_T(T)
    np.testing.assert_allclose(q_xyzw, q_xyzw_from_R(T[:3, :3]))
    np.testing.assert_allclose(T_from_rerun(translation, q_xyzw), T, atol=1e-12)


@FAST
@given(transforms())
def test_foxglove_pose_json_and_protobuf(T):
    d = foxglove_pose_from_T(T)
    d = json.loads(json.dumps(d))
    np.testing.assert_allclose(T_from_foxglove_pose(d), T, atol=1e-12)
    msg = Pose(position=Vector3(**d["position"]), orientation=Quaternion(**d["orientation"]))
    np.testing.assert_allclose(T_from_foxglove_pose(msg), T, atol=1e-12)


def test_foxglove_pose_missing_field():
    with pytest.raises(ValueError, match="orientation"):
        T_from_foxglove_pose({"position": {"x": 0, "y": 0, "z": 0}})
    with pytest.raises(ValueError, match="'w'"):
        T_from_foxglove_pose(
            {"position": {"x": 0, "y": 0, "z": 0}, "orientation": {"x": 0, "y": 0, "z": 0}}
        )


@FAST
@given(transforms())
def test_list_round_trip_is_row_major(T):
    values = T_to_list(T)
    assert len(values) == 16 and all(isinstance(v, float) for v in values)
    assert values[3] == T[0, 3] and values[12:] == [0.0, 0.0, 0.0, 1.0]
    np.testing.assert_array_equal(T_from_list(json.loads(json.dumps(values))), T)


@pytest.mark.parametrize(
    ("values", "match"),
    [
        ([1.0] * 15, "16 numbers"),
        (["a"] * 16, "16 numbers"),
        ([float("nan")] + [0.0] * 15, "non-finite"),
        (T_to_list(se3(np.eye(3), [1, 2, 3]))[:12] + [0.0, 0.0, 1.0, 1.0], "last row"),
        (T_to_list(se3(2 * np.eye(3), [1, 2, 3])), "rotation"),
        (T_to_list(se3(-np.eye(3), [1, 2, 3])), "rotation"),
    ],
)
def test_list_bad_input_names_the_field(values, match):
    with pytest.raises(ValueError, match=match) as info:
        T_from_list(values, name="T_headset_cam0")
    assert "T_headset_cam0" in str(info.value)


# --- Foxglove CameraCalibration --------------------------------------------------------------


def test_foxglove_calibration_round_trip_through_protobuf():
    cam = default_camera()
    fields = foxglove_calibration_from_camera(cam, frame_id="cam0")
    assert fields["distortion_model"] == "kannala_brandt"
    assert fields["D"] == list(cam.k) and fields["K"][0] == cam.fx and fields["K"][5] == cam.cy
    assert fields["P"][:3] == [cam.fx, 0.0, cam.cx] and fields["P"][3] == 0.0
    msg = CameraCalibration.FromString(CameraCalibration(**fields).SerializeToString())
    assert msg.frame_id == "cam0"
    assert camera_from_foxglove_calibration(msg, theta_max=cam.theta_max) == cam
    assert camera_from_foxglove_calibration(fields, theta_max=cam.theta_max) == cam

    pin = PinholeCamera(320, 240, 200.0, 200.0, 159.5, 119.5)
    pin_fields = foxglove_calibration_from_camera(pin, frame_id="rect0")
    assert pin_fields["D"] == [] and camera_from_foxglove_calibration(pin_fields) == pin


def test_foxglove_calibration_bad_input():
    cam = default_camera()
    # A 6-coefficient camera carries all six (as the recordings do; Foxglove reads four).
    six = FisheyeCamera(640, 480, cam.fx, cam.fy, cam.cx, cam.cy, (*cam.k, 1e-4, 0.0), 1.7)
    six_fields = foxglove_calibration_from_camera(six, frame_id="cam0")
    assert len(six_fields["D"]) == 6
    assert camera_from_foxglove_calibration(six_fields, theta_max=1.7) == six
    fields = foxglove_calibration_from_camera(cam, frame_id="cam0")
    with pytest.raises(CameraModelError, match="theta_max"):
        camera_from_foxglove_calibration(fields)
    for key, value, field in [
        ("K", [1.0] * 8, "K"),
        ("D", [0.1, 0.2], "D"),
        ("distortion_model", "rational_polynomial", "distortion_model"),
    ]:
        bad = {**fields, key: value}
        with pytest.raises(CameraModelError) as info:
            camera_from_foxglove_calibration(bad, theta_max=1.7)
        assert info.value.field == field
    missing = {k: v for k, v in fields.items() if k != "width"}
    with pytest.raises(CameraModelError, match="missing") as info:
        camera_from_foxglove_calibration(missing, theta_max=1.7)
    assert info.value.field == "width"
