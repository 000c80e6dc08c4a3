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
