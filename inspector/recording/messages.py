"""Foxglove well-known protobuf messages: built from and parsed into numpy values.

The recording stores images, calibrations, poses, transforms and image annotations as the
``foxglove.*`` protobuf messages (``foxglove-schemas-protobuf``) so that Foxglove and Rerun's MCAP
loader display them. This module converts between those messages and our arrays; it does no I/O.
Quaternions on the wire are Foxglove's (x, y, z, w); transforms are ``T_parent_child``.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.ImageAnnotations_pb2 import ImageAnnotations
from foxglove_schemas_protobuf.PointsAnnotation_pb2 import PointsAnnotation
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.timestamp_pb2 import Timestamp
from numpy.typing import ArrayLike, NDArray

from inspector.geometry.conventions import foxglove_calibration_from_camera
from inspector.geometry.transforms import T_from_q_xyzw_t, q_xyzw_t_from_T

__all__ = [
    "Circle",
    "PointSet",
    "Polyline",
    "Text",
    "AnnotationSet",
    "annotations_message",
    "calibration_message",
    "decode_image",
    "encode_image",
    "file_descriptor_set",
    "parse_annotations",
    "parse_calibration",
    "parse_pose_xyzw",
    "parse_raw_image",
    "raw_image_message",
    "parse_transforms",
    "pose_message",
    "set_timestamp",
    "transforms_message",
]

RGBA = tuple[float, float, float, float]

#: Values of CompressedImage.format this format allows.
IMAGE_FORMATS = ("png", "jpeg")
#: How a writer stores camera images: ``foxglove.CompressedImage`` (png, jpeg) or, for ``raw``,
#: ``foxglove.RawImage`` mono8 in zstd-compressed chunks (no image codec to run when reading).
STORAGE_FORMATS = ("png", "jpeg", "raw")


@functools.cache
def file_descriptor_set(message_class: Any) -> bytes:
    """The serialized FileDescriptorSet of ``message_class`` and its dependencies (MCAP schema)."""
    from mcap_protobuf.schema import build_file_descriptor_set

    return build_file_descriptor_set(message_class).SerializeToString()


def set_timestamp(ts: Timestamp, timestamp_ns: int) -> None:
    ts.seconds, ts.nanos = divmod(int(timestamp_ns), 1_000_000_000)


def timestamp_ns(ts: Timestamp) -> int:
    return int(ts.seconds) * 1_000_000_000 + int(ts.nanos)


# --------------------------------------------------------------------------------------------
# Images


def encode_image(image: NDArray[np.uint8], fmt: str, *, jpeg_quality: int = 95) -> bytes:
    """Encodes an (H, W) uint8 mono8 image as PNG (lossless, OpenCV's defaults) or JPEG."""
    if fmt == "png":
        ok, buf = cv2.imencode(".png", image)
    elif fmt == "jpeg":
        ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
    else:
        raise ValueError(f"image format {fmt!r}: expected one of {IMAGE_FORMATS}")
    if not ok:
        raise ValueError(f"OpenCV could not encode a {image.shape} {image.dtype} image as {fmt}")
    return buf.tobytes()


def decode_image(data: bytes | memoryview, fmt: str) -> NDArray[Any] | None:
    """Decodes PNG/JPEG bytes without colour conversion; None if OpenCV cannot decode them.

    The array is what the file holds (a 16-bit PNG stays uint16): the reader checks mono8.
    """
    if fmt not in IMAGE_FORMATS and fmt != "jpg":
        raise ValueError(f"image format {fmt!r}: expected one of {IMAGE_FORMATS}")
    buf = np.frombuffer(data, dtype=np.uint8)
    if buf.size == 0:
        return None
    return cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)


def raw_image_message(timestamp_ns_: int, frame_id: str, image: NDArray[np.uint8]) -> RawImage:
    """``foxglove.RawImage`` of an (H, W) uint8 image: encoding ``mono8``, step = width."""
    h, w = image.shape
    msg = RawImage(
        frame_id=frame_id,
        width=w,
        height=h,
        encoding="mono8",
        step=w,
        data=np.ascontiguousarray(image, dtype=np.uint8).tobytes(),
    )
    set_timestamp(msg.timestamp, timestamp_ns_)
    return msg


def parse_raw_image(msg: RawImage) -> NDArray[np.uint8]:
    """(H, W) uint8 view of a mono8 ``foxglove.RawImage``.

    Raises:
        ValueError: another encoding, or data that does not hold ``height`` rows of ``step``.
    """
    if msg.encoding != "mono8":
        raise ValueError(f"RawImage encoding {msg.encoding!r}: expected mono8")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if w < 1 or h < 1 or step < w:
        raise ValueError(f"RawImage is {w}x{h} with step {step}: expected step >= width >= 1")
    if len(msg.data) != step * h:
        raise ValueError(
            f"RawImage data is {len(msg.data)} bytes: expected step x height = {step * h}"
        )
    return np.frombuffer(msg.data, dtype=np.uint8).reshape(h, step)[:, :w]


def image_message(timestamp_ns_: int, frame_id: str, data: bytes, fmt: str) -> CompressedImage:
    msg = CompressedImage(frame_id=frame_id, data=data, format=fmt)
    set_timestamp(msg.timestamp, timestamp_ns_)
    return msg


# --------------------------------------------------------------------------------------------
# Camera calibration


def calibration_message(timestamp_ns_: int, frame_id: str, camera: Any) -> CameraCalibration:
    """``foxglove.CameraCalibration`` of a fisheye camera.

    Args:
        camera: an ``inspector.geometry.CameraModel``. ``distortion_model`` is its model name
            (``kannala_brandt``: ``D`` = k1..k4, or k1..k6 of which Foxglove uses the first four;
            ``fisheye624``: ``D`` = k0..k5, p0, p1, s0..s3); ``P`` is ``[K | 0]`` since the images
            are not rectified (``geometry.conventions.foxglove_calibration_from_camera``).
    """
    msg = CameraCalibration(**foxglove_calibration_from_camera(camera, frame_id=frame_id))
    set_timestamp(msg.timestamp, timestamp_ns_)
    return msg


def parse_calibration(msg: CameraCalibration) -> dict[str, Any]:
    """A CameraCalibration as a plain dict (frame_id, width, height, distortion_model, D, K, P)."""
    return {
        "frame_id": msg.frame_id,
        "width": int(msg.width),
        "height": int(msg.height),
        "distortion_model": msg.distortion_model,
        "D": list(msg.D),
        "K": list(msg.K),
        "P": list(msg.P),
    }


# --------------------------------------------------------------------------------------------
# Poses and transforms


def pose_message(timestamp_ns_: int, T: NDArray[np.float64], frame_id: str) -> PoseInFrame:
    """``foxglove.PoseInFrame`` of the (4, 4) ``T_<frame_id>_<entity>`` (metres)."""
    q_xyzw, t = q_xyzw_t_from_T(T)
    msg = PoseInFrame(frame_id=frame_id)
    set_timestamp(msg.timestamp, timestamp_ns_)
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (float(v) for v in t)
    o.x, o.y, o.z, o.w = (float(v) for v in q_xyzw)
    return msg


def parse_pose_xyzw(msg: PoseInFrame) -> tuple[float, float, float, float, float, float, float]:
    """(tx, ty, tz, qx, qy, qz, qw) of a PoseInFrame (convert in bulk with T_from_q_xyzw_t)."""
    p, o = msg.pose.position, msg.pose.orientation
    return (p.x, p.y, p.z, o.x, o.y, o.z, o.w)


def transforms_message(
    timestamp_ns_: int, transforms: Sequence[tuple[str, str, NDArray[np.float64]]]
) -> FrameTransforms:
    """``foxglove.FrameTransforms`` from ``(parent, child, T_parent_child)`` triples."""
    msg = FrameTransforms()
    for parent, child, T in transforms:
        q_xyzw, t = q_xyzw_t_from_T(T)
        ft = msg.transforms.add(parent_frame_id=parent, child_frame_id=child)
        set_timestamp(ft.timestamp, timestamp_ns_)
        ft.translation.x, ft.translation.y, ft.translation.z = (float(v) for v in t)
        r = ft.rotation
        r.x, r.y, r.z, r.w = (float(v) for v in q_xyzw)
    return msg


def parse_transforms(msg: FrameTransforms) -> list[tuple[str, str, NDArray[np.float64]]]:
    """``(parent, child, T_parent_child (4, 4) float64)`` triples of a FrameTransforms."""
    out = []
    for ft in msg.transforms:
        t = (ft.translation.x, ft.translation.y, ft.translation.z)
        q = (ft.rotation.x, ft.rotation.y, ft.rotation.z, ft.rotation.w)
        out.append((ft.parent_frame_id, ft.child_frame_id, T_from_q_xyzw_t(q, t)))
    return out


# --------------------------------------------------------------------------------------------
# Image annotations


@dataclass(frozen=True)
class Polyline:
    """A polyline in pixel coordinates: (N, 2) ``points_uv``; ``closed`` joins last to first."""

    points_uv: ArrayLike
    color: RGBA = (0.0, 1.0, 0.0, 1.0)
    thickness: float = 2.0
    closed: bool = False


@dataclass(frozen=True)
class PointSet:
    """Individual points (N, 2) in pixels, drawn ``size`` pixels wide."""

    points_uv: ArrayLike
    color: RGBA = (1.0, 0.0, 0.0, 1.0)
    size: float = 4.0


@dataclass(frozen=True)
class Circle:
    """A circle centred at ``center_uv`` (pixels) of ``diameter`` pixels."""

    center_uv: tuple[float, float]
    diameter: float
    color: RGBA = (1.0, 1.0, 0.0, 1.0)
    thickness: float = 2.0
    fill_color: RGBA | None = None


@dataclass(frozen=True)
class Text:
    """A text label whose top-left corner is at ``position_uv`` (pixels)."""

    position_uv: tuple[float, float]
    text: str
    color: RGBA = (1.0, 1.0, 1.0, 1.0)
    font_size: float = 12.0
    background: RGBA | None = (0.0, 0.0, 0.0, 0.6)


@dataclass
class AnnotationSet:
    """What one ImageAnnotations message holds, parsed back."""

    polylines: list[Polyline]
    points: list[PointSet]
    circles: list[Circle]
    texts: list[Text]


def _color(c: Color, rgba: RGBA) -> None:
    c.r, c.g, c.b, c.a = (float(v) for v in rgba)


def _rgba(c: Color) -> RGBA:
    return (c.r, c.g, c.b, c.a)


def _uv_array(points: ArrayLike, what: str) -> NDArray[np.float64]:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{what}: expected (N, 2) pixel coordinates, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: pixel coordinates must be finite (drop invalid points first)")
    return arr


def annotations_message(
    timestamp_ns_: int,
    *,
    polylines: Iterable[Polyline] = (),
    points: Iterable[PointSet] = (),
    circles: Iterable[Circle] = (),
    texts: Iterable[Text] = (),
) -> ImageAnnotations:
    """``foxglove.ImageAnnotations`` of polylines, point sets, circles and texts (pixels)."""
    msg = ImageAnnotations()
    set_timestamp(msg.timestamp, timestamp_ns_)
    for i, pl in enumerate(polylines):
        uv = _uv_array(pl.points_uv, f"polylines[{i}]")
        a = msg.points.add(
            type=PointsAnnotation.LINE_LOOP if pl.closed else PointsAnnotation.LINE_STRIP,
            thickness=float(pl.thickness),
        )
        set_timestamp(a.timestamp, timestamp_ns_)
        for u, v in uv:
            a.points.add(x=float(u), y=float(v))
        _color(a.outline_color, pl.color)
    for i, ps in enumerate(points):
        uv = _uv_array(ps.points_uv, f"points[{i}]")
        a = msg.points.add(type=PointsAnnotation.POINTS, thickness=float(ps.size))
        set_timestamp(a.timestamp, timestamp_ns_)
        for u, v in uv:
            a.points.add(x=float(u), y=float(v))
        _color(a.outline_color, ps.color)
        _color(a.fill_color, ps.color)
    for i, c in enumerate(circles):
        _uv_array([c.center_uv], f"circles[{i}]")
        a = msg.circles.add(diameter=float(c.diameter), thickness=float(c.thickness))
        set_timestamp(a.timestamp, timestamp_ns_)
        a.position.x, a.position.y = (float(v) for v in c.center_uv)
        _color(a.outline_color, c.color)
        _color(a.fill_color, c.fill_color or (0.0, 0.0, 0.0, 0.0))
    for i, t in enumerate(texts):
        _uv_array([t.position_uv], f"texts[{i}]")
        a = msg.texts.add(text=str(t.text), font_size=float(t.font_size))
        set_timestamp(a.timestamp, timestamp_ns_)
        a.position.x, a.position.y = (float(v) for v in t.position_uv)
        _color(a.text_color, t.color)
        _color(a.background_color, t.background or (0.0, 0.0, 0.0, 0.0))
    return msg


def parse_annotations(msg: ImageAnnotations) -> AnnotationSet:
    """The polylines, point sets, circles and texts of an ImageAnnotations message."""
    out = AnnotationSet([], [], [], [])
    for a in msg.points:
        uv = np.array([(p.x, p.y) for p in a.points], dtype=np.float64).reshape(-1, 2)
        if a.type == PointsAnnotation.POINTS:
            out.points.append(PointSet(uv, _rgba(a.outline_color), a.thickness))
        else:
            closed = a.type == PointsAnnotation.LINE_LOOP
            out.polylines.append(Polyline(uv, _rgba(a.outline_color), a.thickness, closed))
    for a in msg.circles:
        fill = _rgba(a.fill_color)
        out.circles.append(
            Circle(
                (a.position.x, a.position.y),
                a.diameter,
                _rgba(a.outline_color),
                a.thickness,
                fill if fill[3] > 0 else None,
            )
        )
    for a in msg.texts:
        bg = _rgba(a.background_color)
        out.texts.append(
            Text(
                (a.position.x, a.position.y),
                a.text,
                _rgba(a.text_color),
                a.font_size,
                bg if bg[3] > 0 else None,
            )
        )
    return out
