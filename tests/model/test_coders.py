from __future__ import annotations

import math

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from model.coders import (
    AxisBinCoder,
    BoxCoder,
    EulerCoder,
    FieldCoder,
    KeypointCoder,
    OrientationBinCoder,
    QuatCoder,
    UVZCoder,
)
from model.ops import box_iou, cxcywh_to_xyxy, nms, xyxy_to_cxcywh

coord = st.floats(0.0, 300.0, allow_nan=False)
size = st.floats(2.0, 200.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(coord, coord, size, size, coord, coord, st.floats(8.0, 200.0), st.floats(8.0, 200.0))
def test_box_coder_round_trip(x, y, w, h, ax, ay, aw, ah):
    box = torch.tensor([[x, y, x + w, y + h]], dtype=torch.float64)
    anchor = torch.tensor([[ax, ay, aw, ah]], dtype=torch.float64)
    coder = BoxCoder()
    back = coder.decode(coder.encode(box, anchor), anchor)
    torch.testing.assert_close(back, box, rtol=1e-6, atol=1e-6)


@settings(max_examples=60, deadline=None)
@given(
    coord, coord, st.floats(0.05, 2.0), coord, coord, st.floats(0.05, 2.0), coord, coord, size, size
)
def test_uvz_coder_round_trip(u0, v0, z0, u1, v1, z1, ax, ay, aw, ah):
    anchors = torch.tensor([[ax, ay, aw, ah]], dtype=torch.float64)
    targets = {
        "tip_uv": torch.tensor([[[u0, v0], [u1, v1]]], dtype=torch.float64),
        "tip_z": torch.tensor([[z0, z1]], dtype=torch.float64),
    }
    coder = FieldCoder(
        [UVZCoder("t0", 3, "smooth_l1", cam=0), UVZCoder("t1", 3, "smooth_l1", cam=1)]
    )
    out = coder.decode(coder.encode(targets, anchors), anchors)
    torch.testing.assert_close(out["tip_uv0"], targets["tip_uv"][:, 0])
    torch.testing.assert_close(out["tip_uv1"], targets["tip_uv"][:, 1])
    torch.testing.assert_close(out["tip_z0"], targets["tip_z"][:, 0])
    torch.testing.assert_close(out["tip_z1"], targets["tip_z"][:, 1])


def test_tz_targets_are_of_order_one_for_matched_boxes():
    # A box 30 px high in a 240 px input, tip 0.5 m away: t_z = 0.5 / 0.125 = 4.
    coder = UVZCoder("t0", 3, "smooth_l1", cam=0, image_height=240.0)
    anchors = torch.tensor([[100.0, 100.0, 30.0, 30.0]])
    t = coder.encode(
        {"tip_uv": torch.tensor([[[105.0, 95.0], [0, 0]]]), "tip_z": torch.tensor([[0.5, 0.5]])},
        anchors,
    )
    torch.testing.assert_close(t[0], torch.tensor([10 * 5 / 30, -10 * 5 / 30, 4.0]))


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
        lambda q: sum(x * x for x in q) > 0.1
    ),
    coord,
    coord,
    size,
    size,
)
def test_orientation_and_keypoint_coders_round_trip(q, ax, ay, aw, ah):
    qt = torch.tensor([q], dtype=torch.float64)
    qt = qt / qt.norm()
    qt = torch.where(qt[:, 3:] < 0, -qt, qt)
    anchors = torch.tensor([[ax, ay, aw, ah]], dtype=torch.float64)
    kp = torch.tensor([[[[ax + 3, ay - 2, 0.4]] * 4] * 2], dtype=torch.float64)
    ypr = torch.tensor([[[0.3, -0.2, 2.9], [0.1, 0.2, 0.3]]], dtype=torch.float64)
    targets = {"q_xyzw": torch.stack([qt, qt], 1), "keypoints_uvz": kp, "ypr": ypr}
    coder = FieldCoder(
        [
            QuatCoder("q", 4, "smooth_l1", cam=1),
            KeypointCoder("k", 12, "smooth_l1", cam=0),
            EulerCoder("e", 3, "smooth_l1", cam=0),
        ]
    )
    out = coder.decode(coder.encode(targets, anchors), anchors)
    torch.testing.assert_close(out["q_xyzw1"], qt)
    torch.testing.assert_close(out["keypoints_uvz0"], kp[:, 0])
    torch.testing.assert_close(out["ypr0"], ypr[:, 0])


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-math.pi, math.pi * 0.999),
    st.floats(-math.pi / 2, math.pi / 2 * 0.999),
    st.floats(-math.pi, math.pi * 0.999),
    st.sampled_from([3, 8]),
)
def test_bin_coders_decode_to_the_cell_holding_the_angle(yaw, pitch, roll, b):
    ypr = torch.tensor([[[yaw, pitch, roll], [0, 0, 0]]], dtype=torch.float64)
    anchors = torch.zeros(1, 4)
    grid = OrientationBinCoder("b", b**3, "bce", bins_per_axis=b)
    onehot = grid.encode({"ypr": ypr}, anchors)
    assert onehot.sum() == 1
    dec = grid.decode((onehot * 20 - 10).float(), anchors)
    widths = torch.tensor([2 * math.pi / b, math.pi / b, 2 * math.pi / b])
    assert torch.all((dec["ypr0"][0] - ypr[0, 0].float()).abs() <= widths / 2 + 1e-5)
    axis = AxisBinCoder("a", 60, "bce", bins=20)
    dec = axis.decode(axis.encode({"ypr": ypr}, anchors).float() * 20 - 10, anchors)
    got = dec["ypr_axis0"][0]
    assert torch.all((got - ypr[0, 0].float()).abs() <= widths * b / 40 + 1e-5)


def test_box_iou_and_nms_on_hand_built_boxes():
    a = torch.tensor([[0.0, 0, 10, 10], [5, 0, 15, 10], [100, 100, 110, 110]])
    iou = box_iou(a, a)
    torch.testing.assert_close(iou[0, 1], torch.tensor(50 / 150))
    assert iou[0, 2] == 0
    keep = nms(a, torch.tensor([0.9, 0.8, 0.7]), 0.3)
    assert keep.tolist() == [0, 2]
    keep = nms(a, torch.tensor([0.9, 0.8, 0.7]), 0.4)
    assert keep.tolist() == [0, 1, 2]
    torch.testing.assert_close(cxcywh_to_xyxy(xyxy_to_cxcywh(a)), a)


def test_box_voting_decodes_only_the_voting_components():
    from model.variants import build

    from .conftest import tiny_config

    coder = build(tiny_config("stereo-tri-raybinned")).field_coder
    g = torch.Generator().manual_seed(0)
    rel = torch.randn(7, coder.num_fields, generator=g)
    anchors = torch.tensor([[40.0, 30.0, 12.0, 10.0]]).repeat(7, 1)
    full, votes = coder.decode(rel, anchors), coder.decode_votes(rel, anchors)
    assert set(coder.vote_fields()) <= set(votes) < set(full)
    assert not any(name.startswith("ypr") for name in votes)  # the orientation bins are skipped
    for name, value in votes.items():
        torch.testing.assert_close(value, full[name])
