from __future__ import annotations

import csv
import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from inspector.errors import ReviewError
from inspector.review.export import MANIFEST_FORMAT, export, load_manifest
from inspector.review.store import ReviewStore

from .conftest import fill


def test_export_excludes_exactly_the_invalid_frames(store: ReviewStore, tmp_path: Path) -> None:
    fill(store, tmp_path / "a.mcap", n_items=4, stretch=3)
    fill(store, tmp_path / "b.mcap", sequence_id="seq-b", n_items=2, stretch=1)
    verdicts = {}
    for verdict in ["invalid", "valid", "invalid", "unsure", "skip"]:
        it = store.claim_next("alice", "t")
        store.decide(it.id, "alice", verdict, token="t", note=f"{verdict} note")
        verdicts[it.id] = verdict
    # an undone invalid verdict must not be exported
    it = store.claim_next("alice", "t")
    store.decide(it.id, "alice", "invalid", token="t")
    store.undo_last("alice")

    expected = set()
    for item in store.items():
        if verdicts.get(item.id) == "invalid":
            expected |= {(item.sequence_id, f) for f in range(item.frame_start, item.frame_end + 1)}
    assert len(expected) >= 2

    out = tmp_path / "cleaned"
    summary = export(store, out)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["format"] == MANIFEST_FORMAT and manifest["version"] == 1
    got = {(e["sequence_id"], e["frame_index"]) for e in manifest["exclude"]}
    assert got == expected and summary.frames_excluded == len(expected)
    e0 = manifest["exclude"][0]
    assert set(e0) >= {
        "sequence_id",
        "recording",
        "timestamp_ns",
        "frame_index",
        "reason",
        "reviewer",
        "decided_at",
    }
    assert e0["reviewer"] == "alice" and e0["reason"] == "stretch,tip_error"
    assert e0["timestamp_ns"] == 1_000 + 33_333_333 * e0["frame_index"]
    assert e0["decided_at"].endswith("+00:00") and e0["note"] == "invalid note"

    # HOT3D mask layout: every frame x both streams, False exactly where excluded
    for rec in store.recordings():
        with open(out / rec.sequence_id / "masks" / "mask_review_pass.csv", newline="") as f:
            rows = list(csv.reader(f))
        assert rows[0] == ["timestamp[ns]", "stream_id", "mask"]
        body = rows[1:]
        assert len(body) == 2 * 60 and {r[1] for r in body} == {"1201-1", "1201-2"}
        ts_to_frame = {ts: fi for fi, ts in store.frames(rec.id)}
        false = {ts_to_frame[int(r[0])] for r in body if r[2] == "False"}
        assert false == {f for s, f in expected if s == rec.sequence_id}
        assert {r[2] for r in body} <= {"True", "False"}
    assert load_manifest(out)["summary"]["frames_excluded"] == len(expected)


def test_export_is_atomic_and_leaves_no_temp_files(
    store: ReviewStore, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    fill(store, tmp_path / "a.mcap", n_items=2)
    out = tmp_path / "cleaned"
    export(store, out)
    before = (out / "manifest.json").read_bytes()
    it = store.claim_next("alice", "t")
    store.decide(it.id, "alice", "invalid", token="t")

    import inspector.review.export as ex

    real = ex.os.replace

    def fail_on_manifest(src, dst):
        if str(dst).endswith("manifest.json"):
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(ex.os, "replace", fail_on_manifest)
    with pytest.raises(ReviewError, match="No space left"):
        export(store, out)
    monkeypatch.undo()
    assert (out / "manifest.json").read_bytes() == before  # the old export is intact
    assert not [p for p in out.rglob("*.tmp")]


def test_load_manifest_rejects_bad_files(tmp_path: Path) -> None:
    (tmp_path / "m.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(ReviewError, match="not a cleaned manifest"):
        load_manifest(tmp_path / "m.json")
    (tmp_path / "n.json").write_text(json.dumps({"format": MANIFEST_FORMAT, "version": 9}))
    with pytest.raises(ReviewError, match="newer"):
        load_manifest(tmp_path / "n.json")
    with pytest.raises(ReviewError, match="no cleaned manifest"):
        load_manifest(tmp_path / "missing")


def test_an_invalid_verdict_on_part_of_a_stretch_excludes_only_those_frames(
    store: ReviewStore, tmp_path: Path
) -> None:
    fill(store, tmp_path / "a.mcap", n_items=2, stretch=8)  # items: frames 0-7 and 10-17
    first, second = sorted(store.items(status="open"), key=lambda i: i.frame_start)
    d = store.decide(first.id, "alice", "invalid", frames=(2, 4), note="glitch in 2-4")
    assert (d.frame_start, d.frame_end) == (2, 4)
    assert store.item(first.id).status == "decided" and store.item(first.id).verdict == "invalid"
    # the whole stretch given as a range is stored as the whole item
    whole = store.decide(second.id, "bob", "invalid", frames=(10, 17))
    assert (whole.frame_start, whole.frame_end) == (None, None)
    manifest = json.loads((export(store, tmp_path / "out").manifest).read_text())
    got = sorted(e["frame_index"] for e in manifest["exclude"])
    assert got == [2, 3, 4, *range(10, 18)]
    # undo withdraws the range with the verdict
    store.undo_last("alice")
    manifest = json.loads((export(store, tmp_path / "out2").manifest).read_text())
    assert sorted(e["frame_index"] for e in manifest["exclude"]) == list(range(10, 18))


def test_a_frame_range_is_checked(store: ReviewStore, tmp_path: Path) -> None:
    fill(store, tmp_path / "a.mcap", n_items=1, stretch=8)
    (item,) = store.items(status="open")
    with pytest.raises(ReviewError, match="not within item"):
        store.decide(item.id, "alice", "invalid", frames=(5, 9))
    with pytest.raises(ReviewError, match="only an invalid verdict"):
        store.decide(item.id, "alice", "valid", frames=(1, 2))
    assert store.decisions() == [] and store.item(item.id).status == "open"


def test_export_files_get_the_usual_permissions(store: ReviewStore, tmp_path: Path) -> None:
    fill(store, tmp_path / "a.mcap", n_items=1)
    old = os.umask(0o027)  # restored below: a reviewer's umask, not mkstemp's 0600
    try:
        summary = export(store, tmp_path / "cleaned")
    finally:
        os.umask(old)
    assert stat.S_IMODE(summary.manifest.stat().st_mode) == 0o640
    assert {stat.S_IMODE(m.stat().st_mode) for m in summary.masks} == {0o640}


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "inspector.cli", *args], capture_output=True, text=True, timeout=60
    )


def test_export_reads_a_read_only_database(tmp_path: Path) -> None:
    from .test_store import _make_read_only

    db = tmp_path / "review.sqlite"
    with ReviewStore(db, create=True) as s:
        fill(s, tmp_path / "a.mcap", n_items=2)
        it = s.claim_next("alice", "t")
        s.decide(it.id, "alice", "invalid", token="t")
    before = db.read_bytes()
    undo = _make_read_only(db)
    try:
        r = _cli("export", "--db", str(db), "-o", str(tmp_path / "out"))
    finally:
        undo()
    assert r.returncode == 0, r.stderr
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert len(manifest["exclude"]) == 3 and db.read_bytes() == before


@pytest.mark.parametrize("command", ["export", "review"])
def test_an_empty_or_foreign_db_is_refused_by_review_and_export(
    tmp_path: Path, command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from inspector.cli import main

    empty = tmp_path / "empty.sqlite"
    empty.touch()
    text = tmp_path / "notes.txt"
    text.write_text("my notes, not a database\n" * 50)
    extra = ["-o", str(tmp_path / "out")] if command == "export" else ["--port", "0"]
    for db, message in ((empty, "an empty file, not a review database"), (text, "not an SQLite")):
        before = db.read_bytes()
        code = main([command, "--db", str(db), *extra])
        err = capsys.readouterr().err
        assert code == 2 and err.count("\n") == 1, err
        assert message in err and str(db) in err and "Traceback" not in err
        assert db.read_bytes() == before  # no schema written into it


def test_a_hostile_sequence_id_stays_inside_the_export(store: ReviewStore, tmp_path: Path) -> None:
    hostile = ["../../escaped", "/abs/path", "a/b", "..", "<img src=x>", "ok-seq_1.2"]
    for k, sid in enumerate(hostile):
        fill(store, tmp_path / f"r{k}.mcap", sequence_id=sid, n_items=1)
    out = tmp_path / "deep" / "cleaned"
    summary = export(store, out)
    assert len(summary.masks) == len(hostile)
    for m in summary.masks:
        assert m.resolve().is_relative_to(out.resolve()) and m.parent.parent.parent == out
    assert not (tmp_path / "escaped").exists() and not Path("/abs/path").exists()
    manifest = json.loads(summary.manifest.read_text())
    assert {s["sequence_id"] for s in manifest["sequences"]} == set(hostile)
    assert "ok-seq_1.2/masks/mask_review_pass.csv" in {s["mask"] for s in manifest["sequences"]}
    assert all((out / s["mask"]).is_file() for s in manifest["sequences"])
