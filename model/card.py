"""Model cards for bundled checkpoints: what it was trained on, how long, what it reaches."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

__all__ = ["PAPER", "render_card", "table"]

# The paper's Table 2-4 figures (SSD-AF rows).
PAPER: dict[str, dict[str, Any]] = {
    "2d": {
        "title": "SSD-AF-2D",
        "0.05": 0.9140,
        "0.25": 0.8469,
        "0.5": 0.5180,
        "uv_mae": 12.41,
        "uv_rmse": 30.01,
    },
    "3d": {
        "title": "SSD-AF-3D",
        "0.05": 0.9380,
        "0.25": 0.8761,
        "0.5": 0.5131,
        "uv_mae": 10.23,
        "uv_rmse": 24.38,
        "xyz_mae": 0.0493,
        "xyz_rmse": 0.0937,
    },
    "stereo3d": {
        "title": "SSD-AF-Stereo3D",
        "0.05": 0.9534,
        "0.25": 0.9533,
        "0.5": 0.7767,
        "uv_mae": 8.45,
        "uv_rmse": 23.25,
        "xyz_mae": 0.0335,
        "xyz_rmse": 0.0776,
    },
    "3d-axisbinned": {
        "title": "SSD-AF-3D-AxisBinned",
        "xyz_mae": 0.0503,
        "ypr": (0.1231, 0.8594, 0.5256),
    },
}


def _f(v: Any, nd: int = 4) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return f"{v:.{nd}f}"


def _mm(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return "inf" if math.isinf(v) else f"{1000 * v:.1f}"


def _row(name: str, res: dict[str, Any]) -> str:
    d = res["detection"]
    f = res["fields"]
    uv = f.get("uv0_px", {})
    xyz = f.get("xyz_m", {})
    e3 = f.get("error_3d_m", {})
    ypr = f.get("ypr_rad", {})
    far = (
        f"{100 * e3['over_30mm_share']:.1f} % ({e3['flagged_total']} flagged)"
        if e3.get("n")
        else "–"
    )
    return (
        f"| {name} | {_f(d['0.05']['paper_map'])} | {_f(d['0.25']['paper_map'])} | "
        f"{_f(d['0.5']['paper_map'])} | {_f(d['0.05']['ap'])} / {_f(d['0.5']['ap'])} | "
        f"{_f(uv.get('mae'), 2)} | {_f(uv.get('rmse'), 2)} | {_f(xyz.get('mae'))} | "
        f"{_f(xyz.get('rmse'))} | {_mm(e3.get('mean'))} / {_mm(e3.get('median'))} / "
        f"{_mm(e3.get('p95'))} | {far} | {_f(ypr.get('yaw_mae'), 3)} / "
        f"{_f(ypr.get('pitch_mae'), 3)} / {_f(ypr.get('roll_mae'), 3)} |"
    )


TABLE_HEADER = (
    "| model | mAP@0.05 | mAP@0.25 | mAP@0.5 | AP@0.05 / AP@0.5 | uv MAE px | uv RMSE px | "
    "xyz MAE (per axis) m | xyz RMSE (per axis) m | 3D error (mean / median / p95 distance) mm | "
    "TPs > 30 mm | yaw / pitch / roll MAE rad |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def table(evals: list[tuple[str, dict[str, Any]]], *, paper: bool = True) -> list[str]:
    """Markdown rows of the eval table (ours, then the paper's Tables 2-4 where given)."""
    lines = [TABLE_HEADER, *(_row(row, res) for row, res in evals)]
    if paper:
        for p in PAPER.values():
            ypr = p.get("ypr")
            lines.append(
                f"| paper {p['title']} (real data) | {_f(p.get('0.05'))} | {_f(p.get('0.25'))} | "
                f"{_f(p.get('0.5'))} | – | {_f(p.get('uv_mae'), 2)} | {_f(p.get('uv_rmse'), 2)} | "
                f"{_f(p.get('xyz_mae'))} | {_f(p.get('xyz_rmse'))} | – | – | "
                + (" / ".join(f"{a:.3f}" for a in ypr) if ypr else "–")
                + " |"
            )
    return lines


def render_card(
    *,
    name: str,
    title: str,
    variant: str,
    run: dict[str, Any],
    evals: list[tuple[str, dict[str, Any]]],
    commands: list[str],
    notes: list[str],
) -> str:
    """Markdown text of a model card.

    Args:
        name: file stem of the checkpoint (``ssdaf-stereo3d``).
        run: the run folder's ``run.json``.
        evals: (row name, ``inspector eval`` JSON) pairs to tabulate.
        commands: the exact commands that reproduce it.
        notes: honest remarks (what it does not reach, why).
    """
    sessions = run.get("sessions", [])
    steps = sessions[-1]["last_step"] if sessions else 0
    ips = [s["images_per_s"] for s in sessions if s.get("images_per_s")]
    lines = [
        f"# {name}.pt — {title}",
        "",
        f"Variant `{variant}` of the registry (`model/variants.py`), MobileNet v1 x0.25 + SSD"
        " heads,"
        " 320x240 input. Load with `model.load_parts(path)`; `inspector predict REC.mcap --ckpt "
        f"model/weights/{name}.pt`.",
        "",
        "## Data",
        f"- simulated sequences (`inspector.synth`, 320x240, labelled by `inspector.labelling`); "
        f"{run.get('sequences', '?')} training sequences, {run.get('train_frames', '?')} training "
        f"frames ({run.get('train_frames_with_box', '?')} with a box in cam0)",
        f"- users trained on: {run.get('train_users')}; **validation users (chosen once, before "
        f"training; every choice made on them): {run.get('val_users') or 'none'}**; **held out "
        f"for test: {run.get('test_users')}** (the final figures only)",
        f"- data given: {', '.join(run.get('data', []))}",
        "",
        "## Training",
        f"- {steps} optimiser steps at batch {run.get('train_config', {}).get('batch_size', '?')},"
        f" Adam lr {run.get('train_config', {}).get('lr', '?')} (cosine), random contrast and "
        "brightness; mono variants also train on cam1's images",
        f"- wall time {run.get('total_wall_s', 0) / 60:.1f} min on 2 shared CPU cores, 1 torch "
        f"thread ({', '.join(f'{v:.1f}' for v in ips)} images/s)",
        "",
        "## Evaluation (held-out users)",
        "",
        "paper mAP = the paper's precision tp/(tp+fp) at t_c = 0.0001; AP = standard average "
        "precision over score thresholds (see `model/metrics.py`). uv in pixels of the 640x480 "
        "image. xyz MAE / RMSE (per axis) = the paper's figure, over x, y, z, metres; 3D error ="
        " distance between predicted and labelled tip, mm (median and p95 count a flagged tip as"
        " a miss, an infinite error; the mean is over the others); TPs > 30 mm = the share of "
        "true positives the review queue's 30 mm rule would flag (flagged tips included). "
        "Orientation: MAE of yaw, pitch, roll of R_cam0_tip (`ypr_from_R`), radians.",
        "",
        *table(evals),
    ]
    lines += [
        "",
        "## Notes",
        *[f"- {n}" for n in notes],
        "",
        "## Reproduce",
        "",
        "```sh",
        *commands,
        "```",
        "",
    ]
    return "\n".join(lines)


def write_card(path: str | Path, text: str) -> None:
    Path(path).write_text(text)
