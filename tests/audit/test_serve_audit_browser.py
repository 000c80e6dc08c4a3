"""`inspector serve --audit` driven from real headless Chromium: the audit panel, its heatmap, the
painted-out markers and the file's strings shown as text."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from inspector.cli import main
from inspector.views.net import free_port


def _wait_changed(page, image_of, label: str, before: np.ndarray, min_diff: float) -> np.ndarray:
    for _ in range(75):
        after = image_of(page, label)
        if after.shape == before.shape and np.abs(after.astype(int) - before).mean() > min_diff:
            return after
        page.wait_for_timeout(200)
    raise AssertionError(f"the {label} image did not change")


def test_serve_refuses_an_audit_of_another_sequence(
    audit_fixture, audit_file, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["serve", str(audit_fixture.seq_never), "--audit", str(audit_file), "--port", "0"])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "audit of another recording" in err and str(audit_file) in err


def test_serve_missing_audit_file(audit_fixture, tmp_path: Path, capsys) -> None:
    missing = tmp_path / "nope.audit-x.mcap"
    assert main(["serve", str(audit_fixture.seq), "--audit", str(missing), "--port", "0"]) == 2
    assert f"{missing}: no such file" in capsys.readouterr().err


def _hostile_copy(src: Path, dst: Path) -> None:
    """``src`` rewritten with markup in its metadata, its verdict's reason and target names."""
    from inspector.audit.io import (
        AUDIT_FRAME_SCHEMA,
        AUDIT_MAPS_SCHEMA,
        META_AUDIT,
        META_AUDIT_RESULT,
        TOPIC_AUDIT_FRAME,
        TOPIC_AUDIT_MAPS,
    )
    from inspector.recording import SequenceReader, SequenceWriter

    def evil(tag: str) -> str:
        return (
            f"{tag}` <iframe srcdoc=\"<script>parent.__pwned='{tag}'</script>\"></iframe> "
            f"<img src=x onerror=\"window.__pwned='{tag}'\"> <style>button{{display:none}}</style>"
        )

    rename = {}
    with SequenceReader(src) as r:
        meta = dict(r.metadata)
        audit = dict(meta[META_AUDIT])
        audit["checkpoint"] = evil("CKPT")
        audit["baseline"] = evil("BASE")
        rename = {t: evil(f"TARGET{k}") for k, t in enumerate(audit.get("targets", []))}
        audit["targets"] = [rename[t] for t in audit.get("targets", [])]
        result = dict(meta[META_AUDIT_RESULT])
        result["reason"] = evil("REASON")
        with SequenceWriter(
            dst,
            kind="audit",
            sequence_id=r.sequence_id,
            metadata={META_AUDIT: audit, META_AUDIT_RESULT: result},
        ) as w:
            for ts, obj in r.json_messages(TOPIC_AUDIT_FRAME):
                for t in obj["targets"]:
                    t["name"] = rename.get(t["name"], t["name"])
                w.write_json(TOPIC_AUDIT_FRAME, ts, obj, schema=AUDIT_FRAME_SCHEMA)
            for ts, obj in r.json_messages(TOPIC_AUDIT_MAPS):
                for e in obj["maps"]:
                    e["target"] = rename.get(e["target"], e["target"])
                w.write_json(TOPIC_AUDIT_MAPS, ts, obj, schema=AUDIT_MAPS_SCHEMA)


@pytest.mark.browser
def test_serve_audit_panel_strings_as_text_heatmap_and_painted_out_markers(
    audit_fixture, audit_file, tmp_path: Path, browser, inspector_server, image_of
) -> None:
    """One server, one page (each costs seconds of a loaded machine): an audit file whose
    strings carry markup is shown as text; the panel's verdict, effect and frame table; the
    heatmap and the painted-out markers toggle the image."""
    hostile = tmp_path / "seq.audit-evil.mcap"
    _hostile_copy(audit_file, hostile)
    server = inspector_server(
        ["serve", str(audit_fixture.seq), "--audit", str(hostile), "--port", str(free_port())]
    )
    try:
        page = browser.new_page(viewport={"width": 1400, "height": 1400})
        page.goto(server.url)
        page.get_by_text(re.compile(r"frame 0 / 5")).first.wait_for(timeout=30_000)
        # The panel: its folder, the verdict in words, the effect against its null.
        page.get_by_text("Marker audit", exact=True).first.wait_for(timeout=10_000)
        page.get_by_text("not enough visible markers", exact=False).first.wait_for(timeout=10_000)
        assert page.get_by_text(re.compile(r"4 frames audited")).count() == 1
        assert page.get_by_text("markers painted out vs the null", exact=False).count() >= 1
        # The file's strings, markup and all, as text.
        page.get_by_text(re.compile(r"CKPT` <iframe srcdoc=.*BASE` <iframe")).first.wait_for()
        # frame 0 is audited: its table of targets
        page.get_by_text(re.compile(r"frame 0 · anchor \d+")).first.wait_for(timeout=20_000)
        assert page.locator("td", has_text="TARGET0` <iframe").count() == 1
        assert page.get_by_text(re.compile(r"REASON` <iframe")).count() >= 1
        assert page.get_by_text(re.compile(r"TARGET1` <iframe")).count() >= 1  # dropdown, plot
        assert page.evaluate("() => window.__pwned === undefined")
        assert page.locator("iframe").count() == 0
        assert page.url.rstrip("/") == server.url.rstrip("/")
        assert page.get_by_role("button", name="play ▶").is_visible()
        page.wait_for_timeout(500)  # the image may arrive just after the text
        with_heat = image_of(page, "cam0 (fisheye)").astype(int)
        # Heatmap off: the same frame's image without the blended colours.
        page.get_by_label("heatmap").first.click()
        without = _wait_changed(page, image_of, "cam0 (fisheye)", with_heat, 0.5).astype(int)
        diff = np.abs(with_heat - without).max(axis=2)
        assert (diff > 40).mean() > 0.001, "the heatmap barely changed the image"
        chroma = lambda im: im.max(axis=2) - im.min(axis=2)  # noqa: E731
        assert chroma(with_heat).mean() > chroma(without).mean() + 0.5
        # Markers painted out: the bright markers leave the image.
        page.get_by_label("markers painted out").first.click()
        painted = _wait_changed(page, image_of, "cam0 (fisheye)", without, 0.01).astype(int)
        assert painted.max() < without.max() or (painted >= 250).sum() < (without >= 250).sum()
        assert page.evaluate("() => window.__pwned === undefined")  # nor after the redraws
        page.close()
    finally:
        assert server.stop() == 0
