from __future__ import annotations

import numpy as np
import pytest

from inspector.geometry import (
    StereoRig,
    default_rig,
    pinhole_view,
    se3,
    se3_apply,
    stereo_rectify,
)


def _points(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.25, 2.0, n)
    return np.stack([z * rng.uniform(-0.8, 0.8, n), z * rng.uniform(-0.6, 0.6, n), z], -1)


def _blob_image(cam, uv: np.ndarray, sigma: float = 1.5) -> np.ndarray:
    """A (H, W) uint8 image with a Gaussian blob centred at each uv."""
    v, u = np.mgrid[0 : cam.height, 0 : cam.width].astype(np.float64)
    img = np.zeros((cam.height, cam.width))
    for cu, cv in uv:
        img += np.exp(-((u - cu) ** 2 + (v - cv) ** 2) / (2 * sigma**2))
    return np.clip(img * 255.0, 0, 255).astype(np.uint8)


def _centroid(img: np.ndarray, around: np.ndarray, r: int = 6) -> np.ndarray:
    u0, v0 = np.round(around).astype(int)
    patch = img[v0 - r : v0 + r + 1, u0 - r : u0 + r + 1].astype(np.float64)
    v, u = np.mgrid[v0 - r : v0 + r + 1, u0 - r : u0 + r + 1]
    w = patch.sum()
    return np.array([(patch * u).sum() / w, (patch * v).sum() / w])


def test_rectified_frames():
    rig = default_rig()
    rect = stereo_rectify(rig)
    R = rect.R_rect0_cam0
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    # cam1's centre lies on rect0's x axis at the baseline.
    np.testing.assert_allclose(R @ rig.T_cam0_cam1[:3, 3], [rect.baseline_m, 0, 0], atol=1e-12)
    # Both views share one orientation.
    np.testing.assert_allclose(rect.R_rect1_cam1 @ rig.T_cam0_cam1[:3, :3].T, R, atol=1e-12)
    assert rect.left.pinhole == rect.right.pinhole == rect.camera
    np.testing.assert_allclose(rect.T_rect0_cam0[:3, :3], R)


def test_corresponding_points_share_a_row():
    rig = default_rig()
    rect = stereo_rectify(rig)
    p = _points(2000, 0)
    uv_l, ok_l = rect.project_cam0_points(p)
    uv_r, ok_r = rect.right.project(se3_apply(rig.T_cam1_cam0, p))
    ok = ok_l & ok_r & rect.camera.in_image(uv_l) & rect.camera.in_image(uv_r)
    assert ok.sum() > 1000
    assert np.abs(uv_l[ok, 1] - uv_r[ok, 1]).max() < 1e-6
    disparity = uv_l[ok, 0] - uv_r[ok, 0]
    assert (disparity > 0).all()
    np.testing.assert_allclose(rect.points_from_disparity(uv_l[ok], disparity), p[ok], atol=1e-9)
    z_rect = (p[ok] @ rect.R_rect0_cam0.T)[:, 2]
    np.testing.assert_allclose(rect.depth_from_disparity(disparity), z_rect, rtol=1e-9)
    assert np.isnan(rect.depth_from_disparity(np.array([0.0, -1.0]))).all()


def test_remapped_images_put_corresponding_blobs_on_one_row():
    rig = default_rig()
    rect = stereo_rectify(rig, width=320, height=240, hfov_deg=90.0)
    p = np.array([[-0.25, -0.1, 0.5], [0.15, 0.2, 0.7], [0.3, -0.15, 1.2], [0.0, 0.05, 0.35]])
    proj = rig.project_both(p)
    img0 = _blob_image(rig.cam0, proj.uv0)
    img1 = _blob_image(rig.cam1, proj.uv1)
    out0, out1 = rect.rectify(img0, img1)
    assert out0.shape == (240, 320) and out0.dtype == np.uint8
    uv_l, _ = rect.project_cam0_points(p)
    uv_r, _ = rect.right.project(se3_apply(rig.T_cam1_cam0, p))
    for a, b in zip(uv_l, uv_r, strict=True):
        c0, c1 = _centroid(out0, a), _centroid(out1, b)
        assert abs(c0[1] - c1[1]) < 0.5
        # The blob sits where the rectified projection says (so views can overlay 3D entities).
        assert np.linalg.norm(c0 - a) < 0.5 and np.linalg.norm(c1 - b) < 0.5


def test_remap_tables_are_the_fisheye_projection_of_view_rays():
    rig = default_rig()
    view = pinhole_view(rig.cam0, width=200, height=150, hfov_deg=120.0)
    assert view.map_x.dtype == np.float32 and view.map_x.shape == (150, 200)
    uv_view = np.array([[10.0, 20.0], [100.0, 75.0], [190.0, 140.0]])
    uv_fish, ok = view.view_to_fisheye(uv_view)
    assert ok.all()
    rows, cols = uv_view[:, 1].astype(int), uv_view[:, 0].astype(int)
    np.testing.assert_allclose(view.map_x[rows, cols], uv_fish[:, 0], atol=1e-3)
    np.testing.assert_allclose(view.map_y[rows, cols], uv_fish[:, 1], atol=1e-3)
    back, ok_back = view.fisheye_to_view(uv_fish)
    assert ok_back.all()
    np.testing.assert_allclose(back, uv_view, atol=1e-8)
    assert view.valid_mask.all()  # 120 deg fits inside the fisheye
    # A view wider than the sensor marks the pixels it cannot fill.
    wide = pinhole_view(rig.cam0, width=200, height=150, hfov_deg=170.0)
    assert not wide.valid_mask.all() and (wide.map_x[~wide.valid_mask] == -1).all()
    corner = rig.cam0.unproject(np.array([[-0.5, 0.0]]))[0]
    assert wide.valid_mask[75, 100] and np.isfinite(corner).all()


def test_pinhole_view_keeps_straight_lines_straight():
    rig = default_rig()
    view = pinhole_view(rig.cam0, hfov_deg=100.0)
    line = np.linspace([-0.4, -0.35, 0.5], [0.4, -0.35, 0.5], 25)
    uv, ok = view.project(line)
    assert ok.all()
    d = uv - uv[0]
    cross = d[:, 0] * d[-1, 1] - d[:, 1] * d[-1, 0]
    assert np.abs(cross / np.linalg.norm(d[-1])).max() < 1e-9
    # ...which the fisheye image bends.
    uv_f, _ = rig.cam0.project(line)
    d = uv_f - uv_f[0]
    cross = d[:, 0] * d[-1, 1] - d[:, 1] * d[-1, 0]
    assert np.abs(cross / np.linalg.norm(d[-1])).max() > 10.0  # pixels


def test_bad_inputs():
    rig = default_rig()
    view = pinhole_view(rig.cam0, width=64, height=48)
    with pytest.raises(ValueError, match="expected 480x640"):
        view.apply(np.zeros((240, 320), np.uint8))
    with pytest.raises(ValueError, match="rotation"):
        pinhole_view(rig.cam0, R_view_cam=2 * np.eye(3))
    same_place = StereoRig(rig.cam0, rig.cam1, se3(np.eye(3), np.zeros(3)))
    with pytest.raises(ValueError, match="zero baseline"):
        stereo_rectify(same_place)
