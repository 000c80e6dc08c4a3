"""Every bad input gives our own exception naming file, topic and frame; the CLI exits 2."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from mcap.writer import Writer

from inspector.cli import main
from inspector.errors import (
    FormatVersionError,
    InputError,
    RecordingError,
    TruncatedRecordingError,
)
from inspector.recording import SequenceReader, SequenceWriter
from inspector.recording.messages import file_descriptor_set

from .helpers import frame_images, pose, tiny_rig, write_sample


def craft(
    path: Path,
    messages: Iterable[tuple[str, int, object]] = (),
    *,
    version: str = "1.0",
    kind: str = "raw",
    rig: dict | None = None,
    hmd: bool = True,
) -> Path:
    """A hand-made MCAP file (bypassing SequenceWriter's checks): (topic, ts, protobuf msg)."""
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        if hmd:
            w.add_metadata(
                "hmd_inspector", {"format_version": version, "kind": kind, "sequence_id": "x"}
            )
        w.add_metadata("calibration", {"rig": json.dumps(rig or tiny_rig().to_dict())})
        channels: dict[str, int] = {}
        for topic, ts, msg in messages:
            if topic not in channels:
                cls = type(msg)
                sid = w.register_schema(
                    cls.DESCRIPTOR.full_name, "protobuf", file_descriptor_set(cls)
                )
                channels[topic] = w.register_channel(topic, "protobuf", sid)
            w.add_message(channels[topic], ts, msg.SerializeToString(), ts)
        w.finish()
    return path


def png(img: np.ndarray) -> bytes:
    return cv2.imencode(".png", img)[1].tobytes()


def image_msgs(data0: bytes, data1: bytes, fmt: str = "png") -> list[tuple[str, int, object]]:
    return [
        ("/cam0/image", 10, CompressedImage(frame_id="cam0", data=data0, format=fmt)),
        ("/cam1/image", 10, CompressedImage(frame_id="cam1", data=data1, format=fmt)),
    ]


def cli_error(path: Path, capsys: pytest.CaptureFixture[str], *args: str) -> str:
    code = main(["info", str(path), *args])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(path) in err
    return err


# --------------------------------------------------------------------------------------------
# Reader


def test_not_an_mcap_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "notes.mcap"
    path.write_text("hello, not a recording\n")
    with pytest.raises(RecordingError, match="not an MCAP file") as exc:
        SequenceReader(path)
    assert exc.value.path == path
    assert "not an MCAP file" in cli_error(path, capsys)


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(InputError, match="no such file"):
        SequenceReader(tmp_path / "nope.mcap")
    cli_error(tmp_path / "nope.mcap", capsys)


def test_truncated_file(sample: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "cut.mcap"
    path.write_bytes(sample.read_bytes()[: sample.stat().st_size * 3 // 5])
    with pytest.raises(TruncatedRecordingError, match="inspector recover") as exc:
        SequenceReader(path)
    assert exc.value.path == path
    assert "truncated" in cli_error(path, capsys)


def test_newer_and_bad_format_versions(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = craft(tmp_path / "v2.mcap", version="2.0")
    with pytest.raises(FormatVersionError, match=r"format version 2\.0.*reads 1\.x") as exc:
        SequenceReader(path)
    assert exc.value.field == "format_version"
    assert "upgrade" in cli_error(path, capsys)
    with pytest.raises(RecordingError, match="MAJOR.MINOR"):
        SequenceReader(craft(tmp_path / "vx.mcap", version="one"))
    # A newer minor version is accepted.
    ok = craft(
        tmp_path / "v1_7.mcap", image_msgs(*[png(a) for a in frame_images(0)]), version="1.7"
    )
    with SequenceReader(ok) as rd:
        assert rd.format_version == "1.7"


def test_not_an_hmd_recording(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="no 'hmd_inspector' metadata"):
        SequenceReader(craft(tmp_path / "foreign.mcap", hmd=False))
    with pytest.raises(RecordingError, match="unknown kind 'video'"):
        SequenceReader(craft(tmp_path / "kind.mcap", kind="video"))


def test_missing_topic(tmp_path: Path, sample: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a, _ = frame_images(0)
    only_cam0 = [("/cam0/image", 10, CompressedImage(frame_id="cam0", data=png(a), format="png"))]
    path = craft(tmp_path / "mono.mcap", only_cam0)
    with pytest.raises(RecordingError, match="required topic missing") as exc:
        SequenceReader(path)
    assert exc.value.topic == "/cam1/image"
    assert "topic /cam1/image" in cli_error(path, capsys)
    with SequenceReader(sample) as rd:
        with pytest.raises(RecordingError, match="no such topic") as exc:
            rd.poses("/vicon/tip")
        assert exc.value.topic == "/vicon/tip" and exc.value.path == sample
        with pytest.raises(RecordingError, match="expected foxglove.PoseInFrame"):
            rd.poses("/cam0/image")
        with pytest.raises(RecordingError, match="expected 'json'"):
            list(rd.json_messages("/vicon/headset"))


def test_image_of_wrong_size(tmp_path: Path) -> None:
    small = [png(np.zeros((24, 32), np.uint8))] * 2
    with SequenceReader(craft(tmp_path / "size.mcap", image_msgs(*small))) as rd:
        with pytest.raises(RecordingError, match="image is 32x24: expected 64x48") as exc:
            rd.frame(0)
    assert (exc.value.topic, exc.value.frame) == ("/cam0/image", 0)


@pytest.mark.parametrize(
    ("data", "fmt", "match"),
    [
        (b"raw bytes", "rgb8", "image format 'rgb8': expected png or jpeg"),
        (b"\x89PNG broken", "png", "cannot be decoded as png"),
        (png(np.zeros((48, 64, 3), np.uint8) + 9), "png", "48x64x3 uint8: expected mono8"),
        (png(np.zeros((48, 64), np.uint16)), "png", "uint16: expected mono8"),
    ],
)
def test_image_of_wrong_encoding(tmp_path: Path, data: bytes, fmt: str, match: str) -> None:
    good = png(frame_images(0)[1])
    with SequenceReader(craft(tmp_path / "enc.mcap", image_msgs(data, good, fmt))) as rd:
        with pytest.raises(RecordingError, match=match) as exc:
            rd.frame(0)
    assert (exc.value.topic, exc.value.frame) == ("/cam0/image", 0)


def test_nan_pose_in_file(tmp_path: Path) -> None:
    msgs = image_msgs(*[png(a) for a in frame_images(0)])
    for k in range(3):
        p = PoseInFrame(frame_id="vicon")
        p.pose.orientation.w = 1.0
        p.pose.position.x = float("nan") if k == 2 else 0.1
        msgs.append(("/vicon/headset", 100 + k, p))
    with SequenceReader(craft(tmp_path / "nan.mcap", msgs)) as rd:
        with pytest.raises(RecordingError, match=r"pose 2 \(t=102 ns\) is not finite") as exc:
            rd.poses("/vicon/headset")
    assert exc.value.topic == "/vicon/headset"


def test_bad_rig_in_file(tmp_path: Path) -> None:
    rig = tiny_rig().to_dict()
    rig["cam1"]["fx"] = -5.0
    with pytest.raises(RecordingError, match="bad stereo rig") as exc:
        SequenceReader(craft(tmp_path / "rig.mcap", rig=rig))
    assert exc.value.field == "calibration.rig.cam1.fx"


def test_unpaired_images(tmp_path: Path) -> None:
    a, b = (png(x) for x in frame_images(0))
    msgs = image_msgs(a, b) + [("/cam0/image", 20, CompressedImage(data=a, format="png"))]
    with SequenceReader(craft(tmp_path / "unpaired.mcap", msgs)) as rd:
        with pytest.raises(RecordingError, match="not paired: 2 vs 1 images") as exc:
            rd.frame(0)
    assert exc.value.frame == 1


# --------------------------------------------------------------------------------------------
# Writer


def test_writer_rejects_bad_input_and_keeps_what_it_wrote(tmp_path: Path) -> None:
    path = tmp_path / "w.mcap"
    a, b = frame_images(0)
    with SequenceWriter(path, kind="raw", rig=tiny_rig()) as w:
        w.write_images(0, 100, a, b)
        bad_images = [
            (a[:, :32], "image size 32x48: expected 64x48"),
            (a.astype(np.float32), "dtype float32: expected uint8"),
            (np.dstack([a, a, a]), r"shape \(48, 64, 3\): expected \(height, width\) mono8"),
            (a.tolist(), "must be a numpy array"),
        ]
        for img, match in bad_images:
            with pytest.raises(RecordingError, match=match) as exc:
                w.write_images(1, 200, a, img)
            assert (exc.value.topic, exc.value.frame, exc.value.path) == ("/cam1/image", 1, path)
        with pytest.raises(RecordingError, match="frame_index 5 out of sequence: expected 1"):
            w.write_images(5, 200, a, b)
        with pytest.raises(RecordingError, match="not after the previous frame"):
            w.write_images(1, 100, a, b)
        with pytest.raises(RecordingError, match="must be an int"):
            w.write_images(1, 200.0, a, b)
        nan = pose(0)
        nan[1, 3] = np.nan
        with pytest.raises(RecordingError, match="non-finite") as exc:
            w.write_pose("/vicon/headset", 150, nan)
        assert exc.value.topic == "/vicon/headset"
        with pytest.raises(RecordingError, match="not a rotation"):
            w.write_pose("/vicon/headset", 150, np.diag([2.0, 1, 1, 1]))
        with pytest.raises(RecordingError, match="lacks required field"):
            w.write_json("/imu/headset", 150, {"gyro_rad_s": [0, 0, 0]})
        with pytest.raises(RecordingError, match="write null") as exc:
            w.write_json("/audit/x", 150, {"ok": 1, "err_mm": float("nan")})
        assert exc.value.field == "err_mm"
        with pytest.raises(RecordingError, match="already holds foxglove.CompressedImage"):
            w.write_json("/cam0/image", 150, {})
        with pytest.raises(RecordingError, match="write_images"):
            w.write_image("/cam0/image", 150, a, frame_id="cam0")
        with pytest.raises(InputError, match="reserved"):
            w.add_metadata("hmd_inspector", {})
        w.write_images(1, 200, a, b)
    with pytest.raises(RecordingError, match="writer is closed"):
        w.write_images(2, 300, a, b)
    with SequenceReader(path) as rd:
        assert rd.num_frames == 2
        assert not rd.has_topic("/vicon/headset") and not rd.has_topic("/audit/x")


def test_writer_arguments(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="kind 'movie'"):
        SequenceWriter(tmp_path / "a.mcap", kind="movie")
    with pytest.raises(InputError, match="needs the stereo rig"):
        SequenceWriter(tmp_path / "a.mcap", kind="raw")
    with pytest.raises(InputError, match="image_format 'bmp'"):
        SequenceWriter(tmp_path / "a.mcap", kind="audit", image_format="bmp")
    (tmp_path / "no").write_text("a file, not a folder")
    with pytest.raises(InputError, match="output folder does not exist"):
        SequenceWriter(tmp_path / "no" / "a.mcap", kind="audit")
    existing = write_sample(tmp_path / "keep.mcap", frames=2)
    before = existing.read_bytes()
    with pytest.raises(InputError, match="metadata 'session'.*'bad'"):
        SequenceWriter(
            existing, kind="raw", rig=tiny_rig(), metadata={"session": {"bad": object()}}
        )
    assert existing.read_bytes() == before  # bad metadata never clobbers the file
