from __future__ import annotations

import json

import numpy as np
import pytest

from inspector.audit.io import AuditReader
from inspector.audit.share import region_mask
from inspector.cli import main
from inspector.geometry.lift import scale_pixels

from .conftest import HIDDEN_FRAME, NUM_FRAMES


def test_audit_file_contents(audit_file, audit_fixture):
    with AuditReader(audit_file) as r:
        assert r.sequence_id == audit_fixture.sequence_id
        assert r.meta["sequence_id"] == audit_fixture.sequence_id
        assert r.meta["checkpoint"] == str(audit_fixture.ckpt_stereo)
        assert len(r.meta["checkpoint_sha256"]) == 64
        assert r.meta["variant"] == "stereo3d" and r.meta["controller_version"] == "v2"
        assert r.targets == ["score", "t_u0", "t_z1"]
        recs = r.records
        assert [x["frame_index"] for x in recs] == [1, 2, 3]
        for rec in recs:
            assert rec["settings"]["visibility"] == "truth"
            assert [t["name"] for t in rec["targets"]] == ["score", "t_u0", "t_z1"]
            maps = r.maps(rec["timestamp_ns"]).maps
            assert set(maps) == {(t, c) for t in ["score", "t_u0", "t_z1"] for c in (0, 1)}
            for t in rec["targets"]:
                # The stored maps sum (within quantisation) to the recorded attribution sum.
                total = sum(float(maps[(t["name"], c)].astype(np.float64).sum()) for c in (0, 1))
                peak = max(float(np.abs(maps[(t["name"], c)]).max()) for c in (0, 1))
                assert total == pytest.approx(
                    t["completeness"]["attribution_sum"], abs=240 * 320 * 2 * peak / 65534 + 1e-9
                )
                # The stored share is recomputed exactly from the stored markers and maps.
                share = t["share"]["all"]
                if rec["frame_index"] == HIDDEN_FRAME:
                    assert share["value"] is None and "no visible marker" in share["reason"]
                    continue
                mass = inside = area = 0.0
                for c in (0, 1):
                    ms = [m for m in rec["markers"] if m["cam"] == c and m["visible"]]
                    uv = scale_pixels(np.array([m["uv"] for m in ms]), 0.5)
                    mk = region_mask(
                        240, 320, uv, [m["radius_px"] * 0.5 for m in ms], dilate_px=3.0
                    )
                    a = np.abs(maps[(t["name"], c)].astype(np.float64))
                    mass += a.sum()
                    inside += a[mk].sum()
                    area += mk.sum()
                assert share["area_fraction"] == pytest.approx(area / (2 * 240 * 320))
                assert share["value"] == pytest.approx(
                    (inside / mass) / (area / (2 * 240 * 320)), rel=1e-3
                )
        assert recs[-1]["num_visible_markers"] == 0


def test_summary(audit_file, tmp_path, capsys):
    js = tmp_path / "s.json"
    assert main(["audit", "--summary", str(audit_file), "--json", str(js), "--threshold", "0"]) == 0
    out = capsys.readouterr().out
    assert "By sequence" in out and "By controller version" in out and "seq.mcap" in out
    data = json.loads(js.read_text())
    (row,) = data["by_sequence"]
    assert row["frames"] == 3 and row["undefined"] == 1 and row["with_share"] == 2
    assert [r["group"] for r in data["by_visibility"]] == ["0", "3+"]
    assert data["by_controller"][0]["group"] == "v2"
    assert {x["frame_index"] for x in data["worth_a_look"]} >= {1, 2}


def test_variant_without_the_field(audit_fixture, tmp_path, capsys):
    out = tmp_path / "x.audit.mcap"
    rc = main(
        [
            "audit",
            str(audit_fixture.seq),
            "--ckpt",
            str(audit_fixture.ckpt_2d),
            "--targets",
            "score,t_z0",
            "-o",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "has no field 't_z0'" in err and "2d" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_bad_inputs(audit_fixture, tmp_path, capsys):
    assert (
        main(
            [
                "audit",
                str(audit_fixture.seq),
                "--ckpt",
                str(audit_fixture.ckpt_2d),
                "--frames",
                "9:12",
                "-o",
                str(tmp_path / "a.mcap"),
            ]
        )
        == 2
    )
    assert "selects no frame" in capsys.readouterr().err
    assert (
        main(
            [
                "audit",
                str(audit_fixture.seq),
                "--ckpt",
                str(tmp_path / "none.pt"),
                "-o",
                str(tmp_path / "b.mcap"),
            ]
        )
        == 2
    )
    assert "checkpoint not found" in capsys.readouterr().err
    assert main(["audit", "--summary", str(audit_fixture.seq)]) == 2
    assert "expected an audit file" in capsys.readouterr().err
    assert NUM_FRAMES == 4
