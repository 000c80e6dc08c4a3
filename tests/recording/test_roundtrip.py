"""SequenceWriter -> SequenceReader round trips of every topic kind."""

from __future__ import annotations

import tempfile
import uuid
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from inspector.errors import InputError
from inspector.geometry import T_from_q_xyzw_t
from inspector.recording import (
    Circle,
    FrameNotFoundError,
    PointSet,
    Polyline,
    SequenceReader,
    SequenceWriter,
    Text,
)

from .helpers import PERIOD_NS, T0_NS, frame_images, pose, tiny_rig, write_sample


def test_frames_metadata_and_calibration(sample: Path) -> None:
    with SequenceReader(sample) as rd:
        assert rd.kind == "raw"
        assert rd.format_version == "1.0"
        uuid.UUID(rd.sequence_id)
        assert rd.num_frames == 12
        assert rd.timestamps_ns.dtype == np.int64
        np.testing.assert_array_equal(rd.timestamps_ns, T0_NS + PERIOD_NS * np.arange(12))
        assert rd.rig == tiny_rig()
        assert rd.metadata["session"] == {"user": 3, "pattern": "circle", "size": "64x48"}
        assert rd.metadata["hmd_inspector"]["kind"] == "raw"
        for i in (0, 5, 11, -1):
            f = rd.frame(i)
            a, b = frame_images(f.index)
            np.testing.assert_array_equal(f.image0, a)
            np.testing.assert_array_equal(f.image1, b)
            assert f.timestamp_ns == T0_NS + PERIOD_NS * f.index
        cal = rd.camera_calibrations()
        assert cal["/cam0/calibration"]["distortion_model"] == "kannala_brandt"
        assert cal["/cam1/calibration"]["width"] == 64
        cam = tiny_rig().cam0
        assert cal["/cam0/calibration"]["D"] == pytest.approx(list(cam.k))
        assert cal["/cam0/calibration"]["K"][0] == pytest.approx(cam.fx)
        ((_, tfs),) = list(rd.transforms("/tf_static"))
        assert tfs[0][:2] == ("cam0", "cam1")
        np.testing.assert_allclose(tfs[0][2], tiny_rig().T_cam0_cam1, atol=1e-12)


def test_iter_frames_and_frame_at(sample: Path) -> None:
    with SequenceReader(sample) as rd:
        idx = [f.index for f in rd.iter_frames(2, 11, 3)]
        assert idx == [2, 5, 8]
        assert len(list(rd.iter_frames())) == 12
        f, dt = rd.frame_at(T0_NS + 4 * PERIOD_NS + 1000, tolerance_ns=2000)
        assert (f.index, dt) == (4, -1000)
        f, dt = rd.frame_at(T0_NS + 4 * PERIOD_NS - 7, tolerance_ns=10)
        assert (f.index, dt) == (4, 7)
        with pytest.raises(FrameNotFoundError, match="nearest: frame 4"):
            rd.frame_at(T0_NS + 4 * PERIOD_NS + 10_000_000, tolerance_ns=1_000_000)
        with pytest.raises(InputError, match="frame index 12 out of range"):
            rd.frame(12)


def test_poses_json_and_topics(sample: Path) -> None:
    with SequenceReader(sample) as rd:
        t, T = rd.poses("/vicon/controller")
        assert t.shape == (12 * 16,) and T.shape == (12 * 16, 4, 4)
        np.testing.assert_array_equal(t, T0_NS + 2_000_000 * np.arange(12 * 16))
        for k in (0, 77, 191):
            np.testing.assert_allclose(T[k], pose(k + 1), atol=1e-12)
        t_h, _ = rd.poses("/vicon/headset")
        assert len(t_h) == 12 * 16 - 21  # the gap (samples 40..60) is absent
        imu = list(rd.json_messages("/imu/headset"))
        assert len(imu) == 12 and imu[3] == (
            T0_NS + 3 * PERIOD_NS,
            {"gyro_rad_s": [0.1, 0.0, 3], "accel_m_s2": [0, 0, 9.8]},
        )
        window = list(rd.json_messages("/imu/headset", start_ns=imu[2][0], end_ns=imu[5][0]))
        assert [w[0] for w in window] == [imu[2][0], imu[3][0], imu[4][0]]
        topics = rd.topics()
        assert topics["/cam0/image"].schema == "foxglove.CompressedImage"
        assert topics["/cam0/image"].count == 12
        assert topics["/vicon/status"].schema == "hmd.ViconStatus"
        assert topics["/imu/headset"].message_encoding == "json"
        assert topics["/vicon/controller"].rate_hz == pytest.approx(500.0)
        assert rd.has_topic("/vicon/status") and not rd.has_topic("/labels")


def test_every_other_writer_method(tmp_path: Path) -> None:
    path = tmp_path / "labelled.mcap"
    sid = str(uuid.uuid4())
    with SequenceWriter(path, kind="labelled", rig=tiny_rig(), sequence_id=sid) as w:
        w.add_metadata("controller", {"version": "v2", "markers_cb": [[0.0, 0.01, 0.02]]})
        for i in range(3):
            ts = T0_NS + i * PERIOD_NS
            w.write_images(i, ts, *frame_images(i))
            label = {
                "frame_index": i,
                "timestamp_ns": ts,
                "kept": i != 1,
                "reasons": [] if i != 1 else ["vicon_lost"],
                "T_cam0_tip": np.eye(4).reshape(16),
                "T_vicon_cam0": list(np.eye(4).flat),
                "cams": [{"tip_uv": np.array([10.5, 20.25]), "tip_z": np.float64(0.4)}, {}],
            }
            w.write_json("/labels", ts, label)
            w.write_transforms("/tf", ts, [("vicon", "cam0", pose(i)), ("cam0", "tip", pose(9))])
            w.write_image_annotations(
                "/cam0/annotations",
                ts,
                polylines=[Polyline([[1, 2], [3, 4], [5, 6]], (1, 0, 0, 1), 2.0, closed=True)],
                points=[PointSet([[7, 8]], (0, 1, 0, 1), 5.0)],
                circles=[Circle((9.5, 10.5), 4.0, (0, 0, 1, 1), 1.0)],
                texts=[Text((1, 1), f"frame {i}")],
            )
        w.write_image(
            "/calib/handeye/cam0/image", T0_NS, frame_images(7, 32, 24)[0], frame_id="cam0"
        )
        w.write_json("/audit/custom", T0_NS, {"anything": [1, 2]})
    with SequenceReader(path) as rd:
        assert rd.kind == "labelled" and rd.sequence_id == sid
        assert rd.metadata["controller"] == {"version": "v2", "markers_cb": [[0.0, 0.01, 0.02]]}
        labels = list(rd.json_messages("/labels"))
        assert [lab["kept"] for _, lab in labels] == [True, False, True]
        assert labels[1][1]["reasons"] == ["vicon_lost"]
        assert labels[0][1]["cams"][0]["tip_uv"] == [10.5, 20.25]
        assert labels[0][1]["T_cam0_tip"] == list(np.eye(4).flat)
        assert rd.topics()["/labels"].schema == "hmd.FrameLabel"
        assert rd.topics()["/audit/custom"].schema == "hmd.Json"
        (t2, tf2) = list(rd.transforms("/tf"))[2]
        assert t2 == T0_NS + 2 * PERIOD_NS
        assert [(p, c) for p, c, _ in tf2] == [("vicon", "cam0"), ("cam0", "tip")]
        np.testing.assert_allclose(tf2[0][2], pose(2), atol=1e-12)
        (_, ann), *_ = list(rd.image_annotations("/cam0/annotations"))
        assert ann.polylines[0].closed and ann.polylines[0].color == (1, 0, 0, 1)
        np.testing.assert_array_equal(ann.polylines[0].points_uv, [[1, 2], [3, 4], [5, 6]])
        np.testing.assert_array_equal(ann.points[0].points_uv, [[7, 8]])
        assert ann.circles[0].center_uv == (9.5, 10.5) and ann.circles[0].diameter == 4.0
        assert ann.texts[0].text == "frame 0"
        ((t, img),) = list(rd.images("/calib/handeye/cam0/image"))
        np.testing.assert_array_equal(img, frame_images(7, 32, 24)[0])


def test_jpeg_option(tmp_path: Path) -> None:
    path = tmp_path / "jpeg.mcap"
    write_sample(path, frames=2, image_format="jpeg", jpeg_quality=90)
    with SequenceReader(path) as rd:
        a, _ = frame_images(1)
        im = rd.frame(1).image0
        assert im.shape == a.shape and im.dtype == np.uint8
        assert np.abs(im.astype(int) - a).mean() < 12  # lossy, but the same image
        assert not np.array_equal(im, a)


def test_copy_messages_and_metadata(sample: Path, tmp_path: Path) -> None:
    out = tmp_path / "labelled.mcap"
    with SequenceReader(sample) as raw:
        with SequenceWriter(out, kind="labelled", rig=raw.rig, sequence_id=raw.sequence_id) as w:
            n = w.copy_messages(raw)
            copied = w.copy_metadata(raw)
            assert w.num_frames == 12
            for i, ts in enumerate(raw.timestamps_ns):
                w.write_json(
                    "/labels",
                    int(ts),
                    {
                        "frame_index": i,
                        "timestamp_ns": int(ts),
                        "kept": True,
                        "reasons": [],
                        "T_cam0_tip": list(np.eye(4).flat),
                        "cams": [{}, {}],
                    },
                )
            # Numbering continues after the copied frames.
            w.write_images(12, int(raw.timestamps_ns[-1]) + PERIOD_NS, *frame_images(12))
        expected = sum(raw.mcap.message_count(t) for t in raw.mcap.topic_channels) - 3
        assert n == expected  # all but the writer's own calibration topics
        assert copied == ["session"]
        t_raw, T_raw = raw.poses("/vicon/headset")
    with SequenceReader(out) as lab:
        assert lab.sequence_id != "" and lab.num_frames == 13
        assert lab.metadata["session"]["user"] == 3
        assert lab.topics()["/cam0/calibration"].count == 1
        np.testing.assert_array_equal(lab.frame(11).image1, frame_images(11)[1])
        t_lab, T_lab = lab.poses("/vicon/headset")
        np.testing.assert_array_equal(t_lab, t_raw)
        np.testing.assert_array_equal(T_lab, T_raw)


def test_reader_holds_its_index(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Fetching frame N after the first reads one chunk per image, never the index again."""
    path = write_sample(tmp_path / "small_chunks.mcap", frames=30, chunk_size=4000)
    with SequenceReader(path, cache_chunks=1) as rd:
        assert len(rd.mcap.chunk_indexes) > 20
        rd.frame(0)
        calls = []
        fh = rd.mcap._fh
        orig_read = fh.read

        class Counting:
            def __getattr__(self, name: str):
                return getattr(fh, name)

            def read(self, n: int = -1) -> bytes:
                data = orig_read(n)
                calls.append(len(data))
                return data

        monkeypatch.setattr(rd.mcap, "_fh", Counting())
        monkeypatch.setattr(rd.mcap, "index_topics", lambda *a: pytest.fail("index re-read"))
        rd.frame(29)
        biggest_chunk = max(c.chunk_length for c in rd.mcap.chunk_indexes)
        assert 1 <= len(calls) <= 2 and sum(calls) <= 2 * biggest_chunk


# --------------------------------------------------------------------------------------------
# Property tests

_finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
_quat = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 0.1
)
_json_scalar = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**53), 2**53), _finite, st.text(max_size=8)
)
_json = st.recursive(
    _json_scalar,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    poses=st.lists(st.tuples(_quat, st.tuples(_finite, _finite, _finite)), min_size=1, max_size=8),
    gaps=st.lists(st.integers(1, 10**9), min_size=8, max_size=8),
    messages=st.lists(st.dictionaries(st.text(max_size=6), _json, max_size=4), max_size=5),
    meta=st.dictionaries(st.text(min_size=1, max_size=6), _json, max_size=5),
)
def test_property_round_trip(poses, gaps, messages, meta) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "p.mcap"
        times = np.cumsum(gaps[: len(poses)]).astype(np.int64)
        Ts = [T_from_q_xyzw_t(q, t) for q, t in poses]
        with SequenceWriter(path, kind="audit", metadata={"extra": meta}) as w:
            for ts, T in zip(times, Ts, strict=True):
                w.write_pose("/vicon/controller", int(ts), T)
            for k, msg in enumerate(messages):
                w.write_json("/audit/frame", 10 + k, msg)
        with SequenceReader(path) as rd:
            t_back, T_back = rd.poses("/vicon/controller")
            np.testing.assert_array_equal(t_back, times)
            np.testing.assert_allclose(T_back, np.stack(Ts), atol=1e-9)
            if messages:
                assert [m for _, m in rd.json_messages("/audit/frame")] == messages
            else:
                assert not rd.has_topic("/audit/frame")
            assert rd.metadata["extra"] == meta


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(1, 4), w=st.integers(2, 40), h=st.integers(1, 30))
def test_property_images_lossless(seed: int, n: int, w: int, h: int) -> None:
    rng = np.random.default_rng(seed)
    rig = tiny_rig().scaled(w, h)
    pairs = [[rng.integers(0, 256, (h, w), dtype=np.uint8) for _ in range(2)] for _ in range(n)]
    times = np.cumsum(rng.integers(1, 10**8, n))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "i.mcap"
        with SequenceWriter(path, kind="raw", rig=rig) as wr:
            for i, (a, b) in enumerate(pairs):
                wr.write_images(i, int(times[i]), a, b)
        with SequenceReader(path) as rd:
            assert rd.num_frames == n
            np.testing.assert_array_equal(rd.timestamps_ns, times)
            for f, (a, b) in zip(rd.iter_frames(), pairs, strict=True):
                np.testing.assert_array_equal(f.image0, a)
                np.testing.assert_array_equal(f.image1, b)
