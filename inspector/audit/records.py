"""Typed records of audit files: ``/audit/frame`` and the ``audit`` / ``audit_result`` metadata.

Every reader of an audit file (the summary, the Rerun and viser panels, the review page) goes
through these classes; none indexes a record dict by field name. ``to_json`` writes the layout
of recordings/README.md ("Audit files"); ``from_json`` reads it back and refuses a record that
breaks it with a :class:`RecordingError` naming the file, topic, frame and field.
Non-finite numbers are written ``null`` (JSON has no NaN).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from inspector.errors import RecordingError

from .completeness import Completeness
from .markers import Marker
from .regions import DiskSet
from .share import ShareResult

__all__ = [
    "COMPONENTS",
    "COMPONENT_UNITS",
    "AnchorRecord",
    "AuditFrame",
    "AuditMeta",
    "Counterfactual",
    "Effect",
    "InpaintCheck",
    "NullTest",
    "Readout",
    "TargetAudit",
]

#: The counterfactual's components: |Δ score| (class probability), |Δ tip uv| (pixels of the
#: recording), |Δ tip xyz| (millimetres, cam0).
COMPONENTS = ("score", "tip_uv_px", "tip_xyz_mm")
COMPONENT_UNITS = {"score": "", "tip_uv_px": " px", "tip_xyz_mm": " mm"}

_TOPIC = "/audit/frame"


class _Ctx:
    """Where a record is read from, for error messages."""

    def __init__(self, path: Any = None, frame: int | None = None) -> None:
        self.path, self.frame = path, frame

    def err(self, msg: str, field_name: str) -> RecordingError:
        return RecordingError(msg, path=self.path, topic=_TOPIC, frame=self.frame, field=field_name)

    def get(self, d: Any, key: str, where: str = "") -> Any:
        if not isinstance(d, Mapping):
            raise self.err(f"expected an object at {where or 'the top'}", where or key)
        if key not in d:
            raise self.err(f"missing field {where + '.' if where else ''}{key}", key)
        return d[key]

    def num(self, d: Any, key: str, where: str = "", *, optional: bool = False) -> float | None:
        v = (
            self.get(d, key, where)
            if not optional
            else (d.get(key) if isinstance(d, Mapping) else None)
        )
        if v is None:
            if optional:
                return None
            raise self.err(f"{where + '.' if where else ''}{key} is null, expected a number", key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.err(
                f"{where + '.' if where else ''}{key}: expected a number, got {v!r}", key
            )
        return float(v)


def _f(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)


@dataclass(frozen=True)
class Readout:
    """The matched detection's prediction on one (edited or clean) frame.

    Attributes:
        score: class probability. logit: its logit.
        tip_uv: (u, v) of the tip in each camera the model reads, pixels of the recording.
        tip_xyz_mm: the tip in cam0, millimetres (None for variants without depth).
        anchor: the default box of the matched detection in that frame.
    """

    score: float
    logit: float
    tip_uv: tuple[tuple[float, float], ...]
    tip_xyz_mm: tuple[float, float, float] | None
    anchor: int = -1

    def to_json(self) -> dict:
        return {
            "score": _f(self.score),
            "logit": _f(self.logit),
            "tip_uv": [[_f(u), _f(v)] for u, v in self.tip_uv],
            "tip_xyz_mm": None if self.tip_xyz_mm is None else [_f(v) for v in self.tip_xyz_mm],
            "anchor": self.anchor,
        }

    @classmethod
    def from_json(cls, d: Any, ctx: _Ctx | None = None, where: str = "readout") -> Readout:
        ctx = ctx or _Ctx()
        uv = ctx.get(d, "tip_uv", where)
        xyz = d.get("tip_xyz_mm")
        return cls(
            score=float(ctx.num(d, "score", where) or 0.0),
            logit=float(ctx.num(d, "logit", where) or 0.0),
            tip_uv=tuple((float(a), float(b)) for a, b in uv),
            tip_xyz_mm=None if xyz is None else (float(xyz[0]), float(xyz[1]), float(xyz[2])),
            anchor=int(d.get("anchor", -1)),
        )


@dataclass(frozen=True)
class Effect:
    """|Change| of a prediction: ``score`` (probability), ``tip_uv_px``, ``tip_xyz_mm``."""

    score: float
    tip_uv_px: float
    tip_xyz_mm: float | None

    def get(self, component: str) -> float | None:
        return {"score": self.score, "tip_uv_px": self.tip_uv_px, "tip_xyz_mm": self.tip_xyz_mm}[
            component
        ]

    def to_json(self) -> dict:
        return {c: _f(self.get(c)) for c in COMPONENTS}

    @classmethod
    def from_json(cls, d: Any, ctx: _Ctx | None = None, where: str = "effect") -> Effect:
        ctx = ctx or _Ctx()
        return cls(
            score=float(ctx.num(d, "score", where) or 0.0),
            tip_uv_px=float(ctx.num(d, "tip_uv_px", where) or 0.0),
            tip_xyz_mm=ctx.num(d, "tip_xyz_mm", where, optional=True),
        )


@dataclass(frozen=True)
class NullTest:
    """An effect against its null distribution (the same edit on random disks).

    Attributes:
        effect: the markers' effect. null: the K null effects.
        null_median, null_spread: their median and 1.4826 · median absolute deviation.
        z: (effect − null_median) / max(null_spread, floor). p: (1 + #{null >= effect}) / (K + 1).
    """

    effect: float
    null_median: float
    null_spread: float
    z: float
    p: float
    null: tuple[float, ...] = ()

    def to_json(self) -> dict:
        return {
            "effect": _f(self.effect),
            "null_median": _f(self.null_median),
            "null_spread": _f(self.null_spread),
            "z": _f(self.z),
            "p": _f(self.p),
            "null": [_f(v) for v in self.null],
        }

    @classmethod
    def from_json(cls, d: Any, ctx: _Ctx | None = None, where: str = "test") -> NullTest:
        ctx = ctx or _Ctx()
        return cls(
            effect=float(ctx.num(d, "effect", where) or 0.0),
            null_median=float(ctx.num(d, "null_median", where) or 0.0),
            null_spread=float(ctx.num(d, "null_spread", where) or 0.0),
            z=float(ctx.num(d, "z", where) or 0.0),
            p=float(ctx.num(d, "p", where) or 1.0),
            null=tuple(float(v) for v in (d.get("null") or []) if v is not None),
        )


@dataclass(frozen=True)
class InpaintCheck:
    """The inpainting against the simulator's own marker-free render of the frame.

    Attributes:
        fill_error_grey: mean |inpainted − marker-free render| over the painted disks.
        marker_contrast_grey: mean |recorded − marker-free render| over the same disks (what
            the markers changed; the fill error is to be read against it).
        reference_effect: the effect of the marker-free render itself (the exact
            counterfactual), to compare with the inpainted one.
    """

    fill_error_grey: float
    marker_contrast_grey: float
    reference_effect: Effect

    def to_json(self) -> dict:
        return {
            "fill_error_grey": _f(self.fill_error_grey),
            "marker_contrast_grey": _f(self.marker_contrast_grey),
            "reference_effect": self.reference_effect.to_json(),
        }

    @classmethod
    def from_json(cls, d: Any, ctx: _Ctx | None = None) -> InpaintCheck:
        ctx = ctx or _Ctx()
        w = "counterfactual.inpaint_check"
        return cls(
            fill_error_grey=float(ctx.num(d, "fill_error_grey", w) or 0.0),
            marker_contrast_grey=float(ctx.num(d, "marker_contrast_grey", w) or 0.0),
            reference_effect=Effect.from_json(ctx.get(d, "reference_effect", w), ctx, w),
        )


@dataclass(frozen=True)
class Counterfactual:
    """The counterfactual test of one frame (:mod:`inspector.audit.counterfactual`).

    Attributes:
        status: ``tested``, or why not (``no visible marker``, ``no room for the null disks
            (...)``).
        region_source: where the null disks' region came from: ``mask`` (the simulator's
            object mask) or ``cube`` (the labelled hand cube's hull).
        clean, inpainted, reference: readouts (None when untested; reference None without the
            simulator's render).
        effect: the markers' effect. tests: per component, the effect against its null.
        marker_disks: the visible markers' disks per camera; null_disks: the K null sets, each
            a disk set per camera.
        inpaint_check: the fill against the simulator's marker-free render, or None.
    """

    status: str
    region_source: str
    clean: Readout | None = None
    inpainted: Readout | None = None
    reference: Readout | None = None
    effect: Effect | None = None
    tests: dict[str, NullTest] = field(default_factory=dict)
    marker_disks: tuple[DiskSet, ...] = ()
    null_disks: tuple[tuple[DiskSet, ...], ...] = ()
    inpaint_check: InpaintCheck | None = None

    @property
    def tested(self) -> bool:
        return self.status == "tested"

    @classmethod
    def untested(
        cls, reason: str, region_source: str, *, marker_disks: tuple[DiskSet, ...] = ()
    ) -> Counterfactual:
        return cls(status=reason, region_source=region_source, marker_disks=marker_disks)

    def to_json(self) -> dict:
        return {
            "status": self.status,
            "region_source": self.region_source,
            "clean": None if self.clean is None else self.clean.to_json(),
            "inpainted": None if self.inpainted is None else self.inpainted.to_json(),
            "reference": None if self.reference is None else self.reference.to_json(),
            "effect": None if self.effect is None else self.effect.to_json(),
            "tests": {k: v.to_json() for k, v in self.tests.items()},
            "marker_disks": [s.to_json() for s in self.marker_disks],
            "null_disks": [[s.to_json() for s in n] for n in self.null_disks],
            "inpaint_check": None if self.inpaint_check is None else self.inpaint_check.to_json(),
        }

    @classmethod
    def from_json(cls, d: Any, ctx: _Ctx | None = None) -> Counterfactual:
        ctx = ctx or _Ctx()
        w = "counterfactual"

        def opt(key: str, fn: Any) -> Any:
            v = d.get(key)
            return None if v is None else fn(v)

        status = ctx.get(d, "status", w)
        if not isinstance(status, str):
            raise ctx.err(f"{w}.status: expected a string, got {status!r}", "status")
        tests = ctx.get(d, "tests", w)
        if not isinstance(tests, Mapping) or any(k not in COMPONENTS for k in tests):
            raise ctx.err(f"{w}.tests: expected an object keyed by {COMPONENTS}", "tests")
        return cls(
            status=status,
            region_source=str(d.get("region_source", "")),
            clean=opt("clean", lambda v: Readout.from_json(v, ctx, w + ".clean")),
            inpainted=opt("inpainted", lambda v: Readout.from_json(v, ctx, w + ".inpainted")),
            reference=opt("reference", lambda v: Readout.from_json(v, ctx, w + ".reference")),
            effect=opt("effect", lambda v: Effect.from_json(v, ctx, w + ".effect")),
            tests={k: NullTest.from_json(v, ctx, f"{w}.tests.{k}") for k, v in tests.items()},
            marker_disks=tuple(DiskSet.from_json(s) for s in d.get("marker_disks") or []),
            null_disks=tuple(
                tuple(DiskSet.from_json(s) for s in n) for n in d.get("null_disks") or []
            ),
            inpaint_check=opt("inpaint_check", lambda v: InpaintCheck.from_json(v, ctx)),
        )


@dataclass(frozen=True)
class TargetAudit:
    """Integrated gradients of one target of one frame.

    Attributes:
        name: ``score``, ``t_u0`` ... (``inspector.audit.targets``); field_index, cam.
        completeness: the check at the steps finally used. steps: those steps.
        share: marker share {"all", "cam0", "cam1"} (:mod:`inspector.audit.share`).
        share_vs_null: the markers' attribution mass against the null disks' masses (same
            count, same area): ``effect`` is the markers' mass over the mean null mass (1 = as
            much as random hand and controller pixels), ``null`` each null set's mass over that
            mean; None without a counterfactual.
    """

    name: str
    field_index: int | None
    cam: int | None
    completeness: Completeness
    steps: int
    share: dict[str, ShareResult]
    share_vs_null: NullTest | None = None

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "field_index": self.field_index,
            "cam": self.cam,
            "completeness": self.completeness.to_dict(),
            "steps": self.steps,
            "share": {k: v.to_dict() for k, v in self.share.items()},
            "share_vs_null": None if self.share_vs_null is None else self.share_vs_null.to_json(),
        }

    @classmethod
    def from_json(cls, d: Any, ctx: _Ctx | None = None) -> TargetAudit:
        ctx = ctx or _Ctx()
        w = "targets[]"
        c = ctx.get(d, "completeness", w)
        svn = d.get("share_vs_null")
        return cls(
            name=str(ctx.get(d, "name", w)),
            field_index=None if d.get("field_index") is None else int(d["field_index"]),
            cam=None if d.get("cam") is None else int(d["cam"]),
            completeness=Completeness.from_dict(c),
            steps=int(ctx.num(d, "steps", w) or 0),
            share={k: ShareResult.from_dict(v) for k, v in (ctx.get(d, "share", w)).items()},
            share_vs_null=None
            if svn is None
            else NullTest.from_json(svn, ctx, w + ".share_vs_null"),
        )


@dataclass(frozen=True)
class AnchorRecord:
    """The detection audited: a default box fixed on the clean frame.

    Attributes:
        index: the anchor. score: its class probability on the clean frame.
        box_cxcywh: the default box, pixels of the model input.
        matched: it is the best-scoring box overlapping the labelled box (IoU >= 0.05); False:
            no box overlaps it (or no labelled box), the top-scoring box is audited.
    """

    index: int
    score: float
    box_cxcywh: tuple[float, float, float, float]
    matched: bool

    def to_json(self) -> dict:
        return {
            "index": self.index,
            "score": _f(self.score),
            "box_cxcywh": [_f(v) for v in self.box_cxcywh],
            "matched": self.matched,
        }

    @classmethod
    def from_json(cls, d: Any, ctx: _Ctx | None = None) -> AnchorRecord:
        ctx = ctx or _Ctx()
        box = ctx.get(d, "box_cxcywh", "anchor")
        if not isinstance(box, Sequence) or len(box) != 4:
            raise ctx.err("anchor.box_cxcywh: expected 4 numbers", "box_cxcywh")
        cx, cy, w, h = (float("nan") if v is None else float(v) for v in box)
        return cls(
            index=int(ctx.num(d, "index", "anchor") or 0),
            score=float(ctx.num(d, "score", "anchor") or 0.0),
            box_cxcywh=(cx, cy, w, h),
            matched=bool(d.get("matched", True)),
        )


@dataclass(frozen=True)
class AuditFrame:
    """The ``/audit/frame`` record of one frame.

    Attributes:
        frame_index, timestamp_ns: the frame of the sequence (camera clock).
        anchor: the detection audited. cams: camera of each model input channel.
        targets: the integrated gradients of each target.
        markers: the frame's markers (recording pixels) with their visibility.
        counterfactual: the counterfactual test.
        label_kept: the frame's label survived the cleaning rules.
    """

    frame_index: int
    timestamp_ns: int
    anchor: AnchorRecord
    cams: tuple[int, ...]
    targets: tuple[TargetAudit, ...]
    markers: tuple[Marker, ...]
    counterfactual: Counterfactual
    label_kept: bool = True

    @property
    def num_visible_markers(self) -> int:
        """Visible markers in the cameras the model reads."""
        return sum(bool(m.visible) for m in self.markers if m.cam in self.cams)

    @property
    def completeness_ok(self) -> bool:
        return all(t.completeness.ok for t in self.targets)

    def target(self, name: str) -> TargetAudit | None:
        return next((t for t in self.targets if t.name == name), None)

    def to_json(self) -> dict:
        return {
            "frame_index": self.frame_index,
            "timestamp_ns": self.timestamp_ns,
            "anchor": self.anchor.to_json(),
            "cams": list(self.cams),
            "targets": [t.to_json() for t in self.targets],
            "markers": [m.to_dict() for m in self.markers],
            "num_visible_markers": self.num_visible_markers,
            "completeness_ok": self.completeness_ok,
            "counterfactual": self.counterfactual.to_json(),
            "label_kept": self.label_kept,
        }

    @classmethod
    def from_json(cls, d: Any, *, path: Any = None) -> AuditFrame:
        frame = d.get("frame_index") if isinstance(d, Mapping) else None
        ctx = _Ctx(path, frame if isinstance(frame, int) else None)
        try:
            return cls(
                frame_index=int(ctx.num(d, "frame_index") or 0),
                timestamp_ns=int(ctx.get(d, "timestamp_ns")),
                anchor=AnchorRecord.from_json(ctx.get(d, "anchor"), ctx),
                cams=tuple(int(c) for c in ctx.get(d, "cams")),
                targets=tuple(TargetAudit.from_json(t, ctx) for t in ctx.get(d, "targets")),
                markers=tuple(Marker.from_dict(m) for m in ctx.get(d, "markers")),
                counterfactual=Counterfactual.from_json(ctx.get(d, "counterfactual"), ctx),
                label_kept=bool(d.get("label_kept", True)),
            )
        except RecordingError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            raise ctx.err(f"malformed record: {exc}", "") from None


@dataclass(frozen=True)
class AuditMeta:
    """The ``audit`` metadata record: what was audited, with what.

    Attributes:
        sequence_id: the audited sequence's id (the file's own id too). source_path.
        checkpoint, checkpoint_sha256, variant, title: the model.
        targets: attributed targets. cams: model input channels.
        steps, max_steps: IG's first and largest step counts (adaptive). baseline, method.
        dilate_px: marker region dilation (model-input pixels). visibility: marker policy.
        marker_radius_m. input_size, image_size: [w, h] of the model input and the recording.
        completeness_rel_tol. null_sets: K. seed: the null disks' seed. reference: ``sim``
        (the simulator's marker-free render) or ``none``. null_placement: ``matched`` or
        ``near-tip``. controller_version, session.
    """

    sequence_id: str
    source_path: str
    checkpoint: str
    checkpoint_sha256: str
    variant: str
    title: str
    targets: tuple[str, ...]
    cams: tuple[int, ...]
    steps: int
    max_steps: int
    baseline: str
    method: str
    dilate_px: float
    visibility: str
    marker_radius_m: float
    input_size: tuple[int, int]
    image_size: tuple[int, int]
    completeness_rel_tol: float
    null_sets: int
    seed: int
    reference: str
    null_placement: str = "near-tip"
    controller_version: str = ""
    session: dict[str, Any] = field(default_factory=dict)

    @property
    def input_to_image(self) -> float:
        """Recording pixels per model-input pixel."""
        return self.image_size[0] / self.input_size[0]

    def to_json(self) -> dict:
        return {
            "sequence_id": self.sequence_id,
            "source_path": self.source_path,
            "checkpoint": self.checkpoint,
            "checkpoint_sha256": self.checkpoint_sha256,
            "variant": self.variant,
            "title": self.title,
            "targets": list(self.targets),
            "cams": list(self.cams),
            "steps": self.steps,
            "max_steps": self.max_steps,
            "baseline": self.baseline,
            "method": self.method,
            "dilate_px": self.dilate_px,
            "visibility": self.visibility,
            "marker_radius_m": self.marker_radius_m,
            "input_size": list(self.input_size),
            "image_size": list(self.image_size),
            "completeness_rel_tol": self.completeness_rel_tol,
            "null_sets": self.null_sets,
            "seed": self.seed,
            "reference": self.reference,
            "null_placement": self.null_placement,
            "controller_version": self.controller_version,
            "session": dict(self.session),
        }

    @classmethod
    def from_json(cls, d: Any, *, path: Any = None) -> AuditMeta:
        def err(key: str) -> RecordingError:
            return RecordingError(
                f"audit metadata lacks {key!r} (written by an older inspector audit? audit the "
                "sequence again)",
                path=path,
                field=key,
            )

        try:
            return cls(
                sequence_id=str(d["sequence_id"]),
                source_path=str(d["source_path"]),
                checkpoint=str(d["checkpoint"]),
                checkpoint_sha256=str(d["checkpoint_sha256"]),
                variant=str(d["variant"]),
                title=str(d.get("title", "")),
                targets=tuple(str(t) for t in d["targets"]),
                cams=tuple(int(c) for c in d["cams"]),
                steps=int(d["steps"]),
                max_steps=int(d["max_steps"]),
                baseline=str(d["baseline"]),
                method=str(d["method"]),
                dilate_px=float(d["dilate_px"]),
                visibility=str(d["visibility"]),
                marker_radius_m=float(d["marker_radius_m"]),
                input_size=(int(d["input_size"][0]), int(d["input_size"][1])),
                image_size=(int(d["image_size"][0]), int(d["image_size"][1])),
                completeness_rel_tol=float(d["completeness_rel_tol"]),
                null_sets=int(d["null_sets"]),
                seed=int(d["seed"]),
                reference=str(d["reference"]),
                null_placement=str(d.get("null_placement", "near-tip")),
                controller_version=str(d.get("controller_version", "")),
                session=dict(d.get("session") or {}),
            )
        except KeyError as exc:
            raise err(str(exc.args[0])) from None
        except (TypeError, ValueError, IndexError) as exc:
            raise RecordingError(f"audit metadata malformed: {exc}", path=path) from None
