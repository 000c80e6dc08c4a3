"""The stereo-tip component (SSD-AF-StereoTri) and the ray-relative orientation bins."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from inspector.geometry.rig import default_rig
from inspector.geometry.transforms import R_from_ypr, rotation_angle, ypr_from_R
from model.fields import LiftContext
from model.inference import lift_detection
from model.orientation import R_ray_cam, RayAxisBinCoder, ray_ypr
from model.ssd import SSDAFOutput
from model.stereo_tip import StereoTipCoder
from model.variants import build

RIG = default_rig().scaled(320, 240)


def _exact_output(parts, anchor: int, p_cam0: np.ndarray, *, r_reg=None, log_scales=(0, 0, 0)):
    """Raw outputs whose best box is ``anchor``, encoding the exact projections of ``p_cam0``."""
    proj = RIG.project_both(p_cam0[None])
    assert proj.valid0[0] and proj.valid1[0]
    a = parts.model.anchors[anchor : anchor + 1].double()
    r = float(np.linalg.norm(p_cam0)) if r_reg is None else r_reg
    targets = {
        "tip_uv": torch.tensor(np.stack([proj.uv0, proj.uv1], 1)),
        "tip_range": torch.tensor([[r, 0.0]]),
    }
    comp = parts.components[0]
    enc = comp.encode(targets, a)
    enc[0, 5:8] = torch.tensor(log_scales, dtype=enc.dtype)
    n = parts.model.anchors.shape[0]
    fields = torch.zeros(1, n, parts.field_coder.num_fields, dtype=torch.float64)
    fields[0, anchor, : comp.size] = enc[0]
    cls = torch.full((1, n, 1), -20.0)
    cls[0, anchor] = 20.0
    bbox = torch.zeros(1, n, 4)
    return SSDAFOutput(bbox, cls, fields)


@pytest.mark.parametrize("p", [[0.05, 0.12, 0.35], [-0.2, 0.25, 0.5], [0.3, -0.05, 0.25]])
def test_post_processing_triangulates_an_exact_pair_to_a_micrometre(p):
    parts = build("stereo-tri")
    p = np.array(p)
    # The regressed range is 30 % off but claims a huge uncertainty: triangulation decides.
    out = _exact_output(parts, 2000, p, r_reg=1.3 * np.linalg.norm(p), log_scales=(0, -6, 4))
    det = parts.postprocess(out, parts.model.anchors, top_k=1)[0]
    lifted = lift_detection(parts, det, 0, RIG)
    assert lifted.tip_flag == "" and lifted.tip_valid
    np.testing.assert_allclose(lifted.tip_cam0_xyz, p, atol=1e-6)
    d = lifted.extras["depth"]
    assert d["source"] == "fused" and d["weight_triangulated"] > 0.999
    np.testing.assert_allclose(d["range_triangulated_m"], np.linalg.norm(p), atol=1e-6)
    # The per-camera tips and their z agree with the 3D tip.
    np.testing.assert_allclose(lifted.tip_z[0], p[2], atol=1e-6)
    p1 = RIG.T_cam1_cam0[:3, :3] @ p + RIG.T_cam1_cam0[:3, 3]
    np.testing.assert_allclose(lifted.tip_z[1], p1[2], atol=1e-6)


def test_fusion_weighs_the_two_depths_by_their_uncertainties():
    parts = build("stereo-tri")
    p = np.array([0.05, 0.1, 0.4])
    r = float(np.linalg.norm(p))
    # An uncertain stereo shift against a confident regressed range: the regressed one wins.
    out = _exact_output(parts, 2000, p, r_reg=r + 0.02, log_scales=(0, 3, -6))
    det = parts.postprocess(out, parts.model.anchors, top_k=1)[0]
    fused = lift_detection(parts, det, 0, RIG)
    assert fused.extras["depth"]["weight_triangulated"] < 0.01
    np.testing.assert_allclose(np.linalg.norm(fused.tip_cam0_xyz), r + 0.02, atol=1e-3)
    tri = lift_detection(parts, det, 0, LiftContext(RIG, depth_mode="triangulated"))
    np.testing.assert_allclose(tri.tip_cam0_xyz, p, atol=1e-6)
    reg = lift_detection(parts, det, 0, LiftContext(RIG, depth_mode="regressed"))
    np.testing.assert_allclose(np.linalg.norm(reg.tip_cam0_xyz), r + 0.02, atol=1e-6)
    d = fused.extras["depth"]
    assert d["sigma_triangulated_m"] > 10 * d["sigma_regressed_m"]


def test_a_pair_that_does_not_triangulate_falls_back_to_the_regressed_range():
    parts = build("stereo-tri")
    p = np.array([0.05, 0.1, 0.4])
    out = _exact_output(parts, 2000, p, log_scales=(0, -3, -3))
    # Make cam1's tip lie far to the right of cam0's: the rays diverge (meet behind the rig).
    out.field_regression[0, 2000, 2] += 40.0
    det = parts.postprocess(out, parts.model.anchors, top_k=1)[0]
    lifted = lift_detection(parts, det, 0, RIG)
    assert lifted.extras["depth"]["source"] == "regressed"
    np.testing.assert_allclose(lifted.tip_cam0_xyz, p, atol=1e-6)


@settings(max_examples=50, deadline=None)
@given(
    st.floats(20, 300),
    st.floats(20, 220),
    st.floats(-60, 5),
    st.floats(-5, 5),
    st.floats(0.1, 1.2),
    st.floats(10, 200),
    st.floats(10, 200),
)
def test_stereo_tip_coder_round_trip(u, v, du, dv, r, aw, ah):
    coder = StereoTipCoder("s", 8, "smooth_l1")
    anchors = torch.tensor([[160.0, 120.0, aw, ah]], dtype=torch.float64)
    t = {
        "tip_uv": torch.tensor([[[u, v], [u + du, v + dv]]], dtype=torch.float64),
        "tip_range": torch.tensor([[r, 0.0]], dtype=torch.float64),
    }
    dec = coder.decode(coder.encode(t, anchors), anchors)
    torch.testing.assert_close(dec["tip_uv0"], t["tip_uv"][:, 0])
    torch.testing.assert_close(dec["tip_uv1"], t["tip_uv"][:, 1])
    torch.testing.assert_close(dec["tip_range0"], t["tip_range"][:, 0])


def test_the_scale_fields_learn_the_size_of_the_residuals():
    coder = StereoTipCoder("s", 8, "smooth_l1")
    target = torch.zeros(64, 8)
    pred = torch.zeros(64, 8)
    pred[:, :5] = 0.3 * torch.randn(64, 5, generator=torch.Generator().manual_seed(0))
    known = torch.ones(64, 8, dtype=torch.bool)
    losses = []
    for s in (-6.0, math.log(0.3 * math.sqrt(2 / math.pi)), 3.0):
        pred[:, 5:] = s
        losses.append(float(coder.field_loss(pred, target, known)))
    # The likelihood is best near the residuals' mean absolute size.
    assert losses[1] < losses[0] and losses[1] < losses[2]
    # Unknown targets (a tip not seen by cam1) contribute nothing.
    known[:, 2:4] = False
    pred[:, 2:4] = 100.0
    assert float(coder.field_loss(pred, target, known)) < 1e3


def test_ray_frame_takes_the_bearing_to_the_optical_axis():
    rng = np.random.default_rng(0)
    b = rng.normal(size=(50, 3))
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    R = R_ray_cam(b)
    np.testing.assert_allclose(
        np.einsum("nij,nj->ni", R, b), np.tile([0, 0, 1.0], (50, 1)), atol=1e-12
    )
    np.testing.assert_allclose(
        R @ np.transpose(R, (0, 2, 1)), np.tile(np.eye(3), (50, 1, 1)), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(R_ray_cam([0, 0, 1.0]), np.eye(3), atol=1e-15)


@settings(max_examples=60, deadline=None)
@given(st.floats(-3.1, 3.1), st.floats(-1.3, 1.3), st.floats(-3.1, 3.1))
def test_ray_bins_decode_the_angles_exactly_from_their_target_bumps(yaw, pitch, roll):
    coder = RayAxisBinCoder("r", 60, "bce", bins=20)
    ypr = torch.tensor([[[yaw, pitch, roll], [0, 0, 0]]], dtype=torch.float64)
    t = coder.encode({"ypr_ray": ypr}, torch.zeros(1, 4)).clamp(1e-9, 1 - 1e-9)
    dec = coder.decode(torch.logit(t), torch.zeros(1, 4))
    err = (dec["ypr_ray0"][0] - ypr[0, 0] + math.pi) % (2 * math.pi) - math.pi
    assert float(err.abs().max()) < 1e-6


def test_ray_relative_orientation_lifts_back_to_the_camera_frame():
    parts = build("stereo-tri-raybinned")
    p = np.array([0.25, 0.15, 0.3])  # far from the optical axis: the ray frame matters
    R_cam_tip = R_from_ypr(2.5, 0.3, -1.0)
    out = _exact_output(parts, 2000, p, log_scales=(0, -6, 4))
    bins = parts.components[1]
    ypr_ray = torch.tensor([[ray_ypr(R_cam_tip, p).tolist(), [0, 0, 0]]], dtype=torch.float64)
    t = bins.encode({"ypr_ray": ypr_ray}, torch.zeros(1, 4)).clamp(1e-9, 1 - 1e-9)
    out.field_regression[0, 2000, 8:] = torch.logit(t[0])
    det = parts.postprocess(out, parts.model.anchors, top_k=1)[0]
    lifted = lift_detection(parts, det, 0, RIG)
    assert rotation_angle(lifted.R_cam0_tip, R_cam_tip) < 1e-5
    np.testing.assert_allclose(lifted.ypr, np.array(ypr_from_R(R_cam_tip)), atol=1e-5)
