"""What the review page shows of an item's evidence: a bar per source, the IMU-vs-label plot.

Pure functions from :class:`~inspector.review.evidence_table.StoredEvidence` to the Markdown of
the evidence panel and the arrays of its uPlot chart; :mod:`inspector.review.display` puts them
into the tab. Every text goes through :func:`inspector.views.safe_text.escape` (viser renders
HTML inside Markdown).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from inspector.views.safe_text import escape, escape_cell

from .calibration import COVARIATES, FEATURES
from .evidence_table import StoredEvidence

__all__ = ["BAR_CELLS", "evidence_markdown", "imu_plot_data"]

#: Width of a source's bar, in characters.
BAR_CELLS = 12
#: A source's bar is full at this many times its feature scale (``log1p`` of it).
_FULL = math.log1p(50.0)
_UNITS = {
    "imu_gyro_rad_s": "rad/s",
    "imu_accel_m_s2": "m/s²",
    "imu_orient_deg": "°",
    "imu_position_mm": "mm",
    "head_orient_deg": "°",
    "head_position_mm": "mm",
    "temporal_mm": "mm",
    "label_jump": "× limit",
    "stereo": "× limit",
    "model_mahalanobis": "σ",
    "tip_error_mm": "mm",
}
_TITLES = {
    "imu_gyro": "IMU gyro vs label",
    "imu_accel": "IMU accel vs label",
    "imu_orient": "orientation via gyro",
    "imu_position": "position via accel",
    "head_orient": "headset orientation via gyro",
    "head_position": "headset position via accel",
    "temporal": "temporal (robust fit)",
    "label_jump": "label jump",
    "stereo": "stereo labels",
    "model": "model, in its σ",
    "tip_error": "3D error (rule 3)",
}


def _bar(fraction: float) -> str:
    k = int(round(max(0.0, min(1.0, fraction)) * BAR_CELLS))
    return "█" * k + "░" * (BAR_CELLS - k)


def evidence_markdown(stored: StoredEvidence, frame: int) -> str:
    """The evidence panel for ``frame`` (one row and bar per source; "missing" where none)."""
    fi = stored.evidence.frame_index
    hit = np.flatnonzero(fi == int(frame))
    if hit.size == 0:
        return "**Evidence:** none stored for this frame (scored before schema 5: score again)"
    k = int(hit[0])
    p = float(stored.probability[k])
    lines = [
        f"**Label-error probability {p:.2f}** (frame {int(frame)}, evidence "
        f"{escape(stored.subset[k])})",
        "",
        "| source | | value |",
        "|---|---|---|",
    ]
    for f in FEATURES:
        if f.name in COVARIATES:
            continue
        x = float(stored.evidence.column(f.column)[k])
        title = escape_cell(_TITLES.get(f.name, f.name))
        if not math.isfinite(x):
            lines.append(f"| {title} | {'·' * BAR_CELLS} | missing |")
            continue
        frac = math.log1p(max(x, 0.0) / f.scale) / _FULL
        unit = escape_cell(_UNITS.get(f.column, ""))
        lines.append(f"| {title} | `{_bar(frac)}` | {x:.3g} {unit} |")
    return "\n".join(lines)


def imu_plot_data(
    stored: StoredEvidence, *, t0_ns: int
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None:
    """(t_s from ``t0_ns``, |ω| the label implies, |ω| the gyro measured) per frame, rad/s; None
    when the recording has no IMU evidence. NaN values become gaps in the chart."""
    ev = stored.evidence
    if not np.isfinite(ev.omega_imu_rad_s).any():
        return None
    t = (ev.timestamps_ns - int(t0_ns)).astype(np.float64) * 1e-9
    return t, ev.omega_label_rad_s.copy(), ev.omega_imu_rad_s.copy()
