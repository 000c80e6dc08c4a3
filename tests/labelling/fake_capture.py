"""A small raw capture with known truth, written with the real SequenceWriter.

Independent of the simulator (``inspector.synth``): smooth analytic head and hand motion, a
chessboard rendered through the fisheye model for the hand-eye capture, a tip capture, a clock
offset and drift, and planted Vicon dropouts with their status events. Camera images are blank
(the labeller never looks at them). Options let a test break one thing at a time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from inspector.geometry import default_rig, default_T_headset_cam0
from inspector.geometry.conventions import T_to_list
from inspector.geometry.transforms import R_from_rotvec, rotvec_from_R, se3, se3_inverse
from inspector.labelling.clock import ClockModel
from inspector.recording.writer import SequenceWriter

FRAME_NS = 33_333_333
VICON_NS = 2_000_000
IMU_NS = 5_000_000
T0_NS = 1_000_000_000
BOARD = (7, 5)  # inner corners
SQUARE_M = 0.04
MARKERS_CB = [[0.02, 0.01, 0.0], [-0.015, 0.012, 0.005], [0.0, -0.02, 0.01], [0.01, 0.0, -0.015]]


@dataclass
class FakeTruth:
    T_headset_cam0: np.ndarray
    T_cb_tip: np.ndarray
    clock: ClockModel
    frame_ns: np.ndarray
    T_cam0_tip: np.ndarray
    dropouts: list[tuple[str, int, int]] = field(default_factory=list)  # (subject, a, b) Vicon ns


def _head(t_s: np.ndarray) -> np.ndarray:
    t = np.asarray(t_s, dtype=np.float64)[:, None]
    rv = np.concatenate(
        [
            0.25 * np.sin(1.3 * t) + 0.1 * np.sin(3.1 * t),
            0.35 * np.sin(0.9 * t + 1.0),
            0.12 * np.cos(2.2 * t),
        ],
        axis=1,
    )
    # Level headset frame (x right, y down, z forward) standing in a y-up room: rotate by 180 deg
    # about x so that the headset's y points down.
    R0 = R_from_rotvec([np.pi, 0.0, 0.0])
    p = np.concatenate(
        [0.15 * np.sin(0.7 * t), 1.65 + 0.03 * np.sin(1.1 * t), 0.1 * np.cos(0.5 * t)], 1
    )
    return se3(R0 @ R_from_rotvec(rv), p)


def _hand(t_s: np.ndarray) -> np.ndarray:
    """T_cam0_tip: the controller 0.3-0.6 m in front of cam0, pointing away (z backward)."""
    t = np.asarray(t_s, dtype=np.float64)
    R = R_from_rotvec(
        np.stack([0.3 * np.sin(1.7 * t), np.pi + 0.4 * np.sin(1.1 * t), 0.3 * np.cos(0.8 * t)], 1)
    )
    p = np.stack(
        [0.08 * np.sin(1.2 * t), 0.12 + 0.05 * np.cos(0.9 * t), 0.45 + 0.12 * np.sin(0.6 * t)], 1
    )
    return se3(R, p)


_RENDERED: dict[bytes, np.ndarray] = {}


def render_chessboard(camera, T_cam_board: np.ndarray) -> np.ndarray:
    """(H, W) uint8 image of a chessboard (BOARD inner corners, SQUARE_M squares, one square of
    white border) seen by a fisheye camera, by casting each pixel's ray onto the board plane."""
    key = np.asarray(T_cam_board).tobytes() + repr(camera.to_dict()).encode()
    if key in _RENDERED:  # tests write the same views many times
        return _RENDERED[key]
    rays = camera.ray_directions().reshape(-1, 3).astype(np.float32)
    R, t = T_cam_board[:3, :3].astype(np.float32), T_cam_board[:3, 3].astype(np.float32)
    n = R[:, 2]
    denom = rays @ n
    s = np.divide(t @ n, denom, out=np.full_like(denom, -1.0), where=np.abs(denom) > 1e-9)
    p = rays * s[:, None] - t  # in cam frame relative to the board origin
    q = p @ R  # board coordinates
    cols, rows = BOARD
    u = q[:, 0] / SQUARE_M + 1.0  # squares, origin at the outer corner
    v = q[:, 1] / SQUARE_M + 1.0
    inside = (s > 0) & (u >= 0) & (u < cols + 1) & (v >= 0) & (v < rows + 1)
    border = (s > 0) & (u >= -1) & (u < cols + 2) & (v >= -1) & (v < rows + 2)
    dark = inside & ((np.floor(u) + np.floor(v)) % 2 == 0)
    img = np.full(rays.shape[0], 60, np.uint8)
    img[border] = 230
    img[dark] = 20
    _RENDERED[key] = img.reshape(camera.height, camera.width)
    return _RENDERED[key]


def write_fake_capture(
    path: Path,
    *,
    seconds: float = 10.0,
    views: int = 8,
    handeye: bool = True,
    degenerate_views: bool = False,
    tip: bool = True,
    imu: bool = True,
    rig=None,
    handeye_image_size: tuple[int, int] | None = None,
    dropouts: tuple[tuple[str, float, float], ...] = (
        ("controller", 4.01, 4.31),
        ("headset", 8.02, 8.21),
    ),
    duplicate_vicon_ts: bool = False,
    seed: int = 0,
    image_format: str = "png",
) -> FakeTruth:
    """Writes the capture to ``path`` and returns its truth.

    Args:
        dropouts: (subject, start s, end s) camera-clock seconds after the first frame.
    """
    rng = np.random.default_rng(seed)
    rig = rig or default_rig()
    X = default_T_headset_cam0() @ se3(
        R_from_rotvec(rng.normal(0, 0.02, 3)), rng.normal(0, 0.003, 3)
    )
    T_cb_tip = se3(R_from_rotvec(rng.normal(0, 0.8, 3)), rng.normal(0, 0.04, 3))
    clock = ClockModel(offset_ns=37_250_000.0, drift_ppm=45.0, ref_ns=T0_NS)
    n = int(seconds * 1e9 / FRAME_NS)
    frame_ns = T0_NS + np.arange(n, dtype=np.int64) * FRAME_NS
    v0 = int(clock.vicon_from_camera(T0_NS - 200_000_000)) // VICON_NS * VICON_NS
    v1 = int(clock.vicon_from_camera(frame_ns[-1] + 200_000_000))
    vicon_ns = np.arange(v0, v1, VICON_NS, dtype=np.int64)
    cam_s = (clock.camera_from_vicon(vicon_ns) - T0_NS) * 1e-9
    T_vh = _head(cam_s)
    T_vcb = T_vh @ X @ _hand(cam_s) @ se3_inverse(T_cb_tip)
    noise = [
        se3(
            R_from_rotvec(rng.normal(0, np.radians(s_r), (vicon_ns.size, 3))),
            rng.normal(0, s_t, (vicon_ns.size, 3)),
        )
        for s_r, s_t in ((0.05, 0.0003), (0.02, 0.0002))
    ]
    T_vh_meas, T_vcb_meas = T_vh @ noise[0], T_vcb @ noise[1]
    keep = {"headset": np.ones(vicon_ns.size, bool), "controller": np.ones(vicon_ns.size, bool)}
    drops = []
    for subject, a_s, b_s in dropouts:
        a = int(clock.vicon_from_camera(T0_NS + int(a_s * 1e9)))
        b = int(clock.vicon_from_camera(T0_NS + int(b_s * 1e9)))
        keep[subject] &= (vicon_ns < a) | (vicon_ns >= b)
        drops.append((subject, a, b))
    imu_ns = np.arange(T0_NS - 150_000_000, frame_ns[-1] + 150_000_000, IMU_NS, dtype=np.int64)
    h = 1e-4
    t_imu = (imu_ns - T0_NS) * 1e-9
    R_a = (_head(t_imu - h) @ X)[:, :3, :3]
    R_b = (_head(t_imu + h) @ X)[:, :3, :3]
    gyro = rotvec_from_R(np.swapaxes(R_a, -1, -2) @ R_b) / (2 * h) + rng.normal(
        0, 0.005, (imu_ns.size, 3)
    )

    meta = {
        "session": {"user": 0, "pattern": "fake", "controller": "v1", "frames": n, "seed": seed},
        "controller": {"version": "v1", "markers_cb": MARKERS_CB},
        "handeye_target": {
            "type": "chessboard",
            "inner_corners": list(BOARD),
            "square_m": SQUARE_M,
        },
        "truth": {
            "T_headset_cam0": T_to_list(X),
            "T_cb_tip": T_to_list(T_cb_tip),
            "clock_offset_ns": int(clock.offset_ns),
            "clock_drift_ppm": clock.drift_ppm,
            "clock_ref_ns": T0_NS,
        },
    }
    T_cam0_tip_true = _hand((frame_ns - T0_NS) * 1e-9)
    blank = np.zeros((rig.cam0.height, rig.cam0.width), np.uint8)
    with SequenceWriter(path, kind="raw", rig=rig, metadata=meta, image_format=image_format) as w:
        for i, t in enumerate(frame_ns):
            w.write_images(i, int(t), blank, blank)
            w.write_json(
                "/truth/frame",
                int(t),
                {
                    "frame_index": i,
                    "T_cam0_tip": T_to_list(T_cam0_tip_true[i]),
                    "vicon_state": "ok",
                },
            )
        for subject, topic, T in (
            ("headset", "/vicon/headset", T_vh_meas),
            ("controller", "/vicon/controller", T_vcb_meas),
        ):
            idx = np.flatnonzero(keep[subject])
            for k in idx:
                w.write_pose(topic, int(vicon_ns[k]), T[k])
            if duplicate_vicon_ts and subject == "headset":
                w.write_pose(topic, int(vicon_ns[idx[100]]), T[idx[100]])
        for subject, a, b in drops:
            w.write_json("/vicon/status", a, {"subject": subject, "tracked": False})
            w.write_json("/vicon/status", b, {"subject": subject, "tracked": True})
        if imu:
            for t, g in zip(imu_ns, gyro, strict=True):
                w.write_json(
                    "/imu/headset",
                    int(t),
                    {"gyro_rad_s": g.tolist(), "accel_m_s2": [0.0, 9.81, 0.0]},
                )
        if handeye:
            _write_handeye(
                w,
                rig,
                X,
                clock,
                rng,
                views=views,
                degenerate=degenerate_views,
                size=handeye_image_size,
            )
        if tip:
            t_tip = np.arange(0, 120, dtype=np.int64) * VICON_NS + 500_000_000
            T_c = np.stack(
                [se3(R_from_rotvec(rng.normal(0, 1.0, 3)), rng.normal(0, 0.3, 3)) for _ in t_tip]
            )
            T_t = (
                T_c
                @ T_cb_tip
                @ se3(
                    R_from_rotvec(rng.normal(0, np.radians(0.03), (t_tip.size, 3))),
                    rng.normal(0, 0.0003, (t_tip.size, 3)),
                )
            )
            for t, a, b in zip(t_tip, T_c, T_t, strict=True):
                w.write_pose("/calib/tip/vicon/controller", int(t), a)
                w.write_pose("/calib/tip/vicon/tip", int(t), b)
    return FakeTruth(X, T_cb_tip, clock, frame_ns, T_cam0_tip_true, drops)


def _write_handeye(w, rig, X, clock, rng, *, views, degenerate, size) -> None:
    cam = rig.cam0
    # Board 0.5 m in front of the first view, facing it.
    T_vicon_board = None
    t_cam = 200_000_000_000
    for k in range(views):
        if degenerate:
            rv = np.array([0.0, 0.0, 0.05 * k])  # rotations about one axis only
        else:
            rv = rng.normal(0, 0.25, 3)
        T_cam_board = se3(
            R_from_rotvec(rv),
            [-0.12 + rng.normal(0, 0.03), -0.08 + rng.normal(0, 0.03), 0.5 + rng.normal(0, 0.05)],
        )
        if T_vicon_board is None:
            T_vicon_board = _head(np.array([0.0]))[0] @ X @ T_cam_board
        T_vh = T_vicon_board @ se3_inverse(T_cam_board) @ se3_inverse(X)
        img = render_chessboard(cam, T_cam_board)
        if size is not None:
            import cv2

            img = cv2.resize(img, size)
        w.write_image("/calib/handeye/cam0/image", t_cam, img, frame_id="cam0")
        v = int(clock.vicon_from_camera(t_cam))
        for j in range(-50, 51):  # headset still for 0.2 s around the view
            w.write_pose("/calib/handeye/vicon/headset", v + j * VICON_NS, T_vh)
        t_cam += 1_000_000_000
