from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from inspector.geometry import (
    CameraModelError,
    StereoRig,
    default_rig,
    default_T_headset_cam0,
    default_T_headset_cam1,
    rotation_angle,
    se3,
    se3_apply,
    se3_inverse,
    ypr_from_R,
)

FAST = settings(max_examples=30, deadline=None)


def _hand_points(n: int, seed: int) -> np.ndarray:
    """(n, 3) points in cam0 where a hand would be: 0.2-1.0 m ahead, within +-35 deg."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.2, 1.0, n)
    x = z * np.tan(rng.uniform(-0.6, 0.6, n))
    y = z * np.tan(rng.uniform(-0.6, 0.6, n))
    return np.stack([x, y, z], -1)


def test_default_rig_geometry():
    rig = default_rig()
    assert rig.baseline_m == pytest.approx(0.10)
    c1 = rig.T_cam0_cam1[:3, 3]
    assert c1[0] > 0.099  # cam1 to the right of cam0
    axis0 = np.array([0.0, 0.0, 1.0])
    axis1 = rig.T_cam0_cam1[:3, :3] @ axis0
    between = np.degrees(np.arccos(axis0 @ axis1))
    # Toed out 1 deg each about the headset's vertical, axes pitched 20 deg down.
    expected = np.degrees(2 * np.arcsin(np.sin(np.radians(1.0)) * np.cos(np.radians(20.0))))
    assert between == pytest.approx(expected, abs=1e-9)
    assert np.degrees(rotation_angle(np.eye(3), rig.T_cam0_cam1[:3, :3])) == pytest.approx(2.0)
    assert axis1[0] > 0  # toe-out: cam1 looks a little to the right
    # Both pitched 20 deg down on a level headset; cam0 left of the headset origin.
    T_h0, T_h1 = default_T_headset_cam0(), default_T_headset_cam1()
    yaw0, pitch0, roll0 = ypr_from_R(T_h0[:3, :3])
    assert np.degrees(pitch0) == pytest.approx(-20.0) and np.degrees(yaw0) == pytest.approx(-1.0)
    assert roll0 == pytest.approx(0.0, abs=1e-12)
    assert (T_h0[:3, :3] @ axis0)[1] > 0.3  # optical axis points down (+y)
    assert T_h0[0, 3] == pytest.approx(-0.05) and T_h1[0, 3] == pytest.approx(0.05)
    np.testing.assert_allclose(se3_inverse(T_h0) @ T_h1, rig.T_cam0_cam1, atol=1e-15)
    assert rig.cam0.width == 640 and rig.cam0.height == 480


def test_default_rig_sees_the_hand_in_both_cameras():
    rig = default_rig()
    proj = rig.project_both(_hand_points(500, 1))
    assert proj.valid0.all() and proj.valid1.all()
    assert rig.cam0.in_image(proj.uv0).all() and rig.cam1.in_image(proj.uv1).all()


@FAST
@given(st.integers(0, 2**31 - 1))
def test_triangulation_recovers_exact_projections(seed):
    rig = default_rig()
    p = _hand_points(50, seed)
    proj = rig.project_both(p)
    points, residual_m = rig.triangulate(proj.uv0, proj.uv1)
    np.testing.assert_allclose(points, p, atol=1e-9)
    assert (residual_m < 1e-9).all()


def test_triangulation_beyond_90_degrees():
    rig = default_rig()
    # 95 deg from cam0's axis, to the right and slightly behind the image plane.
    p = np.array([[1.0, 0.1, -0.087]])
    proj = rig.project_both(p)
    assert proj.valid0.all() and proj.valid1.all()
    tri = rig.triangulate(proj.uv0, proj.uv1)
    np.testing.assert_allclose(tri.points, p, atol=1e-8)


def test_triangulation_with_pixel_noise():
    rig = default_rig()
    p = _hand_points(400, 2)
    proj = rig.project_both(p)
    rng = np.random.default_rng(3)
    sigma = 0.3
    tri = rig.triangulate(
        proj.uv0 + rng.normal(0, sigma, proj.uv0.shape),
        proj.uv1 + rng.normal(0, sigma, proj.uv1.shape),
    )
    assert tri.valid.all()
    err = np.linalg.norm(tri.points - p, axis=-1)
    # Depth error ~ Z^2 / (f b) * disparity noise: about 1 cm per pixel at 0.5 m.
    z = p[:, 2]
    expected = z**2 / (rig.cam0.fx * rig.baseline_m) * sigma * np.sqrt(2)
    assert np.median(err / expected) < 2.0
    assert np.median(err) < 0.01
    assert (tri.residual_m > 0).all() and np.median(tri.residual_m) < 0.005


def test_triangulation_flags_failures():
    rig = default_rig()
    p = _hand_points(3, 4)
    proj = rig.project_both(p)
    uv1 = proj.uv1.copy()
    uv1[0] = [1e5, 240.0]  # outside cam1's image circle
    uv1[1] = proj.uv0[1] + [200.0, 0.0]  # rays diverge: meet behind the cameras
    tri = rig.triangulate(proj.uv0, uv1)
    np.testing.assert_array_equal(tri.valid, [False, False, True])
    assert np.isnan(tri.points[:2]).all() and np.isnan(tri.residual_m[:2]).all()
    np.testing.assert_allclose(tri.points[2], p[2], atol=1e-9)
    with pytest.raises(ValueError, match="uv0 and uv1"):
        rig.triangulate(proj.uv0, proj.uv1[:2])


def test_project_both_matches_per_camera():
    rig = default_rig()
    p = _hand_points(10, 5)
    proj = rig.project_both(p)
    uv1, _ = rig.cam1.project(se3_apply(rig.T_cam1_cam0, p))
    np.testing.assert_allclose(proj.uv1, uv1)


def test_scaled_rig_triangulates_the_same_points():
    rig = default_rig().scaled(320, 240)
    assert rig.cam0.width == 320 and rig.cam1.height == 240
    p = _hand_points(20, 6)
    proj = rig.project_both(p)
    np.testing.assert_allclose(rig.triangulate(proj.uv0, proj.uv1).points, p, atol=1e-9)


def test_rig_dict_round_trip_through_json():
    rig = default_rig()
    d = json.loads(json.dumps(rig.to_dict()))
    assert set(d) == {"cam0", "cam1", "T_cam0_cam1"} and len(d["T_cam0_cam1"]) == 16
    back = StereoRig.from_dict(d)
    assert back == rig
    assert back != default_rig(baseline_m=0.08)
    assert not back.T_cam0_cam1.flags.writeable


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d.pop("cam1"), "cam1"),
        (lambda d: d.pop("T_cam0_cam1"), "T_cam0_cam1"),
        (lambda d: d["cam1"].pop("fx"), "cam1.fx"),
        (lambda d: d["cam0"].update(k=[1.0]), "cam0.k"),
        (lambda d: d.update(T_cam0_cam1=[0.0] * 16), "T_cam0_cam1"),
        (lambda d: d.update(T_cam0_cam1=[1.0] * 12), "T_cam0_cam1"),
    ],
)
def test_bad_rig_dict_names_the_field(mutate, field):
    d = default_rig().to_dict()
    mutate(d)
    with pytest.raises(CameraModelError) as info:
        StereoRig.from_dict(d)
    assert info.value.field == field
    assert repr(field) in str(info.value)


def test_rig_rotation_between_cameras_is_small():
    rig = default_rig(toe_out_deg=2.5)
    angle = rotation_angle(np.eye(3), rig.T_cam0_cam1[:3, :3])
    assert np.degrees(angle) == pytest.approx(5.0)
    assert StereoRig(rig.cam0, rig.cam1, se3(np.eye(3), [0.1, 0, 0])).baseline_m == 0.1


def test_rig_is_unhashable():
    """Equality compares the pose array, so a rig has no hash (as numpy arrays have none)."""
    with pytest.raises(TypeError, match="unhashable"):
        hash(default_rig())
