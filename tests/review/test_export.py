from __future__ import annotations

import csv
import json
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
