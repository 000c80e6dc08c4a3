"""`inspector import`: a directory exported from a simulated capture imports and labels the same."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest

from inspector.cli import main
from inspector.errors import InputError
from inspector.labelling.importer import export_directory, import_directory
from inspector.labelling.pipeline import label_capture
from inspector.recording.reader import SequenceReader


@pytest.fixture(scope="module")
def roundtrip(tmp_path_factory, shared_capture):
    # The session's shared simulated capture (84 frames, 320x240: the simulator's guaranteed
    # controller dropout and gross error), only read.
    d = tmp_path_factory.mktemp("import")
    raw = shared_capture
    with SequenceReader(raw) as r:
        export_directory(r, d / "capture")
    imported = d / "imported.mcap"
    assert main(["import", str(d / "capture"), "-o", str(imported), "--no-progress"]) == 0
    a = label_capture(raw, d / "sim_l.mcap")
    b = label_capture(imported, d / "imp_l.mcap")
    return d, raw, imported, a, b


def test_export_layout(roundtrip):
    d = roundtrip[0] / "capture"
    for name in (
        "calibration.json",
        "metadata.json",
        "vicon_headset.csv",
        "vicon_controller.csv",
        "imu_headset.csv",
        "handeye/target.json",
        "handeye/vicon_headset.csv",
        "tip/vicon_controller.csv",
        "tip/vicon_tip.csv",
    ):
        assert (d / name).is_file(), name
    assert len(list((d / "cam0").glob("*.png"))) == 84 == len(list((d / "cam1").glob("*.png")))
    assert len(list((d / "handeye" / "cam0").glob("*.png"))) == 20
    assert "tracked" in (d / "vicon_controller.csv").read_text().splitlines()[0]


def test_imported_capture_matches_the_original(roundtrip):
    _, raw, imported, a, b = roundtrip
    with SequenceReader(raw) as r, SequenceReader(imported) as i:
        assert i.kind == "raw" and i.num_frames == r.num_frames
        assert np.array_equal(i.timestamps_ns, r.timestamps_ns)
        assert i.rig == r.rig
        f0, f1 = r.frame(40), i.frame(40)
        assert np.array_equal(f0.image0, f1.image0) and np.array_equal(f0.image1, f1.image1)
        for topic in ("/vicon/headset", "/vicon/controller", "/calib/tip/vicon/tip"):
            (ta, Ta), (tb, Tb) = r.poses(topic), i.poses(topic)
            assert np.array_equal(ta, tb) and np.allclose(Ta, Tb, atol=1e-12)
        assert not i.has_topic("/truth/frame") and "truth" not in i.metadata
    # Both label the same.
    assert a.counts == b.counts and a.counts["vicon_lost"] > 0 and a.counts["reinit"] > 0
    assert np.allclose(a.labels.T_cam0_tip, b.labels.T_cam0_tip, atol=1e-9)
    assert np.array_equal(a.labels.cleaning.kept, b.labels.cleaning.kept)
    assert abs(a.clock.model.offset_ns - b.clock.model.offset_ns) < 1e3


def _copy(roundtrip, tmp_path):
    dst = tmp_path / "cap"
    shutil.copytree(roundtrip[0] / "capture", dst)
    return dst


def test_non_monotonic_csv(roundtrip, tmp_path):
    d = _copy(roundtrip, tmp_path)
    lines = (d / "vicon_headset.csv").read_text().splitlines()
    lines[10], lines[11] = lines[11], lines[10]
    (d / "vicon_headset.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"vicon_headset.csv.*line 12: timestamp_ns .* not after"):
        import_directory(d, tmp_path / "out.mcap")
    assert not (tmp_path / "out.mcap").exists()


def test_mismatched_cameras_and_bad_names(roundtrip, tmp_path, capsys):
    d = _copy(roundtrip, tmp_path)
    victim = sorted((d / "cam1").glob("*.png"))[5]
    victim.unlink()
    assert main(["import", str(d), "-o", str(tmp_path / "out.mcap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cam0 and cam1 hold different timestamps" in err[0]
    assert victim.stem in err[0]
    shutil.copy(sorted((d / "cam0").glob("*.png"))[5], victim)
    (d / "cam0" / "frame_001.png").write_bytes(b"x")
    with pytest.raises(InputError, match="file name must be its timestamp"):
        import_directory(d, tmp_path / "out.mcap")


def test_missing_calibration_and_wrong_image_size(roundtrip, tmp_path):
    d = _copy(roundtrip, tmp_path)
    (d / "calibration.json").unlink()
    with pytest.raises(InputError, match="calibration.json missing"):
        import_directory(d, tmp_path / "out.mcap")
    d2 = tmp_path / "cap2"
    shutil.copytree(roundtrip[0] / "capture", d2)
    first = sorted((d2 / "cam0").glob("*.png"))[0]
    cv2.imwrite(str(first), np.zeros((10, 10), np.uint8))
    with pytest.raises(InputError, match=r"10x10, calibration.json says 320x240"):
        import_directory(d2, tmp_path / "out.mcap")
    assert not any(p.name.endswith(".tmp") for p in tmp_path.iterdir())
