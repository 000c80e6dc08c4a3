"""`inspector import-hot3d`: a HOT3D-Clips clip (built in the test from the real calibrations and
simulated images) → labelled recording → `view` .rrd read back → `score`; bad clips exit 2."""

from __future__ import annotations

import json
import shutil
import tarfile
from pathlib import Path

import numpy as np
import pytest

from inspector.cli import main
from inspector.geometry import Fisheye624Camera, se3_apply
from inspector.geometry.conventions import T_from_list
from inspector.labelling.cube import CUBE_EDGES, cube_from_box
from inspector.labelling.glb import glb_bounding_box
from inspector.recording import SequenceReader

from ..views.rrd import Rrd, as_array
from .hot3d_fixture import OBJECT_BOX, OBJECT_ID, Clip, write_clip

NOT_VISIBLE = (4, 5)
UNANNOTATED = (8,)
FRAMES = 12
CKPT = Path(__file__).resolve().parents[2] / "model" / "weights" / "ssdaf-stereo3d.pt"


@pytest.fixture(scope="module")
def aria(tmp_path_factory: pytest.TempPathFactory) -> tuple[Clip, Path]:
    d = tmp_path_factory.mktemp("hot3d")
    clip = write_clip(d, "aria", frames=FRAMES, not_visible=NOT_VISIBLE, unannotated=UNANNOTATED)
    out = d / "clip.mcap"
    argv = ["import-hot3d", str(clip.path), "--object", str(OBJECT_ID), "-o", str(out)]
    assert main([*argv, "--no-progress"]) == 0
    return clip, out


@pytest.fixture(scope="module")
def labels(aria: tuple[Clip, Path]) -> dict[int, dict]:
    with SequenceReader(aria[1]) as r:
        return {rec["frame_index"]: rec for _, rec in r.json_messages("/labels")}


def test_glb_box_goes_through_the_node_transforms(aria: tuple[Clip, Path]) -> None:
    clip, _ = aria
    lo, hi = glb_bounding_box(clip.models / f"obj_{OBJECT_ID:06d}.glb")
    np.testing.assert_allclose(lo, OBJECT_BOX[0], atol=1e-7)
    np.testing.assert_allclose(hi, OBJECT_BOX[1], atol=1e-7)


def test_every_frame_is_labelled_from_the_object(
    aria: tuple[Clip, Path], labels: dict[int, dict]
) -> None:
    clip, out = aria
    cube = cube_from_box(*OBJECT_BOX)
    with SequenceReader(out) as r:
        assert (r.kind, r.format_version, r.num_frames) == ("labelled", "1.2", FRAMES)
        assert (r.rig.cam0, r.rig.cam1) == (clip.rig.cam0, clip.rig.cam1)
        assert r.rig.models == ("fisheye624", "fisheye624")
        # The extrinsics went through the clip's quaternions: equal to rounding.
        np.testing.assert_allclose(r.rig.T_cam0_cam1, clip.rig.T_cam0_cam1, atol=1e-12)
        np.testing.assert_array_equal(r.timestamps_ns, clip.frame_ns)
        meta = r.metadata["labelling"]
        np.testing.assert_allclose(meta["hand_cube_tip"], cube, atol=1e-7)
        np.testing.assert_allclose(np.reshape(meta["T_headset_cam0"], (4, 4)), clip.T_device_cam0)
        assert r.metadata["session"]["object_id"] == OBJECT_ID
        t_obj, _ = r.poses("/vicon/controller")
        assert len(t_obj) == FRAMES - len(UNANNOTATED)
    assert sorted(labels) == list(range(FRAMES))  # flagged, not dropped
    for i, rec in labels.items():
        want = ["not_visible"] if i in NOT_VISIBLE else ["vicon_lost"] if i in UNANNOTATED else []
        assert rec["reasons"] == want and rec["kept"] == (not want), i
        if i in UNANNOTATED:
            assert rec.get("visibility") is None  # absent: the clip does not annotate it
            continue
        assert rec["visibility"][0] == (0.0 if i in NOT_VISIBLE else pytest.approx(0.8, abs=0.75))
        T = T_from_list(rec["T_cam0_tip"])
        np.testing.assert_allclose(T, clip.T_cam0_tip[i], atol=1e-9)
        # cube_uv: the object's box through the Fisheye624 model, corner by corner.
        uv, ok = clip.rig.cam0.project(se3_apply(T, cube))
        got = rec["cams"][0]["cube_uv"]
        for k in range(8):
            if ok[k]:
                np.testing.assert_allclose(got[k], uv[k], atol=1e-9)
        assert rec["cams"][0]["cube_valid"] == ok.tolist()


def test_view_rrd_draws_the_object_box_as_fisheye624_curves(
    aria: tuple[Clip, Path], labels: dict[int, dict], tmp_path: Path
) -> None:
    clip, out = aria
    rrd_path = tmp_path / "clip.rrd"
    assert main(["view", str(out), "--save", str(rrd_path)]) == 0
    rrd = Rrd(rrd_path)
    cam0: Fisheye624Camera = clip.rig.cam0
    cube = cube_from_box(*OBJECT_BOX)
    corners_rows = rrd.rows("/cam0/gt/cube_corners:Points2D:positions")
    strips_rows = rrd.rows("/cam0/gt/cube:LineStrips2D:strips")
    assert sorted(corners_rows) == list(range(FRAMES))
    checked = 0
    for i, rec in labels.items():
        T = T_from_list(rec["T_cam0_tip"])
        corners = se3_apply(T, cube)
        uv, ok = cam0.project(corners)
        np.testing.assert_allclose(as_array(corners_rows[i]), uv[ok], atol=1e-3)
        if not ok.all() or not cam0.in_image(uv).all():
            continue
        logged = [as_array(s) for s in strips_rows[i]]
        assert len(logged) == 12 and all(len(s) >= 16 for s in logged)
        ends = {
            tuple(np.round(uv[a], 3)) + tuple(np.round(uv[b], 3)): (a, b) for a, b in CUBE_EDGES
        }
        for s in logged:
            # Every sample's bearing lies in the plane of the camera centre and its 3D edge: the
            # strip is the Fisheye624 image of a straight edge (a curve), not a 2-point line.
            a, b = min(
                ends.values(),
                key=lambda e: np.linalg.norm(uv[e[0]] - s[0]) + np.linalg.norm(uv[e[1]] - s[-1]),
            )
            n = np.cross(corners[a], corners[b])
            n /= np.linalg.norm(n)
            bearings, valid = cam0.unproject(s)
            assert valid.all() and np.max(np.abs(bearings @ n)) < 2e-3
            mid = s[len(s) // 2] - s[0]
            chord = s[-1] - s[0]
            bend = abs(chord[0] * mid[1] - chord[1] * mid[0]) / max(np.linalg.norm(chord), 1e-9)
            checked += bend > 0.05
        break
    assert checked > 0  # at least one edge visibly bends
    calib = rrd.static_value("/info/calibration:TextDocument:text")
    assert "fisheye624 640x480" in str(calib) and "p=[" in str(calib)
    # The 3D cube under the tip frame is the object's box, not the paper's hand cube.
    cube3d = rrd.rows("/world/cam0/tip/hand_cube:LineStrips3D:strips")
    pts = np.concatenate([as_array(s) for s in next(iter(cube3d.values()))])
    np.testing.assert_allclose(pts.min(axis=0), OBJECT_BOX[0], atol=1e-6)
    np.testing.assert_allclose(pts.max(axis=0), OBJECT_BOX[1], atol=1e-6)


@pytest.mark.slow
def test_score_and_review_run_on_it(aria: tuple[Clip, Path], tmp_path: Path) -> None:
    from inspector.review import render
    from inspector.review.sources import RecordingSource
    from inspector.review.store import ReviewStore

    _, out = aria
    db = tmp_path / "review.sqlite"
    argv = ["score", str(out), "--ckpt", str(CKPT), "--db", str(db), "--batch-size", "4"]
    assert main(argv) == 0
    kept = FRAMES - len(NOT_VISIBLE) - len(UNANNOTATED)
    with ReviewStore(db) as store:
        rec = store.recordings()[0]
        (mid,) = {m for (m,) in store._read("SELECT id FROM models")}
        scored = {int(f) for f, *_ in store.scores(rec.id, mid)}
        assert scored == set(range(FRAMES)) - set(NOT_VISIBLE) - set(UNANNOTATED)
        assert len(scored) == kept
        items = store.items()
        src = RecordingSource(out)
        try:
            np.testing.assert_allclose(src.hand_cube_tip, cube_from_box(*OBJECT_BOX), atol=1e-7)
            if items:
                over0, over1, legend = render.frame_overlays(
                    store, src, items[0], items[0].frame_start
                )
                assert over0.shape == (480, 640, 3) and "ground truth" in legend
        finally:
            src.close()


@pytest.mark.slow
def test_predict_audit_and_serve_run_on_it(aria: tuple[Clip, Path], tmp_path: Path) -> None:
    from inspector.audit.io import AuditReader
    from inspector.views.source import SequenceSource
    from inspector.views.viser_app import ViserApp

    _, out = aria
    pred = tmp_path / "clip.pred-x.mcap"
    assert main(["predict", str(out), "--ckpt", str(CKPT), "-o", str(pred)]) == 0
    with SequenceReader(pred) as r:
        assert len(list(r.json_messages("/pred/frame"))) == FRAMES
    audit = tmp_path / "clip.audit-x.mcap"
    argv = ["audit", str(out), "--ckpt", str(CKPT), "-o", str(audit), "--frames", "0:1"]
    assert main([*argv, "--steps", "8", "--targets", "score", "--threads", "1"]) == 0
    with AuditReader(audit) as a:
        (rec,) = a.records
        # HOT3D has no marker positions: nothing to test, and the record says why.
        assert rec.num_visible_markers == 0
        assert rec.counterfactual.status == "no visible marker"
        assert a.result is not None and a.result.verdict == "not enough visible markers"
    with SequenceReader(out) as seq, SequenceReader(pred) as p:
        app = ViserApp(SequenceSource(seq, [p]), port=0)
        try:
            app.request(3)
            assert app.wait_rendered(3, timeout_s=60)
            scene = app.last_scene
            assert scene is not None and scene.gt is not None and scene.gt[0].cube is not None
            np.testing.assert_allclose(app.corners_tip, cube_from_box(*OBJECT_BOX), atol=1e-7)
        finally:
            app.stop()


def _folder(aria: tuple[Clip, Path], tmp_path: Path) -> Path:
    """The fixture's clip extracted to a folder (a clip may be given either way)."""
    d = tmp_path / "clip-000001"
    with tarfile.open(aria[0].path) as tar:
        tar.extractall(d, filter="data")
    return d


def _run(capsys, *args: str) -> str:
    assert main(list(args)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_bad_clips_are_one_line_errors(aria, tmp_path: Path, capsys) -> None:
    clip, _ = aria
    out = tmp_path / "o.mcap"
    models = ["--models", str(clip.models)]
    d = _folder(aria, tmp_path)
    # An extracted folder imports like the tar.
    assert main(["import-hot3d", str(d), "--object", "7", "-o", str(out), *models]) == 0
    capsys.readouterr()
    err = _run(capsys, "import-hot3d", str(d), "--object", "99", "-o", str(out), *models)
    assert "object 99 is not annotated in this clip (objects: 3, 7)" in err
    err = _run(capsys, "import-hot3d", str(clip.path), "--object", "3", "-o", str(out))
    assert "no object model obj_000003.glb" in err and "--models" in err
    info = d / "000000.info.json"
    before = info.read_bytes()
    err = _run(capsys, "import-hot3d", str(d), "--object", "7", "-o", str(info), *models)
    assert "the output would overwrite an input" in err and info.read_bytes() == before
    (d / "000003.image_1201-2.jpg").unlink()
    err = _run(capsys, "import-hot3d", str(d), "--object", "7", "-o", str(out), *models)
    assert "frame 000003 has no 000003.image_1201-2.jpg (stream 1201-2 (cam1))" in err
    shutil.rmtree(d)
    d = _folder(aria, tmp_path)
    cams = json.loads((d / "000000.cameras.json").read_text())
    cams["1201-2"]["calibration"]["projection_params"].pop()
    (d / "000000.cameras.json").write_text(json.dumps(cams))
    err = _run(capsys, "import-hot3d", str(d), "--object", "7", "-o", str(out), *models)
    assert "1201-2.calibration.projection_params" in err and "has 16 parameters" in err
    assert "got 15" in err
    shutil.rmtree(d)
    d = _folder(aria, tmp_path)
    objs = json.loads((d / "000002.objects.json").read_text())
    q = objs["7"][0]["T_world_from_object"]["quaternion_wxyz"]
    objs["7"][0]["T_world_from_object"]["quaternion_wxyz"] = [2 * v for v in q]
    (d / "000002.objects.json").write_text(json.dumps(objs))
    err = _run(capsys, "import-hot3d", str(d), "--object", "7", "-o", str(out), *models)
    assert "norm 2: expected a unit quaternion" in err and "000002.objects.json.7" in err
    for p in d.glob("*.objects.json"):
        p.unlink()
    err = _run(capsys, "import-hot3d", str(d), "--object", "7", "-o", str(out), *models)
    assert "object poses are withheld in HOT3D's test clips" in err
    err = _run(capsys, "import-hot3d", str(tmp_path / "nope.tar"), "--object", "7", "-o", str(out))
    assert "clip not found" in err
    assert not out.exists() or out.stat().st_size > 0
    assert not list(tmp_path.glob(".o.mcap.*"))


@pytest.mark.slow
def test_quest3_clip(tmp_path: Path) -> None:
    clip = write_clip(tmp_path, "quest3", frames=2, as_tar=False, seed=5)
    out = tmp_path / "q.mcap"
    assert main(["import-hot3d", str(clip.path), "--object", "7", "-o", str(out)]) == 0
    with SequenceReader(out) as r:
        assert (r.rig.cam0, r.rig.cam1) == (clip.rig.cam0, clip.rig.cam1)
        assert r.rig.cam0.size == (1280, 1024)
        labs = [rec for _, rec in r.json_messages("/labels")]
        assert len(labs) == 2 and r.frame(1).image0.shape == (1024, 1280)
    for i, rec in enumerate(labs):
        np.testing.assert_allclose(T_from_list(rec["T_cam0_tip"]), clip.T_cam0_tip[i], atol=1e-9)


def test_glb_and_flag_frames_units(tmp_path: Path) -> None:
    from inspector.errors import InputError
    from inspector.labelling.cleaning import clean_frames, flag_frames, tracking_timeline

    bad = tmp_path / "x.glb"
    bad.write_bytes(b"not a model at all, just bytes")
    with pytest.raises(InputError, match="not a binary glTF"):
        glb_bounding_box(bad)
    t = np.arange(10, dtype=np.int64) * 1000
    c = clean_frames(t, np.full(10, 0.5), [tracking_timeline(t)], reinit_frames=0)
    mask = np.zeros(10, bool)
    mask[[2, 3]] = True
    f = flag_frames(c, "not_visible", mask)
    assert f.reasons[2] == ["not_visible"] and not f.kept[2] and f.kept[4]
    assert f.counts()["not_visible"] == 2 and f.counts()["kept"] == 8
    with pytest.raises(ValueError, match="reason"):
        flag_frames(c, "blurry", mask)
