"""The counterfactual test of one frame: paint the markers out, see how far the prediction moves.

For a frame with visible markers:

1. the visible markers' disks (:func:`inspector.audit.inpaint.marker_disk_radius`) are painted
   out of the recording's images, and the model re-run on the edited frame, prepared exactly as
   ``inspector predict`` prepares it; the detection compared is the matched one of each frame
   (the best-scoring box overlapping the labelled box), so a detection that moves to another
   default box or vanishes counts;
2. the **effect** is the change of that detection: ``score`` (|Δ class probability|),
   ``tip_uv_px`` (|Δ tip (u, v)|, pixels of the recording, averaged over the cameras the model
   reads) and ``tip_xyz_mm`` (|Δ tip position in cam0|, millimetres; variants with depth);
3. the **null distribution** of each: the same edit on ``K`` random sets of disks with the
   markers' count and radii, on the hand and controller near the tip
   (:mod:`inspector.audit.regions`), so the effect reads as a robust z-score (against the
   null's median and spread, :func:`null_test`) and an empirical p-value
   ``(1 + #{null >= effect}) / (K + 1)`` against "painting out that much hand";
4. when the simulator's marker-free render of the frame is available
   (:mod:`inspector.audit.reference`), the inpainting is checked against it: the grey-level
   error of the fill inside the disks, and the effect of the true marker-free frame.

All K + 2 (or + 3) edited frames go through the network in batches, without gradients.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from .fastnet import to_channels_last
from .inpaint import MARKER_RIM_PX, disk_mask, inpaint_disks
from .records import (
    COMPONENTS,
    Counterfactual,
    Effect,
    InpaintCheck,
    NullTest,
    Readout,
)
from .regions import DiskSet, matched_distances, null_region, sample_disk_sets

__all__ = [
    "DEFAULT_NULL_SETS",
    "MIN_NULL_SETS",
    "FrameScene",
    "null_test",
    "readouts",
    "run_counterfactual",
]

#: Random disk sets per frame (the null distribution's size); the smallest p-value a frame can
#: give is 1 / (K + 1).
DEFAULT_NULL_SETS = 32
#: Fewer sets than this and the frame is reported "no room for the null disks".
MIN_NULL_SETS = 8
#: Floors of the null's spread in each component's unit, so that z never divides by zero
#: (a probability, pixels, millimetres; the IG mass ratio of ``share_vs_null``).
_STD_FLOOR = {"score": 1e-3, "tip_uv_px": 0.01, "tip_xyz_mm": 0.1, "share": 1e-3}


@dataclass
class FrameScene:
    """What the counterfactual needs of one frame (cameras the model reads only).

    Attributes:
        images: {cam: (H, W) uint8} the recording's images.
        visible: {cam: DiskSet} the visible markers' disks (may be empty).
        all_markers: {cam: DiskSet} every marker's disk, visible or hidden.
        surface: {cam: (H, W) bool} hand-and-controller pixels (mask or hand cube).
        tip_uv: {cam: (2,)} the labelled tip's projection; near_px: {cam: NEAR_TIP_M in px}.
        extra_forbidden: {cam: (H, W) bool} more pixels to keep clear of (the mask's markers).
        reference: {cam: (H, W) uint8} the simulator's marker-free render, or None.
        region_source: ``mask`` (the simulator's object mask) or ``cube`` (the hand cube).
    """

    images: dict[int, NDArray[np.uint8]]
    visible: dict[int, DiskSet]
    all_markers: dict[int, DiskSet]
    surface: dict[int, NDArray[np.bool_]]
    tip_uv: dict[int, NDArray[np.float64]]
    near_px: dict[int, float]
    extra_forbidden: dict[int, NDArray[np.bool_]] = field(default_factory=dict)
    reference: dict[int, NDArray[np.uint8]] | None = None
    region_source: str = "mask"


def readouts(
    parts: Any,
    out: Any,
    cams: Sequence[int],
    *,
    scale: float,
    cam0_full: Any,
    label_box: Sequence[float] | None,
) -> list[Readout]:
    """The matched detection's prediction in each image of a batch.

    The matched detection is chosen in each image anew (the best-scoring box overlapping the
    labelled box, :func:`inspector.audit.targets.select_matched_anchor`): a model that reads the
    markers may lose the detection, or move it to another default box, when they are painted
    out, and that is part of the effect.

    Args:
        parts: the variant's parts (``box_coder``, ``field_coder``, ``model.anchors``).
        out: the network's raw outputs for a batch of B inputs.
        cams: cameras the model reads.
        scale: recording pixels per model-input pixel (2 for 640x480 recordings).
        cam0_full: cam0's ``FisheyeCamera`` at the recording's size (for the 3D tip).
        label_box: the labelled cam0 box, model-input pixels (None: the top box).

    Returns:
        B readouts.
    """
    from inspector.geometry.lift import scale_pixels, unproject_uvz

    from .targets import select_matched_anchor

    anchors = parts.model.anchors
    res = []
    for b in range(out.cls_logits.shape[0]):
        boxes = parts.box_coder.decode(out.bbox_regression[b].detach(), anchors)
        a, _, _ = select_matched_anchor(out.cls_logits[b].detach(), boxes, label_box)
        logit = float(out.cls_logits[b, a, 0])
        dec = parts.field_coder.decode(
            out.field_regression[b : b + 1, a : a + 1].detach(), anchors[a : a + 1]
        )
        uvs, z0 = [], None
        for c in cams:
            if f"tip_uv{c}" in dec:
                uv_in = dec[f"tip_uv{c}"][0, 0].double().numpy()
                z = dec.get(f"tip_z{c}")
                zc = None if z is None else float(z[0, 0])
            elif f"keypoints_uvz{c}" in dec:
                kp = dec[f"keypoints_uvz{c}"][0, 0].double().numpy()
                uv_in, zc = kp[0, :2], float(kp[0, 2])
            else:
                continue
            uvs.append(tuple(float(v) for v in scale_pixels(uv_in, scale)))
            if c == 0:
                z0 = zc
        xyz = None
        if z0 is not None and uvs and cam0_full is not None:
            pt, ok = unproject_uvz(cam0_full, np.asarray(uvs[0]), np.asarray(z0))
            if bool(ok):
                xyz = (float(pt[0]) * 1e3, float(pt[1]) * 1e3, float(pt[2]) * 1e3)
        res.append(
            Readout(
                score=float(1.0 / (1.0 + np.exp(-logit))),
                logit=logit,
                tip_uv=tuple(uvs),
                tip_xyz_mm=xyz,
                anchor=a,
            )
        )
    return res


def effect_of(clean: Readout, edited: Readout) -> Effect:
    """|change| of the matched detection's score, tip uv (mean over cameras) and tip xyz."""
    duv = [
        float(np.hypot(a[0] - b[0], a[1] - b[1]))
        for a, b in zip(clean.tip_uv, edited.tip_uv, strict=True)
    ]
    dxyz = None
    if clean.tip_xyz_mm is not None and edited.tip_xyz_mm is not None:
        dxyz = float(np.linalg.norm(np.subtract(clean.tip_xyz_mm, edited.tip_xyz_mm)))
    return Effect(
        score=abs(edited.score - clean.score),
        tip_uv_px=float(np.mean(duv)) if duv else 0.0,
        tip_xyz_mm=dxyz,
    )


def null_test(component: str, effect: float, null: Sequence[float]) -> NullTest:
    """The effect against its null samples.

    z = (effect − median) / spread, with spread = 1.4826 · the median absolute deviation (the
    standard deviation of a normal null, but not inflated by the few null draws that hit the
    tip itself: the null of a detector is heavy-tailed) floored per component so that it never
    divides by zero; p = (1 + #{null >= effect}) / (K + 1).
    """
    n = np.asarray(null, np.float64)
    med = float(np.median(n)) if n.size else 0.0
    spread = float(1.4826 * np.median(np.abs(n - med))) if n.size else 0.0
    floor = _STD_FLOOR.get(component, 1e-6)
    z = (effect - med) / max(spread, floor)
    p = (1.0 + float((n >= effect).sum())) / (n.size + 1.0)
    return NullTest(
        effect=float(effect),
        null_median=med,
        null_spread=spread,
        z=float(z),
        p=float(p),
        null=tuple(round(float(v), 6) for v in n),
    )


def _edit(images: Mapping[int, NDArray[np.uint8]], sets: Mapping[int, DiskSet]) -> dict:
    return {
        c: (inpaint_disks(im, sets[c].centres_uv, sets[c].radii_px) if c in sets else im)
        for c, im in images.items()
    }


def run_counterfactual(
    parts: Any,
    scene: FrameScene,
    label_box: Sequence[float] | None,
    *,
    cams: Sequence[int],
    model_input: Callable[[Mapping[int, NDArray[np.uint8]]], torch.Tensor],
    scale: float,
    cam0_full: Any,
    null_sets: int = DEFAULT_NULL_SETS,
    placement: str = "near-tip",
    rng: np.random.Generator,
    batch_size: int = 16,
) -> Counterfactual:
    """The counterfactual test of one frame (module docstring).

    Args:
        parts: the variant's parts (model in eval mode).
        scene: the frame (:class:`FrameScene`).
        label_box: the labelled cam0 box, model-input pixels (the matched detection overlaps
            it; None: the top box).
        cams: cameras the model reads. model_input: {cam: image} → (C, H, W) model input.
        scale, cam0_full: see :func:`readouts`.
        null_sets: K. placement: ``matched`` or ``near-tip`` (:mod:`inspector.audit.regions`).
        rng: draws the null disks (seed it per frame for reproducibility).

    Returns:
        :class:`Counterfactual` (``status`` says when there was nothing to test).
    """
    vis = {c: s for c, s in scene.visible.items() if c in cams and len(s.radii_px)}
    marker_sets = tuple(vis[c] for c in sorted(vis))
    if not vis:
        return Counterfactual.untested("no visible marker", scene.region_source)
    draws: dict[int, list[DiskSet]] = {}
    for c, s in vis.items():
        allowed, forbidden = null_region(
            scene.surface[c],
            scene.tip_uv[c],
            scene.near_px[c],
            s,
            extra_forbidden=scene.extra_forbidden.get(c),
        )
        w = scene.images[c].shape[1]
        core = np.maximum(s.radii_px - MARKER_RIM_PX * w / 320.0, 0.5)
        bands = matched_distances(s, scene.tip_uv[c]) if placement == "matched" else None
        draws[c] = sample_disk_sets(
            c, allowed, forbidden, s.radii_px, null_sets, rng, core_px=core,
            tip_uv=scene.tip_uv[c] if bands is not None else None, distance_px=bands,
        )  # fmt: skip
    k = min(len(v) for v in draws.values())
    if k < MIN_NULL_SETS:
        return Counterfactual.untested(
            f"no room for the null disks ({k} of {null_sets} sets fit on the hand and "
            "controller near the tip)",
            scene.region_source,
            marker_disks=marker_sets,
        )
    nulls = [{c: draws[c][i] for c in vis} for i in range(k)]
    distinct = len(
        {
            tuple(np.round(np.concatenate([n[c].centres_uv.ravel() for c in sorted(n)])))
            for n in nulls
        }
    )
    if distinct < MIN_NULL_SETS:
        return Counterfactual.untested(
            f"no room for the null disks (only {distinct} distinct places for them on the hand "
            "and controller near the tip)",
            scene.region_source,
            marker_disks=marker_sets,
        )
    edited = [_edit(scene.images, vis)] + [_edit(scene.images, n) for n in nulls]
    frames = [scene.images, *edited]
    if scene.reference is not None:
        frames.append({c: scene.reference.get(c, scene.images[c]) for c in scene.images})
    xs = torch.stack([model_input(f) for f in frames])
    reads: list[Readout] = []
    with torch.no_grad():
        for start in range(0, len(xs), batch_size):
            out = parts.model(to_channels_last(xs[start : start + batch_size]))
            reads += readouts(
                parts, out, cams, scale=scale, cam0_full=cam0_full, label_box=label_box
            )
    clean, inpainted = reads[0], reads[1]
    null_reads = reads[2 : 2 + k]
    eff = effect_of(clean, inpainted)
    null_effects = [effect_of(clean, r) for r in null_reads]
    tests = {}
    for comp in COMPONENTS:
        v = eff.get(comp)
        if v is None:
            continue
        tests[comp] = null_test(comp, v, [float(e.get(comp) or 0.0) for e in null_effects])
    check = None
    ref_read = None
    if scene.reference is not None:
        ref_read = reads[2 + k]
        check = _inpaint_check(scene, vis, edited[0], clean, ref_read)
    return Counterfactual(
        status="tested",
        region_source=scene.region_source,
        clean=clean,
        inpainted=inpainted,
        reference=ref_read,
        effect=eff,
        tests=tests,
        marker_disks=marker_sets,
        null_disks=tuple(tuple(n[c] for c in sorted(n)) for n in nulls),
        inpaint_check=check,
    )


def _inpaint_check(
    scene: FrameScene,
    vis: Mapping[int, DiskSet],
    inpainted: Mapping[int, NDArray[np.uint8]],
    clean: Readout,
    ref_read: Readout,
) -> InpaintCheck:
    assert scene.reference is not None
    err, contrast, n = 0.0, 0.0, 0
    for c, s in vis.items():
        ref = scene.reference[c].astype(np.float64)
        m = disk_mask(ref.shape[0], ref.shape[1], s.centres_uv, s.radii_px)
        err += float(np.abs(inpainted[c].astype(np.float64) - ref)[m].sum())
        contrast += float(np.abs(scene.images[c].astype(np.float64) - ref)[m].sum())
        n += int(m.sum())
    n = max(n, 1)
    return InpaintCheck(
        fill_error_grey=err / n,
        marker_contrast_grey=contrast / n,
        reference_effect=effect_of(clean, ref_read),
    )
