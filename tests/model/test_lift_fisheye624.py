"""The model's lifting (P = b(u, v) z / b_z) takes a Fisheye624 camera as it takes KB4."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from inspector.geometry import Fisheye624Camera
from inspector.views.overlays import unproject_uvz as views_unproject_uvz
from model.inference import unproject_uvz

DATA = Path(__file__).resolve().parents[1] / "data" / "hot3d"


def test_lifting_inverts_fisheye624_projection_at_the_model_input_size() -> None:
    line = json.loads((DATA / "aria_online_calibration.jsonl").read_text().splitlines()[0])
    params = line["CameraCalibrations"][1]["Projection"]["Params"]
    cam = Fisheye624Camera.from_params(640, 480, params).scaled(320, 240)  # the model's input
    rng = np.random.default_rng(1)
    pts = np.c_[rng.uniform(-0.5, 0.5, (200, 2)), rng.uniform(0.2, 1.5, 200)]
    uv, ok = cam.project(pts)
    assert ok.all()
    np.testing.assert_allclose(unproject_uvz(cam, uv, pts[:, 2]), pts, atol=1e-9)
    lifted, valid = views_unproject_uvz(cam, uv, pts[:, 2])
    assert valid.all()
    np.testing.assert_allclose(lifted, pts, atol=1e-9)
