"""Names and versions of the recording format (recordings/README.md is the one true description).

Everything a producer or consumer of a recording needs to agree on by name lives here: the format
version, the file kinds, the topic names, the metadata record names and which topics a file of a
kind must hold. The JSON schemas of the JSON channels are in :mod:`.registry`; the Foxglove
protobuf messages are built and parsed in :mod:`.messages`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from inspector.errors import FormatVersionError, RecordingError

__all__ = [
    "FORMAT_MAJOR",
    "FORMAT_VERSION",
    "FORMAT_VERSION_FISHEYE624",
    "FORMAT_VERSION_RAW_IMAGES",
    "KINDS",
    "META_CALIBRATION",
    "META_HMD",
    "REQUIRED_TOPICS",
    "TOPIC_CAM0_CALIBRATION",
    "TOPIC_CAM0_IMAGE",
    "TOPIC_CAM1_CALIBRATION",
    "TOPIC_CAM1_IMAGE",
    "TOPIC_TF",
    "TOPIC_TF_STATIC",
    "VICON_POSE_TOPICS",
    "check_format_version",
    "decode_format_version",
    "encode_format_version",
    "format_version_for",
]

#: The versions this code writes. Readers accept any 1.x file; minor versions only add topics,
#: metadata records or optional fields, (1.1) an alternative schema for the camera image topics
#: (``foxglove.RawImage``) or (1.2) the ``fisheye624`` camera model. A file says the lowest
#: version whose features it uses (``format_version_for``): most files still say 1.0.
FORMAT_VERSION = "1.0"
FORMAT_VERSION_RAW_IMAGES = "1.1"
FORMAT_VERSION_FISHEYE624 = "1.2"
FORMAT_MAJOR = 1

#: File kinds (metadata ``hmd_inspector.kind``).
KINDS = ("raw", "labelled", "calibration", "predictions", "audit")
#: Kinds whose files are sequences of camera frames (``/cam0/image``, ``/cam1/image``).
FRAME_KINDS = ("raw", "labelled")

#: MCAP metadata record names.
META_HMD = "hmd_inspector"
META_CALIBRATION = "calibration"
META_SESSION = "session"
META_CONTROLLER = "controller"
META_HANDEYE_TARGET = "handeye_target"
META_TRUTH = "truth"
META_PREDICTION = "prediction"
META_RECOVERY = "recovery"

# Camera streams.
TOPIC_CAM0_IMAGE = "/cam0/image"
TOPIC_CAM1_IMAGE = "/cam1/image"
TOPIC_CAM0_CALIBRATION = "/cam0/calibration"
TOPIC_CAM1_CALIBRATION = "/cam1/calibration"
TOPIC_CAM0_ANNOTATIONS = "/cam0/annotations"
TOPIC_CAM1_ANNOTATIONS = "/cam1/annotations"
IMAGE_TOPICS = (TOPIC_CAM0_IMAGE, TOPIC_CAM1_IMAGE)
CAMERA_FRAME_IDS = ("cam0", "cam1")

# Transforms.
TOPIC_TF_STATIC = "/tf_static"
TOPIC_TF = "/tf"

# Vicon and IMU.
TOPIC_VICON_HEADSET = "/vicon/headset"
TOPIC_VICON_CONTROLLER = "/vicon/controller"
TOPIC_VICON_STATUS = "/vicon/status"
TOPIC_IMU_HEADSET = "/imu/headset"
TOPIC_IMU_CONTROLLER = "/imu/controller"
VICON_POSE_TOPICS = (TOPIC_VICON_HEADSET, TOPIC_VICON_CONTROLLER)
#: Nominal Vicon rate; `inspector info` reports gaps longer than 3 sample periods.
VICON_RATE_HZ = 500.0

# Calibration captures.
TOPIC_HANDEYE_IMAGE = "/calib/handeye/cam0/image"
TOPIC_HANDEYE_HEADSET = "/calib/handeye/vicon/headset"
TOPIC_TIP_CONTROLLER = "/calib/tip/vicon/controller"
TOPIC_TIP_TIP = "/calib/tip/vicon/tip"

# Derived streams.
TOPIC_TRUTH_FRAME = "/truth/frame"
TOPIC_LABELS = "/labels"
TOPIC_PRED_FRAME = "/pred/frame"

#: Topics a file of each kind must hold (the reader refuses a file without them).
REQUIRED_TOPICS: dict[str, tuple[str, ...]] = {
    "raw": IMAGE_TOPICS,
    "labelled": (*IMAGE_TOPICS, TOPIC_LABELS),
    "calibration": (),
    "predictions": (TOPIC_PRED_FRAME,),
    "audit": (),
}

#: Kinds whose files must carry the ``calibration`` metadata record (the stereo rig).
KINDS_WITH_RIG = ("raw", "labelled")


def format_version_for(*, image_format: str, camera_models: Sequence[str] = ()) -> str:
    """The version a file needs: 1.2 with a ``fisheye624`` camera, 1.1 with raw images, else 1.0.

    Args:
        image_format: the writer's camera image storage (``png``, ``jpeg``, ``raw``).
        camera_models: the rig's camera model names (``StereoRig.models``), empty without a rig.
    """
    if "fisheye624" in camera_models:
        return FORMAT_VERSION_FISHEYE624
    if image_format == "raw":
        return FORMAT_VERSION_RAW_IMAGES
    return FORMAT_VERSION


def encode_format_version(version: str) -> str:
    """The stored text of ``format_version``: a JSON string (``"1.2"`` with its quotes).

    MCAP metadata values are JSON text in this format (``metadata.py``); a bare ``1.2`` would read
    as the number 1.2, and ``1.10`` as 1.1.
    """
    return json.dumps(str(version))


def decode_format_version(text: str) -> str:
    """``format_version`` from its stored text: a JSON string (``"1.2"``, written since 1.2) or
    the bare ``MAJOR.MINOR`` text of older writers (``1.1``, read as written, never as a float)."""
    text = str(text).strip()
    try:
        value = json.loads(text)
    except ValueError:
        return text
    return value if isinstance(value, str) else text


def check_format_version(version: str, *, path: str | Path | None = None) -> tuple[int, int]:
    """Parses ``"MAJOR.MINOR"`` and refuses a major version this code does not know.

    Returns:
        (major, minor) ints.

    Raises:
        FormatVersionError: newer major version.
        RecordingError: not of the form ``MAJOR.MINOR``.
    """
    parts = str(version).split(".")
    try:
        if len(parts) != 2:
            raise ValueError(version)
        major, minor = int(parts[0]), int(parts[1])
    except ValueError:
        raise RecordingError(
            f"format_version {version!r} is not of the form MAJOR.MINOR "
            f"(expected {FORMAT_VERSION})",
            path=path,
            field="format_version",
        ) from None
    if major > FORMAT_MAJOR:
        raise FormatVersionError(
            f"written with format version {version}, this hmd-inspector reads {FORMAT_MAJOR}.x "
            "only; upgrade hmd-inspector",
            path=path,
            field="format_version",
        )
    if major < 1:
        raise RecordingError(
            f"format_version {version!r} predates 1.0 (expected {FORMAT_VERSION})",
            path=path,
            field="format_version",
        )
    return major, minor
