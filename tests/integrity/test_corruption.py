"""Silent corruption (12.5): damaged chunks, non-finite values and bad images are refused."""

from __future__ import annotations

import hashlib
import socket
from pathlib import Path

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

from inspector.cli import main
from inspector.errors import RecordingError
from inspector.recording import SequenceReader

from .corrupt import flip_digit_in_labels, replace_in, rewrite


def _one_line_error(capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, err
    return err


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_a_flipped_digit_in_a_label_is_refused_not_read_back(
    labelled: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "flipped.mcap"
    _, k = flip_digit_in_labels(labelled, bad)
    with SequenceReader(labelled) as good:
        true_z = list(good.labels())[k].cams[0].tip_z
    # Without the check the damaged digit reads back as another number, silently.
    with SequenceReader(bad, verify_crc=False) as r:
        assert list(r.labels())[k].cams[0].tip_z != true_z
    with SequenceReader(bad) as r, pytest.raises(RecordingError, match="CRC does not match") as e:
        list(r.labels())
    assert e.value.path == bad and e.value.topic == "/labels"
    assert "/labels" in str(e.value) and str(bad) in str(e.value)
    before = _sha(bad)
    assert main(["stats", str(bad), "--out", str(tmp_path / "stats")]) == 2
    _one_line_error(capsys, str(bad), "topic /labels", "CRC does not match")
    assert _sha(bad) == before


def test_a_damaged_summary_is_refused(labelled: Path, tmp_path: Path) -> None:
    data = bytearray(labelled.read_bytes())
    footer = len(data) - 8 - 29
    summary_start = int.from_bytes(data[footer + 9 : footer + 17], "little")
    pos = data.index(b"/imu/headset", summary_start)  # its channel record in the summary
    data[pos + 5] ^= 0x01
    bad = tmp_path / "summary.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(RecordingError, match="summary section .* is corrupt.*inspector recover"):
        SequenceReader(bad)


@pytest.mark.parametrize(
    ("token", "shown"),
    [
        (b"NaN", "NaN"),
        (b"Infinity", "Infinity"),
        (b"-Infinity", "-Infinity"),
        (b"1e999", "Infinity"),
    ],
)
def test_non_finite_label_values_are_refused(
    labelled: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    token: bytes,
    shown: str,
) -> None:
    bad = rewrite(
        labelled,
        tmp_path / "nan.mcap",
        replace_in("/labels", 0, b'"tip_z":', b'"tip_z":' + token + b',"was":'),
    )
    with SequenceReader(bad) as r, pytest.raises(RecordingError, match="not a finite number") as e:
        list(r.labels())
    assert e.value.topic == "/labels" and e.value.frame == 0 and e.value.field == "cams[0].tip_z"
    assert shown in str(e.value)
    assert main(["stats", str(bad), "--out", str(tmp_path / "s")]) == 2
    _one_line_error(capsys, "frame 0", "cams[0].tip_z", "not a finite number")
    assert main(["view", str(bad), "--save", str(tmp_path / "v.rrd")]) == 2
    _one_line_error(capsys, "not a finite number")
    assert not (tmp_path / "v.rrd").exists()
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    # serve refuses it at start-up, before listening (not when the slider reaches frame 0).
    assert main(["serve", str(bad), "--port", str(port)]) == 2
    _one_line_error(capsys, "not a finite number")


def _png(image: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", image)
    assert ok
    return buf.tobytes()


def _with_image_data(data: bytes, new: bytes) -> bytes:
    msg = CompressedImage.FromString(data)
    msg.data = new
    return msg.SerializeToString()


def _edit_image(k: int, make) -> object:
    def edit(topic: str, i: int, data: bytes) -> bytes | None:
        if topic == "/cam1/image" and i == k:
            old = CompressedImage.FromString(data).data
            return _with_image_data(data, make(bytes(old)))
        return None

    return edit


def _damaged(png: bytes) -> bytes:
    b = bytearray(png)
    b[len(b) // 2] ^= 0xFF
    return bytes(b)


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda old: _png(np.zeros((40, 50), np.uint8)), "image is 50x40: expected 192x144"),
        (_damaged, "CRC of its IDAT chunk does not match"),
        (lambda old: old[: len(old) // 2], "truncated"),
        (lambda old: b"\x00garbage" * 10, "not PNG data"),
        (lambda old: _png(np.zeros((144, 192, 3), np.uint8)), "expected mono8"),
    ],
    ids=["wrong-size", "damaged", "truncated", "garbage", "colour"],
)
def test_label_refuses_bad_images(
    synth_raw: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    make,
    needle: str,
) -> None:
    bad = rewrite(synth_raw, tmp_path / "bad.mcap", _edit_image(7, make))
    before = _sha(bad)
    out = tmp_path / "lab.mcap"
    assert main(["label", str(bad), "-o", str(out), "--no-progress"]) == 2
    _one_line_error(capsys, "topic /cam1/image", "frame 7", needle)
    assert not out.exists() and not list(tmp_path.glob(".*.tmp"))
    assert _sha(bad) == before


def test_view_does_not_write_a_damaged_png_into_the_rrd(
    labelled: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = rewrite(labelled, tmp_path / "bad.mcap", _edit_image(3, _damaged))
    rrd = tmp_path / "v.rrd"
    rrd.write_bytes(b"an older view")
    assert main(["view", str(bad), "--save", str(rrd)]) == 2
    _one_line_error(capsys, "topic /cam1/image", "frame 3", "CRC")
    assert rrd.read_bytes() == b"an older view"
