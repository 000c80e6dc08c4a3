"""The two real calibrations of hot3d's test data, imported by ``inspector import``'s reader and
projected against the independent implementation of the published formula."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from inspector.labelling.device_calibration import read_rig

from . import fisheye624_reference as ref

DATA = Path(__file__).resolve().parents[1] / "data" / "hot3d"


def _raw_cameras() -> dict[tuple[str, str], tuple[int, int, SimpleNamespace]]:
    """The cameras' parameters straight from the JSON (no project code), by (file, label)."""
    out = {}
    for c in json.loads((DATA / "quest3_camera_models.json").read_text()):
        fx, fy, cx, cy, *d = c["projectionParams"]
        out[("quest3_camera_models.json", c["label"])] = (
            c["imageWidth"],
            c["imageHeight"],
            SimpleNamespace(fx=fx, fy=fy, cx=cx, cy=cy, k=d[:6], p=d[6:8], s=d[8:]),
        )
    line = json.loads((DATA / "aria_online_calibration.jsonl").read_text().splitlines()[0])
    for c in line["CameraCalibrations"]:
        if c["Label"].startswith("camera-slam"):
            f, cx, cy, *d = c["Projection"]["Params"]
            out[("aria_online_calibration.jsonl", c["Label"])] = (
                640,
                480,
                SimpleNamespace(fx=f, fy=f, cx=cx, cy=cy, k=d[:6], p=d[6:8], s=d[8:]),
            )
    return out


RAW = _raw_cameras()


@pytest.mark.parametrize("key", sorted(RAW), ids=lambda k: f"{k[0].split('_')[0]}-{k[1]}")
def test_real_camera_projects_as_the_published_formula(key):
    name, label = key
    rig, _ = read_rig(DATA / name)
    cam = rig.cam0 if label == "camera-slam-left" else rig.cam1
    w, h, raw = RAW[key]
    assert (cam.width, cam.height) == (w, h) and cam.model == "fisheye624"
    rng = np.random.default_rng(7)
    theta = np.r_[0.0, cam.theta_max, rng.uniform(0.0, cam.theta_max, 298)]
    phi = rng.uniform(-np.pi, np.pi, theta.size)
    b = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)
    uv, valid = cam.project(b)
    assert valid.all()
    expected = np.array([ref.project(raw, p) for p in b])
    assert np.abs(uv - expected).max() <= 1e-9
    b2, valid2 = cam.unproject(uv)
    assert valid2.all()
    angle = np.arctan2(np.linalg.norm(np.cross(b, b2), axis=-1), np.einsum("ij,ij->i", b, b2))
    assert angle.max() <= 1e-9
    # Pixels of the image, unprojected by ours, land where the formula puts their bearing.
    grid = np.stack(np.meshgrid(np.linspace(0, w - 1, 9), np.linspace(0, h - 1, 7)), -1)
    bearings, ok = cam.unproject(grid.reshape(-1, 2))
    back = np.array([ref.project(raw, p) for p in bearings[ok]])
    assert np.abs(back - grid.reshape(-1, 2)[ok]).max() <= 1e-9
