"""What `inspector info` reports about a recording: `summarize` computes it, `format_info` prints.

Everything comes from the summary and the message indexes (timestamps), except the calibration
messages: no image is decoded, so `summarize` is fast on any size of file.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import schema as s
from .reader import SequenceReader, TopicInfo

__all__ = ["RecordingInfo", "ViconGap", "find_gaps", "format_info", "summarize", "verify"]

#: A Vicon gap is an interval between consecutive samples longer than this many sample periods.
GAP_PERIODS = 3.0


@dataclass(frozen=True)
class ViconGap:
    """An interval without samples on a Vicon topic.

    Attributes:
        start_ns: time of the last sample before the gap (Vicon clock).
        length_ns: time to the first sample after it.
        missing: about how many samples are missing.
    """

    start_ns: int
    length_ns: int
    missing: int


@dataclass
class RecordingInfo:
    """Summary of one recording (see `summarize`)."""

    path: str
    size_bytes: int
    format_version: str
    kind: str
    sequence_id: str
    library: str
    chunks: int
    compression: list[str]
    start_ns: int | None
    end_ns: int | None
    num_frames: int
    first_frame_ns: int | None
    last_frame_ns: int | None
    frame_rate_hz: float | None
    topics: list[TopicInfo]
    cameras: dict[str, dict[str, Any]]
    baseline_m: float | None
    T_cam0_cam1: list[float] | None
    vicon_gaps: dict[str, list[ViconGap]] = field(default_factory=dict)
    vicon_period_ns: dict[str, int] = field(default_factory=dict)
    metadata: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / 1e9

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["duration_s"] = self.duration_s
        for t, info in zip(d["topics"], self.topics, strict=True):
            t["rate_hz"] = info.rate_hz
        return d


def find_gaps(times_ns: np.ndarray, *, periods: float = GAP_PERIODS) -> tuple[int, list[ViconGap]]:
    """Sample period (median spacing, ns) and the gaps longer than ``periods`` of it.

    Args:
        times_ns: (M,) int64 sorted sample times.
    """
    if len(times_ns) < 3:
        return 0, []
    dt = np.diff(times_ns)
    period = int(np.median(dt))
    if period <= 0:
        return period, []
    idx = np.flatnonzero(dt > periods * period)
    gaps = [
        ViconGap(int(times_ns[i]), int(dt[i]), max(0, round(int(dt[i]) / period) - 1)) for i in idx
    ]
    return period, gaps


def verify(path: str | Path) -> tuple[int, int]:
    """Reads the whole file: every chunk (its CRC) and every stored camera image (`imagecheck`).

    Returns:
        (chunks checked, images checked).

    Raises:
        RecordingError: the first damaged chunk or image, naming it.
    """
    with SequenceReader(path) as rd:
        chunks = 0
        for index, _cap in rd.capture_attachments():
            rd.mcap.attachment(index, check_crc=True)
        for r in (rd, *(cap for _index, cap in rd.capture_attachments())):
            for ci in range(len(r.mcap.chunk_indexes)):
                r.mcap.chunk_data(ci)
            chunks += len(r.mcap.chunk_indexes)
        images = rd.verify_images()
        for topic in rd.captures:
            if topic.endswith("/image"):
                images += sum(1 for _ in rd.images(topic))
        return chunks, images


def summarize(path: str | Path) -> RecordingInfo:
    """Reads the summary, indexes and calibration of a recording (no image is decoded).

    Raises:
        The `SequenceReader` errors for unreadable files.
    """
    with SequenceReader(path) as rd:
        topics = list(rd.topics().values())
        stats = rd.mcap.statistics
        desc = rd.mcap.describe()
        n = rd.num_frames
        ts = rd.timestamps_ns if n else np.zeros(0, dtype=np.int64)
        cameras: dict[str, dict[str, Any]] = {}
        baseline = T = None
        if rd.has_rig:
            rig = rd.rig
            cameras = {
                name: {**cam.to_dict(), "description": cam.describe()}
                for name, cam in (("cam0", rig.cam0), ("cam1", rig.cam1))
            }
            baseline = rig.baseline_m
            T = [float(v) for v in np.asarray(rig.T_cam0_cam1).reshape(16)]
        for topic, cal in rd.camera_calibrations().items():
            name = "cam0" if topic == s.TOPIC_CAM0_CALIBRATION else "cam1"
            cameras.setdefault(name, {})["foxglove"] = cal
        gaps: dict[str, list[ViconGap]] = {}
        periods: dict[str, int] = {}
        for topic in s.VICON_POSE_TOPICS:
            if rd.has_topic(topic):
                periods[topic], gaps[topic] = find_gaps(rd.message_times_ns(topic))
        meta = {k: v for k, v in rd.metadata.items() if k not in (s.META_HMD, s.META_CALIBRATION)}
        if stats is not None and stats.message_count > 0:
            start_ns, end_ns = int(stats.message_start_time), int(stats.message_end_time)
        else:
            start_ns = end_ns = None
        return RecordingInfo(
            path=str(path),
            size_bytes=Path(path).stat().st_size,
            format_version=rd.format_version,
            kind=rd.kind,
            sequence_id=rd.sequence_id,
            library=desc["library"],
            chunks=desc["chunks"],
            compression=desc["compression"],
            start_ns=start_ns,
            end_ns=end_ns,
            num_frames=n,
            first_frame_ns=int(ts[0]) if n else None,
            last_frame_ns=int(ts[-1]) if n else None,
            frame_rate_hz=(n - 1) * 1e9 / (ts[-1] - ts[0]) if n > 1 and ts[-1] > ts[0] else None,
            topics=topics,
            cameras=cameras,
            baseline_m=baseline,
            T_cam0_cam1=T,
            vicon_gaps=gaps,
            vicon_period_ns=periods,
            metadata=meta,
        )


def _short(value: Any, width: int = 90) -> str:
    text = value if isinstance(value, str) else repr(value)
    return text if len(text) <= width else text[: width - 3] + "..."


def _compression(names: list[str]) -> str:
    named = [n for n in names if n != "none"]
    if not named:
        return "uncompressed"
    return "/".join(named) + " compressed" + (" and uncompressed" if "none" in names else "")


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB" if n >= 1e5 else f"{n / 1e3:.1f} kB"


def format_info(info: RecordingInfo) -> str:
    """The human-readable report `inspector info` prints."""
    t0 = info.start_ns or 0
    lines = [
        f"{info.path}  ({_mb(info.size_bytes)}, {info.chunks} chunks, "
        f"{_compression(info.compression)}, written by {info.library})",
        f"  format version  {info.format_version}",
        f"  kind            {info.kind}",
        f"  sequence id     {info.sequence_id}",
        f"  duration        {info.duration_s:.3f} s  "
        f"(log time {info.start_ns} .. {info.end_ns} ns)",
    ]
    if info.num_frames:
        rate = f", {info.frame_rate_hz:.2f} Hz" if info.frame_rate_hz else ""
        span = ((info.last_frame_ns or 0) - (info.first_frame_ns or 0)) / 1e9
        lines.append(f"  frames          {info.num_frames} stereo pairs over {span:.3f} s{rate}")
    else:
        lines.append("  frames          0")
    lines.append("")
    lines.append("Topics")
    w = max([len(t.topic) for t in info.topics] + [5])
    sw = max([len(t.schema) for t in info.topics] + [6])
    lines.append(
        f"  {'topic':<{w}}  {'schema':<{sw}}  {'count':>7}  {'rate':>9}  first .. last (s)"
    )
    for t in info.topics:
        rate = f"{t.rate_hz:.1f} Hz" if t.rate_hz else "-"
        span = (
            f"{(t.first_ns - t0) / 1e9:.3f} .. {(t.last_ns - t0) / 1e9:.3f}"
            if t.first_ns is not None and t.last_ns is not None
            else "-"
        )
        where = f"  (attachment {t.attachment})" if t.attachment else ""
        lines.append(f"  {t.topic:<{w}}  {t.schema:<{sw}}  {t.count:>7}  {rate:>9}  {span}{where}")
    lines.append("")
    lines.append("Cameras")
    if not info.cameras:
        lines.append("  (no calibration in this file)")
    for name in sorted(info.cameras):
        cam = info.cameras[name]
        if "description" in cam:
            lines.append(f"  {name}: {cam['description']}")
        if "foxglove" in cam:
            fx = cam["foxglove"]
            lines.append(
                f"  {name}: Foxglove CameraCalibration {fx['distortion_model']} "
                f"{fx['width']}x{fx['height']}, frame_id {fx['frame_id']}"
            )
    if info.baseline_m is not None and info.T_cam0_cam1 is not None:
        T = np.asarray(info.T_cam0_cam1).reshape(4, 4)
        angle = np.degrees(np.arccos(np.clip((np.trace(T[:3, :3]) - 1) / 2, -1, 1)))
        t = ", ".join(f"{v:.4f}" for v in T[:3, 3])
        lines.append(
            f"  T_cam0_cam1: t=({t}) m, baseline {info.baseline_m * 100:.2f} cm, "
            f"rotation {angle:.2f} deg"
        )
    if info.vicon_period_ns:
        lines.append("")
        lines.append(f"Vicon gaps (> {GAP_PERIODS:g} sample periods)")
        for topic, period in info.vicon_period_ns.items():
            gaps = info.vicon_gaps.get(topic, [])
            rate = f"{1e9 / period:.1f} Hz" if period else "?"
            total = sum(g.length_ns for g in gaps) / 1e9
            lines.append(
                f"  {topic}: sample period {period / 1e6:.3f} ms ({rate}), "
                f"{len(gaps)} gaps, {total:.3f} s in total"
            )
            for g in gaps[:20]:
                lines.append(
                    f"    at {(g.start_ns - t0) / 1e9:9.3f} s (t={g.start_ns} ns): "
                    f"{g.length_ns / 1e6:8.1f} ms, ~{g.missing} samples missing"
                )
            if len(gaps) > 20:
                lines.append(f"    ... and {len(gaps) - 20} more")
    if info.metadata:
        lines.append("")
        lines.append("Metadata")
        for name, rec in info.metadata.items():
            lines.append(f"  {name}:")
            for k, v in rec.items():
                lines.append(f"    {k}: {_short(v)}")
    return "\n".join(lines)
