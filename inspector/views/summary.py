"""Per-sequence error summary, accumulated frame by frame in constant memory."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from .scene import FrameScene

__all__ = ["ErrorSummary", "RunningStat"]


@dataclass
class RunningStat:
    """Count, mean absolute value and RMS of a stream of values (NaNs are skipped)."""

    n: int = 0
    sum_abs: float = 0.0
    sum_sq: float = 0.0
    max_abs: float = 0.0

    def add(self, value: float) -> None:
        if not math.isfinite(value):
            return
        self.n += 1
        self.sum_abs += abs(value)
        self.sum_sq += value * value
        self.max_abs = max(self.max_abs, abs(value))

    @property
    def mae(self) -> float:
        return self.sum_abs / self.n if self.n else math.nan

    @property
    def rmse(self) -> float:
        return math.sqrt(self.sum_sq / self.n) if self.n else math.nan


@dataclass
class _SourceSummary:
    frames: int = 0
    detected: int = 0
    flagged: int = 0
    uv0: RunningStat = field(default_factory=RunningStat)
    uv1: RunningStat = field(default_factory=RunningStat)
    err3d: RunningStat = field(default_factory=RunningStat)
    orient: RunningStat = field(default_factory=RunningStat)
    ypr: tuple[RunningStat, RunningStat, RunningStat] = field(
        default_factory=lambda: (RunningStat(), RunningStat(), RunningStat())
    )
    stereo: RunningStat = field(default_factory=RunningStat)
    #: Whether any frame of the source gave an orientation (2D / 3D / Stereo3D never do).
    has_orientation: bool = False


@dataclass
class ErrorSummary:
    """Running summary of a sequence: cleaning states and each prediction source's errors.

    Errors are counted on kept frames only (the frames a training or test set would hold).

    Attributes:
        image_size: (width, height) of the recording's images: the pixel grid of the uv
            errors, which the tables name; None leaves it unnamed.
    """

    states: dict[str, int] = field(default_factory=dict)
    sources: dict[str, _SourceSummary] = field(default_factory=dict)
    image_size: tuple[int, int] | None = None

    def add(self, scene: FrameScene) -> None:
        self.states[scene.state] = self.states.get(scene.state, 0) + 1
        for p in scene.predictions:
            s = self.sources.setdefault(p.source.name, _SourceSummary())
            s.has_orientation |= p.R_cam0_tip is not None
            if scene.state != "kept":
                continue
            m = p.metrics
            s.frames += 1
            s.detected += int(math.isfinite(m.score))
            s.flagged += int(m.flagged)
            s.uv0.add(m.uv_err_px[0])
            s.uv1.add(m.uv_err_px[1])
            s.err3d.add(m.error_3d_mm)
            s.orient.add(m.orient_err_deg)
            for acc, v in zip(s.ypr, m.ypr_err_rad, strict=True):
                acc.add(v)
            s.stereo.add(m.stereo_disagreement_mm)

    def markdown(self, *, cell: Callable[[object], str] = str) -> str:
        """The summary as Markdown tables.

        Args:
            cell: how a name from a file (a label state, a model name) is written into a cell;
                web pages pass ``inspector.views.safe_text.escape_cell`` (viser renders HTML
                inside Markdown), the terminal keeps ``str``.
        """
        total = sum(self.states.values())
        lines = ["### Cleaning", "", "| state | frames | share |", "|---|---|---|"]
        for state, n in sorted(self.states.items(), key=lambda kv: -kv[1]):
            lines.append(f"| {cell(state)} | {n} | {100.0 * n / max(total, 1):.1f} % |")
        if self.sources:
            lines += [
                "",
                "### Prediction errors (kept frames)",
                "",
                "| model | frames | detected | uv MAE cam0 px | uv RMSE px "
                "| 3D error (mean distance) mm | 3D error (RMS distance) mm | orient MAE deg "
                "| yaw / pitch / roll MAE rad | stereo z MAE mm | flagged: 3D error > 3 cm |",
                "|---|---|---|---|---|---|---|---|---|---|---|",
            ]
            for name, s in self.sources.items():
                lines.append(
                    f"| {cell(name)} | {s.frames} | {s.detected} | {_num(s.uv0.mae, 2)} "
                    f"| {_num(s.uv0.rmse, 2)} | {_num(s.err3d.mae, 1)} | {_num(s.err3d.rmse, 1)} "
                    f"| {_orient(s)} | {_ypr(s)} | {_num(s.stereo.mae, 1)} | {s.flagged} |"
                )
            if self.image_size is not None:
                w, h = self.image_size
                lines += [
                    "",
                    f"uv errors are in pixels of this recording's {w}×{h} images "
                    "(the model's input is rescaled back to them).",
                ]
        return "\n".join(lines)


#: What the orientation cell says for a source that never predicts one.
NOT_PREDICTED = "not predicted by this variant"


def _num(value: float, digits: int) -> str:
    return f"{value:.{digits}f}" if math.isfinite(value) else "–"


def _orient(s: _SourceSummary) -> str:
    return _num(s.orient.mae, 1) if s.has_orientation else NOT_PREDICTED


def _ypr(s: _SourceSummary) -> str:
    if not s.has_orientation:
        return NOT_PREDICTED
    return " / ".join(_num(a.mae, 3) for a in s.ypr)
