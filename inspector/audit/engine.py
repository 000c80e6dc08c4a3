"""One frame's audit: the matched detection, the counterfactual test, integrated gradients with
adaptive steps, the marker share and the share against the null disks.

No files here: :mod:`inspector.audit.run` reads the sequence and writes the audit file; this
module takes a prepared frame (:class:`inspector.audit.counterfactual.FrameScene`) and returns
its :class:`inspector.audit.records.AuditFrame` and attribution maps.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from inspector.geometry.lift import scale_pixels
from inspector.recording.records import FrameLabel

from .adaptive import adaptive_integrated_gradients
from .anchorslice import sliced_targets
from .counterfactual import DEFAULT_NULL_SETS, FrameScene, null_test, run_counterfactual
from .fastnet import to_channels_last
from .ig import COMPLETENESS_REL_TOL, BaselineKind, make_baseline
from .markers import Marker
from .records import AnchorRecord, AuditFrame, Counterfactual, NullTest, TargetAudit
from .regions import DiskSet
from .scene import model_input
from .share import DEFAULT_DILATE_PX, ShareResult, marker_share, region_mask
from .targets import AnchoredTargets, AuditTarget, abs_tolerances, select_matched_anchor

__all__ = [
    "AuditSettings",
    "FrameResult",
    "audit_frame",
    "compute_shares",
    "disk_masses",
    "scale_uv",
]


def scale_uv(uv: np.ndarray, from_size: tuple[int, int], to_size: tuple[int, int]) -> np.ndarray:
    """Pixel coordinates (pixel centres at integers) from one image size to another.

    Args:
        uv: (..., 2) pixels of an image of ``from_size`` = (width, height).
        to_size: (width, height) of the target image (same aspect ratio).
    """
    return scale_pixels(uv, [to_size[0] / from_size[0], to_size[1] / from_size[1]])


def compute_shares(
    attributions: np.ndarray,
    markers: Sequence[Marker],
    *,
    cams: Sequence[int],
    image_size: tuple[int, int],
    dilate_px: float = DEFAULT_DILATE_PX,
) -> tuple[dict[str, ShareResult], list[np.ndarray]]:
    """Marker share of one target's attribution, per camera and pooled over the cameras.

    Args:
        attributions: (C, H, W) attributions of one target; channel i is camera ``cams[i]``.
        markers: the frame's markers (full-resolution pixels); only visible ones form regions.
        cams: camera of each input channel.
        image_size: (width, height) of the full-resolution images.
        dilate_px: dilation of the disks, pixels of the attribution map.

    Returns:
        ({"all": pooled, "cam0": ..., "cam1": ...}, the (H, W) bool region mask per channel).
    """
    c, h, w = attributions.shape
    if c != len(cams):
        raise ValueError(f"{c} input channels but cameras {list(cams)}")
    maps, masks, counts = [], [], []
    out: dict[str, ShareResult] = {}
    for i, cam in enumerate(cams):
        vis = [m for m in markers if m.cam == cam and m.visible]
        uv = scale_uv(np.array([m.uv for m in vis]).reshape(-1, 2), image_size, (w, h))
        radii = np.array([m.radius_px for m in vis]) * (w / image_size[0])
        mask = region_mask(h, w, uv, radii, dilate_px=dilate_px)
        a = np.abs(attributions[i])
        out[f"cam{cam}"] = marker_share(a, mask, num_markers=len(vis))
        maps.append(a)
        masks.append(mask)
        counts.append(len(vis))
    out["all"] = marker_share(maps, masks, num_markers=sum(counts))
    return out, masks


def disk_masses(
    attributions: NDArray[np.floating],
    sets: Sequence[DiskSet],
    *,
    cams: Sequence[int],
    image_size: tuple[int, int],
) -> float:
    """Σ |A| over the disks of ``sets`` (recording pixels), on the (C, H, W) model-input map."""
    c, h, w = attributions.shape
    total = 0.0
    for s in sets:
        if s.cam not in cams:
            continue
        i = list(cams).index(s.cam)
        uv = scale_uv(s.centres_uv, image_size, (w, h))
        m = region_mask(h, w, uv, s.radii_px * (w / image_size[0]), dilate_px=0.0)
        total += float(np.abs(attributions[i][m]).sum())
    return total


def share_against_null(
    attributions: NDArray[np.floating],
    cf: Counterfactual,
    *,
    cams: Sequence[int],
    image_size: tuple[int, int],
) -> NullTest | None:
    """The markers' |A| mass against the null disk sets' (same count and area): ratio to their
    mean (1 = as much as random hand and controller pixels), z and p against the sets."""
    if not cf.tested or not cf.null_disks:
        return None
    marker = disk_masses(attributions, cf.marker_disks, cams=cams, image_size=image_size)
    nulls = np.array(
        [disk_masses(attributions, n, cams=cams, image_size=image_size) for n in cf.null_disks]
    )
    mean = float(nulls.mean())
    if mean <= 0:
        return None
    return null_test("share", marker / mean, list(nulls / mean))


@dataclass(frozen=True)
class AuditSettings:
    """How frames are audited.

    Attributes:
        steps: IG's first trapezoid intervals. max_steps: the most a target is refined to.
        baseline: IG reference (``blur``, ``black``, ``noise``). blur_sigma_px.
        rel_tol: completeness's relative tolerance.
        dilate_px: marker-share region dilation, model-input pixels.
        null_sets: K, random disk sets per frame. seed: base seed of the null disks.
        null_placement: ``near-tip`` (default) or ``matched`` (each null disk as far from the
            tip as its marker; :mod:`inspector.audit.regions`).
        every_frame: attribute frames without a visible marker too.
        attribute: run integrated gradients at all (False: the counterfactual test only, which
            is all the verdict uses).
        batch_size: inputs per forward pass of IG (default steps + 1).
    """

    steps: int = 32
    max_steps: int = 256
    baseline: BaselineKind = "blur"
    blur_sigma_px: float = 8.0
    rel_tol: float = COMPLETENESS_REL_TOL
    dilate_px: float = DEFAULT_DILATE_PX
    null_sets: int = DEFAULT_NULL_SETS
    null_placement: str = "near-tip"
    seed: int = 0
    every_frame: bool = False
    attribute: bool = True
    batch_size: int | None = None


@dataclass(frozen=True)
class FrameResult:
    """One frame's audit: the record and the (T, C, H, W) attribution maps (None: not
    attributed, no visible marker); ``evaluations`` of IG's gradient."""

    record: AuditFrame
    attributions: NDArray[np.float32] | None
    evaluations: int


def audit_frame(
    parts: Any,
    targets: Sequence[AuditTarget],
    scene: FrameScene,
    label: FrameLabel,
    markers: Sequence[Marker],
    *,
    frame_index: int,
    timestamp_ns: int,
    cam0_full: Any,
    settings: AuditSettings,
) -> FrameResult:
    """Audits one frame (module docstring).

    Args:
        parts: the checkpoint's parts, its model in eval mode with frozen parameters (the run
            gives :func:`inspector.audit.fastnet.audit_network`'s copy).
        targets: what IG attributes.
        scene: the frame (:func:`inspector.audit.scene.frame_scene`).
        label: its label (the matched detection overlaps the labelled cam0 box).
        markers: its markers.
        frame_index, timestamp_ns: the frame.
        cam0_full: cam0 at the recording's size.
        settings: :class:`AuditSettings`.
    """
    model = parts.model
    cams = (0, 1) if parts.stereo else (0,)
    h_in, w_in = parts.config.image_size
    w_full = scene.images[0].shape[1]
    scale = w_full / w_in
    image_size = (w_full, scene.images[0].shape[0])

    def prep(images: Any) -> torch.Tensor:
        return model_input(images, (h_in, w_in), parts.stereo)

    x = prep(scene.images)
    b = make_baseline(
        x, settings.baseline, blur_sigma_px=settings.blur_sigma_px, noise_seed=frame_index
    )
    with torch.no_grad():
        out = model(to_channels_last(torch.stack([x, b])))
    boxes = parts.box_coder.decode(out.bbox_regression[0], model.anchors)
    cl = label.cam(0)
    label_box = None
    if cl is not None and cl.box_xyxy is not None and cl.box_valid:
        label_box = list(
            scale_pixels(np.asarray(cl.box_xyxy).reshape(2, 2), 1.0 / scale).reshape(4)
        )
    anchor, score, matched = select_matched_anchor(out.cls_logits[0], boxes, label_box)
    box = [float(v) for v in model.anchors[anchor]]
    rng = np.random.default_rng([int(settings.seed), int(frame_index)])
    cf = run_counterfactual(
        parts,
        scene,
        label_box,
        cams=cams,
        model_input=prep,
        scale=scale,
        cam0_full=cam0_full,
        null_sets=settings.null_sets,
        placement=settings.null_placement,
        rng=rng,
    )
    anchor_rec = AnchorRecord(anchor, score, (box[0], box[1], box[2], box[3]), matched)
    has_marker = any(len(s.radii_px) for s in scene.visible.values())
    if not settings.attribute or not (settings.every_frame or has_marker):
        rec = AuditFrame(
            frame_index=frame_index,
            timestamp_ns=timestamp_ns,
            anchor=anchor_rec,
            cams=cams,
            targets=(),
            markers=tuple(markers),
            counterfactual=cf,
            label_kept=label.kept,
        )
        return FrameResult(rec, None, 0)
    # IG's passes run only the layers the anchor's outputs depend on (exact; anchorslice).
    fn = sliced_targets(model, anchor, targets) or AnchoredTargets(model, anchor, targets)
    with torch.no_grad():
        ends = AnchoredTargets(model, anchor, targets).columns(out)
    uvz = next((c for c in parts.field_coder.components if hasattr(c, "w_uv")), None)
    tol = abs_tolerances(
        targets,
        box,
        float(h_in),
        w_uv=float(getattr(uvz, "w_uv", 10.0)),
        w_z=float(getattr(uvz, "w_z", 1.0)),
    )
    res = adaptive_integrated_gradients(
        fn,
        x,
        b,
        abs_tol=tol,
        rel_tol=settings.rel_tol,
        steps=settings.steps,
        max_steps=settings.max_steps,
        batch_size=settings.batch_size,
        f_endpoints=(ends[0], ends[1]),
    )
    attr = res.attributions.numpy()
    audits = []
    for t, tg in enumerate(targets):
        shares, _ = compute_shares(
            attr[t], markers, cams=cams, image_size=image_size, dilate_px=settings.dilate_px
        )
        audits.append(
            TargetAudit(
                name=tg.name,
                field_index=tg.field_index,
                cam=tg.cam,
                completeness=res.completeness[t],
                steps=res.steps[t],
                share=shares,
                share_vs_null=share_against_null(attr[t], cf, cams=cams, image_size=image_size),
            )
        )
    rec = AuditFrame(
        frame_index=frame_index,
        timestamp_ns=timestamp_ns,
        anchor=anchor_rec,
        cams=cams,
        targets=tuple(audits),
        markers=tuple(markers),
        counterfactual=cf,
        label_kept=label.kept,
    )
    return FrameResult(rec, attr.astype(np.float32), res.evaluations)
