"""`inspector serve --audit` driven from real headless Chromium: the IG panel and its heatmap."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from inspector.cli import main
from inspector.views.net import free_port


def _wait_changed(page, image_of, label: str, before: np.ndarray, min_diff: float) -> np.ndarray:  # noqa: ANN001
    for _ in range(75):
        after = image_of(page, label)
        if after.shape == before.shape and np.abs(after.astype(int) - before).mean() > min_diff:
            return after
        page.wait_for_timeout(200)
    raise AssertionError(f"the {label} image did not change")


@pytest.mark.browser
def test_serve_audit_panel_and_heatmap(
    audit_fixture, audit_file, browser, inspector_server, image_of
) -> None:  # noqa: ANN001
    server = inspector_server(
        ["serve", str(audit_fixture.seq), "--audit", str(audit_file), "--port", str(free_port())]
    )
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 1400})
        page.goto(server.url)
        page.get_by_text(re.compile(r"frame 0 / 3")).first.wait_for(timeout=30_000)
        # The panel: its folder, its controls, its plot of the marker share.
        page.get_by_text("Integrated gradients", exact=True).first.wait_for(timeout=10_000)
        assert page.get_by_text("frame 0: not audited").count() == 1
        assert page.get_by_text(re.compile(r"3 frames audited")).count() == 1
        assert page.get_by_text("marker share (pooled over cameras)").count() >= 1
        # Frame 1 is audited: its shares replace the "not audited" text.
        slider = page.locator("[role=slider]").first
        slider.focus()
        slider.press("ArrowRight")
        page.get_by_text(re.compile(r"frame 1 / 3")).first.wait_for(timeout=20_000)
        page.get_by_text(re.compile(r"frame 1 · anchor \d+")).first.wait_for(timeout=20_000)
        page.wait_for_timeout(500)  # the image may arrive just after the text
        with_heat = image_of(page, "cam0 (fisheye)").astype(int)
        # Heatmap off: the same frame's image without the blended colours.
        page.get_by_label("heatmap").first.click()
        without = _wait_changed(page, image_of, "cam0 (fisheye)", with_heat, 0.5).astype(int)
        diff = np.abs(with_heat - without).max(axis=2)
        assert (diff > 40).mean() > 0.001, "the heatmap barely changed the image"
        # The heatmap is a diverging colour map over a mono image: it adds chroma.
        chroma = lambda im: im.max(axis=2) - im.min(axis=2)  # noqa: E731
        assert chroma(with_heat).mean() > chroma(without).mean() + 0.5
        page.close()
    finally:
        assert server.stop() == 0


def test_serve_refuses_an_audit_of_another_sequence(
    audit_fixture, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:  # noqa: ANN001
    from inspector.recording import SequenceWriter

    other = tmp_path / "other.audit-x.mcap"
    meta = {"audit": {"sequence_id": "not-this-one"}}
    with SequenceWriter(other, kind="audit", metadata=meta, sequence_id="f" * 32):
        pass
    code = main(["serve", str(audit_fixture.seq), "--audit", str(other), "--port", "0"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "audit is of sequence" in err and str(other) in err


def test_serve_missing_audit_file(audit_fixture, tmp_path: Path, capsys) -> None:  # noqa: ANN001
    missing = tmp_path / "nope.audit-x.mcap"
    assert main(["serve", str(audit_fixture.seq), "--audit", str(missing), "--port", "0"]) == 2
    assert f"{missing}: no such file" in capsys.readouterr().err
