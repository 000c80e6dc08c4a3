"""viser layer of the marker audit: the verdict, the counterfactual effect against its null
distribution over the frames, the heatmap over the GUI images, the images with the markers
painted out, and the frames worth a look.

Takes an explicit ``viser.ViserServer`` and in-memory audit data (typed records and a maps
lookup, see :class:`AuditLayerData`); never opens a file. The sequence app calls
:meth:`AuditViserPanel.source_image` on each camera image before drawing its overlays (the
"markers painted out" toggle), :meth:`AuditViserPanel.overlay` on the drawn image (the
heatmap) and :meth:`AuditViserPanel.set_frame` when the frame changes. Every string that comes
from a file is escaped before it reaches viser's Markdown (which renders HTML).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from inspector.audit.inpaint import inpaint_disks
from inspector.audit.records import COMPONENT_UNITS, COMPONENTS, AuditFrame, AuditMeta
from inspector.audit.verdict import AuditVerdict

from .audit_rerun import colorize, frame_markdown, legend_image, verdict_markdown

__all__ = ["AuditLayerData", "AuditViserPanel", "blend_heatmap"]

MapsLookup = Callable[[int], Mapping[tuple[str, int], np.ndarray]]


@dataclass
class AuditLayerData:
    """What the panel draws.

    Attributes:
        records: the ``/audit/frame`` records (any order).
        maps: ``maps(timestamp_ns)`` → ``{(target, cam): (H, W) attribution}`` (model input
            resolution); e.g. ``lambda ts: reader.maps(ts).maps`` of an ``AuditReader``.
        meta: the audit file's metadata.
        verdict: its ``audit_result`` (None: recomputed from the records).
    """

    records: Sequence[AuditFrame]
    maps: MapsLookup
    meta: AuditMeta
    verdict: AuditVerdict | None = None
    by_frame: dict[int, AuditFrame] = field(init=False)

    def __post_init__(self) -> None:
        from inspector.audit.verdict import recording_verdict

        self.by_frame = {int(r.frame_index): r for r in self.records}
        if self.verdict is None:
            self.verdict = recording_verdict(
                list(self.records), image_width=int(self.meta.image_size[0])
            )

    @property
    def targets(self) -> list[str]:
        return list(self.meta.targets)


def blend_heatmap(
    image: np.ndarray,
    attribution: np.ndarray,
    peak: float,
    *,
    opacity: float = 1.0,
    disks: Sequence[tuple[float, float, float]] = (),
    null_disks: Sequence[tuple[float, float, float]] = (),
) -> np.ndarray:
    """The heatmap of ``attribution`` blended over ``image``, marker and null disks outlined.

    Args:
        image: (H, W) mono8 or (H, W, 3) RGB uint8, full resolution.
        attribution: (h, w) map at the model input's resolution (resampled to the image).
        peak: |A| of full colour. opacity: scales the heatmap's alpha (0..1).
        disks: (u, v, r) of the painted-out marker disks (yellow), pixels of the image.
        null_disks: (u, v, r) of null disks to outline (grey).

    Returns:
        (H, W, 3) uint8 RGB.
    """
    rgb = image if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
    h, w = rgb.shape[:2]
    heat = colorize(attribution, peak, size=(w, h))
    a = heat[..., 3:4].astype(np.float32) / 255.0 * float(np.clip(opacity, 0.0, 1.0))
    out = (rgb.astype(np.float32) * (1 - a) + heat[..., :3].astype(np.float32) * a).astype(np.uint8)
    for (u, v, r), color in [(d, (160, 160, 160)) for d in null_disks] + [
        (d, (255, 200, 0)) for d in disks
    ]:
        cv2.circle(
            out, (int(round(u)), int(round(v))), max(1, int(round(r))), color, 1, cv2.LINE_AA
        )
    return out


def _disks(record: AuditFrame, cam: int) -> list[tuple[float, float, float]]:
    for s in record.counterfactual.marker_disks:
        if s.cam == cam:
            return [
                (float(u), float(v), float(r))
                for (u, v), r in zip(s.centres_uv, s.radii_px, strict=True)
            ]
    return []


class AuditViserPanel:
    """The "Marker audit" GUI folder of a viser server.

    Args:
        server: the app's ``viser.ViserServer``.
        data: the audit to show.
        on_jump: called with a frame index when the user picks a frame worth a look.
    """

    def __init__(
        self,
        server: Any,
        data: AuditLayerData,
        *,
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
        frames = np.array(sorted(data.by_frame), dtype=np.float64)
        with gui.add_folder("Marker audit"):
            self.g_verdict = gui.add_markdown(verdict_markdown(data.verdict, data.meta))
            gui.add_markdown(f"{len(data.records)} frames audited")
            self.g_component = gui.add_dropdown("effect of", COMPONENTS, initial_value="tip_uv_px")
            self.g_plots: dict[str, Any] = {}
            for c in COMPONENTS:
                cols, series = self._series(frames, c, uplot)
                self.g_plots[c] = gui.add_uplot(
                    cols,
                    series,
                    title=f"markers painted out vs the null ({c}{COMPONENT_UNITS[c]})",
                    aspect=2.0,
                    visible=c == "tip_uv_px",
                )
            self.g_painted = gui.add_checkbox("markers painted out", False)
            self.g_null = gui.add_checkbox("null disks", False)
            self.g_show = gui.add_checkbox("heatmap", True)
            self.g_target = gui.add_dropdown("target", tuple(targets), initial_value=targets[0])
            self.g_opacity = gui.add_slider(
                "opacity", min=0.0, max=1.0, step=0.05, initial_value=0.8
            )
            gui.add_image(
                legend_image(), label="red raises the target, blue lowers it", format="png"
            )
            self.g_frame_md = gui.add_markdown("")
            looks = ["-"] + [
                f"frame {r.frame_index} {c} z {t.z:+.1f} p {t.p:.2g}"
                for r, c, t in self.worth_a_look()
            ]
            self.g_look = gui.add_dropdown("worth a look", tuple(looks), initial_value="-")

        @self.g_component.on_update
        def _(_event: Any) -> None:
            for c, h in self.g_plots.items():
                h.visible = c == self.g_component.value

        @self.g_look.on_update
        def _(_event: Any) -> None:
            v = self.g_look.value
            if v != "-" and self.on_jump is not None:
                self.on_jump(int(v.split()[1]))

    def _series(self, frames: np.ndarray, c: str, uplot: Any) -> tuple[tuple, tuple]:
        eff, mean, p95 = [], [], []
        for f in frames:
            t = self.data.by_frame[int(f)].counterfactual.tests.get(c)
            eff.append(np.nan if t is None else t.effect)
            mean.append(np.nan if t is None else t.null_median)
            p95.append(np.nan if t is None or not t.null else float(np.percentile(t.null, 95)))
        cols = (frames, np.array(eff), np.array(mean), np.array(p95))
        series = (
            uplot.Series(label="frame"),
            uplot.Series(label="markers", stroke="#ff7800", width=2, points={"show": True}),
            uplot.Series(label="null median", stroke="#78a0ff", width=1.5),
            uplot.Series(label="null 95 %", stroke="#3c5ac8", dash=[4, 4], width=1),
        )
        return cols, series

    def worth_a_look(self) -> list[tuple[AuditFrame, str, Any]]:
        """(record, component, test) of the frames where some component's p <= 0.05, by z."""
        out = []
        for r in self.data.records:
            if not r.counterfactual.tested:
                continue
            c, t = max(r.counterfactual.tests.items(), key=lambda kv: kv[1].z)
            if t.p <= 0.05:
                out.append((r, c, t))
        return sorted(out, key=lambda x: -x[2].z)

    def _maps(self, frame_index: int) -> Mapping[tuple[str, int], np.ndarray] | None:
        rec = self.data.by_frame.get(int(frame_index))
        if rec is None:
            return None
        if self._cache is None or self._cache[0] != frame_index:
            self._cache = (frame_index, self.data.maps(int(rec.timestamp_ns)))
        return self._cache[1]

    def set_frame(self, frame_index: int) -> None:
        """Updates the frame's numbers for ``frame_index``."""
        self._frame = int(frame_index)
        rec = self.data.by_frame.get(self._frame)
        if rec is None:
            self.g_frame_md.content = f"frame {int(frame_index)}: not audited"
            return
        self.g_frame_md.content = frame_markdown(rec)

    def source_image(self, cam: int, frame_index: int, image: np.ndarray) -> np.ndarray:
        """``image`` (mono8, before overlays) with the visible markers painted out when the
        "markers painted out" toggle is on and the frame has them; else ``image`` itself."""
        if not bool(self.g_painted.value):
            return image
        rec = self.data.by_frame.get(int(frame_index))
        d = _disks(rec, cam) if rec is not None else []
        if not d or image.ndim != 2:
            return image
        a = np.asarray(d, np.float64)
        return inpaint_disks(image, a[:, :2], a[:, 2])

    def overlay(self, cam: int, frame_index: int, image: np.ndarray) -> np.ndarray:
        """``image`` with the selected target's heatmap and the disks, if audited and on."""
        rec = self.data.by_frame.get(int(frame_index))
        if rec is None:
            return image
        disks = _disks(rec, cam)
        nulls: list[tuple[float, float, float]] = []
        if bool(self.g_null.value):
            for ns in rec.counterfactual.null_disks[:4]:
                for s in ns:
                    if s.cam == cam:
                        nulls += [
                            (float(u), float(v), float(r))
                            for (u, v), r in zip(s.centres_uv, s.radii_px, strict=True)
                        ]
        maps = self._maps(frame_index) if bool(self.g_show.value) else None
        target = str(self.g_target.value)
        if not maps or (target, cam) not in maps:
            if not nulls and not (disks and bool(self.g_show.value)):
                return image
            zero = np.zeros((2, 2), np.float32)
            return blend_heatmap(image, zero, 1.0, disks=disks, null_disks=nulls)
        cams = [c for (t, c) in maps if t == target]
        peak = max(float(np.percentile(np.abs(maps[(target, c)]), 99)) for c in cams) or 1.0
        return blend_heatmap(
            image,
            maps[(target, cam)],
            peak,
            opacity=float(self.g_opacity.value),
            disks=disks,
            null_disks=nulls,
        )
