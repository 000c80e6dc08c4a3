"""`inspector view --db`: the review database's label-error probability as a Rerun series."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from inspector.cli import main
from inspector.review.store import ReviewStore

from .recordings import write_labelled


def test_view_shows_the_label_error_probability(tmp_path: Path) -> None:
    rec = tmp_path / "seq.mcap"
    write_labelled(rec, 20, label_offsets_m={9: 0.08})
    db = tmp_path / "review.sqlite"
    assert main(["score", str(rec), "--no-model", "--db", str(db)]) == 0
    with ReviewStore(db) as s:
        stored = s.evidence(s.recordings()[0].id)
    assert stored is not None
    out = tmp_path / "view.rrd"
    assert main(["view", str(rec), "--db", str(db), "--save", str(out)]) == 0
    from rerun.chunk import RrdReader

    table = RrdReader(out).stream().collect().reader("frame").to_arrow_table()
    col = "/metrics/label_error/probability:Scalars:scalars"
    rows = {
        f: v
        for f, v in zip(
            table.column("frame").to_pylist(), table.column(col).to_pylist(), strict=True
        )
        if v is not None
    }
    assert sorted(rows) == list(range(20))
    got = np.array([float(np.asarray(rows[f], np.float64).reshape(-1)[0]) for f in range(20)])
    assert np.allclose(got, stored.probability, atol=1e-9)
    assert int(np.argmax(got)) == 9  # the planted fault stands out


def test_view_refuses_a_database_of_other_sequences(tmp_path: Path, capsys) -> None:
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    write_labelled(a, 8)
    write_labelled(b, 8)
    db = tmp_path / "review.sqlite"
    assert main(["score", str(a), "--no-model", "--db", str(db)]) == 0
    capsys.readouterr()
    assert main(["view", str(b), "--db", str(db), "--save", str(tmp_path / "v.rrd")]) == 2
    err = capsys.readouterr().err
    assert "was not scored in this review database" in err and err.count("\n") == 1
    assert not (tmp_path / "v.rrd").exists()


@pytest.mark.parametrize("missing", ["db"])
def test_view_with_a_missing_database_is_one_line(tmp_path: Path, capsys, missing: str) -> None:
    rec = tmp_path / "seq.mcap"
    write_labelled(rec, 4)
    assert (
        main(
            [
                "view",
                str(rec),
                "--db",
                str(tmp_path / "no.sqlite"),
                "--save",
                str(tmp_path / "v.rrd"),
            ]
        )
        == 2
    )
    assert capsys.readouterr().err.count("\n") == 1


@pytest.mark.browser
def test_serve_panel_draws_the_probability(tmp_path: Path, browser) -> None:
    import viser

    from inspector.views.label_error_viser import LabelErrorPanel

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        frames = np.arange(30)
        p = np.clip(np.exp(-0.5 * ((frames - 12) / 2.0) ** 2), 0, 1)
        panel = LabelErrorPanel(server, frames, p)
        assert np.allclose(panel.plot.data[1], p) and np.allclose(panel.plot.data[0], frames)
        page = browser.new_page(viewport={"width": 1200, "height": 900})
        page.goto(f"http://127.0.0.1:{server.get_port()}")
        page.get_by_text("Label errors").first.wait_for(timeout=15000)
        page.get_by_text("5 at 0.5 or more", exact=False).first.wait_for(timeout=15000)
        page.locator(".uplot").first.wait_for(timeout=15000)
        page.close()
    finally:
        server.stop()
