"""Device calibration layouts (Aria online calibration JSONL, Quest 3 camera_models.json) read
directly by ``inspector import``; non-unit quaternions and wrong parameter counts refused; the
optional parts of a capture named with what will not work without them."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from inspector.cli import main
from inspector.errors import InputError
from inspector.geometry import T_from_q_wxyz_t, se3_inverse
from inspector.labelling.device_calibration import read_rig
from inspector.labelling.importer import OPTIONAL_PARTS, import_directory
from inspector.recording import SequenceReader, format_info, summarize

DATA = Path(__file__).resolve().parents[1] / "data" / "hot3d"
ARIA = DATA / "aria_online_calibration.jsonl"
QUEST = DATA / "quest3_camera_models.json"
CANONICAL = {ARIA.name: "mps/slam/online_calibration.jsonl", QUEST.name: "camera_models.json"}


def test_aria_online_calibration_gives_the_slam_pair():
    rig, source = read_rig(ARIA)
    assert source == {"layout": "aria_online_calibration"}
    assert rig.models == ("fisheye624", "fisheye624")
    assert rig.cam0.size == rig.cam1.size == (640, 480)
    line = json.loads(ARIA.read_text().splitlines()[0])
    by = {c["Label"]: c for c in line["CameraCalibrations"]}
    params = by["camera-slam-right"]["Projection"]["Params"]
    assert rig.cam1.fx == rig.cam1.fy == params[0] and rig.cam1.cx == params[1]
    assert list(rig.cam1.D) == params[3:]

    def T(c):
        q = c["T_Device_Camera"]["UnitQuaternion"]
        return T_from_q_wxyz_t([q[0], *q[1]], c["T_Device_Camera"]["Translation"])

    expected = se3_inverse(T(by["camera-slam-left"])) @ T(by["camera-slam-right"])
    np.testing.assert_allclose(rig.T_cam0_cam1, expected, atol=1e-12)
    assert 0.10 < rig.baseline_m < 0.16  # Aria's SLAM cameras sit at the temples


def test_aria_record_nearest_the_first_image_is_used():
    lines = [json.loads(x) for x in ARIA.read_text().splitlines()]
    t_us = [rec["tracking_timestamp_us"] for rec in lines]
    first, _ = read_rig(ARIA)
    last, _ = read_rig(ARIA, at_ns=t_us[-1] * 1000 + 5)
    p_last = next(
        c["Projection"]["Params"]
        for c in lines[-1]["CameraCalibrations"]
        if c["Label"] == "camera-slam-left"
    )
    assert last.cam0.fx == p_last[0]
    # The online extrinsics move between the records (this file's third record is line 10).
    t_last = lines[-1]["CameraCalibrations"][1]["T_Device_Camera"]["Translation"]
    assert not np.allclose(first.T_cam0_cam1, last.T_cam0_cam1, atol=1e-9)
    assert np.allclose(
        se3_inverse(first.T_cam0_cam1)[:3, 3], se3_inverse(last.T_cam0_cam1)[:3, 3], atol=1e-3
    )
    assert t_last[0] == pytest.approx(0.004146805731647777)


def test_quest_camera_models_gives_the_tracking_pair():
    rig, source = read_rig(QUEST)
    assert source == {"layout": "quest3_camera_models"}
    assert rig.cam0.size == (1280, 1024)
    cams = json.loads(QUEST.read_text())
    assert list(rig.cam0.D) == cams[0]["projectionParams"][4:]
    assert 0.05 < rig.baseline_m < 0.08


def _edited(tmp_path: Path, src: Path, edit) -> Path:
    dst = tmp_path / src.name
    if src.suffix == ".jsonl":
        recs = [json.loads(x) for x in src.read_text().splitlines()]
        edit(recs[0])
        dst.write_text("\n".join(json.dumps(r) for r in recs) + "\n")
    else:
        obj = json.loads(src.read_text())
        edit(obj)
        dst.write_text(json.dumps(obj))
    return dst


def test_non_unit_quaternion_is_refused(tmp_path):
    def scale_q(obj):
        obj[1]["T_Device_Camera"]["quaternion_wxyz"] = [
            0.9 * v for v in obj[1]["T_Device_Camera"]["quaternion_wxyz"]
        ]

    with pytest.raises(InputError, match="norm 0.9: expected a unit quaternion") as info:
        read_rig(_edited(tmp_path, QUEST, scale_q))
    assert info.value.field == "[1].T_Device_Camera.quaternion_wxyz"

    def scale_uq(rec):
        uq = rec["CameraCalibrations"][0]["T_Device_Camera"]["UnitQuaternion"]
        uq[0] *= 1.01

    with pytest.raises(InputError, match="unit quaternion") as info:
        read_rig(_edited(tmp_path, ARIA, scale_uq))
    assert "UnitQuaternion" in info.value.field


def test_wrong_parameter_count_is_refused(tmp_path):
    def drop(obj):
        obj[0]["projectionParams"] = obj[0]["projectionParams"][:-1]

    with pytest.raises(InputError, match="has 16 parameters .* got 15") as info:
        read_rig(_edited(tmp_path, QUEST, drop))
    assert info.value.field == "[0].projectionParams"

    def add(rec):
        rec["CameraCalibrations"][1]["Projection"]["Params"].append(0.0)

    with pytest.raises(InputError, match="has 15 parameters .* got 16"):
        read_rig(_edited(tmp_path, ARIA, add))


def _capture(tmp_path: Path, calibration: Path, *, frames: int = 3, quat_scale: float = 1.0):
    """A minimal capture directory: images of the calibration's size, two Vicon CSVs, nothing
    optional."""
    d = tmp_path / "capture"
    rig, _ = read_rig(calibration)
    w, h = rig.cam0.size
    for cam in ("cam0", "cam1"):
        (d / cam).mkdir(parents=True)
        for i in range(frames):
            img = np.full((h, w), 40 + 10 * i, np.uint8)
            cv2.imwrite(str(d / cam / f"{1_000_000_000 + i * 33_333_333}.png"), img)
    # The names the devices give them (Aria's MPS folder layout, Quest's file name).
    dst = d / CANONICAL[calibration.name]
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(calibration, dst)
    for name in ("vicon_headset.csv", "vicon_controller.csv"):
        with (d / name).open("w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(["timestamp_ns", "tx", "ty", "tz", "qx", "qy", "qz", "qw"])
            for j in range(60):
                wr.writerow([1_000_000_000 + j * 2_000_000, 0.1, 0.2, 0.3, 0, 0, 0, quat_scale])
    return d


@pytest.mark.parametrize("calibration", [ARIA, QUEST], ids=["aria", "quest3"])
def test_import_reads_device_calibrations_and_names_missing_parts(tmp_path, capsys, calibration):
    d = _capture(tmp_path, calibration)
    out = tmp_path / "raw.mcap"
    assert main(["import", str(d), "-o", str(out), "--no-progress"]) == 0
    captured = capsys.readouterr()
    cal_name = CANONICAL[calibration.name]
    assert f"3 image pairs, calibration {cal_name}" in captured.out
    for name, consequence in OPTIONAL_PARTS.items():
        assert f"missing {name}: {consequence}" in captured.out
    assert "no headset IMU: `inspector label` cannot align the Vicon and camera clocks" in (
        captured.out
    )
    with SequenceReader(out) as r:
        assert r.format_version == "1.2" and r.rig == read_rig(calibration, at_ns=10**9)[0]
        assert r.metadata["session"]["calibration"]["file"] == cal_name
    text = format_info(summarize(out))
    assert "cam0: fisheye624" in text and "Foxglove CameraCalibration fisheye624" in text


def test_import_logs_missing_parts_as_warnings(tmp_path, caplog):
    d = _capture(tmp_path, QUEST, frames=1)
    with caplog.at_level("WARNING"):
        report = import_directory(d, tmp_path / "raw.mcap")
    assert [p.name for p in report.missing] == list(OPTIONAL_PARTS)
    assert sum("imu_headset.csv missing: no headset IMU" in r.message for r in caplog.records) == 1


def test_import_refuses_non_unit_vicon_quaternions_and_bad_calibrations(tmp_path, capsys):
    d = _capture(tmp_path, QUEST, frames=1, quat_scale=0.5)
    out = tmp_path / "raw.mcap"
    assert main(["import", str(d), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "vicon_headset.csv" in err[0] and "row 2" in err[0]
    assert "norm 0.5: expected a unit quaternion" in err[0] and not out.exists()

    d2 = tmp_path / "two"
    shutil.copytree(_capture(tmp_path / "b", QUEST, frames=1), d2)
    shutil.copy(ARIA, d2 / "online_calibration.jsonl")
    assert main(["import", str(d2), "-o", str(out)]) == 2
    assert "several calibration files" in capsys.readouterr().err
    (d2 / "online_calibration.jsonl").unlink()
    cams = json.loads(QUEST.read_text())
    cams[1]["projectionParams"] = cams[1]["projectionParams"][:12]
    (d2 / "camera_models.json").write_text(json.dumps(cams))
    assert main(["import", str(d2), "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "field '[1].projectionParams'" in err[0] and "got 12" in err[0]


def test_kb_calibration_with_8_coefficients_says_which_model(tmp_path, capsys):
    d = _capture(tmp_path, QUEST, frames=1)
    (d / "camera_models.json").unlink()
    rig, _ = read_rig(QUEST)
    cam = {**rig.cam0.to_dict(), "model": "kannala_brandt", "k": list(rig.cam0.D[:8])}
    del cam["p"], cam["s"]
    (d / "calibration.json").write_text(json.dumps({"rig": {**rig.to_dict(), "cam0": cam}}))
    assert main(["import", str(d), "-o", str(tmp_path / "o.mcap")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "expected a list of 4 or 6 numbers, got 8" in err[0]
    assert "'fisheye624'" in err[0] and "cam0.k" in err[0]
