"""Logs a sequence, its labels and predictions to an explicit ``rr.RecordingStream``.

Entity tree (the default blueprint in ``rerun_blueprint`` arranges it):

- ``cam0``, ``cam1``: the raw fisheye images (``cam*/image``) and their 2D overlays, all computed
  with the project's fisheye model (``overlays``): ``cam*/gt/{cube,cube_corners,box,tip,
  keypoints}``, ``cam*/<pred>/{box,tip,keypoints}``, and the debugging layer
  ``cam*/debug/<pred>/{candidates,candidate_tips,matched_anchors}``. These roots are outside
  ``world`` and hold no ``Pinhole``: Rerun never projects 3D entities into a fisheye image
  (its pinhole has no distortion, rerun issue #2315).
- ``world`` (the Vicon frame): ``world/headset`` (Vicon pose), ``world/cam0`` (labelled camera
  pose), ``world/cam0/cam1`` (rig extrinsics, a frustum), ``world/cam0/rect`` (a pinhole view of
  cam0 with the rectified image: there Rerun's projection of 3D entities is correct),
  ``world/cam0/tip`` (tip frame axes and hand cube), ``world/cam0/gt_tip``,
  ``world/cam0/<pred>/{tip,error,tip_frame}``, for tracks (``inspector track``) also
  ``world/cam0/<pred>/uncertainty`` (the tip's 2-sigma ellipsoid), ``world/trajectory/*``
  (last seconds, per frame) and ``world/trajectory_full/*`` (whole sequence, logged static at
  the end). In the fisheye images a track also draws ``cam*/<pred>/uncertainty``: the same
  covariance's 2-sigma ellipse through the camera model.
- ``metrics/*``: per-frame scalars (uv error px, 3D error mm, orientation error deg, yaw /
  pitch / roll error rad, score,
  stereo depth and disagreement, a track's 1-sigma tip uncertainty in mm), batched with
  ``send_columns``.
- ``flags/*``: cleaning lanes (``StateChange``): the label's state, each prediction's
  ``ok`` / ``flagged_gt_3cm`` / ``no_detection``, and each track's status per frame
  (``flags/<pred>/track``: ``updated``, ``gated``, ``missed``, ...).
- ``info/*``: Markdown documents (sequence, calibration, legend, error summary).

Timelines: ``frame`` (sequence: the frame index) and ``time`` (duration since the first frame,
camera clock). Memory stays flat: frames are logged one at a time and nothing grows with the
sequence except the summary's counters and the trajectories (3 floats per frame).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
import rerun as rr
from numpy.typing import NDArray

from inspector.geometry.conventions import RERUN_CAMERA_XYZ, rerun_from_T
from inspector.geometry.rectify import PinholeRemap, pinhole_view
from inspector.geometry.rig import StereoRig
from inspector.geometry.transforms import q_xyzw_from_R, se3_apply

from .inputs import FrameInput, PredictionSource, SequenceInfo
from .overlays import HAND_CUBE_CORNERS_TIP, cube_edge_indices
from .rerun_columns import FrameBlock
from .rerun_static import (
    ORIENTATION_TEXT,
    calibration_markdown,
    log_series_styles,
    orientation_markdown,
    sequence_markdown,
)
from .scene import (
    FrameScene,
    Overlay2D,
    PredictionScene,
    T_cam0_predtip,
    build_frame_scene,
)
from .style import (
    ANCHOR_COLOR,
    CANDIDATE_COLOR,
    ERROR_COLOR,
    GT_STYLE,
    LayerStyle,
    layer_legend_rows,
    legend_markdown,
    prediction_style,
)
from .summary import ErrorSummary

__all__ = [
    "CAMERAS",
    "IMAGE_FORMATS",
    "METRICS",
    "SequenceLogger",
    "log_sequence",
]

CAMERAS = ("cam0", "cam1")
#: How images are stored in the Rerun recording (``SequenceLogger``'s ``image_format``).
IMAGE_FORMATS = ("source", "jpeg", "png", "raw")

#: Time-series groups: (entity prefix, unit, title).
METRICS = (
    ("metrics/uv_err_px", "px", "tip uv error"),
    ("metrics/error_3d_mm", "mm", "3D error (distance of the tips)"),
    ("metrics/orient_err_deg", "deg", "orientation error"),
    ("metrics/ypr_err_rad", "rad", "yaw / pitch / roll error"),
    ("metrics/score", "", "detection score"),
    ("metrics/stereo", "m / mm", "stereo consistency"),
    ("metrics/track_sigma_mm", "mm", "track uncertainty (1 sigma, least certain axis)"),
)

_TRAIL_S = 2.0
_SCALAR_BATCH = 256
#: Frames per ``send_columns`` block: images (heavy) every ~1 s, overlays every ~8 s. Fewer,
#: longer chunks keep the .rrd footer's per-chunk manifest (held in memory until the file is
#: closed) small, so memory stays flat in the sequence's length.
_IMAGE_BLOCK_FRAMES = 32
_BLOCK_FRAMES = 256
_RECT_JPEG_QUALITY = 85
# The axes drawn at the headset, the labelled tip and a predicted tip: made once, not per frame.
_AXES_HEADSET = rr.TransformAxes3D(0.08)
_AXES_TIP = rr.TransformAxes3D(0.05)
_AXES_PRED_TIP = rr.TransformAxes3D(0.03)


def _media_type(data: bytes) -> str:
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        return "image/png"
    if data[:2] == b"\xff\xd8":
        return "image/jpeg"
    return "image/png"


def _rgb(color: tuple[int, int, int]) -> list[int]:
    return [int(c) for c in color]


@dataclass
class _ScalarBuffer:
    """Per-entity scalar columns, sent in batches with ``send_columns`` (fast, bounded)."""

    rec: rr.RecordingStream
    rows: dict[str, tuple[list[int], list[int], list[float]]] = field(default_factory=dict)
    pending: int = 0

    def add(self, path: str, frame: int, time_ns: int, value: float) -> None:
        if not np.isfinite(value):
            return
        f, t, v = self.rows.setdefault(path, ([], [], []))
        f.append(frame)
        t.append(time_ns)
        v.append(float(value))
        self.pending += 1

    def flush(self) -> None:
        for path, (f, t, v) in self.rows.items():
            if not f:
                continue
            self.rec.send_columns(
                path,
                indexes=[
                    rr.TimeColumn("frame", sequence=np.asarray(f, dtype=np.int64)),
                    rr.TimeColumn("time", duration=np.asarray(t, dtype="timedelta64[ns]")),
                ],
                columns=rr.Scalars.columns(scalars=np.asarray(v, dtype=np.float64)),
            )
        self.rows.clear()
        self.pending = 0


class SequenceLogger:
    """Logs one sequence frame by frame.

    Args:
        rec: the recording stream to log to (never the global one).
        rig: the sequence's stereo rig (pixels at the images' resolution).
        sources: the prediction files, in the order of ``FrameInput.predictions``.
        info: what the text panel shows.
        rectify: log the rectified pinhole view of cam0 (costs a remap and a JPEG per frame).
        samples_per_edge: hand-cube edge resolution in the fisheye images.
        image_format: how images are stored in the Rerun recording: ``source`` (default: the
            bytes given in ``FrameInput.encoded`` as they are, lossless and free; decoded
            images fall back to ``png``), ``jpeg`` (quality ``jpeg_quality``: a third of the
            size, about 1 ms per image), ``png`` (lossless, about 7 ms per image) or ``raw``
            (uncompressed).
        jpeg_quality: 1..100.
    """

    def __init__(
        self,
        rec: rr.RecordingStream,
        rig: StereoRig,
        sources: Sequence[PredictionSource] = (),
        info: SequenceInfo | None = None,
        *,
        rectify: bool = True,
        samples_per_edge: int = 32,
        image_format: str = "source",
        jpeg_quality: int = 95,
    ) -> None:
        if image_format not in IMAGE_FORMATS:
            raise ValueError(f"image_format {image_format!r}: expected one of {IMAGE_FORMATS}")
        self.image_format = image_format
        self.jpeg_quality = int(jpeg_quality)
        self.rec = rec
        self.rig = rig
        self.sources = tuple(sources)
        self.info = info
        self.styles = [prediction_style(i, s.name) for i, s in enumerate(self.sources)]
        self.samples_per_edge = samples_per_edge
        self.remap: PinholeRemap | None = pinhole_view(rig.cam0) if rectify else None
        self.summary = ErrorSummary(image_size=(int(rig.cam0.width), int(rig.cam0.height)))
        self._scalars = _ScalarBuffer(rec)
        # Both start with one frame and double: a live viewer gets frame 0 whole (images and
        # overlays) at once, then ever larger blocks.
        self._block = FrameBlock(rec, size=_BLOCK_FRAMES, first=1)
        self._image_block = FrameBlock(rec, size=_IMAGE_BLOCK_FRAMES, first=1)
        #: per entity, its constant style's component batches (`_styled`).
        self._styles: dict[str, list[rr.DescribedComponentBatch]] = {}
        #: (8, 3) the sequence's cube (the labels' hand cube or an imported object's box).
        self.corners_tip = HAND_CUBE_CORNERS_TIP if info is None else info.hand_cube_tip
        self._hand_cube = rr.LineStrips3D(
            self.corners_tip[cube_edge_indices(self.corners_tip)].astype(np.float32),
            colors=_rgb(GT_STYLE.color),
            radii=0.0015,
        )
        self._headset_body = rr.Boxes3D(
            half_sizes=[0.09, 0.05, 0.06], colors=[120, 120, 140], radii=0.001
        )
        self._t0_ns: int | None = None
        self._prev_paths: set[str] = set()
        self._paths: set[str] = set()
        self._prev_states: dict[str, str] = {}
        self._trail: dict[str, list[tuple[int, NDArray[np.float64]]]] = {}
        self._trajectory: dict[str, list[NDArray[np.float64]]] = {}
        self.frames_logged = 0
        self._T_vicon_headset: NDArray[np.float64] | None = None

    # ------------------------------------------------------------------------------------
    # Static content

    def log_static(self) -> None:
        """Logs what does not change over time: frames, calibration, cube, text, styles."""
        rec = self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("world/origin", rr.TransformAxes3D(0.2), static=True)
        rec.log("world/cam0", rr.TransformAxes3D(0.04), static=True)
        t, q = rerun_from_T(self.rig.T_cam0_cam1)
        rec.log(
            "world/cam0/cam1",
            rr.Transform3D(translation=t, quaternion=rr.Quaternion(xyzw=q)),
            static=True,
        )
        if self.remap is not None:
            frustum = self.remap.pinhole
            rec.log(
                "world/cam0/cam1/frustum",
                rr.Pinhole(
                    image_from_camera=frustum.K,
                    resolution=[frustum.width, frustum.height],
                    camera_xyz=getattr(rr.ViewCoordinates, RERUN_CAMERA_XYZ),
                    image_plane_distance=0.05,
                ),
                static=True,
            )
            # The rectified view of cam0: rotate from cam0 into the view, then a true pinhole.
            t, q = rerun_from_T(np.linalg.inv(self.remap.T_view_cam))
            rec.log(
                "world/cam0/rect",
                rr.Transform3D(translation=t, quaternion=rr.Quaternion(xyzw=q)),
                static=True,
            )
            rec.log(
                "world/cam0/rect",
                rr.Pinhole(
                    image_from_camera=frustum.K,
                    resolution=[frustum.width, frustum.height],
                    camera_xyz=getattr(rr.ViewCoordinates, RERUN_CAMERA_XYZ),
                    image_plane_distance=0.1,
                ),
                static=True,
            )
        log_series_styles(self.rec, self.styles)
        rec.log(
            "info/legend",
            rr.TextDocument(
                legend_markdown(layer_legend_rows([GT_STYLE, *self.styles])),
                media_type=rr.MediaType.MARKDOWN,
            ),
            static=True,
        )
        unoriented = [src for src in self.sources if not src.orientation]
        if unoriented:
            rec.log(
                ORIENTATION_TEXT,
                rr.TextDocument(orientation_markdown(unoriented), media_type=rr.MediaType.MARKDOWN),
                static=True,
            )
        rec.log(
            "info/sequence",
            rr.TextDocument(
                sequence_markdown(self.info, self.sources), media_type=rr.MediaType.MARKDOWN
            ),
            static=True,
        )
        rec.log(
            "info/calibration",
            rr.TextDocument(
                calibration_markdown(self.rig, None if self.remap is None else self.remap.pinhole),
                media_type=rr.MediaType.MARKDOWN,
            ),
            static=True,
        )

    # ------------------------------------------------------------------------------------
    # Per frame

    def _log(self, path: str, entity: rr.AsComponents, *, constant: bool = False) -> None:
        """Per-frame data, sent in columns per block (absent next frame = drawn no more);
        ``constant``: the same unchanged object every frame (converted once)."""
        self._block.add(path, entity, extra=self._styles.get(path, ()), constant=constant)

    def _log_image(self, path: str, entity: rr.AsComponents) -> None:
        self._image_block.add(path, entity)

    def _log_now(self, path: str, entity: rr.AsComponents) -> None:
        """Per-frame transforms, logged at once and cleared when absent from a later frame."""
        self.rec.log(path, entity)
        self._paths.add(path)

    def _set_time(self, frame: FrameInput) -> int:
        if self._t0_ns is None:
            self._t0_ns = frame.timestamp_ns
        t_ns = frame.timestamp_ns - self._t0_ns
        self.rec.set_time("frame", sequence=frame.index)
        self.rec.set_time("time", duration=np.timedelta64(t_ns, "ns"))
        return t_ns

    def log_frame(self, frame: FrameInput) -> FrameScene:
        """Logs one frame; returns the scene it computed (for tests and callers)."""
        t_ns = self._set_time(frame)
        self._block.start_frame(frame.index, t_ns)
        self._image_block.start_frame(frame.index, t_ns)
        scene = build_frame_scene(
            frame,
            self.rig,
            self.sources,
            samples_per_edge=self.samples_per_edge,
            corners_tip=self.corners_tip,
        )
        self._paths = set()
        self._log_images(frame)
        for ci, cam in enumerate(CAMERAS):
            if scene.gt is not None:
                self._log_overlay(f"{cam}/gt", scene.gt[ci], with_cube=True)
            for p in scene.predictions:
                self._log_overlay(f"{cam}/{p.style.key}", p.overlays[ci], with_cube=False)
                self._log_debug(f"{cam}/debug/{p.style.key}", p, ci)
                ellipse = p.uncertainty.ellipses_uv[ci] if p.uncertainty is not None else None
                if ellipse is not None:
                    path = f"{cam}/{p.style.key}/uncertainty"
                    self._styled(
                        path, rr.LineStrips2D, colors=_rgb(p.style.color), radii=0.8,
                        draw_order=12.5,
                    )  # fmt: skip
                    self._log(path, rr.LineStrips2D([ellipse]))
        self._T_vicon_headset = frame.T_vicon_headset
        self._log_3d(scene, t_ns)
        self._log_metrics(scene, t_ns)
        self._log_states(scene)
        # Whatever was drawn last frame but not now must disappear, not linger (latest-at).
        for path in sorted(self._prev_paths - self._paths):
            self.rec.log(path, rr.Clear(recursive=False))
        self._prev_paths = self._paths
        self.summary.add(scene)
        self.frames_logged += 1
        images_due = self._image_block.full
        if images_due:  # images before overlays: a live viewer draws the frame, then on it
            self._image_block.flush()
        if self._block.full:
            self._block.flush()
            self._scalars.flush()
        elif self._scalars.pending >= _SCALAR_BATCH:
            self._scalars.flush()
        if images_due:
            # Back-pressure: the SDK queues logged data for its writer without bound, so a
            # long sequence would pile up in memory faster than the sink drains it.
            self.rec.flush()
        return scene

    def _image(self, img: NDArray[np.uint8]) -> rr.AsComponents:
        if self.image_format == "raw":
            return rr.Image(img)
        if self.image_format in ("png", "source"):
            ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 1])
            mime = "image/png"
        else:
            ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
            mime = "image/jpeg"
        if not ok:  # pragma: no cover - cv2 encodes any uint8 image
            return rr.Image(img)
        return rr.EncodedImage(contents=buf.tobytes(), media_type=mime)

    def _decoded(self, frame: FrameInput, ci: int) -> NDArray[Any] | None:
        img = frame.images[ci]
        if img is None and frame.encoded is not None:
            img = cv2.imdecode(np.frombuffer(frame.encoded[ci], np.uint8), cv2.IMREAD_UNCHANGED)
        return img

    def _log_images(self, frame: FrameInput) -> None:
        for ci, cam in enumerate(CAMERAS):
            if frame.encoded is not None and self.image_format == "source":
                data = frame.encoded[ci]
                self._log_image(
                    f"{cam}/image", rr.EncodedImage(contents=data, media_type=_media_type(data))
                )
                continue
            img = self._decoded(frame, ci)
            if img is not None:
                self._log_image(f"{cam}/image", self._image(img))
        if self.remap is not None:
            img = self._decoded(frame, 0)
            if img is not None:
                rect = self.remap.apply(img)
                ok, jpg = cv2.imencode(".jpg", rect, [cv2.IMWRITE_JPEG_QUALITY, _RECT_JPEG_QUALITY])
                if ok:
                    self._log_image(
                        "world/cam0/rect/image",
                        rr.EncodedImage(contents=jpg.tobytes(), media_type="image/jpeg"),
                    )

    def _styled(self, path: str, arch: type, **style: object) -> None:
        """Sets an entity's constant style (colour, radius, draw order), sent with its rows."""
        if path not in self._styles:
            self._styles[path] = list(arch.from_fields(**style).as_component_batches())

    def _log_overlay(self, base: str, ov: Overlay2D, *, with_cube: bool) -> None:
        color = _rgb(ov.style.color)
        if with_cube and ov.cube is not None:
            if ov.cube.strips:
                path = f"{base}/cube"
                self._styled(path, rr.LineStrips2D, colors=color, radii=1.0, draw_order=10.0)
                self._log(path, rr.LineStrips2D(list(ov.cube.strips)))
            valid = ov.cube.corners_valid
            if valid.any():
                path = f"{base}/cube_corners"
                self._styled(path, rr.Points2D, colors=color, radii=2.5, draw_order=11.0)
                self._log(path, rr.Points2D(ov.cube.corners_uv[valid]))
        if ov.box_xyxy is not None:
            path = f"{base}/box"
            self._styled(path, rr.Boxes2D, colors=color, radii=1.0, draw_order=12.0)
            self._log(
                path,
                rr.Boxes2D(
                    array=ov.box_xyxy[None], array_format=rr.Box2DFormat.XYXY, labels=ov.caption
                ),
            )
        if ov.tip_uv is not None:
            path = f"{base}/tip"
            # The caption shows on hover; drawn, it would hide the hand (the box carries it).
            self._styled(
                path, rr.Points2D, colors=color, radii=4.0, draw_order=13.0, show_labels=False
            )
            self._log(path, rr.Points2D(ov.tip_uv[None], labels=ov.caption))
        if ov.keypoints_uv is not None and len(ov.keypoints_uv):
            path = f"{base}/keypoints"
            self._styled(path, rr.Points2D, colors=color, radii=2.5, draw_order=13.0)
            self._log(path, rr.Points2D(ov.keypoints_uv))

    def _log_debug(self, base: str, p: PredictionScene, ci: int) -> None:
        dbg = p.debug[ci]
        if len(dbg.candidates_xyxy):
            path = f"{base}/candidates"
            self._styled(path, rr.Boxes2D, colors=_rgb(CANDIDATE_COLOR), radii=0.5, draw_order=5.0)
            self._log(
                path,
                rr.Boxes2D(
                    array=dbg.candidates_xyxy,
                    array_format=rr.Box2DFormat.XYXY,
                    labels=[f"#{i} {s:.3f}" for i, s in enumerate(dbg.candidate_scores)],
                ),
            )
            tips = dbg.candidate_tips_uv
            ok = np.all(np.isfinite(tips), axis=1)
            if ok.any():
                path = f"{base}/candidate_tips"
                self._styled(
                    path, rr.Points2D, colors=_rgb(CANDIDATE_COLOR), radii=2.0, draw_order=6.0
                )
                self._log(path, rr.Points2D(tips[ok], labels=[f"#{i}" for i in np.flatnonzero(ok)]))
        if len(dbg.matched_anchors_xyxy):
            path = f"{base}/matched_anchors"
            self._styled(path, rr.Boxes2D, colors=_rgb(ANCHOR_COLOR), radii=0.5, draw_order=4.0)
            self._log(
                path,
                rr.Boxes2D(array=dbg.matched_anchors_xyxy, array_format=rr.Box2DFormat.XYXY),
            )

    def _trail_strip(self, key: str, frame_t_ns: int, point: NDArray[np.float64] | None) -> None:
        trail = self._trail.setdefault(key, [])
        if point is not None:
            trail.append((frame_t_ns, point))
            self._trajectory.setdefault(key, []).append(point)
        while trail and frame_t_ns - trail[0][0] > int(_TRAIL_S * 1e9):
            trail.pop(0)

    def _log_3d(self, scene: FrameScene, t_ns: int) -> None:
        rec = self.rec
        frame = scene
        if frame.T_vicon_cam0 is not None:
            t, q = rerun_from_T(frame.T_vicon_cam0)
            rec.log("world/cam0", rr.Transform3D(translation=t, quaternion=rr.Quaternion(xyzw=q)))
        if self._T_vicon_headset is not None:
            t, q = rerun_from_T(self._T_vicon_headset)
            self._log_now(
                "world/headset", rr.Transform3D(translation=t, quaternion=rr.Quaternion(xyzw=q))
            )
            self._log_now("world/headset", _AXES_HEADSET)
            self._log("world/headset/body", self._headset_body, constant=True)
        gt_world = None
        if frame.T_cam0_tip is not None:
            t, q = rerun_from_T(frame.T_cam0_tip)
            self._log_now(
                "world/cam0/tip", rr.Transform3D(translation=t, quaternion=rr.Quaternion(xyzw=q))
            )
            self._log_now("world/cam0/tip", _AXES_TIP)
            # Logged per frame (12 segments) so that it is cleared with the tip frame when a
            # frame has no label, rather than left drawn at cam0.
            self._log("world/cam0/tip/hand_cube", self._hand_cube, constant=True)
            self._styled(
                "world/cam0/gt_tip",
                rr.Points3D,
                colors=_rgb(GT_STYLE.color),
                radii=0.006,
                labels="GT tip",
                show_labels=False,
            )
            self._log("world/cam0/gt_tip", rr.Points3D(t[None]))
            if frame.T_vicon_cam0 is not None:
                gt_world = se3_apply(frame.T_vicon_cam0, t[None])[0]
        self._trail_strip(GT_STYLE.key, t_ns, gt_world)
        for p in frame.predictions:
            base = f"world/cam0/{p.style.key}"
            color = _rgb(p.style.color)
            pred_world = None
            if p.tip_cam0 is not None:
                self._styled(f"{base}/tip", rr.Points3D, colors=color, radii=0.006)
                self._log(
                    f"{base}/tip", rr.Points3D(p.tip_cam0[None], labels=p.overlays[0].caption)
                )
                T = T_cam0_predtip(p)
                if p.R_cam0_tip is not None and T is not None:
                    tt, qq = rerun_from_T(T)
                    self._log_now(
                        f"{base}/tip_frame",
                        rr.Transform3D(translation=tt, quaternion=rr.Quaternion(xyzw=qq)),
                    )
                    self._log_now(f"{base}/tip_frame", _AXES_PRED_TIP)
                u = p.uncertainty
                if u is not None:
                    path = f"{base}/uncertainty"
                    self._styled(
                        path, rr.Ellipsoids3D, colors=[*color, 90],
                        fill_mode=rr.components.FillMode.Solid,
                    )  # fmt: skip
                    self._log(
                        path,
                        rr.Ellipsoids3D(
                            centers=[u.center_cam0],
                            half_sizes=[np.maximum(u.half_axes_m, 1e-5)],
                            quaternions=[rr.Quaternion(xyzw=q_xyzw_from_R(u.R_cam0_axes))],
                        ),
                    )
                gt = frame.gt_tip_cam0
                if gt is not None:
                    self._styled(
                        f"{base}/error", rr.Arrows3D, colors=_rgb(ERROR_COLOR), radii=0.002
                    )
                    self._log(
                        f"{base}/error",
                        rr.Arrows3D(
                            origins=gt[None],
                            vectors=(p.tip_cam0 - gt)[None],
                            labels=f"{p.metrics.error_3d_mm:.0f} mm",
                        ),
                    )
                if frame.T_vicon_cam0 is not None:
                    pred_world = se3_apply(frame.T_vicon_cam0, p.tip_cam0[None])[0]
            self._trail_strip(p.style.key, t_ns, pred_world)
        for key, trail in self._trail.items():
            if len(trail) >= 2:
                style = GT_STYLE if key == GT_STYLE.key else self._style(key)
                path = f"world/trajectory/{key}"
                self._styled(path, rr.LineStrips3D, colors=_rgb(style.color), radii=0.002)
                self._log(path, rr.LineStrips3D([np.stack([pt for _, pt in trail])]))

    def _style(self, key: str) -> LayerStyle:
        for s in self.styles:
            if s.key == key:
                return s
        return GT_STYLE

    def _log_metrics(self, scene: FrameScene, t_ns: int) -> None:
        add = self._scalars.add
        f = scene.index
        if any(np.isfinite(p.metrics.error_3d_mm) for p in scene.predictions):
            add("metrics/error_3d_mm/threshold_3cm", f, t_ns, 30.0)
        for p in scene.predictions:
            m, k = p.metrics, p.style.key
            add(f"metrics/uv_err_px/{k}/cam0", f, t_ns, m.uv_err_px[0])
            add(f"metrics/uv_err_px/{k}/cam1", f, t_ns, m.uv_err_px[1])
            add(f"metrics/error_3d_mm/{k}", f, t_ns, m.error_3d_mm)
            add(f"metrics/orient_err_deg/{k}", f, t_ns, m.orient_err_deg)
            for axis, v in zip(("yaw", "pitch", "roll"), m.ypr_err_rad, strict=True):
                add(f"metrics/ypr_err_rad/{k}/{axis}", f, t_ns, v)
            add(f"metrics/score/{k}", f, t_ns, m.score)
            add(f"metrics/stereo/{k}/disagreement_mm", f, t_ns, m.stereo_disagreement_mm)
            add(f"metrics/stereo/{k}/z_pred_m", f, t_ns, m.z_pred_m)
            add(f"metrics/stereo/{k}/z_stereo_m", f, t_ns, m.z_stereo_m)
            add(f"metrics/track_sigma_mm/{k}", f, t_ns, m.track_sigma_mm)

    def _log_states(self, scene: FrameScene) -> None:
        states = {"flags/label": scene.state}
        present = {p.style.key: p for p in scene.predictions}
        for style in self.styles:
            p = present.get(style.key)
            states[f"flags/{style.key}"] = "no_prediction" if p is None else p.metrics.state
            if p is not None and p.track is not None:
                states[f"flags/{style.key}/track"] = p.track.status
        for path, state in states.items():
            if self._prev_states.get(path) != state:
                self.rec.log(path, rr.StateChange(state=state))
                self._prev_states[path] = state

    # ------------------------------------------------------------------------------------

    def finish(self) -> ErrorSummary:
        """Flushes the scalar columns and logs the full trajectories and the error summary."""
        self._block.flush()
        self._image_block.flush()
        self._scalars.flush()
        for key, pts in self._trajectory.items():
            if len(pts) >= 2:
                style = GT_STYLE if key == GT_STYLE.key else self._style(key)
                self.rec.log(
                    f"world/trajectory_full/{key}",
                    rr.LineStrips3D([np.stack(pts)], colors=_rgb(style.color), radii=0.001),
                    static=True,
                )
        self.rec.log(
            "info/summary",
            rr.TextDocument(
                f"# Error summary ({self.frames_logged} frames)\n\n{self.summary.markdown()}",
                media_type=rr.MediaType.MARKDOWN,
            ),
            static=True,
        )
        return self.summary


def log_sequence(
    rec: rr.RecordingStream,
    rig: StereoRig,
    frames: Iterable[FrameInput],
    *,
    sources: Sequence[PredictionSource] = (),
    info: SequenceInfo | None = None,
    rectify: bool = True,
    image_format: str = "source",
    jpeg_quality: int = 95,
) -> ErrorSummary:
    """Logs a whole sequence, streaming ``frames`` one at a time.

    Args:
        rec: the recording stream (its sinks are the caller's choice: file, gRPC, viewer).
        rig: the stereo rig.
        frames: frames in time order (a generator: never held in memory together).
        sources: prediction files aligned with ``FrameInput.predictions``.
        info: sequence metadata for the text panel.
        rectify: also log the rectified pinhole view of cam0.
        image_format: ``source``, ``jpeg``, ``png`` or ``raw`` (see ``SequenceLogger``).
        jpeg_quality: 1..100, for ``jpeg``.

    Returns:
        The error summary.
    """
    logger = SequenceLogger(
        rec, rig, sources, info, rectify=rectify, image_format=image_format,
        jpeg_quality=jpeg_quality,
    )  # fmt: skip
    for k, frame in enumerate(frames):
        logger.log_frame(frame)
        if k == 0:
            # Static data (3D scene furniture, series styles, text pages) after frame 0: a
            # live viewer shows the first frame with its overlays before it ingests the rest.
            logger.log_static()
    if logger.frames_logged == 0:
        logger.log_static()
    return logger.finish()
