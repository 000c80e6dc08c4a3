from __future__ import annotations

import json
import os

import numpy as np
import pytest

from inspector.audit.io import AuditReader
from inspector.audit.regions import DiskSet
from inspector.cli import main

from .conftest import AUDIT_ARGS


def test_audit_file_contents(audit_file, audit_fixture):
    with AuditReader(audit_file) as r:
        assert r.sequence_id == audit_fixture.sequence_id
        m = r.meta
        assert m.sequence_id == audit_fixture.sequence_id
        assert m.checkpoint == str(audit_fixture.ckpt_stereo) and len(m.checkpoint_sha256) == 64
        assert m.variant == "stereo3d" and m.controller_version == "v3"
        assert m.targets == ("score", "t_u0", "t_v0", "t_z0")  # the default targets
        assert (m.steps, m.max_steps, m.null_sets, m.reference) == (4, 8, 8, "sim")
        recs = r.records
        assert [x.frame_index for x in recs] == [0, 1, 2, 3]
        for rec in recs:
            assert rec.num_visible_markers > 0  # markers "always"
            cf = rec.counterfactual
            assert cf.tested and cf.region_source == "mask"
            assert set(cf.tests) == {"score", "tip_uv_px", "tip_xyz_mm"}
            assert len(cf.null_disks) == 8 and cf.inpaint_check is not None
            for t in cf.tests.values():
                assert len(t.null) == 8 and 1 / 9 <= t.p <= 1.0
            # the null sets copy the markers' disks: count and radii, per camera
            for ns in cf.null_disks:
                for s, mk in zip(ns, cf.marker_disks, strict=True):
                    assert s.cam == mk.cam and np.array_equal(s.radii_px, mk.radii_px)
            maps = r.maps(rec.timestamp_ns).maps
            assert set(maps) == {(t, c) for t in m.targets for c in (0, 1)}
            for t in rec.targets:
                assert t.steps in (4, 8) and t.share_vs_null is not None
                total = sum(float(maps[(t.name, c)].astype(np.float64).sum()) for c in (0, 1))
                peak = max(float(np.abs(maps[(t.name, c)]).max()) for c in (0, 1))
                assert total == pytest.approx(
                    t.completeness.attribution_sum, abs=240 * 320 * 2 * peak / 65534 + 1e-9
                )
        v = r.result
        assert v is not None and v.frames_audited == 4 and v.frames_tested == 4
        assert v.verdict == "not enough visible markers"  # 4 tested frames < 5


def test_audit_prints_the_verdict_and_refuses_to_overwrite_an_input(
    audit_fixture, tmp_path, capsys
):
    out = tmp_path / "a.audit.mcap"
    args = ["audit", str(audit_fixture.seq), "--ckpt", str(audit_fixture.ckpt_2d), *AUDIT_ARGS]
    assert main([*args, "--frames", "0:6", "--no-ig", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "6 frames audited" in text
    with AuditReader(out) as r:
        assert r.result is not None and r.result.verdict in text
        assert r.meta.targets == ("score", "t_u0", "t_v0")  # 2D: no t_z0
        assert all(not x.targets for x in r.records)  # --no-ig: counterfactual only
    # The output is an input (a hard link to the sequence): refused before any work.
    link = tmp_path / "link.mcap"
    os.link(audit_fixture.seq, link)
    before = audit_fixture.seq.read_bytes()
    assert main([*args, "-o", str(link)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "link.mcap" in err
    assert audit_fixture.seq.read_bytes() == before


def test_summary(audit_file, tmp_path, capsys):
    js = tmp_path / "s.json"
    assert main(["audit", "--summary", str(audit_file), "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "Verdicts" in out and "By controller version" in out and "seq.mcap" in out
    data = json.loads(js.read_text())
    (row,) = data["files"]
    assert row["frames"] == 4 and row["tested"] == 4
    assert row["verdict"] == "not enough visible markers"
    assert [r["group"] for r in data["by_controller"]] == ["v3"]
    assert len(data["worth_a_look"]) >= 1


def test_variant_without_the_field(audit_fixture, tmp_path, capsys):
    out = tmp_path / "x.audit.mcap"
    rc = main(
        ["audit", str(audit_fixture.seq), "--ckpt", str(audit_fixture.ckpt_2d),
         "--targets", "score,t_z0", "-o", str(out)]
    )  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "has no field 't_z0'" in err and "2d" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_bad_inputs(audit_fixture, tmp_path, capsys):
    seq, ck = str(audit_fixture.seq), str(audit_fixture.ckpt_2d)
    assert (
        main(["audit", seq, "--ckpt", ck, "--frames", "9:12", "-o", str(tmp_path / "a.mcap")]) == 2
    )
    assert "selects no frame" in capsys.readouterr().err
    missing = str(tmp_path / "none.pt")
    assert main(["audit", seq, "--ckpt", missing, "-o", str(tmp_path / "b.mcap")]) == 2
    assert "checkpoint not found" in capsys.readouterr().err
    assert main(["audit", "--summary", seq]) == 2
    assert "expected an audit file" in capsys.readouterr().err
    assert (
        main(["audit", seq, "--ckpt", ck, "--null-sets", "3", "-o", str(tmp_path / "c.mcap")]) == 2
    )
    assert "--null-sets 3" in capsys.readouterr().err
    assert main(["audit", seq, "--ckpt", ck, "--steps", "64", "--max-steps", "32"]) == 2
    assert "--max-steps 32" in capsys.readouterr().err


def test_an_audit_of_another_recording_or_model_is_refused(
    audit_fixture, audit_file, tmp_path, capsys
):
    seq = str(audit_fixture.seq)
    # Another recording: the marker-free twin has its own sequence id.
    code = main(
        [
            "view",
            str(audit_fixture.seq_never),
            "--audit",
            str(audit_file),
            "--save",
            str(tmp_path / "v.rrd"),
        ]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0
    assert "audit of another recording" in err and str(audit_file) in err
    assert audit_fixture.sequence_id_never in err and not (tmp_path / "v.rrd").exists()
    # Another model: predictions of the 2D checkpoint shown with an audit of the stereo one.
    pred = tmp_path / "seq.pred-2d.mcap"
    assert main(["predict", seq, "--ckpt", str(audit_fixture.ckpt_2d), "-o", str(pred)]) == 0
    capsys.readouterr()
    code = main(
        [
            "view",
            seq,
            "--pred",
            str(pred),
            "--audit",
            str(audit_file),
            "--save",
            str(tmp_path / "w.rrd"),
        ]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0
    assert "audit of another model" in err and "stereo3d.pt" in err and "2d.pt" in err


def test_disk_set_json_round_trip():
    s = DiskSet(1, np.array([[10.25, 20.5], [3.0, 4.0]]), np.array([2.5, 3.125]))
    back = DiskSet.from_json(s.to_json())
    assert back.cam == 1 and np.allclose(back.centres_uv, s.centres_uv)
    assert np.allclose(back.radii_px, s.radii_px)
