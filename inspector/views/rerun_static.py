"""Static parts of the sequence view: time-series styles and the text panel's pages."""

from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np
import rerun as rr

from inspector.geometry.camera import PinholeCamera
from inspector.geometry.rig import StereoRig

from .inputs import PredictionSource, SequenceInfo
from .safe_text import escape
from .style import LayerStyle
from .summary import NOT_PREDICTED

__all__ = [
    "ORIENTATION_TEXT",
    "calibration_markdown",
    "log_series_styles",
    "orientation_markdown",
    "sequence_markdown",
]

#: The text entity shown in the orientation panels' place for sources without orientation.
ORIENTATION_TEXT = "info/orientation"

CAMERAS = ("cam0", "cam1")


def _rgb(color: tuple[int, int, int]) -> list[int]:
    return [int(c) for c in color]


def log_series_styles(rec: rr.RecordingStream, styles: Sequence[LayerStyle]) -> None:
    """Names and colours of every time series (static), one set per prediction source."""
    for style in styles:
        k, c = style.key, _rgb(style.color)
        name = style.label.split(": ", 1)[-1]
        for cam in CAMERAS:
            rec.log(
                f"metrics/uv_err_px/{k}/{cam}",
                rr.SeriesLines(
                    colors=c if cam == "cam0" else [v // 2 for v in c], names=f"{name} {cam}"
                ),
                static=True,
            )
        for prefix in (
            "metrics/error_3d_mm",
            "metrics/orient_err_deg",
            "metrics/score",
            "metrics/track_sigma_mm",
        ):
            rec.log(f"{prefix}/{k}", rr.SeriesLines(colors=c, names=name), static=True)
        for shade, axis in zip((1.0, 0.7, 0.45), ("yaw", "pitch", "roll"), strict=True):
            rec.log(
                f"metrics/ypr_err_rad/{k}/{axis}",
                rr.SeriesLines(colors=[int(v * shade) for v in c], names=f"{name} {axis}"),
                static=True,
            )
        rec.log(
            f"metrics/stereo/{k}/disagreement_mm",
            rr.SeriesLines(colors=c, names=f"{name}: z(stereo) - z(pred), mm"),
            static=True,
        )
        rec.log(
            f"metrics/stereo/{k}/z_pred_m",
            rr.SeriesLines(colors=c, names=f"{name}: predicted z, m"),
            static=True,
        )
        rec.log(
            f"metrics/stereo/{k}/z_stereo_m",
            rr.SeriesPoints(colors=c, names=f"{name}: triangulated z, m", marker_sizes=1.5),
            static=True,
        )
    rec.log(
        "metrics/error_3d_mm/threshold_3cm",
        rr.SeriesLines(colors=[200, 0, 0], names="review threshold: 3D error 30 mm"),
        static=True,
    )


def sequence_markdown(info: SequenceInfo | None, sources: Sequence[PredictionSource]) -> str:
    """The text panel's sequence page: metadata, prediction files, other records."""
    if info is None:
        return "# Sequence\n\n(no metadata)"
    lines = [f"# {info.path}", "", f"- sequence id: `{info.sequence_id}`"]
    lines.append(f"- frames: {info.num_frames}")
    for key in ("user", "pattern", "controller", "lighting", "size", "seed"):
        if key in info.session:
            lines.append(f"- {key}: {info.session[key]}")
    for key, value in info.session.items():
        if key not in {"user", "pattern", "controller", "lighting", "size", "seed"}:
            lines.append(f"- {key}: {json.dumps(value) if not isinstance(value, str) else value}")
    for s in sources:
        meta = ", ".join(f"{k}={v}" for k, v in s.metadata.items() if k != "sequence_id")
        lines.append(f"- predictions **{s.name}** ({s.variant}): {meta}")
    for name, record in info.extra.items():
        lines += ["", f"## {name}", "", "```json", json.dumps(record, indent=1)[:4000], "```"]
    return "\n".join(lines)


def orientation_markdown(sources: Sequence[PredictionSource]) -> str:
    """The text in the orientation panels' place: which sources give no orientation."""
    lines = ["# Orientation error", ""]
    for src in sources:
        variant = f" (variant {escape(src.variant)})" if src.variant else ""
        lines.append(f"- **{escape(src.name)}**{variant}: {NOT_PREDICTED}")
    return "\n".join(lines)


def calibration_markdown(rig: StereoRig, rectified: PinholeCamera | None) -> str:
    """The text panel's calibration page: both fisheye models, extrinsics, rectified view."""
    lines = ["# Calibration", ""]
    for name, cam in (("cam0", rig.cam0), ("cam1", rig.cam1)):
        lines.append(f"- **{name}** {cam.describe()}")
    T = rig.T_cam0_cam1
    lines.append(f"- baseline {rig.baseline_m * 1000:.1f} mm")
    lines += ["", "`T_cam0_cam1` =", "```", np.array2string(T, precision=5), "```"]
    if rectified is not None:
        p = rectified
        lines.append(
            f"- rectified cam0 view (pinhole): {p.width}x{p.height}, f {p.fx:.1f} px "
            "(3D entities are projected only there; fisheye overlays are computed with the "
            "camera model above)"
        )
    return "\n".join(lines)
