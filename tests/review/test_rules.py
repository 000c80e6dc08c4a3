from __future__ import annotations

import numpy as np
import pytest

from inspector.review.rules import (
    HumanLimits,
    RuleConfig,
    evaluate,
    group,
    label_jump_severity,
    stereo_severity,
    tip_error_mm,
)

FRAME_NS = 33_333_333


def _poses(p: np.ndarray) -> np.ndarray:
    T = np.tile(np.eye(4), (len(p), 1, 1))
    T[:, :3, 3] = p
    return T


def test_tip_error_fires_over_threshold_only() -> None:
    gt = np.zeros((4, 3))
    pred = np.array([[0, 0, 0.029], [0, 0, 0.031], [0.02, 0.03, 0], [np.nan, 0, 0]])
    err = tip_error_mm(gt, pred)
    np.testing.assert_allclose(err[:3], [29.0, 31.0, np.hypot(20, 30)])
    assert np.isnan(err[3])
    stretches, sev, _ = evaluate(
        np.arange(4), np.arange(4) * FRAME_NS, tip_gt_m=gt, tip_pred_m=pred
    )
    assert [(s.frame_start, s.frame_end) for s in stretches] == [(1, 2)]
    assert stretches[0].rules == ("stretch", "tip_error")
    assert stretches[0].error_mm == pytest.approx(np.hypot(20, 30))


def test_grouping_stretches_gaps_and_split() -> None:
    fi = np.array([0, 1, 2, 3, 5, 6, 9, 10, 11, 12])
    ts = fi * FRAME_NS
    sev = np.array([2, 2, 0.5, 3, 3, 0.1, 4, 4, 4, 4], float)
    out = group(fi, ts, {"tip_error": sev}, join_gap=1, max_stretch=3)
    # 0-1; 3 alone (frame 4 missing -> gap 2 > 1), 5; 9-11 then 12 (split at 3 frames)
    assert [(s.frame_start, s.frame_end) for s in out] == [
        (0, 1),
        (3, 3),
        (5, 5),
        (9, 11),
        (12, 12),
    ]
    assert out[1].ts_start_ns == 3 * FRAME_NS and out[1].rules == ("tip_error",)
    joined = group(fi, ts, {"tip_error": sev}, join_gap=2, max_stretch=100)
    assert [(s.frame_start, s.frame_end) for s in joined] == [(0, 5), (9, 12)]


def test_a_glitch_inside_a_stretch_of_model_error_is_its_own_item() -> None:
    fi = np.arange(20)
    tip = np.full(20, 2.0)  # the model is off by > 3 cm on every frame
    jump = np.zeros(20)
    jump[8:13] = 5.0  # a label glitch over frames 8-12
    out = group(fi, fi * FRAME_NS, {"tip_error": tip, "label_jump": jump})
    assert [(s.frame_start, s.frame_end) for s in out] == [(0, 7), (8, 12), (13, 19)]
    assert out[1].rules == ("label_jump", "stretch", "tip_error")
    assert out[0].rules == out[2].rules == ("stretch", "tip_error")


def test_priority_and_primary_rule() -> None:
    fi = np.arange(3)
    out = group(fi, fi, {"tip_error": np.array([1.5, 0, 0]), "label_jump": np.array([3.0, 0, 2.0])})
    assert out[0].primary_rule == "label_jump"
    assert out[0].rules == ("label_jump", "tip_error")
    assert out[0].priority == pytest.approx(3.0 * 1.25)  # two rules agree: raised
    assert out[1].priority == pytest.approx(2.0)
    assert (
        group(fi, fi, {"tip_error": np.array([2.0, 2, 2])}, exclude=[True, True, False])[
            0
        ].frame_start
        == 2
    )


def test_label_jump_ignores_a_fast_but_human_swing() -> None:
    t = np.arange(60) * FRAME_NS
    # 3 m/s circular swing of radius 0.4 m: centripetal accel 22.5 m/s^2, below the limits
    w = 3.0 / 0.4
    ang = w * t * 1e-9
    p = np.stack([0.4 * np.cos(ang), 0.4 * np.sin(ang), np.zeros_like(ang)], 1)
    sev = label_jump_severity(t, _poses(p))
    assert np.nanmax(sev) < 1.0


def test_label_jump_flags_a_teleport() -> None:
    t = np.arange(30) * FRAME_NS
    p = np.zeros((30, 3))
    p[:, 0] = np.linspace(0, 0.5, 30)  # 0.5 m/s
    p[15:, 1] += 0.05  # re-init glitch: 5 cm jump between frames 14 and 15, which stays
    sev = label_jump_severity(t, _poses(p))
    fired = np.flatnonzero(sev > 1)
    assert set(fired) == {14, 15}  # acceleration on both sides of the step


def test_label_jump_angular_and_gaps() -> None:
    t = np.array([0, 1, 2, 10]) * FRAME_NS
    T = _poses(np.zeros((4, 3)))
    c, s = np.cos(1.2), np.sin(1.2)  # 1.2 rad in 33 ms = 36 rad/s
    T[1, :3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[2, :3, :3] = T[1, :3, :3]
    T[3, :3, 3] = [5.0, 0, 0]  # far, but 330 ms later: not compared (> max_dt)
    sev = label_jump_severity(t, T, limits=HumanLimits())
    assert sev[0] > 1 and sev[1] > 1
    assert np.isnan(sev[3])


def test_stereo_disagreement() -> None:
    label = np.array([[0, 0, 0.5], [0, 0, 0.5], [0, 0, 0.5]])
    tri = np.array([[0, 0, 0.505], [0.02, 0, 0.5], [np.nan] * 3])
    sev = stereo_severity(label, tri, threshold_mm=10)
    np.testing.assert_allclose(sev[:2], [0.5, 2.0])
    out, _, _ = evaluate(
        np.arange(3),
        np.arange(3),
        tip_gt_m=label,
        tip_triangulated_m=tri,
        config=RuleConfig(stereo_threshold_mm=10),
    )
    assert [(s.frame_start, s.primary_rule, s.error_mm) for s in out] == [
        (1, "stereo_disagreement", None)
    ]


def test_label_jump_flags_a_held_excursion_but_not_a_step() -> None:
    t = np.arange(40) * FRAME_NS
    p = np.zeros((40, 3))
    p[:, 0] = np.linspace(0, 0.4, 40)
    held = p.copy()
    held[12:20, 2] += 0.15  # gross Vicon error: 15 cm off for frames 12..19, then back
    sev = label_jump_severity(t, _poses(held))
    assert set(range(12, 20)) <= set(np.flatnonzero(sev > 1))
    assert not (sev[:10] > 1).any() and not (sev[22:] > 1).any()
    # two unrelated steps that do not return: the frames between stay unflagged
    steps = p.copy()
    steps[12:, 2] += 0.15
    steps[20:, 2] += 0.15
    sev = label_jump_severity(t, _poses(steps))
    assert not (sev[14:18] > 1).any()
    assert not (label_jump_severity(t, _poses(held), max_excursion=0)[14:18] > 1).any()
