"""Format 1.2: a Fisheye624 rig stored, read back by ours, mcap's decoder and Rerun's loader;
``format_version`` stored as a JSON string and read as a string or a number."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
from mcap_protobuf.decoder import DecoderFactory

from inspector.geometry import Fisheye624Camera, StereoRig, se3
from inspector.recording import SequenceReader, SequenceWriter, format_info, summarize
from inspector.recording import schema as s

from .helpers import PERIOD_NS, T0_NS, H, W, frame_images, tiny_rig

DATA = Path(__file__).resolve().parents[1] / "data" / "hot3d"


def aria_rig() -> StereoRig:
    """The real Aria SLAM pair (first online calibration) on the tests' 64x48 grid."""
    line = json.loads((DATA / "aria_online_calibration.jsonl").read_text().splitlines()[0])
    cams = [
        Fisheye624Camera.from_params(640, 480, c["Projection"]["Params"]).scaled(W, H)
        for c in line["CameraCalibrations"]
        if c["Label"].startswith("camera-slam")
    ]
    return StereoRig(cams[0], cams[1], se3(np.eye(3), [0.1, 0.0, 0.0]))


@pytest.fixture(scope="module")
def f624(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("f624") / "f624.mcap"
    with SequenceWriter(path, kind="raw", rig=aria_rig()) as w:
        for i in range(4):
            w.write_images(i, T0_NS + i * PERIOD_NS, *frame_images(i))
    return path


def test_fisheye624_rig_round_trips_as_format_1_2(f624: Path) -> None:
    with SequenceReader(f624) as r:
        assert r.format_version == "1.2"
        assert r.rig == aria_rig()
        assert r.rig.models == ("fisheye624", "fisheye624")
        cal = r.camera_calibrations()["/cam1/calibration"]
        assert cal["distortion_model"] == "fisheye624"
        assert cal["D"] == pytest.approx(aria_rig().cam1.D.tolist(), abs=0)
    info = summarize(f624)
    text = format_info(info)
    assert "format version  1.2" in text
    assert "cam0: fisheye624 64x48" in text and "p=[" in text and "s=[" in text
    assert "theta_max" in text


def test_mcap_decoder_and_rerun_loader_read_it(f624: Path) -> None:
    with open(f624, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert json.loads(meta["hmd_inspector"]["format_version"]) == "1.2"
        rig = json.loads(meta["calibration"]["rig"])
        assert rig["cam0"]["model"] == "fisheye624" and len(rig["cam0"]["s"]) == 4
        fh.seek(0)
        decoded = {
            ch.topic: msg
            for _, ch, _, msg in make_reader(
                fh, decoder_factories=[DecoderFactory()]
            ).iter_decoded_messages(topics=["/cam0/calibration"])
        }
    cal = decoded["/cam0/calibration"]
    assert cal.distortion_model == "fisheye624" and len(cal.D) == 12
    assert cal.K[0] == pytest.approx(aria_rig().cam0.fx)

    from rerun.chunk import McapReader

    pinholes = {}
    for chunk in McapReader(f624, timeline_type="duration_ns").stream():
        rb = chunk.to_record_batch()
        if "Pinhole:image_from_camera" in rb.schema.names:
            row = rb.to_pylist()[0]
            pinholes[chunk.entity_path] = row
    cam0 = pinholes["/cam0/calibration"]
    assert cam0["Pinhole:resolution"][0] == [float(W), float(H)]
    # Rerun stores image_from_camera column-major: fx first, (cx, cy) in the last column.
    K = np.asarray(cam0["Pinhole:image_from_camera"][0]).reshape(3, 3).T
    np.testing.assert_allclose(K, aria_rig().cam0.K, rtol=1e-6)


def test_kb_files_stay_1_0_and_raw_images_1_1(tmp_path: Path) -> None:
    for fmt, version in (("png", "1.0"), ("raw", "1.1")):
        path = tmp_path / f"{fmt}.mcap"
        with SequenceWriter(path, kind="raw", rig=tiny_rig(), image_format=fmt) as w:
            w.write_images(0, T0_NS, *frame_images(0))
        with SequenceReader(path) as r:
            assert r.format_version == version
    assert s.format_version_for(image_format="raw", camera_models=("fisheye624",)) == "1.2"


def _legacy_file(path: Path, version_text: str) -> Path:
    """A file whose hmd_inspector.format_version is stored as ``version_text`` verbatim."""
    with open(path, "wb") as fh:
        w = McapWriter(fh)
        w.start()
        w.add_metadata(
            "hmd_inspector",
            {"format_version": version_text, "kind": "audit", "sequence_id": "x"},
        )
        w.finish()
    return path


@pytest.mark.parametrize(
    ("stored", "read"),
    [("1.1", "1.1"), ("1.10", "1.10"), ('"1.10"', "1.10"), ('"1.2"', "1.2"), (" 1.0 ", "1.0")],
)
def test_format_version_reads_as_string_or_bare_number(tmp_path: Path, stored, read) -> None:
    with SequenceReader(_legacy_file(tmp_path / "v.mcap", stored)) as r:
        assert r.format_version == read
        assert s.check_format_version(r.format_version) == tuple(int(x) for x in read.split("."))


def test_a_newer_major_version_in_either_form_is_refused(tmp_path: Path) -> None:
    from inspector.errors import FormatVersionError

    for text in ('"2.0"', "2.0"):
        with pytest.raises(FormatVersionError, match="upgrade"):
            SequenceReader(_legacy_file(tmp_path / "v2.mcap", text))


def test_the_committed_1_0_sample_still_reads() -> None:
    sample = Path(__file__).resolve().parents[2] / "recordings" / "sample.mcap"
    with open(sample, "rb") as fh:
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    # Rewritten by this writer (a JSON string); the bare form of older writers is read by
    # test_format_version_reads_as_string_or_bare_number above.
    assert meta["hmd_inspector"]["format_version"] in ('"1.0"', "1.0")
    with SequenceReader(sample) as r:
        assert r.format_version == "1.0" and r.rig.models == ("kannala_brandt", "kannala_brandt")
        assert r.num_frames == 60
