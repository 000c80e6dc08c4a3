"""``inspector audit``: integrated gradients over the chosen frames of a labelled sequence.

Reads the sequence (images, ``/labels``, ``/truth/frame`` when simulated), runs the checkpoint's
SSD-AF on each frame exactly as ``inspector predict`` prepares it (INTER_AREA down to the input
size, /255, the pair stacked as 2 channels for stereo variants, cam0 alone otherwise), fixes the
anchor on the clean input, attributes every target, checks completeness, measures the marker
share and writes the audit file (:mod:`inspector.audit.io`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from inspector.errors import InputError, RecordingError

from .engine import FrameAudit, audit_input, compute_shares
from .ig import COMPLETENESS_ABS_TOL, COMPLETENESS_REL_TOL, BaselineKind, Method
from .io import META_AUDIT, write_frame_audit
from .markers import DEFAULT_MARKER_RADIUS_M, VisibilityPolicy, frame_markers
from .share import DEFAULT_DILATE_PX
from .targets import resolve_targets, uvz_field_names

__all__ = ["AuditRunSummary", "audit_recording", "parse_frames"]

log = logging.getLogger(__name__)

TOPIC_LABELS = "/labels"
TOPIC_TRUTH = "/truth/frame"


def parse_frames(spec: str | None, num_frames: int, *, path: str | Path | None = None) -> range:
    """``A:B`` or ``A:B:S`` (Python slice semantics, B exclusive, either end optional) or ``N``.

    Raises:
        InputError: malformed, or selecting no frame.
    """
    if spec is None or spec == "":
        return range(num_frames)
    parts = spec.split(":")
    try:
        if len(parts) == 1:
            i = int(parts[0])
            r = range(i, i + 1)
        elif len(parts) in (2, 3):
            vals = [int(p) if p.strip() else None for p in parts]
            r = range(*slice(*vals).indices(num_frames))
        else:
            raise ValueError(spec)
    except ValueError:
        raise InputError(f"--frames {spec!r}: expected A:B, A:B:S or N", path=path) from None
    r = range(*slice(r.start, r.stop, r.step).indices(num_frames))
    if len(r) == 0:
        raise InputError(
            f"--frames {spec!r} selects no frame (the sequence has {num_frames})", path=path
        )
    return r


@dataclass(frozen=True)
class AuditRunSummary:
    """What an audit run did.

    Attributes:
        frames: frames audited. seconds: wall time. completeness_failures: frames with a
        target outside the tolerance. undefined_share: frames whose pooled score share is
        undefined (no visible marker). median_share: median over frames of the pooled share of
        each target (None where undefined everywhere).
    """

    frames: int
    seconds: float
    completeness_failures: int
    undefined_share: int
    median_share: dict[str, float | None]


def _model_input(frame: Any, size_hw: tuple[int, int], stereo: bool) -> torch.Tensor:
    h, w = size_hw
    pair = [
        im if im.shape == (h, w) else cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA)
        for im in (frame.image0, frame.image1)
    ]
    arr = np.stack(pair) if stereo else pair[0][None]
    return torch.from_numpy(np.ascontiguousarray(arr)).float().div_(255.0)


def _one(reader: Any, topic: str, ts: int) -> dict[str, Any] | None:
    for _, obj in reader.json_messages(topic, start_ns=ts, end_ns=ts + 1):
        return obj
    return None


def audit_recording(
    source: str | Path,
    checkpoint: str | Path,
    out: str | Path,
    *,
    frames: str | None = None,
    steps: int = 32,
    baseline: BaselineKind = "blur",
    method: Method = "gausslegendre",
    dilate_px: float = DEFAULT_DILATE_PX,
    targets: Sequence[str] | None = None,
    visibility: VisibilityPolicy = "auto",
    marker_radius_m: float | None = None,
    threads: int | None = None,
    progress: bool = False,
) -> AuditRunSummary:
    """Audits frames of a labelled sequence with a checkpoint and writes the audit file.

    Args:
        source: labelled sequence (``/labels`` with ``markers_uv``).
        checkpoint: an SSD-AF checkpoint (``model.checkpoint``).
        out: the audit file to write (``REC.audit-NAME.mcap``); never the source.
        frames: ``A:B`` etc. (:func:`parse_frames`); default every frame.
        steps, baseline, method: IG settings (:mod:`inspector.audit.ig`).
        dilate_px: marker disk dilation, pixels of the model input.
        targets: target names (``score``, ``t_u0``, ...); default the score and every tip field.
        visibility: marker visibility policy (:mod:`inspector.audit.markers`).
        marker_radius_m: physical marker radius; default the ``controller`` metadata's
            ``marker_radius_m``, else ``DEFAULT_MARKER_RADIUS_M``.
        threads: torch intra-op threads (default: torch's).

    Raises:
        InputError: bad arguments, ``out`` = ``source``.
        ModelError: unreadable checkpoint, a target the variant does not have.
        RecordingError: the sequence has no labels or no ``markers_uv``.
    """
    from model.checkpoint import load_parts

    source, out, checkpoint = Path(source), Path(out), Path(checkpoint)
    if not source.is_file():
        raise InputError("sequence not found", path=source)
    if out.resolve() == source.resolve():
        raise InputError("the audit file would overwrite its sequence", path=out)
    if steps < 1:
        raise InputError(f"--steps {steps}: expected >= 1")
    if dilate_px < 0:
        raise InputError(f"--dilate-px {dilate_px}: expected >= 0")
    parts, _ = load_parts(checkpoint)
    field_names = uvz_field_names(parts.field_coder.components)
    tgts = resolve_targets(
        targets, field_names, variant=parts.config.variant, checkpoint=str(checkpoint)
    )
    prev_threads = torch.get_num_threads()
    if threads:
        torch.set_num_threads(int(threads))
    try:
        return _audit(
            parts,
            tgts,
            source,
            checkpoint,
            out,
            frames=frames,
            steps=steps,
            baseline=baseline,
            method=method,
            dilate_px=dilate_px,
            visibility=visibility,
            marker_radius_m=marker_radius_m,
            progress=progress,
        )
    finally:
        torch.set_num_threads(prev_threads)


def _audit(
    parts: Any,
    tgts: list[Any],
    source: Path,
    checkpoint: Path,
    out: Path,
    *,
    frames: str | None,
    steps: int,
    baseline: BaselineKind,
    method: Method,
    dilate_px: float,
    visibility: VisibilityPolicy,
    marker_radius_m: float | None,
    progress: bool,
) -> AuditRunSummary:
    from inspector.recording.reader import SequenceReader
    from inspector.recording.writer import SequenceWriter
    from model.checkpoint import file_sha256

    model = parts.model.eval()
    for p in model.parameters():
        p.requires_grad_(False)  # gradients w.r.t. the input only
    cams = (0, 1) if parts.stereo else (0,)
    h_in, w_in = parts.config.image_size
    t0 = time.perf_counter()
    fails = undefined = 0
    shares: dict[str, list[float]] = {t.name: [] for t in tgts}
    with SequenceReader(source) as reader:
        if not reader.has_topic(TOPIC_LABELS):
            raise RecordingError(
                f"a {reader.kind} recording without labels: run `inspector label` first",
                path=source,
                topic=TOPIC_LABELS,
            )
        has_truth = reader.has_topic(TOPIC_TRUTH)
        rig = reader.rig
        image_size = (int(rig.cam0.width), int(rig.cam0.height))
        focal = [float(rig.cam0.fx), float(rig.cam1.fx)]
        controller = reader.metadata.get("controller", {}) or {}
        session = reader.metadata.get("session", {}) or {}
        radius_m = float(
            marker_radius_m or controller.get("marker_radius_m") or DEFAULT_MARKER_RADIUS_M
        )
        chosen = parse_frames(frames, reader.num_frames, path=source)
        policy = visibility
        if policy == "auto":
            policy = "truth" if has_truth else "detected"
        settings = {
            "steps": steps,
            "baseline": baseline,
            "method": method,
            "dilate_px": dilate_px,
            "visibility": policy,
            "marker_radius_m": radius_m,
            "input_size": [w_in, h_in],
            "image_size": list(image_size),
        }
        meta = {
            META_AUDIT: {
                "sequence_id": reader.sequence_id,
                "source_path": str(source),
                "checkpoint": str(checkpoint),
                "checkpoint_sha256": file_sha256(checkpoint),
                "variant": parts.config.variant,
                "title": parts.title,
                "targets": [t.name for t in tgts],
                "cams": list(cams),
                **settings,
                "completeness_rel_tol": COMPLETENESS_REL_TOL,
                "completeness_abs_tol": COMPLETENESS_ABS_TOL,
                "controller_version": str(
                    session.get("controller") or controller.get("version") or ""
                ),
                "session": session,
            }
        }
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(chosen), desc="audit", unit="frame")
        with SequenceWriter(
            out, kind="audit", metadata=meta, sequence_id=reader.sequence_id
        ) as writer:
            for i in chosen:
                fr = reader.frame(i)
                label = reader.label_at(fr.timestamp_ns)
                if label is None:
                    raise RecordingError(
                        "no label at this frame's timestamp",
                        path=source,
                        topic=TOPIC_LABELS,
                        frame=i,
                    )
                truth = _one(reader, TOPIC_TRUTH, fr.timestamp_ns) if policy == "truth" else None
                markers = frame_markers(
                    label,
                    truth=truth,
                    images={0: fr.image0, 1: fr.image1},
                    focal_px=focal,
                    image_size=image_size,
                    marker_radius_m=radius_m,
                    policy=policy,
                    cams=cams,
                    path=str(source),
                )
                x = _model_input(fr, (h_in, w_in), parts.stereo)
                anchor, score, box, res = audit_input(
                    model, x, tgts, baseline=baseline, steps=steps, method=method, noise_seed=i
                )
                attr = res.attributions.numpy()
                frame_shares = {}
                for t, tg in enumerate(tgts):
                    frame_shares[tg.name], _ = compute_shares(
                        attr[t], markers, cams=cams, image_size=image_size, dilate_px=dilate_px
                    )
                    v = frame_shares[tg.name]["all"].value
                    if v is not None:
                        shares[tg.name].append(v)
                fa = FrameAudit(
                    frame_index=i,
                    timestamp_ns=fr.timestamp_ns,
                    anchor=anchor,
                    anchor_score=score,
                    anchor_box_cxcywh=[float(v) for v in box],
                    cams=cams,
                    targets=tgts,
                    attributions=attr,
                    completeness=list(res.completeness),
                    markers=markers,
                    shares=frame_shares,
                    settings={**settings, "label_kept": label.kept},
                )
                if not all(c.ok for c in res.completeness):
                    fails += 1
                    worst = max(res.completeness, key=lambda c: c.relative_error)
                    log.warning(
                        "%s frame %d: completeness off by %.1f%% (tolerance %.0f%%): more --steps",
                        source.name,
                        i,
                        100 * worst.relative_error,
                        100 * COMPLETENESS_REL_TOL,
                    )
                if frame_shares[tgts[0].name]["all"].value is None:
                    undefined += 1
                write_frame_audit(writer, fa)
                if bar is not None:
                    bar.update(1)
        if bar is not None:
            bar.close()
    return AuditRunSummary(
        frames=len(chosen),
        seconds=time.perf_counter() - t0,
        completeness_failures=fails,
        undefined_share=undefined,
        median_share={k: (float(np.median(v)) if v else None) for k, v in shares.items()},
    )
