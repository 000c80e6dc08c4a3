"""Camera images stored as foxglove.RawImage mono8 (format 1.1, ``image_format="raw"``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from inspector.errors import InputError, RecordingError
from inspector.recording import SequenceReader, SequenceWriter
from inspector.recording import messages as m
from inspector.views.source import SequenceSource

from .helpers import H, W, frame_images, write_sample


@pytest.fixture
def raw_file(tmp_path: Path) -> Path:
    return write_sample(tmp_path / "raw.mcap", frames=5, image_format="raw")


def test_raw_images_round_trip_lossless(raw_file: Path) -> None:
    with SequenceReader(raw_file) as r:
        assert r.metadata["hmd_inspector"]["format_version"] == "1.1"
        assert r.image_storage() == "raw" and r.num_frames == 5
        for i in range(5):
            f = r.frame(i)
            a, b = frame_images(i)
            np.testing.assert_array_equal(f.image0, a)
            np.testing.assert_array_equal(f.image1, b)
        with pytest.raises(RecordingError, match="stored raw"):
            next(r.iter_encoded_frames())
        got = [img for _ts, img in r.images("/cam1/image")]
        np.testing.assert_array_equal(got[3], frame_images(3)[1])
        assert r.topics()["/cam0/image"].schema == "foxglove.RawImage"


def test_raw_file_opens_in_mcap_and_rerun(raw_file: Path) -> None:
    with open(raw_file, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        msgs = list(reader.iter_decoded_messages(topics=["/cam0/image"]))
    assert len(msgs) == 5
    decoded = msgs[2][3]
    assert (decoded.encoding, decoded.width, decoded.height, decoded.step) == ("mono8", W, H, W)
    np.testing.assert_array_equal(
        np.frombuffer(decoded.data, np.uint8).reshape(H, W), frame_images(2)[0]
    )
    from rerun.chunk import McapReader

    frames = 0
    for chunk in McapReader(raw_file, timeline_type="duration_ns").stream():
        if chunk.entity_path == "/cam0/image" and not chunk.is_static:
            rb = chunk.to_record_batch()
            assert "Image:buffer" in rb.schema.names
            frames += pa.Table.from_batches([rb]).num_rows
    assert frames == 5


def test_view_source_gives_raw_frames_decoded(raw_file: Path) -> None:
    with SequenceReader(raw_file) as r:
        got = list(SequenceSource(r).frames(0, 3, encoded=True))  # raw: no encoded form
    assert [f.encoded for f in got] == [None, None, None]
    np.testing.assert_array_equal(got[1].images[0], frame_images(1)[0])


def test_bad_raw_image_is_named(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    good = m.raw_image_message

    def rgb_on_frame_2(ts: int, frame_id: str, image: np.ndarray):
        msg = good(ts, frame_id, image)
        if ts == 1_000_000_000 + 2 * 33_333_333 and frame_id == "cam1":
            msg.encoding = "rgb8"  # the fault: a colour image on a mono topic
        return msg

    monkeypatch.setattr(m, "raw_image_message", rgb_on_frame_2)
    p = write_sample(tmp_path / "bad.mcap", frames=4, image_format="raw")
    with SequenceReader(p) as r:
        r.frame(1)
        with pytest.raises(RecordingError) as e:
            r.frame(2)
    text = str(e.value)
    assert "rgb8" in text and "mono8" in text and "/cam1/image" in text and str(p) in text


def test_parse_raw_image_checks_its_size(tmp_path: Path) -> None:
    msg = m.raw_image_message(0, "cam0", frame_images(0)[0])
    msg.data = msg.data[:-1]
    with pytest.raises(ValueError, match="expected step x height"):
        m.parse_raw_image(msg)
    with pytest.raises(InputError, match="image_format 'tiff'"):
        SequenceWriter(tmp_path / "never.mcap", kind="raw", image_format="tiff")
    assert not (tmp_path / "never.mcap").exists()
