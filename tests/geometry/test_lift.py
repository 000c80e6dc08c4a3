"""The one lifting rule (inspector.geometry.lift) on constructed edge cases, and pixel rescaling."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from inspector.geometry.camera import PinholeCamera
from inspector.geometry.lift import (
    LIFT_FLAGS,
    MAX_RANGE_M,
    lift_tip,
    scale_pixels,
    unproject_range,
    unproject_uvz,
)
from inspector.geometry.rig import default_rig

CAM = default_rig().cam0


def _uv_at(theta_deg: float, azimuth_deg: float = 0.0) -> np.ndarray:
    """Pixel of a bearing at incidence ``theta_deg`` along ``azimuth_deg`` (0 = +x)."""
    t, a = np.radians(theta_deg), np.radians(azimuth_deg)
    b = np.array([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), np.cos(t)])
    uv, ok = CAM.project(b)
    assert ok
    return uv


def _flag(uv, depth, kind="z") -> str:
    return lift_tip(CAM, np.asarray(uv, float), depth, depth_kind=kind).flag_names()[0]


def test_a_tip_in_front_is_valid_and_on_its_bearing():
    p = np.array([0.05, -0.1, 0.4])
    uv, _ = CAM.project(p)
    for kind, d in (("z", p[2]), ("range", np.linalg.norm(p))):
        lifted = lift_tip(CAM, uv, d, depth_kind=kind)
        assert lifted.flag_names() == [""] and bool(lifted.valid)
        np.testing.assert_allclose(lifted.points, p, atol=1e-9)


def test_non_finite_pixels_or_depths_are_flagged_first():
    uv = _uv_at(10.0)
    assert _flag([np.nan, uv[1]], 0.4) == "non_finite"
    assert _flag(uv, np.inf) == "non_finite"
    assert _flag(uv, np.nan, "range") == "non_finite"
    # Non-finite wins over every other reason.
    assert _flag([np.inf, -5000.0], -1.0) == "non_finite"


def test_pixels_outside_the_image_circle_are_outside_the_fov():
    far = np.array([CAM.cx + 5000.0, CAM.cy])
    assert not CAM.in_image_circle(far)
    assert _flag(far, 0.4) == "outside_fov"
    assert _flag(far, 0.4, "range") == "outside_fov"


def test_behind_the_camera_and_grazing_incidence():
    assert _flag(_uv_at(20.0), -0.3) == "behind_camera"
    assert _flag(_uv_at(20.0), 0.0, "range") == "behind_camera"
    # Beyond 90 degrees (the fisheye sees up to 102): a z depth names no point.
    assert _flag(_uv_at(95.0), 0.3) == "behind_camera"
    # Grazing: 88 degrees, where P = b z / b_z amplifies a depth error 29 times.
    assert _flag(_uv_at(88.0), 0.02) == "behind_camera"
    # The same pixel with a range (well conditioned there) lifts.
    assert _flag(_uv_at(88.0), 0.5, "range") == ""
    assert _flag(_uv_at(95.0), 0.5, "range") == ""


def test_implausibly_far_tips_are_flagged():
    uv = _uv_at(30.0)
    assert _flag(uv, 0.9 * MAX_RANGE_M, "range") == ""
    assert _flag(uv, 1.1 * MAX_RANGE_M, "range") == "too_far"
    # z = 0.5 m at 85 degrees is 5.7 m away: the grazing blow-up is caught by the range.
    assert _flag(_uv_at(85.0), 0.5) == "too_far"
    pts, ok = unproject_uvz(CAM, _uv_at(85.0), 0.5)
    assert not ok and np.linalg.norm(pts) > 5.0  # still returned, but not trusted


def test_batched_flags_and_codes():
    uvs = np.stack([_uv_at(10), _uv_at(10), [CAM.cx + 5000.0, CAM.cy], _uv_at(30)])
    lifted = lift_tip(CAM, uvs, np.array([0.4, -0.4, 0.4, 5.0]))
    assert lifted.flag_names() == ["", "behind_camera", "outside_fov", "too_far"]
    assert lifted.valid.tolist() == [True, False, False, False]
    assert [LIFT_FLAGS[int(f)] for f in lifted.flags] == lifted.flag_names()


def test_works_through_any_camera_with_unproject():
    pin = PinholeCamera(320, 240, 200.0, 200.0, 159.5, 119.5)
    p = np.array([0.1, 0.05, 0.6])
    uv = np.array([200.0 * 0.1 / 0.6 + 159.5, 200.0 * 0.05 / 0.6 + 119.5])
    pts, ok = unproject_uvz(pin, uv, 0.6)
    assert ok
    np.testing.assert_allclose(pts, p, atol=1e-9)
    pts, ok = unproject_range(pin, uv, np.linalg.norm(p))
    np.testing.assert_allclose(pts, p, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(0.05, 1.0))
def test_range_lifting_inverts_projection(x, y, z):
    p = np.array([x, y, z])
    uv, ok = CAM.project(p)
    if not ok or np.linalg.norm(p) > MAX_RANGE_M:
        return
    q, valid = unproject_range(CAM, uv, np.linalg.norm(p))
    assert valid
    np.testing.assert_allclose(q, p, atol=1e-7)


def test_scale_pixels_keeps_pixel_centres():
    # The centre of the top-left 2x2 block of a 640 image is pixel (0, 0) of the 320 one.
    np.testing.assert_allclose(scale_pixels([0.5, 0.5], 0.5), [0.0, 0.0])
    np.testing.assert_allclose(scale_pixels([-0.5, 639.5], 0.5), [-0.5, 319.5])
    uv = np.array([[12.25, 100.0], [300.0, 7.5]])
    np.testing.assert_allclose(scale_pixels(scale_pixels(uv, 0.5), 2.0), uv)
    np.testing.assert_allclose(scale_pixels(uv, [0.5, 0.25])[0], [5.875, 24.625])


def test_lifting_through_a_fisheye624_camera():
    """The rule needs only ``unproject``: a real Aria SLAM camera (Fisheye624) lifts exactly."""
    import json
    from pathlib import Path

    from inspector.geometry.fisheye624 import Fisheye624Camera

    data = Path(__file__).resolve().parents[1] / "data" / "hot3d"
    line = json.loads((data / "aria_online_calibration.jsonl").read_text().splitlines()[0])
    params = next(
        c["Projection"]["Params"]
        for c in line["CameraCalibrations"]
        if c["Label"].startswith("camera-slam")
    )
    cam = Fisheye624Camera.from_params(640, 480, params)
    p = np.array([[0.1, -0.05, 0.4], [0.35, 0.1, 0.12], [-0.2, 0.2, 0.3]])
    uv, ok = cam.project(p)
    assert ok.all()
    pts, valid = unproject_range(cam, uv, np.linalg.norm(p, axis=1))
    assert valid.all()
    np.testing.assert_allclose(pts, p, atol=1e-7)
    pts, valid = unproject_uvz(cam, uv, p[:, 2])
    # 71 degrees off-axis for the second point: still forward enough for a z depth.
    assert valid.all()
    np.testing.assert_allclose(pts, p, atol=1e-7)
    far = lift_tip(cam, np.array([5000.0, 0.0]), 0.4)
    assert far.flag_names() == ["outside_fov"]
