"""viser layer of the integrated-gradients panel: heatmap over the GUI images, target choice,
marker regions, the marker share over time and the flagged frames.

Takes an explicit ``viser.ViserServer`` and in-memory audit data (records and a maps lookup,
see :class:`AuditLayerData`); never opens a file. The sequence app calls :meth:`overlay` on
each camera image before showing it and :meth:`set_frame` when the frame changes.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from .audit_rerun import colorize, legend_image
from .safe_text import escape, escape_cell

__all__ = ["AuditLayerData", "AuditViserPanel", "blend_heatmap"]

MapsLookup = Callable[[int], Mapping[tuple[str, int], np.ndarray]]


@dataclass
class AuditLayerData:
    """What the panel draws.

    Attributes:
        records: the ``/audit/frame`` records (any order).
        maps: ``maps(timestamp_ns)`` → ``{(target, cam): (H, W) attribution}`` (model input
            resolution); e.g. ``lambda ts: reader.maps(ts).maps`` of an ``AuditReader``.
        meta: the audit file's ``audit`` metadata (checkpoint, baseline, ...), for the text.
    """

    records: Sequence[Mapping[str, Any]]
    maps: MapsLookup
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.by_frame: dict[int, Mapping[str, Any]] = {
            int(r["frame_index"]): r for r in self.records
        }
        self.targets: list[str] = (
            [t["name"] for t in self.records[0]["targets"]] if self.records else []
        )


def _share(record: Mapping[str, Any], target: str) -> float | None:
    for t in record["targets"]:
        if t["name"] == target:
            return t.get("share", {}).get("all", {}).get("value")
    return None


def blend_heatmap(
    image: np.ndarray,
    attribution: np.ndarray,
    peak: float,
    *,
    opacity: float = 1.0,
    markers: Sequence[Mapping[str, Any]] = (),
    marker_extra_px: float = 0.0,
) -> np.ndarray:
    """The heatmap of ``attribution`` blended over ``image``, marker regions outlined.

    Args:
        image: (H, W) mono8 or (H, W, 3) RGB uint8, full resolution.
        attribution: (h, w) map at the model input's resolution (resampled to the image).
        peak: |A| of full colour. opacity: scales the heatmap's alpha (0..1).
        markers: marker dicts (``uv``, ``radius_px``, ``visible``) of this camera.
        marker_extra_px: dilation added to the drawn radius, pixels of the image.

    Returns:
        (H, W, 3) uint8 RGB.
    """
    rgb = image if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    h, w = rgb.shape[:2]
    heat = colorize(attribution, peak, size=(w, h))
    a = heat[..., 3:4].astype(np.float32) / 255.0 * float(np.clip(opacity, 0.0, 1.0))
    out = (rgb.astype(np.float32) * (1 - a) + heat[..., :3].astype(np.float32) * a).astype(np.uint8)
    for m in markers:
        if m.get("uv") is None:
            continue
        u, v = m["uv"]
        if m.get("visible"):
            r = max(1, int(round(float(m["radius_px"]) + marker_extra_px)))
            cv2.circle(out, (int(round(u)), int(round(v))), r, (255, 200, 0), 1, cv2.LINE_AA)
        else:
            cv2.drawMarker(
                out, (int(round(u)), int(round(v))), (128, 128, 128), cv2.MARKER_CROSS, 5
            )
    return out


class AuditViserPanel:
    """The "Integrated gradients" GUI folder of a viser server.

    Args:
        server: the app's ``viser.ViserServer``.
        data: the audit to show.
        threshold: share above which a frame is flagged (editable in the GUI).
        on_jump: called with a frame index when the user picks a flagged frame.
    """

    def __init__(
        self,
        server: Any,
        data: AuditLayerData,
        *,
        threshold: float = 3.0,
        on_jump: Callable[[int], None] | None = None,
    ) -> None:
        import viser.uplot as uplot

        self.server = server
        self.data = data
        self.on_jump = on_jump
        self._frame: int | None = None
        self._cache: tuple[int, Mapping[tuple[str, int], np.ndarray]] | None = None
        gui = server.gui
        targets = data.targets or ["score"]
        with gui.add_folder("Integrated gradients"):
            m = data.meta
            # The metadata and the records come from the audit file: escaped (safe_text).
            gui.add_markdown(
                f"{escape(m.get('checkpoint', '?'))} · baseline {escape(m.get('baseline', '?'))}"
                f" · {escape(m.get('steps', '?'))} steps · dilation "
                f"{escape(m.get('dilate_px', '?'))} px · {len(data.records)} frames audited"
            )
            self.g_show = gui.add_checkbox("heatmap", True)
            self.g_target = gui.add_dropdown("target", tuple(targets), initial_value=targets[0])
            self.g_opacity = gui.add_slider(
                "opacity", min=0.0, max=1.0, step=0.05, initial_value=0.8
            )
            self.g_threshold = gui.add_number(
                "flag above", initial_value=float(threshold), step=0.5
            )
            gui.add_image(
                legend_image(), label="red raises the target, blue lowers it", format="png"
            )
            frames = np.array(sorted(data.by_frame), dtype=np.float64)
            series = [uplot.Series(label="frame")]
            cols = [frames]
            for k, t in enumerate(targets):
                vals = [_share(data.by_frame[int(f)], t) for f in frames]
                cols.append(np.array([np.nan if v is None else v for v in vals], dtype=np.float64))
                series.append(
                    uplot.Series(label=t, stroke=f"hsl({(67 * k) % 360}, 70%, 50%)", width=1.5)
                )
            cols.append(np.full(frames.shape, float(threshold)))
            series.append(uplot.Series(label="threshold", stroke="#ffc800", dash=[4, 4], width=1))
            self.g_plot = (
                gui.add_uplot(
                    tuple(cols),
                    tuple(series),
                    title="marker share (pooled over cameras)",
                    aspect=2.0,
                )
                if frames.size >= 1
                else None
            )
            self.g_frame_md = gui.add_markdown("")
            self.g_flagged = gui.add_dropdown("flagged frames", ("-",), initial_value="-")
        self._refresh_flags()

        @self.g_threshold.on_update
        def _(_event: Any) -> None:
            self._refresh_flags()

        @self.g_flagged.on_update
        def _(_event: Any) -> None:
            v = self.g_flagged.value
            if v != "-" and self.on_jump is not None:
                self.on_jump(int(v.split()[1]))

    def flagged(self) -> list[tuple[int, float, str]]:
        """(frame, share, target) of the frames whose largest share exceeds the threshold."""
        thr = float(self.g_threshold.value)
        out = []
        for f, r in sorted(self.data.by_frame.items()):
            best = max(
                (
                    (v, t["name"])
                    for t in r["targets"]
                    if (v := t.get("share", {}).get("all", {}).get("value")) is not None
                ),
                default=None,
            )
            if best is not None and best[0] > thr:
                out.append((f, float(best[0]), best[1]))
        return out

    def _refresh_flags(self) -> None:
        opts = ["-"] + [f"frame {f} share {v:.2f} ({t})" for f, v, t in self.flagged()]
        self.g_flagged.options = tuple(opts)
        self.g_flagged.value = "-"

    def _maps(self, frame_index: int) -> Mapping[tuple[str, int], np.ndarray] | None:
        rec = self.data.by_frame.get(int(frame_index))
        if rec is None:
            return None
        if self._cache is None or self._cache[0] != frame_index:
            self._cache = (frame_index, self.data.maps(int(rec["timestamp_ns"])))
        return self._cache[1]

    def set_frame(self, frame_index: int) -> None:
        """Updates the frame's text (shares, completeness) for ``frame_index``."""
        self._frame = int(frame_index)
        rec = self.data.by_frame.get(self._frame)
        if rec is None:
            self.g_frame_md.content = f"frame {frame_index}: not audited"
            return
        lines = [
            f"**frame {frame_index}** · anchor {escape(rec['anchor']['index'])} "
            f"(p = {float(rec['anchor']['score']):.3f}) · "
            f"{escape(rec.get('num_visible_markers', 0))} visible markers",
            "",
            "| target | share | completeness |",
            "|---|---|---|",
        ]
        for t in rec["targets"]:
            s = t["share"]["all"]
            c = t["completeness"]
            sv = (
                f"{float(s['value']):.2f}"
                if s["value"] is not None
                else f"– ({escape_cell(s.get('reason'))})"
            )
            ok = "ok" if c["ok"] else "off"
            rel = c["relative_error"]
            rel_s = "–" if rel is None else f"{100 * rel:.1f}%"
            lines.append(f"| {escape_cell(t['name'])} | {sv} | {rel_s} {ok} |")
        self.g_frame_md.content = "\n".join(lines)

    def overlay(self, cam: int, frame_index: int, image: np.ndarray) -> np.ndarray:
        """``image`` with the selected target's heatmap and marker regions, if audited and on."""
        if not bool(self.g_show.value):
            return image
        maps = self._maps(frame_index)
        rec = self.data.by_frame.get(int(frame_index))
        target = str(self.g_target.value)
        if maps is None or rec is None or (target, cam) not in maps:
            return image
        cams = [c for (t, c) in maps if t == target]
        peak = max(float(np.percentile(np.abs(maps[(target, c)]), 99)) for c in cams) or 1.0
        settings = rec.get("settings", {}) or {}
        img_size, in_size = settings.get("image_size"), settings.get("input_size")
        to_full = img_size[0] / in_size[0] if img_size and in_size else 1.0
        return blend_heatmap(
            image,
            maps[(target, cam)],
            peak,
            opacity=float(self.g_opacity.value),
            markers=[m for m in rec.get("markers", []) if m["cam"] == cam],
            marker_extra_px=float(settings.get("dilate_px", 0.0)) * to_full,
        )
