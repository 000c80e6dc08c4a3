"""Fisheye624 camera: agreement with the published formula, round trips, the camera interface."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from inspector.geometry import (
    CameraModel,
    CameraModelError,
    Fisheye624Camera,
    FisheyeCamera,
    StereoRig,
    camera_from_dict,
    default_theta_max,
    fisheye_from_dict,
    pinhole_view,
    se3,
)
from inspector.geometry.fisheye624 import MIN_RADIAL_SLOPE

from . import fisheye624_reference as ref

FAST = settings(max_examples=30, deadline=None)
DATA = Path(__file__).resolve().parents[1] / "data" / "hot3d"


def _real_params() -> list[tuple[int, int, list[float]]]:
    """(width, height, projection params) of the four real SLAM cameras in tests/data/hot3d."""
    out = []
    for c in json.loads((DATA / "quest3_camera_models.json").read_text()):
        out.append((c["imageWidth"], c["imageHeight"], c["projectionParams"]))
    line = json.loads((DATA / "aria_online_calibration.jsonl").read_text().splitlines()[0])
    for c in line["CameraCalibrations"]:
        if c["Label"].startswith("camera-slam"):
            out.append((640, 480, c["Projection"]["Params"]))
    return out


REAL = _real_params()


def _bearings(n: int, theta_max: float, seed: int) -> np.ndarray:
    """(n, 3) unit vectors, incidence uniform in [0, theta_max] (both ends included)."""
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0.0, theta_max, n)
    theta[:2] = (0.0, theta_max)
    phi = rng.uniform(-np.pi, np.pi, n)
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between (N, 3) vectors, radians, accurate near 0."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.einsum("ij,ij->i", a, b))


@st.composite
def fisheye624_cameras(draw: st.DrawFn) -> Fisheye624Camera:
    """Cameras around the four real calibrations: coefficients perturbed, theta_max derived."""
    w, h, params = REAL[draw(st.integers(0, len(REAL) - 1))]
    p = np.asarray(params, np.float64)
    n0 = 2 if len(p) == 16 else 1
    scale = 1.0 + draw(st.floats(-0.05, 0.05))
    p[:n0] *= scale
    p[n0 : n0 + 2] += [draw(st.floats(-8.0, 8.0)), draw(st.floats(-8.0, 8.0))]
    start = n0 + 2
    for i in range(12):
        p[start + i] *= 1.0 + draw(st.floats(-0.3, 0.3))
    # Quest's thin-prism terms are zero: give them some so that every term is exercised.
    p[start + 8 :] += [draw(st.floats(-2e-3, 2e-3)) for _ in range(4)]
    try:
        return Fisheye624Camera.from_params(w, h, p.tolist())
    except CameraModelError:
        assume(False)
        raise


@FAST
@given(fisheye624_cameras(), st.integers(0, 2**31 - 1))
def test_project_matches_the_published_formula_over_the_valid_fov(cam, seed):
    rng = np.random.default_rng(seed)
    pts = _bearings(40, cam.theta_max, seed) * rng.uniform(0.05, 20.0, (40, 1))
    uv, valid = cam.project(pts)
    assert valid.all()
    expected = np.array([ref.project(cam, p) for p in pts])
    assert np.abs(uv - expected).max() <= 1e-9


@FAST
@given(fisheye624_cameras(), st.integers(0, 2**31 - 1))
def test_unproject_inverts_project_to_1e9_rad(cam, seed):
    b = _bearings(400, cam.theta_max, seed)
    uv, valid = cam.project(b)
    assert valid.all()
    b2, valid2 = cam.unproject(uv)
    assert valid2.all()
    assert _angle(b, b2).max() <= 1e-9
    assert np.abs(np.linalg.norm(b2, axis=-1) - 1.0).max() < 1e-12
    uv2, _ = cam.project(b2)
    assert np.abs(uv2 - uv).max() <= 1e-9


@settings(max_examples=10, deadline=None)
@given(fisheye624_cameras(), st.integers(0, 2**31 - 1))
def test_unproject_matches_an_independent_root_finder(cam, seed):
    b = _bearings(6, cam.theta_max * 0.999, seed)
    uv, _ = cam.project(b)
    ours, valid = cam.unproject(uv)
    assert valid.all()
    theirs = np.array([ref.unproject(cam, u, v) for u, v in uv])
    assert _angle(ours, theirs).max() <= 1e-9


def test_the_extra_terms_matter_and_dropping_them_gives_kb6():
    w, h, params = REAL[3]  # Aria right
    cam = Fisheye624Camera.from_params(w, h, params)
    kb6 = FisheyeCamera(w, h, cam.fx, cam.fy, cam.cx, cam.cy, cam.k, cam.theta_max)
    flat = Fisheye624Camera(
        w, h, cam.fx, cam.fy, cam.cx, cam.cy, cam.k, (0, 0), (0, 0, 0, 0), cam.theta_max
    )
    b = _bearings(2000, cam.theta_max, 3)
    uv, _ = cam.project(b)
    uv_kb, _ = kb6.project(b)
    np.testing.assert_allclose(flat.project(b)[0], uv_kb, atol=1e-12)
    np.testing.assert_allclose(flat.unproject(uv_kb)[0], kb6.unproject(uv_kb)[0], atol=1e-12)
    # More than a pixel for this real camera (bench/fisheye624.py measures it exactly).
    assert np.linalg.norm(uv - uv_kb, axis=-1).max() > 2.0


def test_points_beyond_theta_max_behind_and_non_finite():
    cam = Fisheye624Camera.from_params(*REAL[2])
    pts = np.array(
        [
            [0.0, 0.0, 1.0],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, -1.0],
            [np.nan, 0.0, 1.0],
            [np.sin(cam.theta_max + 0.01), 0.0, np.cos(cam.theta_max + 0.01)],
        ]
    )
    uv, valid = cam.project(pts)
    assert valid.tolist() == [True, False, False, False, False]
    np.testing.assert_allclose(uv[0], [cam.cx, cam.cy])
    assert np.isnan(uv[3]).all()
    b, ok = cam.unproject(np.array([[cam.cx, cam.cy], [np.nan, 1.0], [1e5, 1e5]]))
    np.testing.assert_allclose(b[0], [0.0, 0.0, 1.0])
    assert ok.tolist() == [True, False, False]
    assert np.isnan(b[1]).all()


def test_image_circle_mask_vignettes_quest_corners():
    cam = Fisheye624Camera.from_params(*REAL[0])  # Quest left: corners beyond the lens' range
    mask = cam.valid_pixels()
    assert mask.shape == (cam.height, cam.width) and not mask.flags.writeable
    assert mask[cam.height // 2, cam.width // 2] and not mask[0, 0] and not mask[-1, -1]
    assert 0.9 < mask.mean() < 0.99
    uv = np.array([[cam.cx, cam.cy], [0.0, 0.0]])
    assert cam.in_image_circle(uv).tolist() == [True, False]
    rays = cam.ray_directions()
    assert rays.shape == (cam.height, cam.width, 3)
    np.testing.assert_allclose(np.linalg.norm(rays[mask], axis=-1), 1.0, atol=1e-12)
    aria = Fisheye624Camera.from_params(*REAL[2])  # Aria left: the whole image is valid
    assert aria.valid_pixels().all()


@pytest.mark.parametrize("i", range(len(REAL)))
def test_default_theta_max_covers_the_image_within_the_polynomials_range(i):
    w, h, params = REAL[i]
    cam = Fisheye624Camera.from_params(w, h, params)
    assert cam.theta_max == pytest.approx(
        default_theta_max(w, h, cam.fx, cam.fy, cam.cx, cam.cy, cam.k, cam.p, cam.s)
    )
    slope = cam._radial._dtheta_d(np.linspace(0.0, cam.theta_max, 1000))
    assert slope.min() >= MIN_RADIAL_SLOPE - 1e-3
    border = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
    covered = cam.unproject(border)[1]
    # Either every corner is valid (with a margin), or the slope limit is what stops it.
    assert covered.all() or slope[-1] < MIN_RADIAL_SLOPE + 0.01


def test_scaled_is_exact_and_keeps_the_model():
    cam = Fisheye624Camera.from_params(*REAL[3])
    half = cam.scaled(320, 240)
    assert isinstance(half, Fisheye624Camera) and half.theta_max == cam.theta_max
    b = _bearings(300, cam.theta_max, 5)
    uv, _ = cam.project(b)
    uv_half, _ = half.project(b)
    np.testing.assert_allclose(uv_half, (uv + 0.5) * 0.5 - 0.5, atol=1e-9)
    q = cam.scaled(1280, 1024)  # anisotropic: distortion acts before fx, fy
    np.testing.assert_allclose(q.project(b)[0], (uv + 0.5) * [2.0, 1024 / 480] - 0.5, atol=1e-9)


def test_dict_round_trip_pickle_and_interface():
    cam = Fisheye624Camera.from_params(*REAL[2])
    d = json.loads(json.dumps(cam.to_dict()))
    assert d["model"] == "fisheye624" and len(d["k"]) == 6 and len(d["p"]) == 2
    assert Fisheye624Camera.from_dict(d) == cam
    assert camera_from_dict(d) == cam and fisheye_from_dict(d) == cam
    assert cam.D.shape == (12,) and cam.K[0, 2] == cam.cx
    assert isinstance(cam, CameraModel) and isinstance(
        FisheyeCamera(640, 480, 200, 200, 320, 240, (0, 0, 0, 0), 1.5), CameraModel
    )
    cam.ray_directions()
    blob = pickle.dumps(cam)
    assert len(blob) < 5_000
    back = pickle.loads(blob)
    assert back == cam
    np.testing.assert_array_equal(back.project(np.eye(3))[0], cam.project(np.eye(3))[0])
    text = cam.describe()
    assert text.startswith("fisheye624 640x480") and "p=[" in text and "s=[" in text
    h, v = cam.field_of_view_deg()
    assert 140 < h < 160 and 100 < v < 120


@pytest.mark.parametrize(
    ("change", "field", "match"),
    [
        ({"k": [0.1] * 4}, "k", "6"),
        ({"p": [0.1]}, "p", "2"),
        ({"s": [0.0, 0.0, "x", 0.0]}, "s", "4"),
        ({"fx": -1.0}, "fx", "focal"),
        ({"theta_max": 4.0}, "theta_max", "pi"),
        ({"model": "fisheye62"}, "model", "fisheye624"),
    ],
)
def test_bad_dicts_name_the_field(change, field, match):
    d = {**Fisheye624Camera.from_params(*REAL[2]).to_dict(), **change}
    with pytest.raises(CameraModelError, match=match) as info:
        fisheye_from_dict(d, prefix="cam1.")
    assert info.value.field == f"cam1.{field}"


def test_from_params_refuses_a_wrong_parameter_count():
    with pytest.raises(CameraModelError, match="15 parameters .* got 14") as info:
        Fisheye624Camera.from_params(640, 480, [1.0] * 14)
    assert info.value.field == "projection_params"
    with pytest.raises(CameraModelError, match="list of numbers"):
        Fisheye624Camera.from_params(640, 480, [1.0] * 14 + ["x"])  # type: ignore[list-item]


def test_a_kb_dict_with_8_coefficients_points_to_fisheye624():
    d = {
        "model": "kannala_brandt",
        "width": 640,
        "height": 480,
        "fx": 240.0,
        "fy": 240.0,
        "cx": 320.0,
        "cy": 240.0,
        "k": [0.0] * 8,
        "theta_max": 1.5,
    }
    with pytest.raises(CameraModelError, match="fisheye624") as info:
        fisheye_from_dict(d)
    assert info.value.field == "k"


def test_folding_thin_prism_terms_are_refused():
    w, h, params = REAL[2]
    p = list(params)
    p[-4] = -0.5  # s0: a strong thin prism folds the outer image
    with pytest.raises(CameraModelError, match="fold") as info:
        Fisheye624Camera.from_params(w, h, p, theta_max=np.radians(100))
    assert info.value.field == "theta_max"


def test_rig_of_fisheye624_cameras_triangulates_and_rectifies():
    cam0 = Fisheye624Camera.from_params(*REAL[2])
    cam1 = Fisheye624Camera.from_params(*REAL[3])
    T = se3(np.eye(3), [0.1, 0.0, 0.0])
    rig = StereoRig(cam0, cam1, T)
    assert rig.models == ("fisheye624", "fisheye624")
    assert StereoRig.from_dict(json.loads(json.dumps(rig.to_dict()))) == rig
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-0.4, 0.4, (50, 2)), rng.uniform(0.3, 1.5, 50)]
    proj = rig.project_both(pts)
    assert proj.valid0.all() and proj.valid1.all()
    tri = rig.triangulate(proj.uv0, proj.uv1)
    np.testing.assert_allclose(tri.points, pts, atol=1e-9)
    view = pinhole_view(cam0, hfov_deg=90.0)
    img = np.tile(np.arange(cam0.width, dtype=np.float32) / 4, (cam0.height, 1)).astype(np.uint8)
    out = view.apply(img)
    assert out.shape == (view.pinhole.height, view.pinhole.width)
    # A view pixel maps to the fisheye pixel its bearing projects to, and back.
    uv_view = np.array([[100.0, 80.0], [320.0, 240.0], [500.0, 400.0]])
    uv_fish, ok = view.view_to_fisheye(uv_view)
    assert ok.all()
    back, ok2 = view.fisheye_to_view(uv_fish)
    assert ok2.all()
    np.testing.assert_allclose(back, uv_view, atol=1e-6)
    centre = view.pinhole.height // 2, view.pinhole.width // 2
    u_fish = view.map_x[centre]
    assert abs(float(out[centre]) - img[int(round(view.map_y[centre])), int(round(u_fish))]) <= 1


def test_foxglove_calibration_carries_all_12_coefficients():
    from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration

    from inspector.geometry import (
        camera_from_foxglove_calibration,
        foxglove_calibration_from_camera,
    )

    cam = Fisheye624Camera.from_params(*REAL[3])
    fields = foxglove_calibration_from_camera(cam, frame_id="cam1")
    assert fields["distortion_model"] == "fisheye624"
    assert fields["D"] == [*cam.k, *cam.p, *cam.s]
    msg = CameraCalibration.FromString(CameraCalibration(**fields).SerializeToString())
    assert camera_from_foxglove_calibration(msg, theta_max=cam.theta_max) == cam
    assert camera_from_foxglove_calibration(msg) == cam  # theta_max derived the same way
    with pytest.raises(CameraModelError, match="12 numbers") as info:
        camera_from_foxglove_calibration({**fields, "D": fields["D"][:8]})
    assert info.value.field == "D"


def test_constructor_stores_tuples_and_a_float_theta_max():
    """Any sequence in, tuples of floats out; theta_max=None is derived once (a float), so the
    attributes have the types ``CameraModel`` promises; replace() and pickle rebuild it."""
    import dataclasses

    w, h, params = REAL[3]
    ref_cam = Fisheye624Camera.from_params(w, h, params)
    cam = Fisheye624Camera(
        w, h, ref_cam.fx, ref_cam.fy, ref_cam.cx, ref_cam.cy,
        list(ref_cam.k), np.asarray(ref_cam.p), list(ref_cam.s), None,
    )  # fmt: skip
    assert isinstance(cam.k, tuple) and isinstance(cam.p, tuple) and isinstance(cam.s, tuple)
    assert all(type(v) is float for v in (*cam.k, *cam.p, *cam.s))
    assert type(cam.theta_max) is float and 0.0 < cam.theta_max <= np.pi
    assert cam == Fisheye624Camera(w, h, cam.fx, cam.fy, cam.cx, cam.cy, cam.k, cam.p, cam.s)
    assert hash(cam) == hash(dataclasses.replace(cam))
    smaller = dataclasses.replace(cam, theta_max=cam.theta_max / 2)
    assert smaller.theta_max == cam.theta_max / 2 and smaller.k == cam.k
    assert pickle.loads(pickle.dumps(cam)) == cam
    with pytest.raises(CameraModelError, match="expected 6 coefficients"):
        Fisheye624Camera(w, h, cam.fx, cam.fy, cam.cx, cam.cy, cam.k[:5], cam.p, cam.s)
