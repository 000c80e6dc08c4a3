"""Our files read by other tools: mcap's own reader + protobuf decoder, and Rerun's MCAP loader."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pyarrow as pa
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from .helpers import frame_images, tiny_rig


def test_mcap_reader_decodes_every_topic(sample: Path) -> None:
    with open(sample, "rb") as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        # A JSON string (with its quotes), as every metadata value is JSON text.
        assert json.loads(meta["hmd_inspector"]["format_version"]) == "1.0"
        assert json.loads(meta["calibration"]["rig"]) == tiny_rig().to_dict()
        counts: dict[str, int] = {}
        images: list[np.ndarray] = []
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.message_encoding == "json":
                assert schema.encoding == "jsonschema"
                assert json.loads(schema.data)["title"] == schema.name
                assert isinstance(json.loads(message.data), dict)
        fh.seek(0)
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, _message, decoded in reader.iter_decoded_messages(
            topics=["/cam0/image", "/cam0/calibration", "/vicon/headset", "/tf_static"]
        ):
            if channel.topic == "/cam0/image":
                assert decoded.format == "png" and decoded.frame_id == "cam0"
                images.append(cv2.imdecode(np.frombuffer(decoded.data, np.uint8), -1))
            elif channel.topic == "/cam0/calibration":
                assert decoded.distortion_model == "kannala_brandt" and len(decoded.D) == 4
            elif channel.topic == "/vicon/headset":
                assert decoded.frame_id == "vicon"
                assert abs(decoded.pose.position.y - 0.5) < 1e-12
            else:
                assert decoded.transforms[0].child_frame_id == "cam1"
            assert schema.encoding == "protobuf"
    assert counts["/cam0/image"] == counts["/cam1/image"] == 12
    assert counts["/vicon/controller"] == 12 * 16
    for i, img in enumerate(images):
        np.testing.assert_array_equal(img, frame_images(i)[0])


def test_rerun_mcap_loader_gets_the_images(sample: Path) -> None:
    from rerun.chunk import McapReader

    reader = McapReader(sample, timeline_type="duration_ns")
    blobs: dict[str, list[tuple[int, bytes]]] = {"/cam0/image": [], "/cam1/image": []}
    entities = set()
    for chunk in reader.stream():
        entities.add(chunk.entity_path)
        if chunk.entity_path not in blobs or chunk.is_static:
            continue
        rb = chunk.to_record_batch()
        names = rb.schema.names
        if "EncodedImage:blob" not in names:
            continue
        times = rb.column(names.index("message_log_time")).cast(pa.int64()).to_pylist()
        for t, blob in zip(
            times, rb.column(names.index("EncodedImage:blob")).to_pylist(), strict=True
        ):
            blobs[chunk.entity_path].append((t, bytes(blob[0])))
    assert {"/cam0/calibration", "/tf_static", "/vicon/headset"} <= entities
    for topic, cam in (("/cam0/image", 0), ("/cam1/image", 1)):
        got = sorted(blobs[topic])
        assert len(got) == 12
        for i, (_, png) in enumerate(got):
            img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
            np.testing.assert_array_equal(img, frame_images(i)[cam])
