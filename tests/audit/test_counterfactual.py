"""The counterfactual test: inpainting, the random-disk null, the frame and recording verdicts."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import torch

from inspector.audit.counterfactual import null_test, run_counterfactual
from inspector.audit.inpaint import INPAINT_RADIUS_PX, disk_mask, inpaint_disks
from inspector.audit.markers import frame_markers
from inspector.audit.records import AuditFrame, Counterfactual
from inspector.audit.reference import SimulatedReference
from inspector.audit.regions import DiskSet, null_region, sample_disk_sets
from inspector.audit.scene import frame_scene, model_input
from inspector.audit.verdict import (
    DRIVE,
    NO_EVIDENCE,
    TOO_FEW,
    chi2_sf_even,
    fisher_combined_p,
    verdict_of,
)
from inspector.recording import SequenceReader


def _frame(seq, i: int):
    r = SequenceReader(seq)
    fr = r.frame(i)
    label = r.label_at(fr.timestamp_ns)
    truth = next(
        o
        for _, o in r.json_messages(
            "/truth/frame", start_ns=fr.timestamp_ns, end_ns=fr.timestamp_ns + 1
        )
    )
    rig = r.rig
    size = (rig.cam0.width, rig.cam0.height)
    ref = SimulatedReference.for_recording(r.metadata, size)
    r.close()
    focal = [rig.cam0.fx, rig.cam1.fx]
    images = {0: fr.image0, 1: fr.image1}
    markers = frame_markers(label, truth=truth, images=images, focal_px=focal, image_size=size)
    return images, label, markers, focal, ref, rig


def test_inpainting_nothing_changes_nothing():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (48, 64), dtype=np.uint8)
    out = inpaint_disks(img, np.zeros((0, 2)), np.zeros(0))
    assert out is not img and np.array_equal(out, img)
    # A disk of radius 0.3 around a point between pixel centres covers no pixel either.
    assert np.array_equal(inpaint_disks(img, [[10.5, 10.5]], [0.3]), img)


def test_a_frame_with_no_visible_marker_is_reported_and_its_input_unchanged(audit_fixture):
    from model.checkpoint import load_parts

    images, label, markers, focal, ref, rig = _frame(audit_fixture.seq_never, 2)
    assert not any(m.visible for m in markers)
    scene = frame_scene(images, label, markers, cams=(0, 1), focal_px=focal, reference=ref.frame(2))
    assert all(len(s.radii_px) == 0 for s in scene.visible.values())
    # Painting out the (no) visible markers leaves the model's input exactly as it was.
    edited = {
        c: inpaint_disks(im, scene.visible[c].centres_uv, scene.visible[c].radii_px)
        for c, im in images.items()
    }
    assert torch.equal(model_input(edited, (240, 320), True), model_input(images, (240, 320), True))
    parts, _ = load_parts(audit_fixture.ckpt_stereo)
    cf = run_counterfactual(
        parts, scene, None, cams=(0, 1), model_input=lambda im: model_input(im, (240, 320), True),
        scale=1.0, cam0_full=rig.cam0, rng=np.random.default_rng(0),
    )  # fmt: skip
    assert not cf.tested and cf.status == "no visible marker" and cf.effect is None
    # ...and the recording of such frames says so, with no division by zero anywhere.
    v = verdict_of([cf] * 7, frames_with_markers=0)
    assert v.verdict == TOO_FEW and v.frames_tested == 0 and v.components == {}
    assert "0 frame(s) could be tested (0 of 7" in v.reason
    assert "\n".join(v.lines())  # prints without dividing by zero


def test_the_marker_free_render_is_the_recording_minus_its_markers(audit_fixture):
    images, label, markers, focal, ref, rig = _frame(audit_fixture.seq, 1)
    rf = ref.frame(1)
    vis = [m for m in markers if m.visible and m.cam == 0]
    assert len(vis) >= 2
    for c in (0, 1):
        assert rf.mismatch(c, images[c]) == 0  # the render reproduces the recording exactly
    scene = frame_scene(images, label, markers, cams=(0, 1), focal_px=focal, reference=rf)
    s = scene.visible[0]
    inside = disk_mask(240, 320, s.centres_uv, s.radii_px)
    diff = np.abs(images[0].astype(int) - rf.images[0].astype(int))
    # The markers are bright (retro-reflective, clipping at their core) and the recording
    # differs from the marker-free render only inside the painted disks (within 9 grey levels).
    assert images[0][inside].max() == 255
    assert diff[~inside].max() <= 12 and diff[inside].mean() > 20
    filled = inpaint_disks(images[0], s.centres_uv, s.radii_px)
    err = np.abs(filled.astype(int) - rf.images[0].astype(int))[inside].mean()
    assert err < 0.5 * diff[inside].mean()  # the fill is much closer to the truth than the marker


def _scene_for_null(seed: int):
    rng = np.random.default_rng(seed)
    h, w = 120, 160
    surface = np.zeros((h, w), bool)
    cu, cv = rng.uniform(50, 110), rng.uniform(40, 80)
    yy, xx = np.mgrid[0:h, 0:w]
    surface |= ((xx - cu) / rng.uniform(15, 30)) ** 2 + ((yy - cv) / rng.uniform(12, 25)) ** 2 <= 1
    n = int(rng.integers(1, 5))
    centres = np.column_stack([rng.normal(cu, 8, n), rng.normal(cv, 8, n)])
    radii = rng.uniform(2.0, 4.0, n)
    return surface, (cu, cv), DiskSet(0, centres, radii)


@pytest.mark.parametrize("seed", range(12))
def test_the_null_never_samples_marker_pixels(seed: int):
    surface, tip, markers = _scene_for_null(seed)
    h, w = surface.shape
    allowed, forbidden = null_region(surface, tip, 40.0, markers)
    sets = sample_disk_sets(
        0, allowed, forbidden, markers.radii_px, 32, np.random.default_rng(seed)
    )
    marker_px = markers.mask(h, w)
    # distance of every pixel centre to the nearest marker pixel
    to_marker = cv2.distanceTransform(
        (~marker_px).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE
    )
    for s in sets:
        # Same count and radii as the markers (the same area), not overlapping each other.
        assert np.array_equal(s.radii_px, markers.radii_px)
        m = s.mask(h, w)
        assert m.sum() == sum(
            disk_mask(h, w, [c], [r]).sum() for c, r in zip(s.centres_uv, s.radii_px, strict=True)
        )
        # Never on a marker pixel, never within the fill's reach of one...
        assert not (m & marker_px).any()
        assert to_marker[m].min() > INPAINT_RADIUS_PX
        # ...on the hand and controller surface, near the tip.
        assert m[surface].sum() == m.sum()
        assert np.all(np.hypot(*(s.centres_uv - np.asarray(tip)).T) <= 40.0)


def test_null_test_and_fisher():
    t = null_test("tip_uv_px", 5.0, [0.1, 0.2, 0.3, 0.2, 0.1, 0.25, 0.15, 0.2])
    assert t.p == pytest.approx(1 / 9) and t.z > 20 and t.null_median == pytest.approx(0.2)
    t = null_test("tip_uv_px", 0.0, [0.0] * 8)  # no spread at all: the floor, not a zero division
    assert t.z == 0.0 and t.p == 1.0 and math.isfinite(t.z)
    assert chi2_sf_even(2.0, 2) == pytest.approx(math.exp(-1.0))
    assert chi2_sf_even(10.0, 6) == pytest.approx(0.124652, rel=1e-5)  # scipy.stats.chi2.sf
    assert fisher_combined_p([1.0] * 5) == pytest.approx(1.0)
    assert fisher_combined_p([1 / 33] * 8) == pytest.approx(2.4858e-6, rel=1e-3)


def _cf(effect: float, null: list[float]) -> Counterfactual:
    tests = {c: null_test(c, effect, null) for c in ("score", "tip_uv_px")}
    return Counterfactual(status="tested", region_source="mask", tests=tests)


def test_verdicts_in_words():
    null = list(np.linspace(0.1, 0.5, 32))
    drive = verdict_of([_cf(3.0, null)] * 6, frames_with_markers=6)
    assert drive.verdict == DRIVE and drive.deciding in ("score", "tip_uv_px")
    assert "median z" in drive.reason and "over 6 frames" in drive.reason
    honest = verdict_of([_cf(0.2, null)] * 6, frames_with_markers=6)
    assert honest.verdict == NO_EVIDENCE
    # A reliable but tiny excess (every frame just above the null's median) is not "driving".
    tiny = verdict_of([_cf(0.32, null)] * 40, frames_with_markers=40)
    assert tiny.components["tip_uv_px"].median_z < 2 and tiny.verdict == NO_EVIDENCE
    few = verdict_of([_cf(3.0, null)] * 4, frames_with_markers=4)
    assert few.verdict == TOO_FEW


def test_audit_frame_record_round_trip_and_errors(audit_file):
    from inspector.audit.io import AuditReader
    from inspector.errors import RecordingError

    with AuditReader(audit_file) as r:
        rec = r.records[1]
    js = rec.to_json()
    back = AuditFrame.from_json(js, path="x.mcap")
    assert back.to_json() == js
    bad = dict(js)
    del bad["counterfactual"]
    with pytest.raises(RecordingError, match="missing field counterfactual") as e:
        AuditFrame.from_json(bad, path="x.mcap")
    assert e.value.frame == rec.frame_index and "x.mcap" in str(e.value)
    bad = {**js, "counterfactual": {**js["counterfactual"], "tests": {"nope": {}}}}
    with pytest.raises(RecordingError, match="counterfactual.tests"):
        AuditFrame.from_json(bad)


@pytest.mark.parametrize("seed", range(6))
def test_matched_null_disks_sit_as_far_from_the_tip_as_their_markers(seed: int):
    from inspector.audit.regions import matched_distances

    surface, tip, markers = _scene_for_null(seed)
    allowed, forbidden = null_region(surface, tip, 40.0, markers)
    bands = matched_distances(markers, tip)
    d_marker = np.hypot(*(markers.centres_uv - np.asarray(tip)).T)
    assert np.all(bands[:, 0] <= d_marker) and np.all(d_marker <= bands[:, 1])
    sets = sample_disk_sets(
        0, allowed, forbidden, markers.radii_px, 16, np.random.default_rng(seed),
        tip_uv=tip, distance_px=bands,
    )  # fmt: skip
    for s in sets:
        d = np.hypot(*(s.centres_uv - np.asarray(tip)).T)
        assert np.all(d >= bands[:, 0]) and np.all(d <= bands[:, 1])
        assert not (s.mask(*surface.shape) & markers.mask(*surface.shape)).any()


def test_a_reliable_effect_too_small_for_tracking_is_not_driving():
    null = list(np.linspace(0.2, 0.5, 32))

    def cf(effect: float) -> Counterfactual:
        return Counterfactual(
            status="tested",
            region_source="mask",
            tests={"tip_uv_px": null_test("tip_uv_px", effect, null)},
        )

    # A pixel at 320 wide, far above every null draw (the bundled model on v3 captures):
    # significant, but below 0.8 % of the width, so no evidence, and the reason says why.
    small = verdict_of([cf(1.2)] * 30, frames_with_markers=30, image_width=320)
    s = small.components["tip_uv_px"]
    assert s.median_z > 5 and s.combined_p < 1e-10
    assert small.verdict == NO_EVIDENCE and "less than the 2.56 px" in small.reason
    assert small.min_effect == {"tip_uv_px": pytest.approx(2.56)}
    # The same 4 px drives at 320 wide, not at 640 wide: the threshold follows the width.
    assert verdict_of([cf(4.0)] * 30, frames_with_markers=30, image_width=320).verdict == DRIVE
    wide = verdict_of([cf(4.0)] * 30, frames_with_markers=30, image_width=640)
    assert wide.verdict == NO_EVIDENCE and "5.12 px" in wide.reason
    assert "drives from 5.12 px" in "\n".join(wide.lines())
    back = type(wide).from_json(wide.to_json())
    assert back.min_effect == wide.min_effect and back.image_width == 640
