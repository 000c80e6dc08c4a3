"""``inspector serve``: a sequence, its labels and predictions in viser, in the browser.

3D scene (the Vicon frame as world): cam0 and cam1 frustums showing the current images with
their overlays, the headset (when the hand-eye calibration is known), the tip frame with the
hand cube, the ground-truth and predicted tips with the error vector between them, and the
whole-sequence trajectories. GUI: a frame slider with play / pause / step, a toggle per layer,
both fisheye images with their overlays (drawn with OpenCV from the fisheye model's geometry,
``draw``), the frame's state and errors, the sequence's metadata and error summary.

The app takes a frame source (``SequenceSource``: ``frame(i)``, ``frames()``, ``rig``,
``sources``, ``info()``, ``num_frames``); it opens no file. It binds 127.0.0.1 unless given
another host.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Protocol

import numpy as np

from inspector.geometry.conventions import viser_from_T
from inspector.geometry.rig import StereoRig
from inspector.geometry.transforms import q_wxyz_from_R, se3_apply

from .draw import DrawLayers, draw_camera
from .inputs import FrameInput, PredictionSource, SequenceInfo
from .overlays import cube_edge_indices
from .safe_text import escape, escape_cell
from .scene import FrameScene, build_frame_scene, predicted_tip
from .style import ERROR_COLOR, GT_STYLE, prediction_style
from .summary import ErrorSummary
from .web_guard import serve_viser

if TYPE_CHECKING:
    from .audit_viser import AuditLayerData

__all__ = ["ViserApp"]

log = logging.getLogger(__name__)

_BLACK = (20, 20, 20)


class FrameSource(Protocol):
    """What the app reads frames from (``inspector.views.source.SequenceSource``)."""

    sources: list[PredictionSource]

    @property
    def rig(self) -> StereoRig: ...
    @property
    def num_frames(self) -> int: ...
    def info(self) -> SequenceInfo: ...
    def frame(self, i: int) -> FrameInput: ...
    def frames(
        self, start: int = 0, stop: int | None = None, step: int = 1, *, images: bool = True
    ) -> Iterator[FrameInput]: ...


def _vertical_fov(rig: StereoRig) -> float:
    """Vertical field of view of cam0's image rectangle, radians, capped at 120 deg (the
    frustum of a fisheye's wider view would dwarf the scene)."""
    cam = rig.cam0
    top, _ = cam.unproject(np.array([[cam.cx, -0.5]]))
    bottom, _ = cam.unproject(np.array([[cam.cx, cam.height - 0.5]]))
    theta = np.arccos(np.clip(top[0, 2], -1, 1)) + np.arccos(np.clip(bottom[0, 2], -1, 1))
    return float(min(theta, np.radians(120.0)))


class _Trajectories:
    """World-frame tip positions of every frame: ground truth and each prediction source."""

    def __init__(self, n_sources: int) -> None:
        self.gt: list[np.ndarray] = []
        self.pred: list[list[np.ndarray]] = [[] for _ in range(n_sources)]

    @staticmethod
    def segments(points: list[np.ndarray]) -> np.ndarray:
        if len(points) < 2:
            return np.zeros((0, 2, 3))
        p = np.asarray(points)
        return np.stack([p[:-1], p[1:]], axis=1)


class ViserApp:
    """The viser server of one sequence.

    Args:
        source: the frames (see ``FrameSource``).
        host: interface to bind; 127.0.0.1 unless the user widened it explicitly.
        port: HTTP port; the app refuses to start (InputError) when it is taken rather than
            silently moving to another port.
        fps: playback rate.
        audit: a marker audit of this sequence (``inspector audit``), shown as the "Marker
            audit" panel: the verdict, the markers' effect against its null over time, the
            heatmap over both GUI images, the images with the markers painted out, frames
            worth a look (``audit_viser.AuditViserPanel``); None for none.

    Raises:
        InputError: the port is in use.
    """

    def __init__(
        self,
        source: FrameSource,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        fps: float = 30.0,
        audit: AuditLayerData | None = None,
    ) -> None:
        self.source = source
        self.rig = source.rig
        #: (8, 3) the sequence's cube (the labels' hand cube or an imported object's box).
        self.corners_tip = source.info().hand_cube_tip
        self.sources: Sequence[PredictionSource] = list(source.sources)
        self.styles = [prediction_style(i, s.name) for i, s in enumerate(self.sources)]
        self.num_frames = source.num_frames
        # Bound before viser starts (a taken port is an InputError, never another port); every
        # request's Host and every websocket's Origin are checked (web_guard).
        self.served = serve_viser(host, port, title="hmd-inspector serve")
        self.server = self.served.server
        self.host = host
        self.port = self.served.port
        self.fps = fps
        self.current = -1
        self.last_scene: FrameScene | None = None
        self.renders = 0
        self._requested = 0
        self._cond = threading.Condition()
        self._stopping = False
        self._playing = False
        self.summary = ErrorSummary(
            image_size=(int(self.rig.cam0.width), int(self.rig.cam0.height))
        )
        self._build_scene()
        self._build_gui()
        self.audit_panel = None
        if audit is not None:
            from .audit_viser import AuditViserPanel

            self.audit_panel = AuditViserPanel(self.server, audit, on_jump=self.jump)
            p = self.audit_panel
            for h in (p.g_show, p.g_target, p.g_opacity, p.g_painted, p.g_null):
                h.on_update(lambda _: self.request(self.current, force=True))
        self._trajectories = self._compute_trajectories()
        self._draw_trajectories()
        self._aim_initial_camera()
        self._summary_md.content = self._summary_markdown()
        self._worker = threading.Thread(target=self._render_loop, name="viser-render", daemon=True)
        self._worker.start()
        self._player = threading.Thread(target=self._play_loop, name="viser-play", daemon=True)
        self._player.start()
        self.request(0)

    @property
    def url(self) -> str:
        shown = "127.0.0.1" if self.host in ("0.0.0.0", "::") else self.host
        return f"http://{shown}:{self.port}"

    # ------------------------------------------------------------------------------------
    # Scene

    def _build_scene(self) -> None:
        sc = self.server.scene
        sc.set_up_direction("+z")
        sc.add_grid("/grid", width=4.0, height=4.0, cell_size=0.25, plane="xy")
        sc.add_frame("/world", axes_length=0.2, axes_radius=0.005)
        self.h_cam0 = sc.add_frame("/world/cam0", axes_length=0.05, axes_radius=0.002)
        fov = _vertical_fov(self.rig)
        aspect = self.rig.cam0.width / self.rig.cam0.height
        self.h_frustum0 = sc.add_camera_frustum(
            "/world/cam0/frustum",
            fov=fov,
            aspect=aspect,
            scale=0.05,
            color=_BLACK,
            thickness=0.002,
        )
        wxyz, pos = viser_from_T(self.rig.T_cam0_cam1)
        sc.add_frame("/world/cam0/cam1", show_axes=False, wxyz=wxyz, position=pos)
        self.h_frustum1 = sc.add_camera_frustum(
            "/world/cam0/cam1/frustum",
            fov=fov,
            aspect=aspect,
            scale=0.05,
            color=_BLACK,
            thickness=0.002,
        )
        self.h_headset = sc.add_frame(
            "/world/headset", axes_length=0.08, axes_radius=0.003, visible=False
        )
        self.h_tip = sc.add_frame("/world/cam0/tip", axes_length=0.04, axes_radius=0.0015)
        edges = self.corners_tip[cube_edge_indices(self.corners_tip)]
        self.h_cube = sc.add_line_segments(
            "/world/cam0/tip/hand_cube", edges, GT_STYLE.color, thickness=0.0015
        )
        self.h_gt_tip = sc.add_icosphere("/world/cam0/gt_tip", radius=0.006, color=GT_STYLE.color)
        self.h_pred_tip = []
        self.h_error = []
        self.h_uncertainty = []  # a track's 2-sigma tip ellipsoid (scaled unit sphere)
        self.h_pred_frame = []  # predicted (or tracked) orientation
        for style in self.styles:
            self.h_pred_tip.append(
                sc.add_icosphere(f"/world/cam0/{style.key}/tip", radius=0.006, color=style.color)
            )
            self.h_uncertainty.append(
                sc.add_icosphere(
                    f"/world/cam0/{style.key}/uncertainty",
                    radius=1.0,
                    color=style.color,
                    opacity=0.3,
                    visible=False,
                )
            )
            self.h_pred_frame.append(
                sc.add_frame(
                    f"/world/cam0/{style.key}/tip_frame",
                    axes_length=0.03,
                    axes_radius=0.001,
                    visible=False,
                )
            )
            self.h_error.append(
                sc.add_line_segments(
                    f"/world/cam0/{style.key}/error",
                    np.zeros((1, 2, 3)),
                    ERROR_COLOR,
                    thickness=0.002,
                )
            )

    def _compute_trajectories(self) -> _Trajectories:
        """One pass over labels and predictions (no images): trajectories and the summary."""
        traj = _Trajectories(len(self.sources))
        for fr in self.source.frames(images=False):
            scene = build_frame_scene(fr, self.rig, self.sources, cube=False)
            self.summary.add(scene)
            if scene.T_vicon_cam0 is None:
                continue
            if scene.T_cam0_tip is not None:
                traj.gt.append(se3_apply(scene.T_vicon_cam0, scene.T_cam0_tip[None, :3, 3])[0])
            for k, pred in enumerate(fr.predictions):
                d = pred.best if pred is not None else None
                p = predicted_tip(d, self.rig) if d is not None else None
                if p is not None:
                    traj.pred[k].append(se3_apply(scene.T_vicon_cam0, p[None])[0])
        return traj

    def _draw_trajectories(self) -> None:
        sc = self.server.scene
        self.h_traj = [
            sc.add_line_segments(
                "/world/trajectory/gt",
                _Trajectories.segments(self._trajectories.gt),
                GT_STYLE.color,
                thickness=0.0015,
            )
        ]
        for style, pts in zip(self.styles, self._trajectories.pred, strict=True):
            self.h_traj.append(
                sc.add_line_segments(
                    f"/world/trajectory/{style.key}",
                    _Trajectories.segments(pts),
                    style.color,
                    thickness=0.001,
                )
            )

    def _aim_initial_camera(self) -> None:
        pts = self._trajectories.gt or [p for ps in self._trajectories.pred for p in ps]
        if not pts:
            return
        p = np.asarray(pts)
        centre = p.mean(axis=0)
        extent = float(np.clip(np.ptp(p, axis=0).max(), 0.3, 3.0))
        self.server.initial_camera.look_at = centre
        self.server.initial_camera.position = centre + extent * np.array([-1.2, -1.2, 0.9])

    # ------------------------------------------------------------------------------------
    # GUI

    def _build_gui(self) -> None:
        gui = self.server.gui
        info = self.source.info()
        gui.configure_theme(control_width="large", show_share_button=False)
        gui.add_markdown(f"**{escape(info.path)}** — {info.num_frames} frames")
        with gui.add_folder("Timeline"):
            self.g_slider = gui.add_slider(
                "frame", min=0, max=max(self.num_frames - 1, 0), step=1, initial_value=0
            )
            self.g_prev = gui.add_button("◀ step")
            self.g_play = gui.add_button("play ▶")
            self.g_next = gui.add_button("step ▶")
            self.g_fps = gui.add_number("fps", initial_value=self.fps, min=1, max=60, step=1)
        with gui.add_folder("Images"):
            blank = np.zeros((self.rig.cam0.height, self.rig.cam0.width, 3), np.uint8)
            self.g_img0 = gui.add_image(blank, label="cam0 (fisheye)", format="jpeg")
            self.g_img1 = gui.add_image(blank, label="cam1 (fisheye)", format="jpeg")
        self.g_frame_md = gui.add_markdown("")
        with gui.add_folder("Layers"):
            self.g_frustum_images = gui.add_checkbox("images in frustums", True)
            self.g_cube = gui.add_checkbox("hand cube", True)
            self.g_box = gui.add_checkbox("2D boxes", True)
            self.g_gt_tip = gui.add_checkbox("ground-truth tip", True)
            self.g_preds = [gui.add_checkbox(f"{s.label}", True) for s in self.styles]
            self.g_error = gui.add_checkbox("error vectors", True)
            self.g_traj = gui.add_checkbox("trajectories", True)
            self.g_debug = gui.add_checkbox("debug: candidates, matched anchors", False)
        with gui.add_folder("Sequence", expand_by_default=False):
            gui.add_markdown(self._sequence_markdown(info))
            self._summary_md = gui.add_markdown("")

        self.g_slider.on_update(lambda _: self.request(int(self.g_slider.value)))
        self.g_prev.on_click(lambda _: self.step(-1))
        self.g_next.on_click(lambda _: self.step(+1))
        self.g_play.on_click(lambda _: self.toggle_play())
        for h in (
            self.g_frustum_images,
            self.g_cube,
            self.g_box,
            self.g_gt_tip,
            self.g_error,
            self.g_traj,
            self.g_debug,
            *self.g_preds,
        ):
            h.on_update(lambda _: self.request(self.current, force=True))

    def _sequence_markdown(self, info: SequenceInfo) -> str:
        # Everything here but the camera numbers comes from the files: escaped (safe_text).
        lines = [f"- sequence id: {escape(info.sequence_id)}"]
        for k, v in info.session.items():
            lines.append(f"- {escape(k)}: {escape(v)}")
        for s in self.sources:
            lines.append(f"- predictions: **{escape(s.name)}** ({escape(s.variant)})")
        cam = self.rig.cam0
        lines.append(
            f"- cam0: {cam.model}, fx {cam.fx:.1f}, cx {cam.cx:.1f}, cy {cam.cy:.1f}, "
            f"theta_max {np.degrees(cam.theta_max):.0f} deg; baseline "
            f"{self.rig.baseline_m * 1000:.0f} mm"
        )
        return "\n".join(lines)

    def _summary_markdown(self) -> str:
        return self.summary.markdown(cell=escape_cell)

    # ------------------------------------------------------------------------------------
    # Playback

    def jump(self, i: int) -> None:
        """Shows frame ``i`` and moves the slider there."""
        i = int(np.clip(i, 0, max(self.num_frames - 1, 0)))
        self.g_slider.value = i
        self.request(i)

    def step(self, delta: int) -> None:
        i = (max(self.current, 0) + delta) % max(self.num_frames, 1)
        self.g_slider.value = i
        self.request(i)

    def toggle_play(self) -> None:
        self._playing = not self._playing
        self.g_play.label = "pause ⏸" if self._playing else "play ▶"
        with self._cond:
            self._cond.notify_all()

    @property
    def playing(self) -> bool:
        return self._playing

    def _play_loop(self) -> None:
        while not self._stopping:
            with self._cond:
                while not self._playing and not self._stopping:
                    self._cond.wait()
            if self._stopping:
                return
            t0 = time.monotonic()
            self.step(+1)
            dt = 1.0 / max(float(self.g_fps.value), 1.0)
            time.sleep(max(dt - (time.monotonic() - t0), 0.0))

    def request(self, i: int, *, force: bool = False) -> None:
        """Asks the render thread to show frame ``i`` (the latest request wins)."""
        with self._cond:
            self._requested = int(i)
            if force:
                self.current = -1
            self._cond.notify_all()

    def wait_rendered(self, i: int, timeout_s: float = 10.0) -> bool:
        """Blocks until frame ``i`` is shown (for tests and scripts)."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self.current != i and time.monotonic() < deadline:
                self._cond.wait(0.05)
        return self.current == i

    def _render_loop(self) -> None:
        while True:
            with self._cond:
                while not self._stopping and self._requested == self.current:
                    self._cond.wait()
                if self._stopping:
                    return
                i = self._requested
            try:
                self._show(i)
            except Exception:  # a bad frame must not kill the server thread
                log.exception("cannot show frame %d", i)
            with self._cond:
                self.current = i
                self._cond.notify_all()

    # ------------------------------------------------------------------------------------
    # Rendering one frame

    def _layers(self) -> DrawLayers:
        hidden = frozenset(
            s.name for s, g in zip(self.sources, self.g_preds, strict=True) if not g.value
        )
        return DrawLayers(
            cube=bool(self.g_cube.value),
            box=bool(self.g_box.value),
            tip=bool(self.g_gt_tip.value),
            debug=bool(self.g_debug.value),
            hidden_sources=hidden,
        )

    def _show(self, i: int) -> None:
        frame = self.source.frame(i)
        scene = build_frame_scene(frame, self.rig, self.sources, corners_tip=self.corners_tip)
        layers = self._layers()
        raw = list(frame.images)
        if self.audit_panel is not None:  # the "markers painted out" toggle, before overlays
            raw = [
                self.audit_panel.source_image(c, frame.index, im) if im is not None else None
                for c, im in enumerate(raw)
            ]
        images = [
            draw_camera(im, scene, c, layers) if im is not None else None
            for c, im in zip((0, 1), raw, strict=True)
        ]
        if self.audit_panel is not None:
            images = [
                self.audit_panel.overlay(c, frame.index, im) if im is not None else None
                for c, im in enumerate(images)
            ]
        with self.server.atomic():
            if self.audit_panel is not None:
                self.audit_panel.set_frame(frame.index)
            if images[0] is not None:
                self.g_img0.image = images[0]
            if images[1] is not None:
                self.g_img1.image = images[1]
            show_img = bool(self.g_frustum_images.value)
            self.h_frustum0.image = images[0] if show_img else None
            self.h_frustum1.image = images[1] if show_img else None
            if scene.T_vicon_cam0 is not None:
                self.h_cam0.wxyz, self.h_cam0.position = viser_from_T(scene.T_vicon_cam0)
            if frame.T_vicon_headset is not None:
                self.h_headset.wxyz, self.h_headset.position = viser_from_T(frame.T_vicon_headset)
                self.h_headset.visible = True
            else:
                self.h_headset.visible = False
            T_gt = scene.T_cam0_tip
            has_gt = T_gt is not None
            if has_gt:
                self.h_tip.wxyz, self.h_tip.position = viser_from_T(T_gt)
                self.h_gt_tip.position = T_gt[:3, 3]
            self.h_tip.visible = has_gt
            self.h_cube.visible = has_gt and bool(self.g_cube.value)
            self.h_gt_tip.visible = has_gt and bool(self.g_gt_tip.value)
            present = {p.source.name: p for p in scene.predictions}
            for k, s in enumerate(self.sources):
                p = present.get(s.name)
                on = bool(self.g_preds[k].value)
                tip = p.tip_cam0 if p is not None else None
                ok = tip is not None
                self.h_pred_tip[k].visible = ok and on
                self.h_error[k].visible = ok and on and has_gt and bool(self.g_error.value)
                u = p.uncertainty if p is not None else None
                self.h_uncertainty[k].visible = u is not None and on
                if u is not None:
                    self.h_uncertainty[k].position = u.center_cam0
                    self.h_uncertainty[k].wxyz = q_wxyz_from_R(u.R_cam0_axes)
                    self.h_uncertainty[k].scale = tuple(
                        float(a) for a in np.maximum(u.half_axes_m, 1e-5)
                    )
                R = p.R_cam0_tip if p is not None and ok else None
                self.h_pred_frame[k].visible = R is not None and on
                if R is not None and tip is not None:  # R implies a tip
                    self.h_pred_frame[k].wxyz = q_wxyz_from_R(R)
                    self.h_pred_frame[k].position = tip
                if ok:
                    self.h_pred_tip[k].position = tip
                    if has_gt:
                        self.h_error[k].points = np.stack([T_gt[:3, 3], tip])[None]
            for h in self.h_traj:
                h.visible = bool(self.g_traj.value)
            self.g_frame_md.content = self._frame_markdown(scene)
        self.last_scene = scene
        self.renders += 1

    def _frame_markdown(self, scene: FrameScene) -> str:
        lines = [
            f"**frame {scene.index} / {self.num_frames - 1}** — t = "
            f"{scene.timestamp_ns / 1e9:.3f} s — label: {escape(scene.state)}"
        ]
        for p in scene.predictions:
            m = p.metrics
            lines.append(
                f"- {escape(p.source.name)}: score {m.score:.2f}, uv err {m.uv_err_px[0]:.1f} px, "
                f"3D error {m.error_3d_mm:.1f} mm, yaw / pitch / roll error "
                f"{' / '.join(f'{v:.2f}' for v in m.ypr_err_rad)} rad, "
                f"stereo dz {m.stereo_disagreement_mm:.1f} mm"
                + (" — **flagged > 3 cm**" if m.flagged else "")
                + (
                    f" — track `{p.track.status}`, sigma {m.track_sigma_mm:.1f} mm"
                    if p.track is not None
                    else ""
                )
            )
        return "\n".join(lines)

    # ------------------------------------------------------------------------------------

    def stop(self) -> None:
        """Stops the threads and the server."""
        with self._cond:
            self._stopping = True
            self._playing = False
            self._cond.notify_all()
        self._worker.join(timeout=5)
        self._player.join(timeout=5)
        self.served.stop()

    def __enter__(self) -> ViserApp:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
