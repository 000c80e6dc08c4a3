"""Fisheye624 on the real headset calibrations: what dropping its extra terms costs, and its speed.

For each SLAM camera of the given calibrations (default: the Aria online calibration and the
Quest 3 camera_models.json of tests/data/hot3d, read as `inspector import` reads them):

  (a) projection difference, px, between the full Fisheye624 model and the same camera with the
      tangential and thin-prism terms dropped (the 6-coefficient Kannala-Brandt model that the
      importer accepted before): max over bearings of the valid field of view that land in the
      image, overall and up to incidence 60 / 75 / 90 deg; and how much of it each group of
      terms makes (tangential p only, thin-prism s only).
  (b) speed: time of Fisheye624Camera.project / unproject against the baseline FisheyeCamera
      (KB6, the same radial polynomial) on the same N bearings of the valid field of view,
      interleaved (baseline, ours, baseline, ours, ...) and repeated; ratio of medians.
  (c) ray_directions (the per-pixel table the simulator and views use), ms, ours vs baseline.

Usage: .venv/bin/python bench/fisheye624.py [--points N] [--repeat R] [CALIBRATION ...]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from inspector.geometry import Fisheye624Camera, FisheyeCamera
from inspector.labelling.device_calibration import read_rig

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "hot3d"
DEFAULT = [DATA / "aria_online_calibration.jsonl", DATA / "quest3_camera_models.json"]


def _grid(theta_max: float, n_theta: int = 800, n_phi: int = 1441) -> tuple[np.ndarray, np.ndarray]:
    """Unit bearings on a (theta, phi) grid of the valid field of view, and their incidences."""
    th, ph = np.meshgrid(np.linspace(0.0, theta_max, n_theta), np.linspace(-np.pi, np.pi, n_phi))
    b = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    return b.reshape(-1, 3), th.reshape(-1)


def _variant(cam: Fisheye624Camera, *, p: bool, s: bool) -> Fisheye624Camera:
    return Fisheye624Camera(
        cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, cam.k,
        cam.p if p else (0.0, 0.0), cam.s if s else (0.0, 0.0, 0.0, 0.0), cam.theta_max,
    )  # fmt: skip


def dropped_terms(cam: Fisheye624Camera) -> dict[str, float]:
    """(a) for one camera: max pixel differences, by incidence limit and by group of terms."""
    kb6 = FisheyeCamera(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, cam.k, cam.theta_max)
    b, th = _grid(cam.theta_max)
    uv, _ = cam.project(b)
    inside = cam.in_image(uv)
    d = np.linalg.norm(uv - kb6.project(b)[0], axis=-1)
    out = {"all_fov": float(d.max()), "in_image": float(d[inside].max())}
    for lim in (60, 75, 90):
        m = inside & (th <= np.radians(lim))
        out[f"<= {lim} deg"] = float(d[m].max()) if m.any() else float("nan")
    for name, variant in (
        ("p only", _variant(cam, p=True, s=False)),
        ("s only", _variant(cam, p=False, s=True)),
    ):
        dv = np.linalg.norm(variant.project(b)[0] - kb6.project(b)[0], axis=-1)
        out[name] = float(dv[inside].max())
    return out


def _interleaved(fns: dict[str, Callable[[], object]], repeat: int) -> dict[str, float]:
    times: dict[str, list[float]] = {k: [] for k in fns}
    for r in range(repeat):
        order = list(fns) if r % 2 == 0 else list(reversed(fns))
        for k in order:
            t0 = time.perf_counter()
            fns[k]()
            times[k].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("calibrations", nargs="*", type=Path, default=DEFAULT)
    parser.add_argument("--points", type=int, default=300_000)
    parser.add_argument("--repeat", type=int, default=9)
    args = parser.parse_args()

    cams: list[tuple[str, Fisheye624Camera]] = []
    for path in args.calibrations:
        rig, source = read_rig(path)
        for name, cam in (("left", rig.cam0), ("right", rig.cam1)):
            cams.append((f"{source['layout'].split('_')[0]} {name}", cam))

    print("(a) Fisheye624 vs the same camera without tangential and thin-prism terms (KB6), px")
    print("    max over the valid field of view, bearings landing in the image (and beyond)")
    for label, cam in cams:
        r = dropped_terms(cam)
        print(
            f"    {label:12s} {cam.width}x{cam.height} "
            f"theta_max {np.degrees(cam.theta_max):5.1f} deg: in image {r['in_image']:.2f} "
            f"(whole FOV {r['all_fov']:.2f}); <=60 {r['<= 60 deg']:.2f}, "
            f"<=75 {r['<= 75 deg']:.2f}, <=90 {r['<= 90 deg']:.2f}; "
            f"tangential alone {r['p only']:.2f}, thin prism alone {r['s only']:.2f}"
        )
    print(
        f"(b) speed, {args.points} bearings of the valid FOV, median of {args.repeat} interleaved"
    )
    rng = np.random.default_rng(0)
    for label, cam in cams[:1] + cams[-2:-1]:
        _speed(label, cam, rng, args.points, args.repeat)


def _fresh(cam: Fisheye624Camera, kind: str) -> FisheyeCamera | Fisheye624Camera:
    """A new camera (no cached tables): the Fisheye624 itself, or its KB6 baseline."""
    c = cam
    if kind == "624":
        return Fisheye624Camera(
            c.width, c.height, c.fx, c.fy, c.cx, c.cy, c.k, c.p, c.s, c.theta_max
        )
    return FisheyeCamera(c.width, c.height, c.fx, c.fy, c.cx, c.cy, c.k, c.theta_max)


def _speed(label: str, cam: Fisheye624Camera, rng, points: int, repeat: int) -> None:
    """(b) and (c) for one camera."""
    kb6 = _fresh(cam, "kb6")
    theta = rng.uniform(0.0, cam.theta_max, points)
    phi = rng.uniform(-np.pi, np.pi, points)
    pts = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1)
    uv, _ = cam.project(pts)
    uv_kb, _ = kb6.project(pts)
    t = _interleaved(
        {
            "kb6 project": lambda: kb6.project(pts),
            "624 project": lambda: cam.project(pts),
            "kb6 unproject": lambda: kb6.unproject(uv_kb),
            "624 unproject": lambda: cam.unproject(uv),
        },
        repeat,
    )
    ms = {k: v * 1e3 for k, v in t.items()}
    print(
        f"    {label:12s} project ours {ms['624 project']:6.1f} ms, KB6 {ms['kb6 project']:6.1f} "
        f"ms: ratio {t['624 project'] / t['kb6 project']:.2f}; unproject ours "
        f"{ms['624 unproject']:6.1f} ms, KB6 {ms['kb6 unproject']:6.1f} ms: ratio "
        f"{t['624 unproject'] / t['kb6 unproject']:.2f}"
    )
    tr = _interleaved(
        {
            "kb6": lambda: _fresh(cam, "kb6").ray_directions(),
            "624": lambda: _fresh(cam, "624").ray_directions(),
        },
        3,
    )
    print(
        f"(c) {label:12s} ray_directions {cam.width}x{cam.height}: ours {tr['624'] * 1e3:.0f} ms, "
        f"KB6 {tr['kb6'] * 1e3:.0f} ms: ratio {tr['624'] / tr['kb6']:.2f}"
    )


if __name__ == "__main__":
    main()
