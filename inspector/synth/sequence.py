"""One simulated capture session: calibration captures, then the sequence, written as a raw file.

``SequenceSimulator(config)`` draws everything random from the seed at construction (motion,
room, lighting, clock, Vicon failures, IMU biases) and can then render any frame
(``render_frame``) or write the whole capture (``write``) in the format of recordings/README.md:
measured streams for the labeller, the simulator's truth on ``/truth/frame`` and in the ``truth``
metadata. Nothing depends on the wall clock, so the same configuration gives the same bytes.

Timeline (camera clock): hand-eye capture 45 s before the first frame, tip capture 15 s before,
then frames at 30 Hz. Vicon messages carry Vicon-clock times (``clock.Clock``).
"""

from __future__ import annotations

import hashlib
import heapq
import logging
import math
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from inspector.errors import InputError
from inspector.geometry import (
    R_from_rotvec,
    StereoRig,
    T_to_list,
    default_rig,
    default_T_headset_cam0,
    se3,
    se3_apply,
    se3_inverse,
)

from . import calibration as cal
from .clock import Clock
from .config import MAX_FRAMES as MAX_FRAMES
from .config import SynthConfig as SynthConfig
from .config import parse_size as parse_size
from .controller import MARKER_RADIUS_M, VERSIONS, get_controller
from .imu import IMU_RATE_HZ, ImuModel
from .lighting import get_lighting
from .markers import VISIBLE_AREA_PX, MarkerMode, check_marker_mode
from .motion import Motion
from .patterns import PATTERNS
from .render import Board, Primitives, Renderer
from .room import Room, bake_environment
from .scene import SceneBuilder
from .users import get_user
from .vicon import (
    STATE_RANK,
    ViconNoise,
    apply_events,
    schedule_events,
    state_at,
    vicon_ticks,
)

log = logging.getLogger(__name__)
FloatArray = NDArray[np.float64]

FPS = 30
_EPOCH_NS = 1_560_000_000 * 10**9  # simulated sessions happen in mid-2019
HANDEYE_LEAD_S = 45.0
TIP_LEAD_S = 15.0
#: The headset constellation H relative to the camera mount (above and behind the cameras,
#: tilted a few degrees): the true hand-eye calibration is inv(this) @ default_T_headset_cam0().
T_HEAD_HEADSET = se3(
    R_from_rotvec(np.array([0.05, -0.08, 0.03])), np.array([0.004, -0.085, -0.055])
)
_LIGHTING_WEIGHTS = {
    "normal": 0.4,
    "dim": 0.15,
    "bright": 0.15,
    "side_light": 0.15,
    "low_contrast": 0.15,
}


class FrameResult(NamedTuple):
    """One rendered frame: images (H, W) uint8, masks (object ids, or None), truth record."""

    image0: NDArray[np.uint8]
    image1: NDArray[np.uint8]
    mask0: NDArray[np.uint8] | None
    mask1: NDArray[np.uint8] | None
    truth: dict[str, Any]


@dataclass(frozen=True)
class SynthSummary:
    """What ``SequenceSimulator.write`` produced."""

    path: Path
    sequence_id: str
    kind: str
    frames: int
    vicon_states: dict[str, int]
    frames_with_visible_markers: int
    lighting: str


class SequenceSimulator:
    """Everything about one capture session, drawn from ``config.seed`` (see module docstring)."""

    def __init__(self, config: SynthConfig, *, rig: StereoRig | None = None) -> None:
        """
        Args:
            config: what to simulate.
            rig: the cameras to render with, of ``config.size`` (any ``CameraModel``s, e.g. a
                real headset's Fisheye624 pair); None: the default Kannala-Brandt rig. cam0 keeps
                the default mounting on the head (``default_T_headset_cam0``).
        """
        config.validate()
        if rig is not None and rig.cam0.size != tuple(config.size):
            raise InputError(
                f"rig is {rig.cam0.width}x{rig.cam0.height}, the configuration's size "
                f"{config.size[0]}x{config.size[1]}",
                field="rig",
            )
        self.config = c = config
        self.user = get_user(c.user)
        self.controller = get_controller(c.controller)
        seq = np.random.SeedSequence(
            [c.seed, c.user, PATTERNS.index(c.pattern), VERSIONS.index(c.controller), 0x4D43]
        )
        (
            r_motion,
            r_room,
            r_light,
            r_clock,
            r_events,
            r_nh,
            r_nc,
            r_imu_h,
            r_imu_c,
            r_render,
            r_calib,
            r_calib_noise,
        ) = (np.random.default_rng(s) for s in seq.spawn(12))
        self.rng_render = r_render
        # Per-frame noise offsets come from their own stream keyed by the frame index, so that
        # any frame renders identically on its own (``render_frame(i, markers="never")`` is the
        # marker-free twin of the written frame i, pixel for pixel away from the markers).
        self._frame_entropy = [int(v) for v in seq.spawn(1)[0].generate_state(2)]
        digest = hashlib.sha256(c.key().encode()).hexdigest()
        self.sequence_id = str(uuid.UUID(digest[:32], version=5))
        self.t0_ns = _EPOCH_NS + (int(digest[32:40], 16) % 10**7) * 10**9
        self.frame_ns = self.t0_ns + np.rint(np.arange(c.frames) * (1e9 / FPS)).astype(np.int64)
        self.duration_s = max(c.frames / FPS, 0.1)

        names = list(_LIGHTING_WEIGHTS)
        pick = names[int(r_light.choice(len(names), p=list(_LIGHTING_WEIGHTS.values())))]
        self.lighting = get_lighting(c.lighting or pick)
        self.rig: StereoRig = default_rig().scaled(*c.size) if rig is None else rig
        self.T_head_cam0 = default_T_headset_cam0()
        self.T_headset_cam0 = se3_inverse(T_HEAD_HEADSET) @ self.T_head_cam0
        self.T_cb_tip = self.controller.T_cb_tip
        self.T_tip_cb = se3_inverse(self.T_cb_tip)
        self.clock = Clock.random(r_clock, self.t0_ns)

        self.motion = Motion(self.user, c.pattern, r_motion, self.duration_s)
        self.scene = SceneBuilder(self.user, self.controller, self.motion.hand, self.motion.lhand)
        self.room = Room(r_room)
        head0 = self.motion.evaluate(np.linspace(0, self.duration_s, 16)).T_vicon_head[:, :3, 3]
        env_h = int(np.clip(0.8 * c.size[1], 128, 512))
        self.env = bake_environment(self.room, head0.mean(axis=0), self.lighting, height=env_h)
        self._renderers: list[Renderer] | None = None
        self._frames = (
            self.motion.evaluate((self.frame_ns - self.t0_ns) / 1e9) if c.frames else None
        )

        end_ns = int(self.frame_ns[-1]) if c.frames else self.t0_ns
        v0, v1 = (int(v) for v in self.clock.vicon_from_cam([self.t0_ns, end_ns]))
        self.events = schedule_events(r_events, v0, v1) if c.frames else []
        self._noise = {
            "headset": ViconNoise("headset", r_nh),
            "controller": ViconNoise("controller", r_nc),
        }
        self._imu = {"headset": ImuModel(r_imu_h), "controller": ImuModel(r_imu_c)}
        self.handeye = cal.plan_handeye(r_calib, self.rig.cam0, c.handeye_views)
        self.tip_capture = cal.TipCapture(r_calib)
        self._calib_noise = {
            "headset": ViconNoise("headset", r_calib_noise),
            "controller": ViconNoise("controller", r_calib_noise),
            "tip": ViconNoise("controller", r_calib_noise),
        }
        self.handeye_start_ns = self.t0_ns - int(HANDEYE_LEAD_S * 1e9)
        self.tip_start_ns = self.t0_ns - int(TIP_LEAD_S * 1e9)

    # ------------------------------------------------------------------------------------------
    # Rendering

    @property
    def renderers(self) -> list[Renderer]:
        if self._renderers is None:
            s = self.config.seed
            self._renderers = [
                Renderer(self.rig.cam0, noise_seed=2 * s + 1),
                Renderer(self.rig.cam1, noise_seed=2 * s + 2),
            ]
        return self._renderers

    def T_vicon_cams(self, T_vicon_head: FloatArray) -> tuple[FloatArray, FloatArray]:
        T0 = T_vicon_head @ self.T_head_cam0
        return T0, T0 @ self.rig.T_cam0_cam1

    def frame_rng(self, i: int) -> np.random.Generator:
        """The generator of frame i's sensor-noise offsets (the same on every call)."""
        return np.random.default_rng([*self._frame_entropy, int(i)])

    def render_frame(
        self, i: int, *, with_mask: bool = False, markers: MarkerMode | None = None
    ) -> FrameResult:
        """Renders frame i (0 <= i < frames) and computes its truth record.

        Args:
            i: frame index.
            with_mask: also return the object-id masks.
            markers: override the configuration's marker mode (``never``: the same frame with
                no marker drawn; identical to the captured frame away from the markers).
        """
        ms = self._frames
        if ms is None or not 0 <= i < self.config.frames:
            raise IndexError(f"frame {i} out of range 0..{self.config.frames - 1}")
        mode = check_marker_mode(self.config.markers if markers is None else markers)
        rng = self.frame_rng(i)
        prims = self.scene.build(ms, i)
        T_vicon_tip = ms.T_vicon_tip[i]
        markers_v = self.scene.markers_vicon(T_vicon_tip)
        palm_v = self.scene.palm_center(T_vicon_tip)
        out_img, out_mask, cams = [], [], []
        for cam, rend, T_vc in zip(
            (self.rig.cam0, self.rig.cam1),
            self.renderers,
            self.T_vicon_cams(ms.T_vicon_head[i]),
            strict=True,
        ):
            T_cv = se3_inverse(T_vc)
            pc = prims.transformed(T_cv)
            out = rend.render_full(
                pc, T_vc, self.env, self.lighting, rng, with_mask=with_mask, markers=mode
            )
            out_img.append(out.image)
            out_mask.append(out.mask)
            mk = se3_apply(T_cv, markers_v)
            uv, ok = cam.project(mk)
            frac = np.where(ok & cam.in_image(uv), out.markers.visible_fraction, 0.0)
            vis = frac * out.markers.area_px >= VISIBLE_AREA_PX
            puv, pok = cam.project(se3_apply(T_cv, palm_v[None]))
            cams.append(
                (np.nan_to_num(uv, nan=-1.0), vis, bool(pok[0] and cam.in_image(puv)[0]), frac)
            )
        T_vicon_cam0 = self.T_vicon_cams(ms.T_vicon_head[i])[0]
        t_v = int(self.clock.vicon_from_cam([int(self.frame_ns[i])])[0])
        st = {s: state_at(s, np.array([t_v]), self.events)[0] for s in ("headset", "controller")}
        worst = max(st.values(), key=lambda k: STATE_RANK[k])
        truth = {
            "frame_index": i,
            "T_cam0_tip": T_to_list(se3_inverse(T_vicon_cam0) @ T_vicon_tip),
            "T_vicon_headset": T_to_list(ms.T_vicon_head[i] @ T_HEAD_HEADSET),
            "vicon_state": worst,
            "vicon_state_headset": st["headset"],
            "vicon_state_controller": st["controller"],
            "t_vicon_ns": t_v,
            "markers": [
                {
                    "uv0": [round(float(a), 3) for a in cams[0][0][m]],
                    "visible0": bool(cams[0][1][m]),
                    "visible_fraction0": round(float(cams[0][3][m]), 3),
                    "uv1": [round(float(a), 3) for a in cams[1][0][m]],
                    "visible1": bool(cams[1][1][m]),
                    "visible_fraction1": round(float(cams[1][3][m]), 3),
                }
                for m in range(len(markers_v))
            ],
            "hand_in_view0": cams[0][2],
            "hand_in_view1": cams[1][2],
            "left_hand_raised": round(float(ms.left_raised[i]), 3),
            "lighting": self.lighting.name,
            "markers_mode": mode,
        }
        return FrameResult(out_img[0], out_img[1], out_mask[0], out_mask[1], truth)

    def render_handeye(self, v: int) -> NDArray[np.uint8]:
        """The cam0 image of hand-eye view v (no hand; the board on its stand)."""
        T_vc = self.handeye.T_vicon_cam0_views[v]
        board = Board(
            se3_inverse(T_vc) @ cal.board_pose(),
            cal.HANDEYE_INNER,
            cal.HANDEYE_SQUARE_M,
            float(self.rig.cam0.fx),
        )
        light = get_lighting("normal")
        img, _ = self.renderers[0].render(
            Primitives(), T_vc, self.env, light, self.rng_render, board=board
        )
        return img

    # ------------------------------------------------------------------------------------------
    # Measured streams

    def _vicon_stream(
        self,
        subject: str,
        start_cam_ns: int,
        end_cam_ns: int,
        truth_fn: Callable[[FloatArray], FloatArray],
        t_ref_ns: int,
        noise: ViconNoise,
        events: list | None,
    ) -> tuple[NDArray[np.int64], FloatArray, NDArray[np.bool_]]:
        """Vicon samples of a subject between two camera times: (ticks (Vicon ns), T, tracked)."""
        a, b = (int(v) for v in self.clock.vicon_from_cam([start_cam_ns, end_cam_ns]))
        ticks = vicon_ticks(a, b)
        t_cam = self.clock.cam_from_vicon(ticks)
        t_s = (t_cam - t_ref_ns) / 1e9
        T = noise.apply(t_s, truth_fn(t_s))
        if events is None:
            return ticks, T, np.ones(len(ticks), bool)
        T, tracked = apply_events(subject, ticks, T, events)
        return ticks, T, tracked

    def _head_T(self, t_s: FloatArray) -> FloatArray:
        return self.motion.evaluate(t_s).T_vicon_head @ T_HEAD_HEADSET

    def _cb_T(self, t_s: FloatArray) -> FloatArray:
        return self.motion.evaluate(t_s).T_vicon_tip @ self.T_tip_cb

    def metadata(self) -> dict[str, dict[str, Any]]:
        """The metadata records of the file (session, controller, handeye_target, truth)."""
        c = self.config
        truth = {
            "T_headset_cam0": T_to_list(self.T_headset_cam0),
            "T_cb_tip": T_to_list(self.T_cb_tip),
            "clock_offset_ns": self.clock.offset_ns,
            "clock_drift_ppm": self.clock.drift_ppm,
            "clock_ref_ns": self.clock.ref_cam_ns,
            "vicon_events": [e.to_dict() for e in self.events],
            "T_vicon_board": T_to_list(cal.board_pose()),
            "handeye_start_ns": self.handeye_start_ns,
            "handeye_image_ns": [
                self.handeye_start_ns + int(round(s * 1e9)) for s in self.handeye.image_s
            ],
            "tip_start_ns": self.tip_start_ns,
            "first_frame_ns": self.t0_ns,
            "marker_radius_m": MARKER_RADIUS_M,
            "user_params": self.user.to_dict(),
        }
        return {
            "session": {
                "user": c.user,
                "pattern": c.pattern,
                "controller": c.controller,
                "lighting": self.lighting.name,
                "frames": c.frames,
                "seed": c.seed,
                "size": f"{c.size[0]}x{c.size[1]}",
                "fps": FPS,
                "simulated": True,
                "imu_rate_hz": IMU_RATE_HZ,
                "markers": c.markers,
            },
            "controller": self.controller.metadata(),
            "handeye_target": {
                "type": "chessboard",
                "inner_corners": list(cal.HANDEYE_INNER),
                "square_m": cal.HANDEYE_SQUARE_M,
            },
            "truth": truth,
        }

    def _calibration_streams(self) -> list[Iterator[tuple[int, int, Callable[[Any], None]]]]:
        """The calibration captures, one iterator per stream, each sorted by (log time, order)."""
        he0 = self.handeye_start_ns
        dur = int(self.handeye.duration_s * 1e9)
        ticks, T, _ = self._vicon_stream(
            "headset",
            he0,
            he0 + dur,
            lambda t: self.handeye.T_vicon_cam0(t) @ se3_inverse(self.T_headset_cam0),
            he0,
            self._calib_noise["headset"],
            None,
        )
        handeye_poses = (
            (int(ticks[k]), 1, _pose("/calib/handeye/vicon/headset", int(ticks[k]), T[k]))
            for k in range(len(ticks))
        )
        image_ns = [he0 + int(round(s * 1e9)) for s in self.handeye.image_s]
        order = sorted(range(len(image_ns)), key=image_ns.__getitem__)
        handeye_images = ((image_ns[v], 0, _image(self, v, image_ns[v])) for v in order)
        tp0 = self.tip_start_ns
        tdur = int(self.tip_capture.duration_s * 1e9)
        tip_fn = self.tip_capture.T_vicon_tip
        ticks_c, Tc, _ = self._vicon_stream(
            "controller",
            tp0,
            tp0 + tdur,
            lambda t: tip_fn(t) @ self.T_tip_cb,
            tp0,
            self._calib_noise["controller"],
            None,
        )
        _, Tt, _ = self._vicon_stream(
            "controller", tp0, tp0 + tdur, tip_fn, tp0, self._calib_noise["tip"], None
        )

        def tip_poses() -> Iterator[tuple[int, int, Callable[[Any], None]]]:
            for k in range(len(ticks_c)):
                tk = int(ticks_c[k])
                yield tk, 2, _pose("/calib/tip/vicon/controller", tk, Tc[k])
                yield tk, 3, _pose("/calib/tip/vicon/tip", tk, Tt[k])

        return [handeye_poses, handeye_images, tip_poses()]

    def _sequence_streams(self) -> list[Iterator[tuple[int, int, Callable[[Any], None]]]]:
        """The Vicon and IMU streams of the sequence, one iterator per stream, each sorted by
        (log time, order): `write` merges them so the file holds them in log-time order."""
        if not self.config.frames:
            return []
        a = int(self.frame_ns[0]) - 200_000_000
        b = int(self.frame_ns[-1]) + 200_000_000
        streams = []

        def vicon(order: int, subject: str, fn: Any, topic: str) -> Iterator[Any]:
            ticks, T, tracked = self._vicon_stream(
                subject, a, b, fn, self.t0_ns, self._noise[subject], self.events
            )
            prev = None
            for k in range(len(ticks)):
                tk = int(ticks[k])
                if tracked[k] != prev:
                    yield (
                        tk,
                        10 + order,
                        _json(
                            "/vicon/status", tk, {"subject": subject, "tracked": bool(tracked[k])}
                        ),
                    )
                    prev = tracked[k]
                if tracked[k]:
                    yield tk, 12 + order, _pose(topic, tk, T[k])

        for order, (subject, fn, topic) in enumerate(
            (
                ("headset", self._head_T, "/vicon/headset"),
                ("controller", self._cb_T, "/vicon/controller"),
            )
        ):
            streams.append(vicon(order, subject, fn, topic))
        period = int(round(1e9 / IMU_RATE_HZ))
        t_imu = np.arange(a, b, period, dtype=np.int64)
        t_s = (t_imu - self.t0_ns) / 1e9

        def imu(order: int, subject: str, fn: Any, topic: str) -> Iterator[Any]:
            gyro, accel, _, _ = self._imu[subject].sample(t_s, fn)
            for k in range(len(t_imu)):
                yield (
                    int(t_imu[k]),
                    20 + order,
                    _json(
                        topic,
                        int(t_imu[k]),
                        {
                            "gyro_rad_s": [round(float(v), 6) for v in gyro[k]],
                            "accel_m_s2": [round(float(v), 5) for v in accel[k]],
                        },
                    ),
                )

        for order, (subject, fn, topic) in enumerate(
            (
                (
                    "headset",
                    lambda t: self.motion.evaluate(t).T_vicon_head @ self.T_head_cam0,
                    "/imu/headset",
                ),
                ("controller", lambda t: self.motion.evaluate(t).T_vicon_tip, "/imu/controller"),
            )
        ):
            streams.append(imu(order, subject, fn, topic))
        return streams

    # ------------------------------------------------------------------------------------------

    def write(
        self,
        path: str | Path,
        *,
        progress: Callable[[int], object] | None = None,
        keep_partial: bool = True,
        clean_stale: bool = False,
    ) -> SynthSummary:
        """Writes the capture to ``path`` (a raw file, or a calibration file).

        Args:
            path: output ``.mcap``; its folder must exist. Written under a temporary name
                beside it and renamed when complete (`SequenceWriter`).
            progress: called with the number of frames done after each frame.
            keep_partial, clean_stale: as `SequenceWriter`'s (the CLI: False, True: an
                interrupted run leaves ``path`` as it was).

        Raises:
            InputError: the path cannot be written (a folder, read-only, no folder).
            OutputError: the file system failed (disk full...).
        """
        from inspector.recording import SequenceWriter

        path = Path(path)
        c = self.config
        kind = "calibration" if c.calibration_only else "raw"
        created = datetime.fromtimestamp(self.handeye_start_ns // 10**9, UTC).strftime(
            "%Y-%m-%dT%H:%M:%SZ"
        )
        if path.exists() and path.is_dir():
            raise InputError("output path is a folder", path=path)
        try:
            writer = SequenceWriter(
                path,
                kind=kind,
                rig=self.rig,
                metadata=self.metadata(),
                image_format=c.image_format,
                sequence_id=self.sequence_id,
                flush_interval_s=math.inf,
                created_utc=created,
                keep_partial=keep_partial,
                clean_stale=clean_stale,
            )
        except OSError as exc:
            raise InputError(f"cannot write: {exc.strerror or exc}", path=path) from None
        states = {k: 0 for k in STATE_RANK}
        visible = 0
        with writer:
            # Every stream is its own sorted iterator: merged, the file holds them in log-time
            # order, so a file cut anywhere keeps each stream up to about a second before the cut.
            streams = self._calibration_streams()
            if not c.calibration_only:
                streams += self._sequence_streams()
            pending = heapq.merge(*streams, key=lambda m: (m[0], m[1]))
            nxt = next(pending, None)
            frames = 0 if c.calibration_only else c.frames
            for i in range(frames):
                ts = int(self.frame_ns[i])
                while nxt is not None and nxt[0] <= ts:
                    nxt[2](writer)
                    nxt = next(pending, None)
                fr = self.render_frame(i)
                writer.write_images(i, ts, fr.image0, fr.image1)
                writer.write_json("/truth/frame", ts, fr.truth)
                states[fr.truth["vicon_state"]] += 1
                visible += any(m["visible0"] or m["visible1"] for m in fr.truth["markers"])
                if progress is not None:
                    progress(i + 1)
            while nxt is not None:
                nxt[2](writer)
                nxt = next(pending, None)
        return SynthSummary(
            path, self.sequence_id, kind, frames, states, visible, self.lighting.name
        )


def _pose(topic: str, ts: int, T: FloatArray) -> Callable[[Any], None]:
    return lambda w: w.write_pose(topic, ts, T, frame_id="vicon")


def _json(topic: str, ts: int, obj: dict[str, Any]) -> Callable[[Any], None]:
    return lambda w: w.write_json(topic, ts, obj)


def _image(sim: SequenceSimulator, v: int, ts: int) -> Callable[[Any], None]:
    return lambda w: w.write_image(
        "/calib/handeye/cam0/image", ts, sim.render_handeye(v), frame_id="cam0"
    )
