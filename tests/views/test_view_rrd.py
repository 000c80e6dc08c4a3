"""`inspector view --save`: the .rrd read back and checked against the files it came from."""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np
import pytest

from inspector.cli import main
from inspector.geometry.conventions import T_from_list
from inspector.geometry.transforms import se3_apply
from inspector.labelling.cube import HAND_CUBE_TIP
from inspector.recording import SequenceReader
from inspector.views.overlays import unproject_uvz

from .conftest import SyntheticSequence, write_sequence
from .rrd import Rrd, as_array

PRED = "pred_ssd_test"


@pytest.fixture(scope="module")
def rrd(synthetic_sequence: SyntheticSequence, tmp_path_factory: pytest.TempPathFactory) -> Rrd:
    out = tmp_path_factory.mktemp("rrd") / "view.rrd"
    s = synthetic_sequence
    assert main(["view", str(s.path), "--pred", str(s.pred), "--save", str(out)]) == 0
    assert out.exists() and not out.with_name(out.name + ".partial").exists()
    return Rrd(out)


@pytest.fixture(scope="module")
def labels(synthetic_sequence: SyntheticSequence) -> dict[int, dict]:
    with SequenceReader(synthetic_sequence.path) as r:
        return {rec["frame_index"]: rec for _, rec in r.json_messages("/labels")}


@pytest.fixture(scope="module")
def predictions(synthetic_sequence: SyntheticSequence) -> dict[int, dict]:
    with SequenceReader(synthetic_sequence.pred) as r:
        return {rec["frame_index"]: rec for _, rec in r.json_messages("/pred/frame")}


def test_entities_and_blueprint(rrd: Rrd) -> None:
    assert len(rrd.recordings) == 1
    assert len(rrd.blueprints) == 1
    want = {
        "/cam0/image",
        "/cam1/image",
        "/cam0/gt/cube",
        "/cam0/gt/cube_corners",
        "/cam0/gt/box",
        "/cam0/gt/tip",
        "/cam1/gt/cube",
        f"/cam0/{PRED}/box",
        f"/cam0/{PRED}/tip",
        f"/cam0/debug/{PRED}/candidates",
        f"/cam0/debug/{PRED}/candidate_tips",
        f"/cam0/debug/{PRED}/matched_anchors",
        "/world",
        "/world/cam0",
        "/world/cam0/cam1",
        "/world/cam0/rect",
        "/world/cam0/rect/image",
        "/world/cam0/tip",
        "/world/cam0/tip/hand_cube",
        "/world/cam0/gt_tip",
        f"/world/cam0/{PRED}/tip",
        f"/world/cam0/{PRED}/error",
        "/world/trajectory/gt",
        "/world/trajectory_full/gt",
        f"/metrics/error_3d_mm/{PRED}",
        f"/metrics/uv_err_px/{PRED}/cam0",
        f"/metrics/stereo/{PRED}/disagreement_mm",
        f"/metrics/score/{PRED}",
        "/flags/label",
        f"/flags/{PRED}",
        "/info/sequence",
        "/info/calibration",
        "/info/summary",
        "/info/legend",
    }
    assert want <= rrd.entities, want - rrd.entities
    # No pinhole anywhere under the fisheye roots: Rerun cannot project 3D into them.
    assert not any(c.startswith(("/cam0", "/cam1")) and ":Pinhole:" in c for c in rrd.columns)


def test_one_image_pair_per_frame(rrd: Rrd, synthetic_sequence: SyntheticSequence) -> None:
    n = synthetic_sequence.num_frames
    for cam in ("cam0", "cam1"):
        rows = rrd.rows(f"/{cam}/image:EncodedImage:blob")
        assert sorted(rows) == list(range(n))
    assert sorted(rrd.rows("/world/cam0/rect/image:EncodedImage:blob")) == list(range(n))


def test_cube_corners_are_the_fisheye_projection_of_the_labels(
    rrd: Rrd, labels: dict[int, dict], synthetic_sequence: SyntheticSequence
) -> None:
    rig = synthetic_sequence.rig
    rows0 = rrd.rows("/cam0/gt/cube_corners:Points2D:positions")
    rows1 = rrd.rows("/cam1/gt/cube_corners:Points2D:positions")
    assert sorted(rows0) == sorted(labels)
    for i, label in labels.items():
        T = T_from_list(label["T_cam0_tip"])
        uv0, ok0 = rig.cam0.project(se3_apply(T, HAND_CUBE_TIP))
        uv1, ok1 = rig.cam1.project(se3_apply(rig.T_cam1_cam0 @ T, HAND_CUBE_TIP))
        np.testing.assert_allclose(as_array(rows0[i]), uv0[ok0], atol=1e-3)
        np.testing.assert_allclose(as_array(rows1[i]), uv1[ok1], atol=1e-3)
        # ... and the labeller's own cube_uv.
        np.testing.assert_allclose(
            as_array(rows0[i]), np.asarray(label["cams"][0]["cube_uv"]), atol=1e-3
        )


def test_cube_edges_are_fisheye_curves(
    rrd: Rrd, labels: dict[int, dict], synthetic_sequence: SyntheticSequence
) -> None:
    rig = synthetic_sequence.rig
    strips = rrd.rows("/cam0/gt/cube:LineStrips2D:strips")
    for i in (0, 5):
        logged = [as_array(s) for s in strips[i]]
        assert len(logged) == 12
        assert all(len(s) >= 16 for s in logged)  # densely sampled, not 2-point lines
        # Every sample lies on a 3D edge of the cube: its bearing hits the edge's line.
        T = T_from_list(labels[i]["T_cam0_tip"])
        corners = se3_apply(T, HAND_CUBE_TIP)
        for s in logged:
            b, ok = rig.cam0.unproject(s)
            assert ok.all()
            ends = [
                corners[np.argmin(np.linalg.norm(rig.cam0.project(corners)[0] - p, axis=1))]
                for p in (s[0], s[-1])
            ]
            a, c = ends
            n = np.cross(a, c)
            n /= np.linalg.norm(n)
            # Bearings of points on segment a-c lie in the plane through the camera centre, a, c.
            assert np.max(np.abs(b @ n)) < 2e-3


def test_tips_are_where_the_files_say(
    rrd: Rrd,
    labels: dict[int, dict],
    predictions: dict[int, dict],
    synthetic_sequence: SyntheticSequence,
) -> None:
    rig = synthetic_sequence.rig
    gt = rrd.rows("/world/cam0/gt_tip:Points3D:positions")
    pred3d = rrd.rows(f"/world/cam0/{PRED}/tip:Points3D:positions")
    pred2d = rrd.rows(f"/cam0/{PRED}/tip:Points2D:positions")
    gt2d = rrd.rows("/cam0/gt/tip:Points2D:positions")
    assert sorted(pred3d) == sorted(predictions)
    for i, label in labels.items():
        np.testing.assert_allclose(
            as_array(gt[i])[0], T_from_list(label["T_cam0_tip"])[:3, 3], atol=1e-6
        )
        np.testing.assert_allclose(as_array(gt2d[i])[0], label["cams"][0]["tip_uv"], atol=1e-3)
    for i, rec in predictions.items():
        best = max(rec["detections"], key=lambda d: d["score"])
        uv, z = best["fields"]["tip_uv0"], best["fields"]["tip_z0"]
        p, ok = unproject_uvz(rig.cam0, np.asarray(uv), z)
        assert ok
        np.testing.assert_allclose(as_array(pred3d[i])[0], p, atol=1e-5)
        np.testing.assert_allclose(as_array(pred2d[i])[0], uv, atol=1e-3)


def test_metrics_and_flags(rrd: Rrd, labels: dict[int, dict], predictions: dict[int, dict]) -> None:
    xyz = rrd.rows(f"/metrics/error_3d_mm/{PRED}:Scalars:scalars")
    score = rrd.rows(f"/metrics/score/{PRED}:Scalars:scalars")
    assert sorted(xyz) == sorted(predictions)
    # The fixture's best detection is 4 mm x |(1, -0.5, 2)| off the truth.
    np.testing.assert_allclose(
        [v[0] for v in xyz.values()], 4.0 * np.linalg.norm([1, -0.5, 2]), rtol=1e-4
    )
    assert all(v[0] == pytest.approx(0.93) for v in score.values())
    # Stereo: both (u, v) are exact projections of the predicted point, so they triangulate to z.
    dis = rrd.rows(f"/metrics/stereo/{PRED}/disagreement_mm:Scalars:scalars")
    assert max(abs(v[0]) for v in dis.values()) < 0.5
    # The cleaning lane changes state at each Vicon loss and back.
    states = rrd.rows("/flags/label:StateChange:state")
    lost = sorted(i for i, lab in labels.items() if not lab["kept"])
    assert [states[i] for i in lost] == [["vicon_lost"]] * len(lost)
    assert all(states[i + 1] == ["kept"] for i in lost if i + 1 in labels)
    summary = rrd.static_value("/info/summary:TextDocument:text")[0]
    assert "ssd-test" in summary and "vicon_lost" in summary


def test_frame_range_and_step(synthetic_sequence: SyntheticSequence, tmp_path: Path) -> None:
    out = tmp_path / "part.rrd"
    s = synthetic_sequence
    args = ["view", str(s.path), "--pred", str(s.pred), "--save", str(out)]
    assert main([*args, "--frames", "5:15", "--every", "2", "--no-rectified"]) == 0
    r = Rrd(out)
    assert sorted(r.rows("/cam0/image:EncodedImage:blob")) == [5, 7, 9, 11, 13]
    assert "/world/cam0/rect/image" not in r.entities


def test_prediction_for_another_sequence(
    synthetic_sequence: SyntheticSequence, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    other = write_sequence(tmp_path, 3)
    out = tmp_path / "x.rrd"
    code = main(
        ["view", str(synthetic_sequence.path), "--pred", str(other.pred), "--save", str(out)]
    )
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert str(other.pred) in err and "predictions are for sequence" in err
    assert not out.exists()


def test_prediction_timestamps_not_frames(
    synthetic_sequence: SyntheticSequence, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from inspector.recording import SequenceWriter

    bad = tmp_path / "shifted.pred.mcap"
    meta = {"prediction": {"model": "m", "variant": "3d"}}  # no sequence id: timestamps decide
    with SequenceWriter(bad, kind="predictions", metadata=meta) as w:
        for i in range(5):
            w.write_json("/pred/frame", 10_000 + i, {"frame_index": i, "detections": []})
    code = main(
        [
            "view",
            str(synthetic_sequence.path),
            "--pred",
            str(bad),
            "--save",
            str(tmp_path / "y.rrd"),
        ]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "5 of 5 prediction timestamps are not frames" in err and str(bad) in err


def test_missing_file_and_bad_range(
    synthetic_sequence: SyntheticSequence, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "nope.mcap"
    assert main(["view", str(missing), "--save", str(tmp_path / "z.rrd")]) == 2
    assert f"{missing}: no such file" in capsys.readouterr().err
    assert (
        main(
            [
                "view",
                str(synthetic_sequence.path),
                "--frames",
                "30:40",
                "--save",
                str(tmp_path / "z.rrd"),
            ]
        )
        == 2
    )
    assert "selects no frame" in capsys.readouterr().err


def test_existing_output_survives_a_failed_run(
    synthetic_sequence: SyntheticSequence, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "keep.rrd"
    out.write_bytes(b"previous run")
    import inspector.views.rerun_log as rl

    def boom(*a: object, **k: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(rl.SequenceLogger, "log_frame", boom)
    assert main(["view", str(synthetic_sequence.path), "--save", str(out)]) == 130
    assert out.read_bytes() == b"previous run"


def test_overlays_vanish_on_frames_without_prediction(tmp_path: Path) -> None:
    s = write_sequence(tmp_path, 6, pred_every=2)
    out = tmp_path / "sparse.rrd"
    assert main(["view", str(s.path), "--pred", str(s.pred), "--save", str(out)]) == 0
    r = Rrd(out)
    boxes = r.rows(f"/cam0/{PRED}/box:Boxes2D:half_sizes")
    assert [len(boxes[i]) for i in range(6)] == [1, 0, 1, 0, 1, 0]
    states = r.rows(f"/flags/{PRED}:StateChange:state")
    assert states[1] == ["no_prediction"] and states[2] == ["ok"]


def test_web_viewer_binds_loopback(
    synthetic_sequence: SyntheticSequence, capsys: pytest.CaptureFixture[str]
) -> None:
    from inspector.views.net import free_port

    port = free_port()
    s = synthetic_sequence
    args = ["view", str(s.path), "--frames", "0:3", "--web", "--no-wait", "--port", str(port)]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert (
        f"Rerun web viewer: http://127.0.0.1:{port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A" in out
    )
    # The port is free again: the server went away with the command.
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", port))
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        taken = busy.getsockname()[1]
        assert main([*args[:-1], str(taken)]) == 2
    assert f"port {taken} on 127.0.0.1 is not available" in capsys.readouterr().err


def test_two_prediction_files_of_one_model(
    synthetic_sequence: SyntheticSequence, tmp_path: Path
) -> None:
    s = synthetic_sequence
    out = tmp_path / "two.rrd"
    args = ["view", str(s.path), "--pred", str(s.pred), "--pred", str(s.pred), "--frames", "0:2"]
    assert main([*args, "--save", str(out)]) == 0
    r = Rrd(out)
    assert {f"/cam0/{PRED}/box", f"/cam0/{PRED}_2/box"} <= r.entities


def _blueprint_views(path: Path) -> dict[str, tuple[str, str]]:
    """The blueprint's views read back from the .rrd: display name -> (class, origin)."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    table = reader.stream(store=reader.blueprints()[0]).collect().reader("blueprint")
    table = table.to_arrow_table()

    def last(col: str) -> str | None:
        if col not in table.column_names:
            return None
        vals = [v for v in table.column(col).to_pylist() if v is not None]
        return str(vals[-1][0]) if vals else None

    views = {c.split(":", 1)[0] for c in table.column_names if c.startswith("/view/")}
    out = {}
    for v in views:
        name = last(f"{v}:ViewBlueprint:display_name")
        if name is not None:
            cls = last(f"{v}:ViewBlueprint:class_identifier") or ""
            out[name] = (cls, last(f"{v}:ViewBlueprint:space_origin") or "")
    return out


def test_orientation_panel_says_not_predicted(rrd: Rrd, tmp_path: Path) -> None:
    """The fixture's variant (stereo3d) predicts no orientation: its panel says so, in words."""
    text = rrd.static_value("/info/orientation:TextDocument:text")[0]
    assert "not predicted by this variant" in text and "stereo3d" in text
    out = tmp_path / "again.rrd"  # the fixture's file is read by the Rrd; its blueprint here
    s = write_sequence(tmp_path, 3)
    assert main(["view", str(s.path), "--pred", str(s.pred), "--save", str(out)]) == 0
    views = _blueprint_views(out)
    assert views["orientation: not predicted"] == ("TextDocument", "info/orientation")
    assert not any(origin.startswith("metrics/orient") for _, origin in views.values())
    assert "orientation error (deg)" not in views


def test_orientation_panel_plots_a_variant_with_orientation(tmp_path: Path) -> None:
    s = write_sequence(tmp_path, 3)
    from inspector.recording import SequenceWriter

    oriented = tmp_path / "seq.pred-oriented.mcap"
    with SequenceReader(s.pred) as r:
        meta = {**r.metadata["prediction"], "model": "oriented", "variant": "stereo6d-quat"}
        with SequenceWriter(
            oriented, kind="predictions", metadata={"prediction": meta}, sequence_id=s.sequence_id
        ) as w:
            for ts, rec in r.json_messages("/pred/frame"):
                q = {"q_cam0_tip_xyzw": [0.0, 0.0, 0.0, 1.0]}
                dets = [{**d, **q} for d in rec["detections"]]
                w.write_json("/pred/frame", ts, {**rec, **q, "detections": dets})
    out = tmp_path / "o.rrd"
    assert main(["view", str(s.path), "--pred", str(oriented), "--save", str(out)]) == 0
    views = _blueprint_views(out)
    assert views["orientation error (deg)"] == ("TimeSeries", "metrics/orient_err_deg")
    assert "orientation: not predicted" not in views
    assert "/info/orientation" not in Rrd(out).entities
