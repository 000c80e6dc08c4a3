"""``inspector import``: a capture directory → a raw capture that ``inspector label`` accepts.

The directory layout is documented in recordings/README.md ("Importing your own capture")::

    DIR/
      calibration.json           {"rig": StereoRig.to_dict()} (or the rig dict itself); or, read
                                 directly, an Aria online_calibration.jsonl (also under
                                 mps/slam/) or a Quest 3 camera_models.json (device_calibration)
      cam0/<timestamp_ns>.png    mono8 images (png, jpg, jpeg, pgm, bmp, tif), name = camera-clock
      cam1/<timestamp_ns>.png    time in integer ns; cam0 and cam1 hold the same timestamps
      vicon_headset.csv          timestamp_ns,tx,ty,tz,qx,qy,qz,qw[,tracked]  T_vicon_headset
      vicon_controller.csv       same columns, T_vicon_cb
      imu_headset.csv            timestamp_ns,gx,gy,gz,ax,ay,az  (rad/s, m/s², cam0 frame)
      imu_controller.csv         optional, same columns (tip frame)
      metadata.json              optional: {"session": {...}, "controller": {"version",
                                 "markers_cb"}}
      handeye/target.json        {"type": "chessboard", "inner_corners": [cols, rows], "square_m"}
      handeye/cam0/<ts>.png      hand-eye views of the target (camera clock)
      handeye/vicon_headset.csv  T_vicon_headset during the hand-eye capture
      tip/vicon_controller.csv   T_vicon_cb during the tip capture
      tip/vicon_tip.csv          T_vicon_tip of the temporary tip marker

Vicon CSVs are in the Vicon clock, metres and unit quaternions (x, y, z, w). A row with
``tracked`` = 0 marks the subject as lost from that time (its pose columns may be empty); the
next tracked row marks it found again; both become ``/vicon/status`` events. Rows must be in
strictly increasing time order, and quaternions unit (a non-unit one is refused, never normalised
silently).

The optional parts each leave something undone; ``import_directory`` names what is missing and
what will not work without it (``ImportReport.missing``, logged as warnings).

``export_directory`` writes the same layout from a recording (used to test the importer on a
simulated capture, and to hand a capture to other tools).
"""

from __future__ import annotations

import csv
import heapq
import json
import logging
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from inspector.errors import InputError
from inspector.geometry.transforms import T_from_q_xyzw_t, q_xyzw_t_from_T
from inspector.recording import schema as s
from inspector.recording.writer import SequenceWriter

from .device_calibration import QUATERNION_NORM_TOL, read_rig

__all__ = [
    "CALIBRATION_FILES",
    "IMAGE_SUFFIXES",
    "OPTIONAL_PARTS",
    "ImportReport",
    "MissingPart",
    "export_directory",
    "import_directory",
]

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".pgm", ".bmp", ".tif", ".tiff")
POSE_COLUMNS = ("timestamp_ns", "tx", "ty", "tz", "qx", "qy", "qz", "qw")
IMU_COLUMNS = ("timestamp_ns", "gx", "gy", "gz", "ax", "ay", "az")

_POSE_FILES = {
    "vicon_headset.csv": (s.TOPIC_VICON_HEADSET, "headset"),
    "vicon_controller.csv": (s.TOPIC_VICON_CONTROLLER, "controller"),
}

#: Calibration files looked for in DIR, in the layouts ``device_calibration.read_rig`` reads.
CALIBRATION_FILES = (
    "calibration.json",
    "camera_models.json",
    "online_calibration.jsonl",
    "mps/slam/online_calibration.jsonl",
)

#: The optional parts of the layout and what will not work without each.
OPTIONAL_PARTS: dict[str, str] = {
    "imu_headset.csv": (
        "no headset IMU: `inspector label` cannot align the Vicon and camera clocks (it "
        "correlates the headset gyroscope with the Vicon rotation), so it will refuse this capture"
    ),
    "imu_controller.csv": (
        "no controller IMU: the clock alignment uses the headset alone (less robust when the "
        "head keeps still)"
    ),
    "metadata.json": (
        "no controller marker positions (controller.markers_cb): labels carry no markers_uv, "
        "and `inspector audit` cannot measure the share of attribution on the markers"
    ),
    "handeye": (
        "no hand-eye capture (handeye/): give `inspector label --handeye CAL.mcap`, or it cannot "
        "solve the headset-to-camera calibration"
    ),
    "tip": (
        "no tip capture (tip/): give `inspector label --tip CAL.mcap`, or it cannot calibrate "
        "the controller tip offset"
    ),
}


@dataclass(frozen=True)
class MissingPart:
    """An optional part of the capture directory that is absent.

    Attributes:
        name: the file or folder (``imu_headset.csv``, ``handeye``...).
        consequence: what will not work without it.
    """

    name: str
    consequence: str


@dataclass(frozen=True)
class ImportReport:
    """What ``import_directory`` wrote.

    Attributes:
        frames: image pairs written.
        calibration: the calibration file read (relative to the directory).
        layout: its layout (``hmd_inspector``, ``aria_online_calibration``,
            ``quest3_camera_models``).
        missing: the optional parts that are absent, with their consequences.
    """

    frames: int
    calibration: str
    layout: str
    missing: tuple[MissingPart, ...] = field(default_factory=tuple)


def _images(folder: Path) -> list[tuple[int, Path]]:
    if not folder.is_dir():
        raise InputError("image folder missing", path=folder)
    out = []
    for p in folder.iterdir():
        if p.suffix.lower() not in IMAGE_SUFFIXES:
            continue
        try:
            out.append((int(p.stem), p))
        except ValueError:
            raise InputError(
                "image file name must be its timestamp in integer nanoseconds (e.g. "
                "1700000000123456789.png)",
                path=p,
            ) from None
    out.sort()
    for (t0, p0), (t1, p1) in zip(out, out[1:], strict=False):
        if t1 == t0:
            raise InputError(f"two images share timestamp {t0} ns ({p0.name})", path=p1)
    return out


def _read_image(
    path: Path, size: tuple[int, int] | None, calibration: str = "calibration.json"
) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError("cannot read image", path=path)
    if img.ndim == 3:
        raise InputError(
            f"image has {img.shape[2]} channels: expected mono8 (grayscale)", path=path
        )
    if img.dtype != np.uint8:
        raise InputError(f"image is {img.dtype}: expected 8-bit (mono8)", path=path)
    if size is not None and img.shape != size:
        raise InputError(
            f"image is {img.shape[1]}x{img.shape[0]}, {calibration} says {size[1]}x{size[0]}",
            path=path,
        )
    return img


def _read_csv(
    path: Path, columns: tuple[str, ...], *, optional: tuple[str, ...] = ()
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(timestamps int64 (N,), values float64 (N, C), optional column or None), time-checked."""
    if not path.is_file():
        raise InputError("file missing", path=path)
    try:
        return _parse_csv(path, columns, optional)
    except UnicodeDecodeError as exc:
        raise InputError(
            f"not a text CSV (undecodable byte at position {exc.start}): expected UTF-8 text",
            path=path,
        ) from None
    except csv.Error as exc:
        raise InputError(f"malformed CSV: {exc}", path=path) from None


def _parse_csv(
    path: Path, columns: tuple[str, ...], optional: tuple[str, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if header is None:
            raise InputError("empty CSV: expected a header line", path=path)
        header = [h.strip() for h in header]
        missing = [c for c in columns if c not in header]
        if missing:
            raise InputError(
                f"CSV header lacks {', '.join(missing)}; expected columns {','.join(columns)}",
                path=path,
                field=missing[0],
            )
        idx = [header.index(c) for c in columns]
        opt = [header.index(c) for c in optional if c in header]
        ts, vals, extra = [], [], []
        for line_no, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            flag = 1.0
            if opt:
                try:
                    flag = float(row[opt[0]])
                except (ValueError, IndexError):
                    raise InputError(
                        f"line {line_no}: bad {optional[0]!r} value", path=path, field=optional[0]
                    ) from None
            try:
                t = int(row[idx[0]])
            except (ValueError, IndexError):
                raise InputError(
                    f"line {line_no}: timestamp_ns must be an integer",
                    path=path,
                    field="timestamp_ns",
                ) from None
            try:
                v = [float(row[i]) if row[i].strip() else np.nan for i in idx[1:]]
            except (ValueError, IndexError):
                raise InputError(
                    f"line {line_no}: expected numbers in {','.join(columns[1:])}", path=path
                ) from None
            if ts and t <= ts[-1]:
                raise InputError(
                    f"line {line_no}: timestamp_ns {t} is not after the previous row's "
                    f"({ts[-1]}): rows must be in strictly increasing time order",
                    path=path,
                    field="timestamp_ns",
                )
            if flag and not np.all(np.isfinite(v)):
                raise InputError(f"line {line_no}: missing or non-finite value", path=path)
            ts.append(t)
            vals.append(v)
            extra.append(flag)
    return (
        np.asarray(ts, np.int64),
        np.asarray(vals, np.float64).reshape(-1, len(columns) - 1),
        np.asarray(extra, np.float64) if opt else None,
    )


def _read_poses(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """(row times, tracked mask, (K, 4, 4) poses of the tracked rows, tracked column or None)."""
    t, v, tracked = _read_csv(path, POSE_COLUMNS, optional=("tracked",))
    ok = np.ones(t.size, bool) if tracked is None else tracked != 0
    norms = np.linalg.norm(np.nan_to_num(v[:, 3:]), axis=1)
    bad = np.flatnonzero(ok & (norms < 1e-9))
    if bad.size:
        raise InputError(f"row {int(bad[0]) + 2}: zero quaternion", path=path)
    bad = np.flatnonzero(ok & (np.abs(norms - 1.0) > QUATERNION_NORM_TOL))
    if bad.size:
        raise InputError(
            f"row {int(bad[0]) + 2}: quaternion (qx, qy, qz, qw) has norm {norms[bad[0]]:.6g}: "
            f"expected a unit quaternion (|q| = 1 within {QUATERNION_NORM_TOL:g}); it is not "
            "normalised silently, check the columns",
            path=path,
            field="qw",
        )
    T = T_from_q_xyzw_t(v[ok, 3:], v[ok, :3]) if ok.any() else np.zeros((0, 4, 4))
    return t, ok, T, tracked


_Write = tuple[int, int, Callable[[SequenceWriter], None]]  # (log time, order, write)


def _pose_writes(parsed, topic: str, subject: str | None, order: int) -> Iterator[_Write]:
    """The writes of a pose CSV (and its /vicon/status events), in time order."""
    t, ok, T, tracked = parsed
    poses = iter(zip(t[ok], T, strict=True))
    state = True
    for ti, good in zip(t, ok, strict=True):
        tk = int(ti)
        if subject is not None and tracked is not None and bool(good) != state:
            state = bool(good)
            event = {"subject": subject, "tracked": state}
            yield tk, order, lambda w, tk=tk, e=event: w.write_json(s.TOPIC_VICON_STATUS, tk, e)
        if good:
            _, Ti = next(poses)
            yield (
                tk,
                order + 1,
                lambda w, tk=tk, Ti=Ti: w.write_pose(topic, tk, Ti, frame_id="vicon"),
            )


def _imu_writes(parsed, topic: str, order: int) -> Iterator[_Write]:
    t, v, _ = parsed
    for ti, row in zip(t, v, strict=True):
        msg = {"gyro_rad_s": row[:3].tolist(), "accel_m_s2": row[3:].tolist()}
        yield int(ti), order, lambda w, tk=int(ti), m=msg: w.write_json(topic, tk, m)


def _json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read JSON: {exc}", path=path) from None


def _find_calibration(src: Path, given: Path | None) -> Path:
    if given is not None:
        return given
    found = [src / name for name in CALIBRATION_FILES if (src / name).is_file()]
    if not found:
        raise InputError(
            "calibration.json missing (the stereo rig; an Aria online_calibration.jsonl or a "
            "Quest 3 camera_models.json is read too)",
            path=src / "calibration.json",
        )
    if len(found) > 1:
        names = ", ".join(str(p.relative_to(src)) for p in found)
        raise InputError(f"several calibration files ({names}): pass --calibration FILE", path=src)
    return found[0]


def _missing_parts(src: Path, meta: dict) -> tuple[MissingPart, ...]:
    out = []
    for name, consequence in OPTIONAL_PARTS.items():
        present = (src / name).exists()
        if name == "metadata.json":
            present = bool((meta.get("controller") or {}).get("markers_cb"))
        if not present:
            out.append(MissingPart(name, consequence))
    return tuple(out)


def import_directory(
    src: str | Path,
    out: str | Path,
    *,
    calibration: str | Path | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> ImportReport:
    """Imports a capture directory into a raw capture.

    Args:
        src: the directory (layout in the module docstring).
        out: the ``.mcap`` to write (replaced atomically when complete).
        calibration: the calibration file, when it is not one of ``CALIBRATION_FILES`` in
            ``src`` (any layout ``device_calibration.read_rig`` reads).
        progress: ``progress(done, total)`` over the image pairs.

    Returns:
        The report: pairs written, the calibration used, the optional parts missing (each also
        logged as a warning naming what will not work without it).

    Raises:
        InputError: the directory does not follow the layout (the message names the file).
    """
    src, out = Path(src), Path(out)
    if not src.is_dir():
        raise InputError("capture directory not found", path=src)
    cal_path = _find_calibration(src, None if calibration is None else Path(calibration))
    cam0 = _images(src / "cam0")
    cam1 = _images(src / "cam1")
    t0 = [t for t, _ in cam0]
    t1 = [t for t, _ in cam1]
    if t0 != t1:
        only0 = sorted(set(t0) - set(t1))
        only1 = sorted(set(t1) - set(t0))
        raise InputError(
            f"cam0 and cam1 hold different timestamps ({len(t0)} vs {len(t1)} images; "
            + (f"{only0[0]} only in cam0" if only0 else f"{only1[0]} only in cam1")
            + ")",
            path=src / "cam1",
        )
    if not t0:
        raise InputError("no images", path=src / "cam0")
    rig, source = read_rig(cal_path, at_ns=t0[0])
    meta = _json(src / "metadata.json") if (src / "metadata.json").is_file() else {}
    if not isinstance(meta, dict):
        raise InputError("expected a JSON object", path=src / "metadata.json")
    records: dict[str, dict] = {k: v for k, v in meta.items() if isinstance(v, dict)}
    records.setdefault("session", {})
    cal_name = str(cal_path.relative_to(src)) if cal_path.is_relative_to(src) else cal_path.name
    records["session"] = {
        **records["session"],
        "frames": len(t0),
        "source": "import",
        "size": f"{rig.cam0.width}x{rig.cam0.height}",
        "calibration": {**source, "file": cal_name, "models": list(rig.models)},
    }
    target = src / "handeye" / "target.json"
    if target.is_file():
        records[s.META_HANDEYE_TARGET] = _json(target)
    size = (rig.cam0.height, rig.cam0.width)
    if not out.parent.is_dir():
        raise InputError("output folder does not exist", path=out.parent)
    # Parse every CSV before writing anything, so that a bad row fails fast.
    poses = {name: _read_poses(src / name) for name in _POSE_FILES}
    imus = {
        topic: _read_csv(src / name, IMU_COLUMNS)
        for name, topic in (
            ("imu_headset.csv", s.TOPIC_IMU_HEADSET),
            ("imu_controller.csv", s.TOPIC_IMU_CONTROLLER),
        )
        if (src / name).is_file()
    }
    he = src / "handeye"
    he_images = _images(he / "cam0") if (he / "cam0").is_dir() else []
    he_poses = _read_poses(he / "vicon_headset.csv") if he_images else None
    tip = src / "tip"
    tip_poses = (
        (_read_poses(tip / "vicon_controller.csv"), _read_poses(tip / "vicon_tip.csv"))
        if tip.is_dir()
        else None
    )
    missing = _missing_parts(src, records)
    n = len(cam0)

    def pairs() -> Iterator[_Write]:
        for i, ((t, p0), (_, p1)) in enumerate(zip(cam0, cam1, strict=True)):

            def write(w: SequenceWriter, i: int = i, t: int = t, p0=p0, p1=p1) -> None:
                w.write_images(
                    i, t, _read_image(p0, size, cal_name), _read_image(p1, size, cal_name)
                )
                if progress is not None:
                    progress(i + 1, n)

            yield t, 0, write

    streams: list[Iterable[_Write]] = [pairs()]
    for k, (name, (topic, subject)) in enumerate(_POSE_FILES.items()):
        streams.append(_pose_writes(poses[name], topic, subject, 10 + 2 * k))
    for k, (topic, parsed) in enumerate(imus.items()):
        streams.append(_imu_writes(parsed, topic, 20 + k))
    streams.append(
        (
            t,
            30,
            lambda w, t=t, p=p: w.write_image(
                s.TOPIC_HANDEYE_IMAGE, t, _read_image(p, size, cal_name), frame_id="cam0"
            ),
        )
        for t, p in he_images
    )
    if he_poses is not None:
        streams.append(_pose_writes(he_poses, s.TOPIC_HANDEYE_HEADSET, None, 31))
    if tip_poses is not None:
        streams.append(_pose_writes(tip_poses[0], s.TOPIC_TIP_CONTROLLER, None, 33))
        streams.append(_pose_writes(tip_poses[1], s.TOPIC_TIP_TIP, None, 35))
    # Every stream in time order, merged: a cut file keeps each up to about a second before the
    # cut. Written beside `out` and renamed when complete; a failure leaves `out` as it was.
    with SequenceWriter(
        out,
        kind="raw",
        rig=rig,
        metadata=records,
        inputs=[src, cal_path],
        keep_partial=False,
        clean_stale=True,
    ) as w:
        for _, _, write in heapq.merge(*streams, key=lambda m: (m[0], m[1])):
            write(w)
    for part in missing:
        log.warning("%s: %s missing: %s", src, part.name, part.consequence)
    return ImportReport(len(t0), cal_name, str(source["layout"]), missing)


# --------------------------------------------------------------------------------------------
# Export (the inverse), for tests and for handing captures to other tools


def _pose_csv(path: Path, t: np.ndarray, T: np.ndarray, lost: list[int] | None = None) -> None:
    q, p = q_xyzw_t_from_T(T) if len(T) else (np.zeros((0, 4)), np.zeros((0, 3)))
    rows = [(int(ti), *pi, *qi, 1) for ti, pi, qi in zip(t, p, q, strict=True)]
    rows += [(int(ti), "", "", "", "", "", "", "", 0) for ti in (lost or [])]
    rows.sort(key=lambda r: r[0])
    with path.open("w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow([*POSE_COLUMNS, "tracked"])
        for r in rows:
            wr.writerow([r[0], *(repr(float(x)) if x != "" else "" for x in r[1:8]), r[8]])


def export_directory(reader, out_dir: str | Path) -> None:
    """Writes a raw recording (``SequenceReader``) as a capture directory (measured streams only:
    no truth)."""
    out = Path(out_dir)
    for sub in ("cam0", "cam1"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    (out / "calibration.json").write_text(json.dumps({"rig": reader.rig.to_dict()}, indent=1))
    meta = {k: v for k, v in reader.metadata.items() if k in ("session", "controller")}
    (out / "metadata.json").write_text(json.dumps(meta, indent=1))
    for f in reader.iter_frames():
        cv2.imwrite(str(out / "cam0" / f"{f.timestamp_ns}.png"), f.image0)
        cv2.imwrite(str(out / "cam1" / f"{f.timestamp_ns}.png"), f.image1)
    lost: dict[str, list[int]] = {"headset": [], "controller": []}
    if reader.has_topic(s.TOPIC_VICON_STATUS):
        for t, msg in reader.json_messages(s.TOPIC_VICON_STATUS):
            if not msg["tracked"]:
                lost[msg["subject"]].append(int(t))
    for name, (topic, subject) in _POSE_FILES.items():
        t, T = reader.poses(topic)
        # A lost marker must not coincide with a sample's time (rows are strictly increasing).
        marks = [x for x in lost[subject] if x not in set(t.tolist())]
        _pose_csv(out / name, t, T, marks)
    for topic, name in (
        (s.TOPIC_IMU_HEADSET, "imu_headset.csv"),
        (s.TOPIC_IMU_CONTROLLER, "imu_controller.csv"),
    ):
        if not reader.has_topic(topic):
            continue
        with (out / name).open("w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(IMU_COLUMNS)
            for t, msg in reader.json_messages(topic):
                wr.writerow(
                    [
                        t,
                        *map(repr, map(float, msg["gyro_rad_s"])),
                        *map(repr, map(float, msg["accel_m_s2"])),
                    ]
                )
    if reader.has_topic(s.TOPIC_HANDEYE_IMAGE):
        (out / "handeye" / "cam0").mkdir(parents=True, exist_ok=True)
        target = reader.metadata.get(s.META_HANDEYE_TARGET)
        if target is not None:
            (out / "handeye" / "target.json").write_text(json.dumps(target))
        for t, img in reader.images(s.TOPIC_HANDEYE_IMAGE):
            cv2.imwrite(str(out / "handeye" / "cam0" / f"{t}.png"), img)
        _pose_csv(out / "handeye" / "vicon_headset.csv", *reader.poses(s.TOPIC_HANDEYE_HEADSET))
    if reader.has_topic(s.TOPIC_TIP_TIP):
        (out / "tip").mkdir(exist_ok=True)
        _pose_csv(out / "tip" / "vicon_controller.csv", *reader.poses(s.TOPIC_TIP_CONTROLLER))
        _pose_csv(out / "tip" / "vicon_tip.csv", *reader.poses(s.TOPIC_TIP_TIP))
