"""``inspector audit``: do the visible markers drive the model's predictions on a recording?

Reads the labelled sequence (images, ``/labels``, ``/truth/frame`` when simulated), and for each
chosen frame: fixes the matched detection on the clean frame, runs the counterfactual test
(markers painted out against random disks of hand and controller, checked against the
simulator's marker-free render when the sequence is simulated), attributes the targets with
integrated gradients (adaptive steps), measures the marker share and the markers' attribution
against the null disks; writes the audit file (:mod:`inspector.audit.io`) through a temporary
beside it, and the recording's verdict (:mod:`inspector.audit.verdict`) last.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from inspector.errors import InputError, RecordingError
from inspector.recording.inputs import require_labels

from .engine import AuditSettings, audit_frame
from .fastnet import audit_network
from .io import META_AUDIT, META_AUDIT_RESULT, write_frame_audit
from .markers import DEFAULT_MARKER_RADIUS_M, VisibilityPolicy, frame_markers
from .records import AuditFrame, AuditMeta
from .reference import SimulatedReference
from .regions import NULL_PLACEMENTS
from .scene import frame_scene
from .targets import resolve_targets, uvz_field_names
from .verdict import AuditVerdict, recording_verdict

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
        out: the audit file. frames: frames audited. seconds: wall time.
        attributed: frames attributed with IG. evaluations: IG gradient evaluations in all.
        verdict: the recording's verdict.
        incomplete: (frame, target) where completeness did not hold at ``max_steps``.
    """

    out: Path
    frames: int
    seconds: float
    attributed: int
    evaluations: int
    verdict: AuditVerdict
    incomplete: list[tuple[int, str]]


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
    settings: AuditSettings | None = None,
    method: str = "trapezoid",
    targets: Sequence[str] | str | None = None,
    visibility: VisibilityPolicy = "auto",
    marker_radius_m: float | None = None,
    reference: str = "auto",
    threads: int | None = None,
    progress: bool = False,
) -> AuditRunSummary:
    """Audits frames of a labelled sequence with a checkpoint and writes the audit file.

    Args:
        source: labelled sequence (``/labels`` with ``markers_uv``).
        checkpoint: an SSD-AF checkpoint (``model.checkpoint``).
        out: the audit file to write (``REC.audit-NAME.mcap``); never an input.
        frames: ``A:B`` etc. (:func:`parse_frames`); default every frame.
        settings: :class:`inspector.audit.engine.AuditSettings`.
        method: IG's quadrature, recorded in the metadata (the adaptive trapezoid).
        targets: target names; ``"all"``; None: the score and the cam0 tip (u, v, z).
        visibility: marker visibility policy (:mod:`inspector.audit.markers`).
        marker_radius_m: physical marker radius; default the ``controller`` metadata's
            ``marker_radius_m``, else ``DEFAULT_MARKER_RADIUS_M``.
        reference: ``auto`` (the simulator's marker-free render when the sequence is
            simulated), ``sim`` (required), ``none``.
        threads: torch intra-op threads while auditing (restored after; default: torch's).

    Raises:
        InputError: bad arguments; ``out`` is an input (by inode) or cannot be written.
        ModelError: unreadable checkpoint, a target the variant does not have.
        RecordingError: the sequence has no labels or no ``markers_uv``.
    """
    from inspector.outputs import check_output
    from model.checkpoint import load_parts

    st = settings or AuditSettings()
    source, out, checkpoint = Path(source), Path(out), Path(checkpoint)
    if not source.is_file():
        raise InputError("sequence not found", path=source)
    if out.resolve() == source.resolve():
        raise InputError("the audit file would overwrite its sequence", path=out)
    if st.steps < 1 or st.max_steps < st.steps:
        raise InputError(
            f"--steps {st.steps} / --max-steps {st.max_steps}: expected 1 <= steps <= max-steps"
        )
    if st.dilate_px < 0:
        raise InputError(f"--dilate-px {st.dilate_px}: expected >= 0")
    if st.null_sets < 8:
        raise InputError(f"--null-sets {st.null_sets}: expected >= 8")
    if st.null_placement not in NULL_PLACEMENTS:
        raise InputError(
            f"--null {st.null_placement!r}: expected one of {', '.join(NULL_PLACEMENTS)}"
        )
    if reference not in ("auto", "sim", "none"):
        raise InputError(f"--reference {reference!r}: expected auto, sim or none")
    check_output(out, inputs=[source, checkpoint])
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
            parts, tgts, source, checkpoint, out, frames, st, method, visibility,
            marker_radius_m, reference, progress,
        )  # fmt: skip
    finally:
        torch.set_num_threads(prev_threads)


def _audit(
    parts: Any,
    tgts: list[Any],
    source: Path,
    checkpoint: Path,
    out: Path,
    frames: str | None,
    st: AuditSettings,
    method: str,
    visibility: VisibilityPolicy,
    marker_radius_m: float | None,
    reference: str,
    progress: bool,
) -> AuditRunSummary:
    from inspector.recording.reader import SequenceReader
    from inspector.recording.writer import SequenceWriter
    from model.checkpoint import file_sha256

    # BatchNorm folded, channels-last, parameters frozen (gradients w.r.t. the input only).
    parts.model = audit_network(parts.model)
    cams = (0, 1) if parts.stereo else (0,)
    h_in, w_in = parts.config.image_size
    t0 = time.perf_counter()
    with SequenceReader(source) as reader:
        require_labels(reader)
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
        ref = None
        if reference != "none":
            ref = SimulatedReference.for_recording(reader.metadata, image_size)
            if ref is None and reference == "sim":
                raise InputError(
                    "--reference sim: the sequence is not a simulated capture whose session "
                    "metadata rebuilds the simulator",
                    path=source,
                    field="session",
                )
        meta = AuditMeta(
            sequence_id=reader.sequence_id,
            source_path=str(source),
            checkpoint=str(checkpoint),
            checkpoint_sha256=file_sha256(checkpoint),
            variant=parts.config.variant,
            title=str(parts.title),
            targets=tuple(t.name for t in tgts),
            cams=cams,
            steps=st.steps,
            max_steps=st.max_steps,
            baseline=st.baseline,
            method=method,
            dilate_px=st.dilate_px,
            visibility=policy,
            marker_radius_m=radius_m,
            input_size=(w_in, h_in),
            image_size=image_size,
            completeness_rel_tol=st.rel_tol,
            null_sets=st.null_sets,
            seed=st.seed,
            reference="sim" if ref is not None else "none",
            null_placement=st.null_placement,
            controller_version=str(session.get("controller") or controller.get("version") or ""),
            session=dict(session),
        )
        from inspector.progress import Progress

        # A bar on a terminal, plain lines every 10 s / 10 % in a log.
        bar = Progress(len(chosen), desc="audit", unit="frame", enabled=progress)
        records: list[AuditFrame] = []
        attributed = evaluations = 0
        incomplete: list[tuple[int, str]] = []
        mismatch_warned = False
        # Written beside `out` and renamed when complete: an interrupted audit never replaces
        # an earlier one, and `out` is never the sequence or the checkpoint (by inode).
        with SequenceWriter(
            out,
            kind="audit",
            metadata={META_AUDIT: meta.to_json()},
            sequence_id=reader.sequence_id,
            inputs=[source, checkpoint],
            keep_partial=False,
            clean_stale=True,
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
                images = {0: fr.image0, 1: fr.image1}
                markers = frame_markers(
                    label,
                    truth=truth,
                    images=images,
                    focal_px=focal,
                    image_size=image_size,
                    marker_radius_m=radius_m,
                    policy=policy,
                    cams=cams,
                    path=str(source),
                )
                rf = None
                if ref is not None and any(m.visible for m in markers):
                    rf = ref.frame(i, cams)
                    worst = max(rf.mismatch(c, images[c]) for c in cams)
                    if worst > 2:  # a lossy (JPEG) recording differs by a few levels
                        if not mismatch_warned:
                            log.warning(
                                "%s: the simulator's render differs from the recording by "
                                "up to %d grey levels (another simulator version?): no "
                                "marker-free reference, hand cube regions",
                                source.name,
                                int(worst),
                            )
                            mismatch_warned = True
                        rf = None
                scene = frame_scene(images, label, markers, cams=cams, focal_px=focal, reference=rf)
                res = audit_frame(
                    parts,
                    tgts,
                    scene,
                    label,
                    markers,
                    frame_index=i,
                    timestamp_ns=fr.timestamp_ns,
                    cam0_full=rig.cam0,
                    settings=st,
                )
                records.append(res.record)
                if res.attributions is not None:
                    attributed += 1
                    evaluations += res.evaluations
                for t in res.record.targets:
                    if not t.completeness.ok:
                        incomplete.append((i, t.name))
                write_frame_audit(writer, res)
                bar.update(1)
            verdict = recording_verdict(records, image_width=int(rig.cam0.width))
            writer.add_metadata(META_AUDIT_RESULT, verdict.to_json())
        bar.close()
    if incomplete:
        frames_off = sorted({f for f, _ in incomplete})
        log.warning(
            "%s: completeness did not hold at %d steps on %d frame(s) (%s): raise --max-steps",
            source.name,
            st.max_steps,
            len(frames_off),
            ", ".join(map(str, frames_off[:12])) + (" ..." if len(frames_off) > 12 else ""),
        )
    return AuditRunSummary(
        out=out,
        frames=len(chosen),
        seconds=time.perf_counter() - t0,
        attributed=attributed,
        evaluations=evaluations,
        verdict=verdict,
        incomplete=incomplete,
    )
