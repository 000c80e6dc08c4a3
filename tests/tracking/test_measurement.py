"""A detection as a measurement: ray-frame covariance, stereo-fused depth, box offsets."""

from __future__ import annotations

import numpy as np
import pytest

from inspector.geometry.rig import default_rig
from inspector.geometry.transforms import R_from_rotvec, se3, se3_apply
from inspector.labelling.cube import HAND_CUBE_TIP, boxes_from_corners, project_points
from inspector.tracking import Candidate, TrackerParams, measurements, ray_covariance
from inspector.tracking.box import box_offsets, measured_offsets

RIG = default_rig().scaled(320, 240)
P = np.array([0.05, 0.08, 0.45])


def test_ray_covariance_is_narrow_across_and_long_along_the_line_of_sight() -> None:
    C = ray_covariance(P, 0.004, 0.03)
    w, V = np.linalg.eigh(C)
    np.testing.assert_allclose(w, [0.004**2, 0.004**2, 0.03**2], rtol=1e-9)
    b = P / np.linalg.norm(P)
    assert abs(abs(V[:, 2] @ b) - 1.0) < 1e-12  # the long axis is the ray


def _candidate(p_net: np.ndarray, p_true: np.ndarray, *, uv1_shift: float = 0.0) -> Candidate:
    uv0, _ = RIG.cam0.project(p_net)
    uv1, _ = RIG.cam1.project(se3_apply(RIG.T_cam1_cam0, p_true[None])[0])
    return Candidate(0, 0.9, p_net, tip_uv0=uv0, tip_uv1=uv1 + [uv1_shift, 0.0])


def test_the_stereo_depth_pulls_a_wrong_network_depth_towards_the_truth() -> None:
    b = P / np.linalg.norm(P)
    p_net = P + 0.04 * b  # the network's depth 40 mm long, pixels right
    params = TrackerParams(depth_m=0.03, depth_per_m=0.0, stereo_per_m2=0.08)
    fused, net, stereo = measurements([_candidate(p_net, P)], params, RIG)
    assert (fused.depth, net.depth, stereo.depth) == ("fused", "network", "stereo")
    np.testing.assert_allclose(net.z, p_net)
    assert np.linalg.norm(stereo.z - P) < 2e-3  # triangulated from exact pixels
    # Inverse-variance weights: s_net = 30 mm, s_st = 0.08 * 0.455^2 = 16.6 mm.
    s_st = 0.08 * np.linalg.norm(p_net) ** 2
    w = (1 / 0.03**2) / (1 / 0.03**2 + 1 / s_st**2)
    d_expect = w * np.linalg.norm(p_net) + (1 - w) * (stereo.z @ b)
    assert fused.z @ b == pytest.approx(d_expect, abs=1e-9)
    sig = np.sqrt(np.linalg.eigvalsh(fused.R)[-1])
    assert sig == pytest.approx(1 / np.sqrt(1 / 0.03**2 + 1 / s_st**2), rel=1e-6)


def test_no_stereo_depth_without_rig_cam1_pixel_or_when_the_rays_miss() -> None:
    params = TrackerParams()
    c = _candidate(P, P)
    assert [m.depth for m in measurements([c], params, None)] == ["network"]
    mono = Candidate(0, 0.9, P, tip_uv0=c.tip_uv0)
    assert [m.depth for m in measurements([mono], params, RIG)] == ["network"]
    off = _candidate(P, P, uv1_shift=0.0)
    off = Candidate(0, 0.9, P, tip_uv0=off.tip_uv0, tip_uv1=off.tip_uv1 + [0.0, 25.0])
    assert [m.depth for m in measurements([off], params, RIG)] == ["network"]
    assert [m.depth for m in measurements([c], params.replace(stereo_per_m2=0.0), RIG)] == [
        "network"
    ]


def _box(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    proj = project_points(RIG.cam0, se3(R, p)[None], HAND_CUBE_TIP)
    return boxes_from_corners(RIG.cam0, proj).xyxy[0]


def test_box_offsets_match_the_labellers_box_and_their_jacobian() -> None:
    R = R_from_rotvec([1.2, 0.3, -0.2])
    bo = box_offsets(RIG.cam0, R, P)
    uv, _ = RIG.cam0.project(P)
    np.testing.assert_allclose(bo.h, _box(R, P) - np.concatenate([uv, uv]), atol=1e-9)
    eps = 1e-6
    for i in range(3):
        d = np.zeros(3)
        d[i] = eps
        num = (box_offsets(RIG.cam0, R_from_rotvec(d) @ R, P).h - bo.h) / eps
        np.testing.assert_allclose(bo.J[:, i], num, atol=0.05 * np.abs(bo.J).max())
    z = measured_offsets(RIG.cam0, _box(R, P), uv)
    np.testing.assert_allclose(z, bo.h, atol=1e-9)
    # A box touching the border is no measurement.
    assert measured_offsets(RIG.cam0, np.array([0.0, 10.0, 50.0, 60.0]), uv) is None


def test_the_box_tells_the_heading_about_the_vertical() -> None:
    """The hand cube reaches back towards the wrist: turning the controller about the vertical
    moves the box around the tip pixel by several pixels (the positions see this worst)."""
    # Pointing away from the camera (tip -z along cam0 +z), top face up (tip y = cam0 -y).
    R = np.diag([1.0, -1.0, -1.0])
    up = np.array([0.0, -1.0, 0.0])  # cam0's y points down
    h0 = box_offsets(RIG.cam0, R, P).h
    moved = [
        np.abs(box_offsets(RIG.cam0, R_from_rotvec(np.radians(d) * up) @ R, P).h - h0).sum()
        for d in (15, 45, 90)
    ]
    assert moved[0] > 3.0 and moved[0] < moved[1] < moved[2]  # pixels, summed over 4 edges
