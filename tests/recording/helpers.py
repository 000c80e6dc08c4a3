"""Helpers of the recording tests: a tiny rig and recordings written in tmp_path."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from inspector.geometry import StereoRig, default_rig
from inspector.recording import SequenceWriter

W, H = 64, 48
PERIOD_NS = 33_333_333
T0_NS = 1_000_000_000


def tiny_rig() -> StereoRig:
    """The default rig sampled on a 64x48 grid (keeps the tests fast)."""
    return default_rig().scaled(W, H)


def frame_images(i: int, width: int = W, height: int = H) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic, textured (H, W) uint8 pair for frame ``i``."""
    rng = np.random.default_rng(1000 + i)
    yy, xx = np.mgrid[0:height, 0:width]
    base = (xx * 3 + yy * 2 + i * 7) % 256
    a = np.clip(base + rng.integers(-20, 21, (height, width)), 0, 255).astype(np.uint8)
    b = np.roll(a, 3, axis=1)
    return a, b


def pose(i: int) -> np.ndarray:
    """A rigid (4, 4) transform that changes with ``i``."""
    c, s = np.cos(0.01 * i), np.sin(0.01 * i)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    T[:3, 3] = [0.001 * i, 0.5, 1.5]
    return T


def write_sample(
    path: Path, *, frames: int = 12, vicon_gap: tuple[int, int] | None = None, **kw
) -> Path:
    """A raw recording with images, 500 Hz Vicon poses, status and IMU JSON, and metadata.

    Args:
        vicon_gap: (first, last) Vicon sample indices to leave out of /vicon/headset.
    """
    kw.setdefault("rig", tiny_rig())
    kw.setdefault("metadata", {"session": {"user": 3, "pattern": "circle", "size": "64x48"}})
    with SequenceWriter(path, kind=kw.pop("kind", "raw"), **kw) as w:
        k = 0
        for i in range(frames):
            ts = T0_NS + i * PERIOD_NS
            w.write_images(i, ts, *frame_images(i))
            for j in range(16):  # 500 Hz: 2 ms period, ~16.7 per frame
                tv = T0_NS + k * 2_000_000
                if vicon_gap is None or not vicon_gap[0] <= k <= vicon_gap[1]:
                    w.write_pose("/vicon/headset", tv, pose(k))
                w.write_pose("/vicon/controller", tv, pose(k + 1))
                k += 1
                del j
            w.write_json(
                "/imu/headset", ts, {"gyro_rad_s": [0.1, 0.0, i], "accel_m_s2": [0, 0, 9.8]}
            )
        w.write_json("/vicon/status", T0_NS, {"subject": "headset", "tracked": True})
    return path


def write_old_layout(src: Path, dst: Path) -> None:
    """Rewrites ``src`` in the layout of writers before 2026-12-18: the calibration captures
    (held as attachments by today's writer) as ordinary messages of the file, every message in
    log-time order, no attachment."""
    from mcap.writer import CompressionType
    from mcap.writer import Writer as McapWriter

    from inspector.recording import SequenceReader

    with SequenceReader(src) as r, open(dst, "wb") as fh:
        w = McapWriter(fh, compression=CompressionType.NONE)
        w.start(profile="", library="hmd-inspector/0.1.0")
        for rec in r.mcap.metadata_records():
            w.add_metadata(rec.name, dict(rec.metadata))
        files = [r.mcap, *(cap.mcap for _index, cap in r.capture_attachments())]
        msgs = []
        for k, f in enumerate(files):
            ids = {}
            for cid, ch in sorted(f.channels.items()):
                sch = f.schemas[ch.schema_id]
                sid = w.register_schema(name=sch.name, encoding=sch.encoding, data=sch.data)
                ids[cid] = w.register_channel(
                    topic=ch.topic, message_encoding=ch.message_encoding, schema_id=sid
                )
            for n, msg in enumerate(f.iter_time_order()):
                msgs.append((msg.log_time, k, n, ids[msg.channel_id], msg))
        for t, _k, _n, cid, msg in sorted(msgs, key=lambda m: m[:3]):
            w.add_message(
                channel_id=cid,
                log_time=t,
                data=bytes(msg.data),
                publish_time=msg.publish_time,
                sequence=msg.sequence,
            )
        w.finish()
