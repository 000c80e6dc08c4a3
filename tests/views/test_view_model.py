"""The view with files made by the real model code: `inspector predict` and `inspector audit`.

The checkpoint is an untrained (randomly initialised) SSD-AF-Stereo3D: what matters here is the
file layout and the geometry, not the accuracy.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from inspector.cli import main
from inspector.recording import SequenceReader

from .conftest import SyntheticSequence
from .rrd import Rrd, as_array


@pytest.fixture(scope="module")
def model_files(
    synthetic_sequence: SyntheticSequence, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Path]:
    from model.checkpoint import save_checkpoint
    from model.variants import ModelConfig, build

    d = tmp_path_factory.mktemp("model_files")
    torch.manual_seed(0)
    parts = build(ModelConfig("stereo3d"))
    parts.model.eval()
    ckpt = d / "random-stereo3d.pt"
    save_checkpoint(ckpt, parts)
    pred = d / "seq.pred-random-stereo3d.mcap"
    s = synthetic_sequence
    assert (
        main(["predict", str(s.path), "--ckpt", str(ckpt), "-o", str(pred), "--threads", "1"]) == 0
    )
    audit = d / "seq.audit-random.mcap"
    args = ["audit", str(s.path), "--ckpt", str(ckpt), "--frames", "2:4", "--steps", "4"]
    args += ["--max-steps", "4", "--every-frame"]  # heatmaps whether markers show or not
    assert main([*args, "--targets", "score", "--threads", "1", "-o", str(audit)]) == 0
    return {"ckpt": ckpt, "pred": pred, "audit": audit}


@pytest.mark.slow
def test_view_with_real_predictions_and_audit(
    synthetic_sequence: SyntheticSequence, model_files: dict[str, Path], tmp_path: Path
) -> None:
    s = synthetic_sequence
    out = tmp_path / "model.rrd"
    args = [
        "view",
        str(s.path),
        "--pred",
        str(model_files["pred"]),
        "--audit",
        str(model_files["audit"]),
    ]
    assert main([*args, "--save", str(out)]) == 0
    r = Rrd(out)
    key = "pred_random_stereo3d"
    assert {
        f"/cam0/{key}/box",
        f"/world/cam0/{key}/tip",
        f"/cam0/debug/{key}/candidates",
    } <= r.entities
    # The model's own 3D tip (tip_cam0_xyz) is where the view puts the predicted tip.
    with SequenceReader(model_files["pred"]) as pr:
        recs = {rec["frame_index"]: rec for _, rec in pr.json_messages("/pred/frame")}
    tips = r.rows(f"/world/cam0/{key}/tip:Points3D:positions")
    for i, rec in recs.items():
        if rec["tip_cam0_xyz"] is not None:
            np.testing.assert_allclose(
                as_array(tips[i])[0], rec["tip_cam0_xyz"], rtol=1e-5, atol=1e-6
            )
    # Matched default boxes come from the model's own anchors and matcher.
    anchors = r.rows(f"/cam0/debug/{key}/matched_anchors:Boxes2D:half_sizes")
    assert anchors and all(len(v) >= 1 for v in anchors.values())
    # The audit's heatmaps sit under the fisheye images at the audited frames.
    assert sorted(r.rows("/cam0/ig/score:EncodedImage:blob")) == [2, 3]
    assert "/audit/verdict" in r.entities and "/audit/frame" in r.entities


def test_audit_of_another_sequence(
    synthetic_sequence: SyntheticSequence,
    model_files: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    from .conftest import write_sequence

    other = write_sequence(tmp_path, 3)
    assert (
        main(
            [
                "view",
                str(other.path),
                "--audit",
                str(model_files["audit"]),
                "--save",
                str(tmp_path / "x.rrd"),
            ]
        )
        == 2
    )
    assert "audit of another recording" in capsys.readouterr().err
