"""Dataset statistics on a known synthetic distribution; figures, JSON and Rerun read back."""

from __future__ import annotations

import json

import numpy as np
from rerun.chunk import RrdReader

from inspector.geometry import default_rig
from inspector.geometry.conventions import T_to_list
from inspector.geometry.transforms import R_from_ypr, se3
from inspector.labelling.stats import HISTOGRAM_BINS, DatasetStats, write_figures
from inspector.recording.records import FrameLabel
from inspector.views.stats_rerun import save_stats_rrd


def _record(T, box, *, kept=True, reasons=(), cube_uv=None):
    cam = {
        "box_xyxy": box,
        "cube_uv": cube_uv or [[0, 0]] * 8,
        "cube_valid": [cube_uv is not None] * 8,
    }
    rec = {"kept": kept, "reasons": list(reasons), "T_cam0_tip": T_to_list(T), "cams": [cam, cam]}
    return FrameLabel.from_json({"frame_index": 0, "timestamp_ns": 0, **rec})


def test_histograms_of_a_known_distribution():
    st = DatasetStats()
    # z takes 0.35 for 30 frames and 0.65 for 10; yaw 10 deg / -40 deg; boxes 50x20 and 120x80.
    for i in range(40):
        z, yaw, box = (
            (0.35, 10.0, [100, 100, 150, 120]) if i < 30 else (0.65, -40.0, [0, 0, 120, 80])
        )
        st.add(_record(se3(R_from_ypr(np.radians(yaw), 0.0, 0.0), [0.0, 0.1, z]), box))
    st.add(_record(np.eye(4), [0, 0, 1, 1], kept=False, reasons=["vicon_lost", "reinit"]))
    st.add(_record(np.eye(4), [0, 0, 1, 1], kept=False, reasons=["out_of_range"]))
    h = st.histograms()
    z_edges = HISTOGRAM_BINS["z"][0]
    expect = np.zeros(len(z_edges) - 1, int)
    expect[np.searchsorted(z_edges, 0.35, side="right") - 1] = 30
    expect[np.searchsorted(z_edges, 0.65, side="right") - 1] = 10
    assert h["z"]["counts"] == expect.tolist()
    assert h["z"]["n"] == 40 and np.isclose(h["z"]["mean"], 0.425)
    yaw_counts = np.asarray(h["yaw"]["counts"])
    assert yaw_counts.sum() == 40 and sorted(yaw_counts[yaw_counts > 0].tolist()) == [10, 30]
    assert np.allclose([h["yaw"]["min"], h["yaw"]["max"]], [-40.0, 10.0])
    assert np.allclose(h["pitch"]["mean"], 0.0) and np.allclose(h["roll"]["mean"], 0.0)
    w = np.asarray(h["box_width"]["counts"])
    assert w[5] == 30 and w[12] == 10  # 50 px -> bin [50, 60), 120 px -> [120, 130)
    assert h["box_height"]["counts"][2] == 30 and h["box_height"]["counts"][8] == 10
    assert np.allclose(h["y"]["mean"], 0.1)
    assert st.counts == {
        "out_of_range": 1,
        "vicon_lost": 1,
        "reinit": 1,
        "kept": 40,
        "dropped": 2,
        "total": 42,
    }


def test_heatmap_counts_the_cube_hull():
    st = DatasetStats()
    square = [[100, 100], [200, 100], [200, 150], [100, 150]] * 2
    for _ in range(3):
        st.add(_record(np.eye(4), [100, 100, 200, 150], cube_uv=square))
    assert st.heatmaps[0, 125, 150] == 3 and st.heatmaps[0, 50, 50] == 0
    assert st.heatmaps[0].max() == 3
    assert 95 * 45 < (st.heatmaps[0] > 0).sum() < 105 * 55


def test_heatmap_with_the_camera_model_matches_the_projection():
    rig = default_rig()
    st = DatasetStats()
    T = se3(np.eye(3), [0.0, 0.0, 0.5])
    st.add(_record(T, [0, 0, 1, 1]), (rig.cam0, rig.cam1), rig.T_cam1_cam0)
    uv, _ = rig.cam0.project(np.array([[0.01, -0.02, 0.545]]))  # inside the cube
    u, v = np.round(uv[0]).astype(int)
    assert st.heatmaps[0, v, u] == 1 and st.heatmaps[0, 5, 5] == 0
    assert st.heatmaps[1].sum() > 0


def test_figures_json_and_rerun(tmp_path):
    st = DatasetStats()
    rng = np.random.default_rng(0)
    for _ in range(25):
        st.add(
            _record(
                se3(np.eye(3), [*rng.normal(0, 0.1, 2), rng.uniform(0.2, 0.8)]), [10, 20, 60, 90]
            )
        )
    paths = write_figures(st, tmp_path / "out")
    names = sorted(p.name for p in paths)
    assert names == ["box_size.png", "heatmap.png", "orientation.png", "position.png", "stats.json"]
    for p in paths:
        assert p.stat().st_size > 1000
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads((tmp_path / "out" / "stats.json").read_text())
    assert data["counts"]["kept"] == 25 and data["histograms"]["z"]["n"] == 25
    assert sum(data["histograms"]["box_width"]["counts"]) == 25
    rrd = tmp_path / "stats.rrd"
    save_stats_rrd(st, str(rrd))
    chunks = {c.entity_path: c for c in RrdReader(rrd).store().stream()}
    values = (
        chunks["/stats/hist/z"].to_record_batch().to_pydict()["BarChart:values"][0][0]["buffer"]
    )
    assert values == [float(c) for c in data["histograms"]["z"]["counts"]]
    counts = (
        chunks["/stats/counts"].to_record_batch().to_pydict()["BarChart:values"][0][0]["buffer"]
    )
    assert counts == [0.0, 0.0, 0.0, 25.0, 0.0]
    assert "/stats/heatmap/cam0" in chunks and "/stats/summary" in chunks
