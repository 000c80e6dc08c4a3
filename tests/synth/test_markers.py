"""Markers as the paper describes them: ~2.5 px wide at 320x240, bright, occludable, and the
--markers modes (as-captured, always, never) on the same frame."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from inspector.cli import main
from inspector.errors import InputError
from inspector.recording import SequenceReader
from inspector.synth import SequenceSimulator, SynthConfig
from inspector.synth.render import OBJ_MARKER

CFG = SynthConfig(
    user=17,
    pattern="wrist_twists",
    controller="v3",
    frames=40,
    seed=3,
    size=(320, 240),
    lighting="dim",
    handeye_views=3,
)


@pytest.fixture(scope="module")
def sims() -> dict[str, SequenceSimulator]:
    return {
        m: SequenceSimulator(replace(CFG, markers=m)) for m in ("as-captured", "always", "never")
    }


def test_modes_differ_only_at_the_markers(sims):
    i = 12
    cap = sims["as-captured"].render_frame(i, with_mask=True)
    always = sims["always"].render_frame(i, with_mask=True)
    never = sims["never"].render_frame(i, with_mask=True)
    # Each frame renders the same on its own, whatever was rendered before it.
    again = sims["as-captured"].render_frame(i)
    assert np.array_equal(again.image0, cap.image0) and np.array_equal(again.image1, cap.image1)
    # never: no marker pixel, no visible marker; identical away from where markers were drawn.
    assert not (never.mask0 == OBJ_MARKER).any()
    assert not any(m["visible0"] or m["visible1"] for m in never.truth["markers"])
    lit = cap.image0.astype(int) != never.image0.astype(int)
    yy, xx = np.mgrid[0:240, 0:320]
    near = np.zeros((240, 320), bool)
    for m in cap.truth["markers"]:
        near |= (xx - m["uv0"][0]) ** 2 + (yy - m["uv0"][1]) ** 2 <= 5.0**2
    assert lit.any() and (lit <= near).all()  # within 5 px of a marker's centre
    assert (always.mask0 == OBJ_MARKER).any()
    # The override on one simulator is the other mode's frame, pixel for pixel.
    assert np.array_equal(sims["as-captured"].render_frame(i, markers="never").image0, never.image0)
    # always: every marker in front of the camera and in the image is visible.
    for m in always.truth["markers"]:
        u, v = m["uv0"]
        if 2 <= u < 318 and 2 <= v < 238:  # away from the border
            assert m["visible0"]
        elif not (-0.5 <= u < 319.5 and -0.5 <= v < 239.5):
            assert not m["visible0"]
    n_cap = sum(m["visible0"] for m in cap.truth["markers"])
    n_all = sum(m["visible0"] for m in always.truth["markers"])
    assert n_all >= n_cap and n_all >= 1


def test_markers_are_small_bright_blobs(sims):
    sim = sims["always"]
    widths, peaks, contrast = [], [], []
    for i in range(0, 40, 4):
        fr = sim.render_frame(i, with_mask=True)
        never = sims["never"].render_frame(i)
        z = np.linalg.norm(np.asarray(fr.truth["T_cam0_tip"]).reshape(4, 4)[:3, 3])
        for m in fr.truth["markers"]:
            if not m["visible0"] or m["visible_fraction0"] < 0.99:
                continue
            u, v = (int(round(c)) for c in m["uv0"])
            if not (3 <= u < 317 and 3 <= v < 237):
                continue
            win = fr.image0[v - 3 : v + 4, u - 3 : u + 4].astype(int)
            base = never.image0[v - 3 : v + 4, u - 3 : u + 4].astype(int)
            d = win - base
            # width at half maximum of the marker's own light, through its centre row
            row = d[3]
            widths.append((row >= row.max() / 2).sum() * 0.45 / z)  # normalised to 45 cm
            peaks.append(win.max())
            contrast.append(d.max())
    assert len(widths) >= 5
    # ≈2.5 px wide at 45 cm in the 320x240 images (paper §3.2), bright: the core clips.
    assert 1.5 <= np.median(widths) <= 4.0, widths
    assert np.median(peaks) >= 250 and np.median(contrast) >= 100, (peaks, contrast)


def test_cli_option_and_bad_mode(tmp_path, capsys):
    out = tmp_path / "never.mcap"
    args = ["synth", str(out), "--user", "17", "--pattern", "wrist_twists", "--controller", "v3"]
    args += ["--frames", "3", "--size", "320x240", "--handeye-views", "3", "--no-progress"]
    assert main([*args, "--markers", "never"]) == 0
    assert "frames with visible markers: 0" in capsys.readouterr().out
    with SequenceReader(out) as r:
        assert r.metadata["session"]["markers"] == "never"
    with pytest.raises(SystemExit):
        main([*args, "--markers", "sometimes"])
    with pytest.raises(InputError, match="markers 'sometimes'"):
        replace(CFG, markers="sometimes").validate()


def test_marker_mode_enters_the_sequence_id_only_when_not_default():
    base = SequenceSimulator(replace(CFG, frames=0)).sequence_id
    same = SequenceSimulator(replace(CFG, frames=0, markers="as-captured")).sequence_id
    never = SequenceSimulator(replace(CFG, frames=0, markers="never")).sequence_id
    assert base == same and never != base
