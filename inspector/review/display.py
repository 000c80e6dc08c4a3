"""What one tab shows of an item: its headline, the frame slider, images and the 3D view.

:class:`ItemDisplay` reads the item's recording (through the shared
:class:`~inspector.review.sources.SourceCache`), the stored prediction (the review database)
and the audit heatmap (:class:`~inspector.review.heatmaps.AuditHeatmaps`) and writes them into
the tab's :class:`~inspector.review.gui.ReviewGui` and
:class:`~inspector.review.scene3d.ReviewScene`.
It holds no per-tab state besides those two; the session decides what to show.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from inspector.errors import InspectorError
from inspector.recording.records import FrameLabel
from inspector.views.safe_text import escape

from . import render
from .evidence_table import StoredEvidence
from .evidence_view import evidence_markdown, imu_plot_data
from .gui import ReviewGui, item_markdown, progress_markdown
from .heatmaps import AuditHeatmaps
from .records import Item
from .scene3d import ReviewScene
from .sources import SourceCache
from .store import ReviewStore

#: Frames of the filmstrip before and after the current one.
STRIP_HALF = 5
#: Frames before and after an item whose evidence the IMU plot shows.
PLOT_HALF = 45


class ItemDisplay:
    """Draws items into one tab.

    Args:
        gui, scene: the tab's panel and 3D view.
        store: the tab's database connection.
        sources: recordings, opened on demand (shared by the tabs).
        heatmaps: audit heatmaps (shared by the tabs).
        neighbours: frames shown before and after a stretch.
    """

    def __init__(
        self,
        gui: ReviewGui,
        scene: ReviewScene,
        store: ReviewStore,
        sources: SourceCache,
        heatmaps: AuditHeatmaps,
        *,
        neighbours: int,
    ) -> None:
        self.gui, self.scene, self.store = gui, scene, store
        self.sources, self.heatmaps = sources, heatmaps
        self.neighbours = int(neighbours)
        self._evidence: tuple[int, StoredEvidence | None] | None = None

    def progress(self) -> None:
        self.gui.progress.content = progress_markdown(self.store.progress())

    def empty(self) -> None:
        """Nothing to show: the queue is empty for these filters (or no reviewer name yet)."""
        self.gui.invalid_range.visible = False
        self.gui.blank_images()
        self.scene.hide()

    def show(self, item: Item) -> int:
        """The item's headline, slider range and its worst frame drawn; returns that frame."""
        g = self.gui
        g.info.content = item_markdown(item)
        lo = max(0, item.frame_start - self.neighbours)
        hi = item.frame_end + self.neighbours
        rec_frames = self.store.recording(item.sequence_id).num_frames
        if rec_frames:
            hi = min(hi, rec_frames - 1)
        rng = g.invalid_range
        rng.visible = item.frame_end > item.frame_start  # a stretch: its frames can be judged apart
        if rng.visible:
            rng.min, rng.max = item.frame_start, item.frame_end
            rng.value = (item.frame_start, item.frame_end)
        frame = item.frame_start
        scores = self.store.scores(
            item.recording_id, item.model_id or -1, item.frame_start, item.frame_end
        )
        errs = [(e, f) for f, e, _ in scores if e is not None]
        if errs:
            frame = max(errs)[1]  # open on the worst frame of the stretch (no evidence stored)
        stored = self.store.evidence(
            item.recording_id,
            frame_start=item.frame_start - PLOT_HALF,
            frame_end=item.frame_end + PLOT_HALF,
        )
        self._evidence = (item.id, stored)
        if stored is not None:
            inside = (stored.evidence.frame_index >= item.frame_start) & (
                stored.evidence.frame_index <= item.frame_end
            )
            if inside.any():  # open on the frame most likely wrong
                k = np.flatnonzero(inside)[int(np.argmax(stored.probability[inside]))]
                frame = int(stored.evidence.frame_index[k])
        self._imu_plot(item, stored)
        s = g.frame
        s.min, s.max = lo, max(hi, lo + 1)
        s.value = frame
        self.draw(item, frame)
        return frame

    def _imu_plot(self, item: Item, stored: StoredEvidence | None) -> None:
        data = None if stored is None else imu_plot_data(stored, t0_ns=item.ts_start_ns)
        plot = self.gui.imu_plot
        if data is None:
            plot.visible = False
            return
        plot.data = data
        plot.title = (
            f"angular velocity around item {item.id}: label track vs controller IMU "
            "(t = 0: the item's first frame)"
        )
        plot.visible = True

    def _evidence_text(self, item: Item, frame: int) -> str:
        if self._evidence is None or self._evidence[0] != item.id:
            return ""
        stored = self._evidence[1]
        if stored is None:
            return "**Evidence:** none stored (scored before schema 5: run `inspector score` again)"
        return evidence_markdown(stored, frame)

    def draw(self, item: Item, frame: int) -> None:
        """Both fisheye images with overlays, the crop, filmstrip, heatmap and the 3D view."""
        g = self.gui
        try:
            path = self.store.check_recording(self.store.recording(item.sequence_id))
            src = self.sources.get(path)
        except InspectorError as exc:
            g.info.content = (
                item_markdown(item) + f"\n\n**Recording unavailable:** {escape(exc.detail)}"
            )
            g.blank_images()
            self.scene.hide()
            return
        g.evidence.content = self._evidence_text(item, frame)
        label = src.label(frame)
        img0 = src.pair(frame)[0]
        over0, over1, legend = render.frame_overlays(self.store, src, item, frame)
        g.cam0.image = over0
        g.cam1.image = over1
        g.legend.content = legend
        g.crop.image = render.hand_crop(over0, render.crop_box(label, 0, img0.shape))
        lo, hi = int(g.frame.min), int(g.frame.max)
        window = list(range(max(lo, frame - STRIP_HALF), min(hi, frame + STRIP_HALF) + 1))
        g.strip.image = render.filmstrip(
            [src.pair(f)[0] for f in window],
            current=window.index(frame),
            flagged=[item.frame_start <= f <= item.frame_end for f in window],
        )
        heat = None if label is None else self.heatmaps.heatmap(Path(item.path), label.timestamp_ns)
        if heat is not None:
            g.heat.image = render.heatmap_overlay(img0, heat)
        g.heat.visible = heat is not None
        self._scene(src, item, frame, label, window)

    def _scene(
        self, src: Any, item: Item, frame: int, label: FrameLabel | None, window: list[int]
    ) -> None:
        if label is None:
            self.scene.hide()
            return
        pred = self._pred(item, frame)
        detail = (
            self.store.score_detail(item.recording_id, item.model_id, frame)
            if item.model_id is not None and pred is not None
            else None
        )
        T_pred, _source = render.pred_T_cam0_tip(
            pred, None if detail is None else detail.q_cam0_tip_wxyz, label
        )
        trajectory = []
        for f in window:
            lab = src.label(f)
            if lab is not None:
                trajectory.append(lab.tip_cam0)
        self.scene.update(
            item_id=item.id,
            T_cam0_tip=label.T_cam0_tip,
            trajectory=trajectory,
            pred_tip_cam0_m=pred,
            T_pred=T_pred,
            corners_tip=src.hand_cube_tip,
        )

    def _pred(self, item: Item, frame: int) -> NDArray[np.float64] | None:
        if item.model_id is None:
            return None
        rows = self.store.scores(item.recording_id, item.model_id, frame, frame)
        return None if not rows or rows[0][2] is None else np.asarray(rows[0][2], np.float64)
