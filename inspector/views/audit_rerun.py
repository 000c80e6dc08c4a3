"""Rerun layer of the marker audit: the verdict, the counterfactual effect against its null
distribution, the attribution heatmaps and the images with the markers painted out.

Takes an explicit ``rr.RecordingStream`` and in-memory audit data (the typed records of
:class:`inspector.audit.io.AuditReader`, its maps, and the frame's images); never opens a file.
Entities (``<cam>`` is the camera's image entity root, ``cam0`` / ``cam1`` as in
``inspector.views.rerun_log``):

- ``audit/verdict`` (static): the recording's verdict in words with the numbers behind it.
- ``audit/effect/<component>/markers``, ``.../null_median``, ``.../null_p95``: per tested frame,
  the markers' effect (``score``, ``tip_uv_px``, ``tip_xyz_mm``) against the mean and the 95th
  percentile of the null effects (the same inpainting on random disks of hand and controller).
- ``audit/ig_vs_null/<target>``: the markers' IG mass over the null disks' mean mass (1 = as
  much as random hand and controller pixels).
- ``audit/frame``: the frame's numbers (effect, null, z, p; completeness and steps per target).
- ``audit/flags``: a text-log event on every frame where some component's p <= 0.05, so those
  frames show as marks on the timeline.
- ``<cam>/ig/<target>``: the attribution heatmap of ``target`` as an RGBA image at the image's
  full resolution, over ``<cam>/image`` (diverging colours: red raises the target, blue lowers
  it; opacity grows with |A| up to the frame's 99th percentile of |A|, ``audit/legend``).
- ``<cam>/ig/markers``: the painted-out disks of the visible markers; ``<cam>/ig/null_disks``:
  the first null sets' disks (grey).
- ``<cam>/inpainted``: the image with the visible markers painted out (what the model was run
  on for the effect), hidden in the fisheye views by the default blueprint and shown in a view
  of its own beside them.

Time: the timelines of the sequence view: ``frame`` (sequence = frame index) and ``time``
(duration since ``t0_ns``, the first frame of the view).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import cv2
import numpy as np
import rerun as rr

from inspector.audit.inpaint import inpaint_disks
from inspector.audit.records import COMPONENT_UNITS, COMPONENTS, AuditFrame, AuditMeta
from inspector.audit.verdict import AuditVerdict

from .safe_text import escape

__all__ = [
    "HEATMAP_DRAW_ORDER",
    "INPAINTED_DRAW_ORDER",
    "colorize",
    "frame_markdown",
    "legend_image",
    "log_audit_frame",
    "log_audit_static",
    "marker_outline",
    "verdict_markdown",
]

#: Above the camera image (Rerun's default -10 for images is what the sequence view uses)
#: and below the 2D overlays (line strips and points default to 30).
HEATMAP_DRAW_ORDER = 5.0
INPAINTED_DRAW_ORDER = -5.0
_MAX_ALPHA = 0.75
_FLAG_COLOR = [255, 200, 0]
_NULL_COLOR = [160, 160, 160]
_NULL_SETS_SHOWN = 4
_SERIES = {"markers": [255, 120, 0], "null_median": [120, 160, 255], "null_p95": [60, 90, 200]}


def colorize(
    a: np.ndarray,
    peak: float,
    *,
    size: tuple[int, int] | None = None,
    max_alpha: float = _MAX_ALPHA,
) -> np.ndarray:
    """Signed attribution map to an RGBA heatmap.

    Args:
        a: (H, W) attribution. peak: |A| of full colour and opacity (> 0).
        size: (width, height) to resample to (bilinear), e.g. the full-resolution image.

    Returns:
        (H', W', 4) uint8: red for A > 0, blue for A < 0, alpha = max_alpha · min(|A|/peak, 1)^0.5.
    """
    a = np.asarray(a, dtype=np.float32)
    if size is not None and (a.shape[1], a.shape[0]) != tuple(size):
        a = cv2.resize(a, tuple(int(s) for s in size), interpolation=cv2.INTER_LINEAR)
    t = np.clip(a / max(float(peak), 1e-30), -1.0, 1.0)
    mag = np.abs(t)
    rgba = np.empty((*a.shape, 4), dtype=np.uint8)
    pos = t >= 0
    rgba[..., 0] = np.where(pos, 255, 255 * (1 - mag)).astype(np.uint8)
    rgba[..., 1] = (255 * (1 - mag)).astype(np.uint8)
    rgba[..., 2] = np.where(pos, 255 * (1 - mag), 255).astype(np.uint8)
    rgba[..., 3] = (255 * max_alpha * np.sqrt(mag)).astype(np.uint8)
    return rgba


def legend_image(width: int = 256, height: int = 40) -> np.ndarray:
    """The colour bar of :func:`colorize` over a grey background, labelled −peak, 0, +peak."""
    t = np.linspace(-1.0, 1.0, width, dtype=np.float32)[None, :].repeat(height // 2, 0)
    bar = colorize(t, 1.0, max_alpha=1.0)
    alpha = bar[..., 3:4].astype(np.float32) / 255.0
    rgb = (bar[..., :3] * alpha + 96 * (1 - alpha)).astype(np.uint8)
    out = np.full((height, width, 3), 32, np.uint8)
    out[: height // 2] = rgb
    for text, x in (("-peak", 2), ("0", width // 2 - 4), ("+peak", width - 42)):
        cv2.putText(out, text, (x, height - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (235, 235, 235), 1)
    return out


def marker_outline(
    center_uv: Sequence[float], radius_px: float, *, samples: int = 24
) -> np.ndarray:
    """(samples + 1, 2) closed circle around ``center_uv``, pixels."""
    ang = np.linspace(0.0, 2 * np.pi, samples + 1)
    return np.column_stack(
        [center_uv[0] + radius_px * np.cos(ang), center_uv[1] + radius_px * np.sin(ang)]
    )


def verdict_markdown(verdict: AuditVerdict | None, meta: AuditMeta) -> str:
    """The verdict and how it was measured, as Markdown (every file string escaped)."""
    head = "# Marker audit\n"
    if verdict is None:
        body = "*No verdict in this file (an interrupted audit?).*\n"
    else:
        lines = verdict.lines()
        body = f"**{escape(lines[0])}**\n\n" + "\n".join(
            f"- {escape(x.strip())}" for x in lines[1:]
        )
    how = (
        f"\n\nCheckpoint {escape(meta.checkpoint)} ({escape(meta.variant)}); "
        f"{meta.null_sets} random disk sets per frame on hand and controller near the tip; "
        f"IG baseline {escape(meta.baseline)}, {meta.steps}..{meta.max_steps} steps; "
        f"marker visibility from {escape(meta.visibility)}; inpainting checked against "
        f"{'the simulator' if meta.reference == 'sim' else 'nothing (not simulated)'}.\n\n"
        "Effect: how far painting the visible markers out moves the audited detection (score, "
        "tip uv px, tip xyz mm), against the same painting on random disks of equal count and "
        "area (the null). Heatmap: red raises the target, blue lowers it."
    )
    return head + body + how


def frame_markdown(record: AuditFrame) -> str:
    """One frame's numbers as a Markdown table (escaped)."""
    cf = record.counterfactual
    lines = [
        f"**frame {record.frame_index}** · anchor {record.anchor.index} "
        f"(p = {record.anchor.score:.3f}{'' if record.anchor.matched else ', unmatched'}) · "
        f"{record.num_visible_markers} visible markers",
        "",
    ]
    if not cf.tested:
        lines.append(f"counterfactual: {escape(cf.status)}")
    else:
        lines += ["| effect | markers | null median ± spread | z | p |", "|---|---|---|---|---|"]
        for c, t in cf.tests.items():
            u = COMPONENT_UNITS[c]
            lines.append(
                f"| {c} | {t.effect:.3g}{u} | {t.null_median:.3g} ± {t.null_spread:.2g}{u} | "
                f"{t.z:+.1f} | {t.p:.2g} |"
            )
    if record.targets:
        lines += [
            "",
            "| target | IG on markers / null | completeness | steps |",
            "|---|---|---|---|",
        ]
        for t in record.targets:
            svn = "–" if t.share_vs_null is None else f"{t.share_vs_null.effect:.2f}"
            rel = t.completeness.relative_error
            ok = "ok" if t.completeness.ok else "off"
            rel_s = f"{100 * rel:.1f}%" if np.isfinite(rel) else "–"
            lines.append(f"| {escape(t.name)} | {svn} | {rel_s} {ok} | {t.steps} |")
    return "\n".join(lines)


def log_audit_static(
    rec: rr.RecordingStream, meta: AuditMeta, verdict: AuditVerdict | None
) -> None:
    """Static parts: the verdict, the legend, the series' styles."""
    rec.log("audit/legend", rr.Image(legend_image()), static=True)
    rec.log(
        "audit/verdict",
        rr.TextDocument(verdict_markdown(verdict, meta), media_type=rr.MediaType.MARKDOWN),
        static=True,
    )
    for c in COMPONENTS:
        for k, color in _SERIES.items():
            name = {"markers": "markers painted out", "null_median": "null median",
                    "null_p95": "null 95th percentile"}[k]  # fmt: skip
            rec.log(
                f"audit/effect/{c}/{k}",
                rr.SeriesLines(colors=color, names=f"{name} ({c})"),
                static=True,
            )
    for i, t in enumerate(meta.targets):
        hue = (37 * i) % 180
        rgb = cv2.cvtColor(np.array([[[hue, 200, 255]]], np.uint8), cv2.COLOR_HSV2RGB)[0, 0]
        rec.log(
            f"audit/ig_vs_null/{t}",
            rr.SeriesLines(colors=[int(v) for v in rgb], names=f"IG on markers / null ({t})"),
            static=True,
        )


def _set_time(rec: rr.RecordingStream, frame_index: int, timestamp_ns: int, t0_ns: int) -> None:
    rec.set_time("frame", sequence=int(frame_index))
    rec.set_time("time", duration=np.timedelta64(int(timestamp_ns) - int(t0_ns), "ns"))


def _encode_png(img: np.ndarray) -> bytes:
    conv = cv2.COLOR_RGBA2BGRA if img.ndim == 3 and img.shape[2] == 4 else None
    ok, buf = cv2.imencode(".png", cv2.cvtColor(img, conv) if conv is not None else img)
    if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def log_audit_frame(
    rec: rr.RecordingStream,
    record: AuditFrame,
    maps: Mapping[tuple[str, int], np.ndarray],
    *,
    t0_ns: int,
    images: Mapping[int, np.ndarray] | None = None,
    cam_entities: Mapping[int, str] | None = None,
    targets: Sequence[str] | None = None,
    image_size: tuple[int, int] | None = None,
) -> None:
    """Logs one audited frame.

    Args:
        rec: the recording stream (the sequence view's).
        record: the frame's ``/audit/frame`` record.
        maps: ``{(target, cam): (H, W) attribution}`` at the model input's resolution (empty
            for a frame that was not attributed).
        t0_ns: timestamp of the view's first frame (the ``time`` timeline's zero).
        images: {cam: (H, W) uint8} the frame's images, for the painted-out versions.
        cam_entities: image entity root of each camera (default ``cam0``, ``cam1``).
        targets: targets whose heatmaps to log (default all).
        image_size: (width, height) of the recording's images (heatmaps are resampled to it).
    """
    ents = dict(cam_entities or {0: "cam0", 1: "cam1"})
    _set_time(rec, record.frame_index, record.timestamp_ns, t0_ns)
    cf = record.counterfactual
    rec.log(
        "audit/frame", rr.TextDocument(frame_markdown(record), media_type=rr.MediaType.MARKDOWN)
    )
    if cf.tested:
        for c, t in cf.tests.items():
            rec.log(f"audit/effect/{c}/markers", rr.Scalars(float(t.effect)))
            rec.log(f"audit/effect/{c}/null_median", rr.Scalars(float(t.null_median)))
            if t.null:
                rec.log(f"audit/effect/{c}/null_p95", rr.Scalars(float(np.percentile(t.null, 95))))
        sig = [(c, t) for c, t in cf.tests.items() if t.p <= 0.05]
        if sig:
            c, t = min(sig, key=lambda x: x[1].p)
            rec.log(
                "audit/flags",
                rr.TextLog(
                    f"frame {record.frame_index}: painting the markers out moved {c} by "
                    f"{t.effect:.3g}{COMPONENT_UNITS[c]}, more than {100 * (1 - t.p):.0f} % of "
                    f"the null disk sets (z {t.z:+.1f})",
                    level=rr.TextLogLevel.WARN,
                ),
            )
    for t in record.targets:
        if t.share_vs_null is not None:
            rec.log(f"audit/ig_vs_null/{t.name}", rr.Scalars(float(t.share_vs_null.effect)))
    show = {t.name for t in record.targets} if targets is None else set(targets)
    for name in sorted({t for (t, _) in maps} & show):
        cams = [c for (t, c) in maps if t == name]
        peak = max((float(np.percentile(np.abs(maps[(name, c)]), 99)) for c in cams), default=0)
        if peak <= 0:
            peak = max((float(np.abs(maps[(name, c)]).max()) for c in cams), default=1.0) or 1.0
        for c in cams:
            rgba = colorize(maps[(name, c)], peak, size=image_size)
            rec.log(
                f"{ents.get(c, f'cam{c}')}/ig/{name}",
                rr.EncodedImage(
                    contents=_encode_png(rgba),
                    media_type="image/png",
                    draw_order=HEATMAP_DRAW_ORDER,
                ),
            )
    disks = {s.cam: s for s in cf.marker_disks}
    for c, ent in ents.items():
        s = disks.get(c)
        if s is not None and len(s.radii_px):
            strips = [marker_outline(uv, r) for uv, r in zip(s.centres_uv, s.radii_px, strict=True)]
            rec.log(f"{ent}/ig/markers", rr.LineStrips2D(strips, colors=_FLAG_COLOR, radii=0.7))
        else:
            rec.log(f"{ent}/ig/markers", rr.Clear(recursive=False))
        null = [n for ns in cf.null_disks[:_NULL_SETS_SHOWN] for n in ns if n.cam == c]
        if null:
            strips = [
                marker_outline(uv, r)
                for n in null
                for uv, r in zip(n.centres_uv, n.radii_px, strict=True)
            ]
            rec.log(f"{ent}/ig/null_disks", rr.LineStrips2D(strips, colors=_NULL_COLOR, radii=0.5))
        else:
            rec.log(f"{ent}/ig/null_disks", rr.Clear(recursive=False))
        if images is not None and c in images and s is not None and len(s.radii_px):
            painted = inpaint_disks(images[c], s.centres_uv, s.radii_px)
            rec.log(
                f"{ent}/inpainted",
                rr.EncodedImage(
                    contents=_encode_png(painted),
                    media_type="image/png",
                    draw_order=INPAINTED_DRAW_ORDER,
                ),
            )
        elif images is not None:
            rec.log(f"{ent}/inpainted", rr.Clear(recursive=False))
