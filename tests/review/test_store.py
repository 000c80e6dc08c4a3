from __future__ import annotations

import os
import sqlite3
import stat
import subprocess
import threading
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from inspector.errors import ReviewError
from inspector.review.store import (
    SCHEMA_VERSION,
    ConflictError,
    QueueFilter,
    RecordingMovedError,
    ReviewStore,
    ScoreDetail,
)

from .conftest import FakeClock, fill


def test_schema_is_wal_and_versioned(store: ReviewStore) -> None:
    db = sqlite3.connect(store.path)
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    db.close()


def test_queue_order_claim_and_decide(store: ReviewStore, tmp_path: Path) -> None:
    fill(store, tmp_path / "a.mcap")
    a = store.claim_next("alice", "tab-a")
    b = store.claim_next("bob", "tab-b")
    assert a.priority == 5.0 and b.priority == 4.0  # highest priority first, never the same
    d = store.decide(a.id, "alice", "invalid", note="marker occluded", token="tab-a")
    assert d.verdict == "invalid" and d.note == "marker occluded"
    item = store.item(a.id)
    assert item.status == "decided" and item.verdict == "invalid" and item.claimed_by is None
    # the decided item never comes back
    c = store.claim_next("alice", "tab-a")
    assert c.id not in (a.id, b.id)
    p = store.progress()
    assert p["reviewed"] == 1 and p["remaining"] == 4
    assert p["by_rule"]["tip_error"] == {"open": 4, "decided": 1}


def test_claim_lease_expires(store: ReviewStore, tmp_path: Path, clock: FakeClock) -> None:
    fill(store, tmp_path / "a.mcap", n_items=1)
    a = store.claim_next("alice", "tab-a", lease_s=30)
    assert store.claim_next("bob", "tab-b", lease_s=30) is None  # held by alice
    clock.advance(31)  # alice's tab died without releasing
    b = store.claim_next("bob", "tab-b", lease_s=30)
    assert b.id == a.id and b.claimed_by == "bob"
    with pytest.raises(ConflictError, match="held by bob"):
        store.decide(a.id, "alice", "valid", token="tab-a")


def test_release_and_renew(store: ReviewStore, tmp_path: Path, clock: FakeClock) -> None:
    fill(store, tmp_path / "a.mcap", n_items=1)
    a = store.claim_next("alice", "tab-a", lease_s=30)
    clock.advance(20)
    assert store.renew("tab-a", lease_s=30) == 1
    clock.advance(20)
    assert store.claim_next("bob", "tab-b") is None  # renewed lease still holds
    store.release("tab-a")
    assert store.claim_next("bob", "tab-b").id == a.id


def test_conditional_decide_loses_on_stale_version(store: ReviewStore, tmp_path: Path) -> None:
    fill(store, tmp_path / "a.mcap", n_items=1)
    it = store.claim_next("alice", "tab-a")
    store.decide(it.id, "alice", "valid", token="tab-a", expected_version=it.version)
    with pytest.raises(ConflictError, match="already decided"):
        store.decide(it.id, "bob", "invalid", expected_version=it.version)
    assert [d.reviewer for d in store.decisions(item_id=it.id)] == ["alice"]


def test_undo_supersedes_and_reopens(store: ReviewStore, tmp_path: Path) -> None:
    fill(store, tmp_path / "a.mcap", n_items=2)
    it = store.claim_next("alice", "t")
    d = store.decide(it.id, "alice", "invalid", token="t")
    undone = store.undo_last("alice")
    assert undone.id == d.id
    rows = store.decisions(item_id=it.id)
    assert [r.verdict for r in rows] == ["invalid", "undo"]
    assert rows[0].superseded_by == rows[1].id  # history kept, nothing overwritten
    assert store.item(it.id).status == "open"
    assert store.undo_last("alice") is None
    # a new verdict after undo is a new row
    store.decide(it.id, "alice", "valid", token="t")
    assert [r.verdict for r in store.decisions(item_id=it.id, standing_only=True)] == ["valid"]


def test_request_id_makes_retries_idempotent(store: ReviewStore, tmp_path: Path) -> None:
    fill(store, tmp_path / "a.mcap", n_items=1)
    it = store.claim_next("alice", "t")
    d1 = store.decide(it.id, "alice", "invalid", token="t", request_id="click-1")
    d2 = store.decide(it.id, "alice", "invalid", token="t", request_id="click-1")
    assert d1 == d2 and len(store.decisions()) == 1


def test_skip_hides_only_from_that_reviewer(store: ReviewStore, tmp_path: Path) -> None:
    fill(store, tmp_path / "a.mcap", n_items=1)
    it = store.claim_next("alice", "t")
    store.decide(it.id, "alice", "skip", token="t")
    assert store.item(it.id).status == "open"
    assert store.claim_next("alice", "t") is None
    assert store.claim_next("bob", "u").id == it.id


def test_double_review_needs_two_agreeing(store: ReviewStore, tmp_path: Path) -> None:
    (tmp_path / "a.mcap").write_bytes(b"x")
    rec = store.add_recording("s", tmp_path / "a.mcap")
    store.put_frames(rec.id, [0, 1], [0, 1])
    store.sync_items(
        rec.id,
        [
            dict(
                frame_start=0,
                frame_end=1,
                ts_start_ns=0,
                ts_end_ns=1,
                rules=["tip_error"],
                primary_rule="tip_error",
                error_mm=50.0,
                priority=2.0,
            )
        ],
        model_id=None,
        required_verdicts=2,
    )
    it = store.claim_next("alice", "a")
    store.decide(it.id, "alice", "invalid", token="a")
    assert store.item(it.id).status == "open"
    assert store.claim_next("alice", "a") is None  # alice cannot be her own second reviewer
    store.decide(store.claim_next("bob", "b").id, "bob", "valid", token="b")
    item = store.item(it.id)
    assert item.status == "open" and item.disputed
    store.decide(store.claim_next("carol", "c").id, "carol", "invalid", token="c")
    item = store.item(it.id)
    assert item.status == "decided" and item.verdict == "invalid"


def test_filters(store: ReviewStore, tmp_path: Path) -> None:
    fill(store, tmp_path / "a.mcap", n_items=5)
    fill(store, tmp_path / "b.mcap", sequence_id="seq-b", n_items=2, stretch=1)
    assert store.claim_next("r", "t", flt=QueueFilter(sequence_id="seq-b")).sequence_id == "seq-b"
    got = store.claim_next("r", "t", flt=QueueFilter(min_error_mm=55, max_error_mm=65))
    assert got.error_mm == 60.0
    assert store.claim_next("r", "t", flt=QueueFilter(rule="stereo_disagreement")) is None
    it = store.claim_next("r", "t", flt=QueueFilter(rule="stretch"))
    assert "stretch" in it.rules and it.sequence_id == "seq-a"


def test_rescore_keeps_decisions(store: ReviewStore, tmp_path: Path) -> None:
    fill(store, tmp_path / "a.mcap", n_items=3)
    first = store.claim_next("alice", "t")
    store.decide(first.id, "alice", "invalid", token="t")
    rec = store.recording("seq-a")
    m2 = store.model_id("unit-model", "1" * 64)
    # new model: only one old stretch still flagged, one new stretch
    old = [i for i in store.items() if i.id != first.id]
    keep = old[0]
    counts = store.sync_items(
        rec.id,
        [
            dict(
                frame_start=keep.frame_start,
                frame_end=keep.frame_end,
                ts_start_ns=keep.ts_start_ns,
                ts_end_ns=keep.ts_end_ns,
                rules=["tip_error"],
                primary_rule="tip_error",
                error_mm=99.0,
                priority=9.0,
            ),
            dict(
                frame_start=50,
                frame_end=50,
                ts_start_ns=5,
                ts_end_ns=5,
                rules=["label_jump"],
                primary_rule="label_jump",
                error_mm=None,
                priority=3.0,
            ),
        ],
        model_id=m2,
    )
    assert counts == {"added": 1, "updated": 1, "retired": 1}
    assert store.item(first.id).status == "decided"  # decision kept
    assert store.item(keep.id).error_mm == 99.0 and store.item(keep.id).model_id == m2
    assert store.decided_frame_ranges(rec.id) == [(first.frame_start, first.frame_end)]


def test_newer_schema_refused(tmp_path: Path) -> None:
    p = tmp_path / "review.sqlite"
    ReviewStore(p, create=True).close()
    db = sqlite3.connect(p)
    db.execute(f"PRAGMA user_version={SCHEMA_VERSION + 1}")
    db.commit()
    db.close()
    with pytest.raises(ReviewError, match="newer than this hmd-inspector"):
        ReviewStore(p)


#: ``frame_scores`` as schema version 1 wrote it (the only table version 2 changed).
_V1_FRAME_SCORES = """
CREATE TABLE frame_scores (
    recording_id INTEGER NOT NULL REFERENCES recordings(id),
    model_id INTEGER NOT NULL REFERENCES models(id),
    frame_index INTEGER NOT NULL,
    err_mm REAL,
    pred_x REAL, pred_y REAL, pred_z REAL,
    PRIMARY KEY (recording_id, model_id, frame_index)
) WITHOUT ROWID
"""


def test_scores_store_box_score_and_orientation(store: ReviewStore, tmp_path: Path) -> None:
    fill(store, tmp_path / "rec.mcap")
    rec = store.recordings()[0]
    mid = store.model_id("unit-model", "0" * 64)
    detail = ScoreDetail(
        score=0.87,
        box_xyxy=((100.0, 120.0, 160.0, 190.0), (80.5, 121.0, 140.5, 191.0)),
        q_cam0_tip_wxyz=(1.0, 0.0, 0.0, 0.0),
    )
    store.put_scores(
        rec.id,
        mid,
        [
            (0, 12.0, (0.0, 0.1, 0.4), detail),
            (1, None, None, ScoreDetail(box_xyxy=((1.0, 2.0, float("nan"), 4.0), None))),
            (2, 3.0, (0.0, 0.1, 0.4)),  # a tip-only predictor's row
        ],
    )
    assert store.score_detail(rec.id, mid, 0) == detail
    assert store.score_detail(rec.id, mid, 1) == ScoreDetail()  # a partial box is no box
    assert store.score_detail(rec.id, mid, 2) == ScoreDetail()
    assert store.score_detail(rec.id, mid, 3) is None  # not scored
    assert [r[0] for r in store.scores(rec.id, mid)] == [0, 1, 2]


def test_version_1_database_is_migrated_in_place(tmp_path: Path) -> None:
    p = tmp_path / "review.sqlite"
    with ReviewStore(p, create=True) as s:
        fill(s, tmp_path / "rec.mcap")
        rec = s.recordings()[0]
        mid = s.model_id("unit-model", "0" * 64)
        item = s.items(status="open")[0]
        s.decide(item.id, "alice", "invalid", note="marker visible")
    # Rewrite it as version 1 wrote it: the old frame_scores, user_version 1, one scored row.
    db = sqlite3.connect(p, isolation_level=None)
    db.execute("BEGIN")
    db.execute("DROP TABLE frame_scores")
    db.execute(_V1_FRAME_SCORES)
    db.execute("INSERT INTO frame_scores VALUES (?, ?, 7, 41.5, 0.01, 0.02, 0.4)", (rec.id, mid))
    db.execute("ALTER TABLE decisions DROP COLUMN frame_start")  # added by version 3
    db.execute("ALTER TABLE decisions DROP COLUMN frame_end")
    db.execute("DROP TABLE reviewer_names")  # added by version 4
    db.execute("DROP TABLE frame_evidence")  # added by version 5
    db.execute("PRAGMA user_version=1")
    db.execute("COMMIT")
    db.close()
    with ReviewStore(p) as s:
        assert s.score_detail(rec.id, mid, 7) == ScoreDetail()  # old rows: no box, no score
        assert s.scores(rec.id, mid) == [(7, 41.5, (0.01, 0.02, 0.4))]
        (d,) = s.decisions(item_id=item.id)
        assert (d.reviewer, d.verdict, d.note) == ("alice", "invalid", "marker visible")
        assert s.item(item.id).status == "decided" and s.item(item.id).verdict == "invalid"
        s.put_scores(rec.id, mid, [(8, 5.0, (0.0, 0.0, 0.5), ScoreDetail(score=0.5))])
        assert s.score_detail(rec.id, mid, 8).score == 0.5
    db = sqlite3.connect(p)
    assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 5
    cols = {r[1] for r in db.execute("PRAGMA table_info(frame_scores)")}
    assert {"score", "box0_x0", "box1_y1", "q_w", "q_z"} <= cols
    cols = {r[1] for r in db.execute("PRAGMA table_info(decisions)")}
    assert {"frame_start", "frame_end"} <= cols
    cols = {r[1] for r in db.execute("PRAGMA table_info(reviewer_names)")}
    assert cols == {"browser_id", "reviewer", "updated_ns"}
    cols = {r[1] for r in db.execute("PRAGMA table_info(frame_evidence)")}
    assert {"probability", "subset", "imu_gyro_rad_s", "temporal_mm", "model_mahalanobis"} <= cols
    db.close()
    ReviewStore(p).close()  # opening a current database again changes nothing


def test_unknown_older_schema_refused(tmp_path: Path) -> None:
    p = tmp_path / "review.sqlite"
    ReviewStore(p, create=True).close()
    db = sqlite3.connect(p)
    db.execute("PRAGMA user_version=0")
    db.commit()
    db.close()
    with pytest.raises(ReviewError, match="cannot be upgraded"):
        ReviewStore(p)
    db = sqlite3.connect(p)
    assert db.execute("PRAGMA user_version").fetchone()[0] == 0  # untouched
    db.close()


def test_foreign_sqlite_and_garbage_refused(tmp_path: Path) -> None:
    p = tmp_path / "other.sqlite"
    db = sqlite3.connect(p)
    db.execute("CREATE TABLE t (x)")
    db.commit()
    db.close()
    with pytest.raises(ReviewError, match="not a review database"):
        ReviewStore(p)
    g = tmp_path / "garbage.sqlite"
    g.write_bytes(b"this is not sqlite at all" * 100)
    with pytest.raises(ReviewError, match="not an SQLite database"):
        ReviewStore(g)
    with pytest.raises(ReviewError, match="no review database"):
        ReviewStore(tmp_path / "missing.sqlite")


def _make_read_only(p: Path) -> Callable[[], None]:
    """Make ``p`` unwritable even for root (chattr +i), returning the undo."""
    if os.geteuid() != 0:
        p.chmod(stat.S_IRUSR)
        return lambda: p.chmod(stat.S_IRUSR | stat.S_IWUSR)
    if subprocess.run(["chattr", "+i", str(p)], capture_output=True).returncode != 0:
        pytest.skip("running as root on a file system without chattr +i")
    return lambda: subprocess.run(["chattr", "-i", str(p)], check=True)


def test_read_only_database(tmp_path: Path) -> None:
    p = tmp_path / "review.sqlite"
    with ReviewStore(p, create=True) as s:
        fill(s, tmp_path / "a.mcap", n_items=1)
    undo = _make_read_only(p)
    try:
        with pytest.raises(ReviewError, match="read-only"):
            ReviewStore(p)
    finally:
        undo()
    with ReviewStore(p) as s:  # intact afterwards
        assert len(s.items()) == 1


def test_locked_database(store: ReviewStore, tmp_path: Path) -> None:
    fill(store, tmp_path / "a.mcap", n_items=1)
    other = sqlite3.connect(store.path, isolation_level=None)
    other.execute("BEGIN EXCLUSIVE")
    try:
        with ReviewStore(store.path, busy_timeout_s=0.2) as fast:
            assert fast.progress()["remaining"] == 1  # WAL: reading still works
            with pytest.raises(ReviewError, match="locked by another process"):
                fast.claim_next("alice", "t")
    finally:
        other.execute("ROLLBACK")
        other.close()
    assert store.claim_next("alice", "t") is not None  # nothing was lost


def test_moved_recording(store: ReviewStore, tmp_path: Path) -> None:
    fill(store, tmp_path / "a.mcap", n_items=2)
    it = store.claim_next("alice", "t")
    store.decide(it.id, "alice", "invalid", token="t")
    rec = store.recording("seq-a")
    store.check_recording(rec)
    moved = tmp_path / "moved" / "a.mcap"
    moved.parent.mkdir()
    (tmp_path / "a.mcap").rename(moved)
    with pytest.raises(RecordingMovedError, match="no longer at .*decisions are kept"):
        store.check_recording(rec)
    with pytest.raises(ReviewError, match="holds sequence other"):
        store.relocate("seq-a", moved, verify=lambda p: "other")
    rec2 = store.relocate("seq-a", moved, verify=lambda p: "seq-a")
    assert rec2.id == rec.id and store.check_recording(rec2) == moved.resolve()
    assert store.item(it.id).verdict == "invalid"


def test_two_connections_race_on_one_item(tmp_path: Path) -> None:
    """Two reviewers press a verdict on the same item at the same moment: exactly one wins."""
    p = tmp_path / "review.sqlite"
    with ReviewStore(p, create=True) as s:
        fill(s, tmp_path / "a.mcap", n_items=3)
        target = s.claim_next("setup", "setup")
        s.release("setup")
    for _round in range(5):
        barrier = threading.Barrier(2)
        results: dict[str, object] = {}

        def decide(name: str, verdict: str, barrier=barrier, results=results) -> None:
            with ReviewStore(p) as s:
                it = s.item(target.id)
                barrier.wait()
                try:
                    results[name] = s.decide(it.id, name, verdict, expected_version=it.version)
                except ConflictError as exc:
                    results[name] = exc

        ts = [
            threading.Thread(target=decide, args=("alice", "valid")),
            threading.Thread(target=decide, args=("bob", "invalid")),
        ]
        for t in ts:
            t.start()
        for t in ts:
            t.join()
        wins = [r for r in results.values() if not isinstance(r, Exception)]
        losses = [r for r in results.values() if isinstance(r, ConflictError)]
        assert len(wins) == 1 and len(losses) == 1
        with ReviewStore(p) as s:
            standing = s.decisions(item_id=target.id, standing_only=True)
            assert len(standing) == 1 and standing[0].reviewer == wins[0].reviewer
            # the loser is handed a different item
            loser = "bob" if wins[0].reviewer == "alice" else "alice"
            nxt = s.claim_next(loser, loser)
            assert nxt is not None and nxt.id != target.id
            s.release(loser)
            s.undo_last(wins[0].reviewer)


_ops = st.lists(
    st.tuples(
        st.sampled_from(["claim", "valid", "invalid", "unsure", "skip", "undo"]),
        st.sampled_from(["alice", "bob"]),
    ),
    max_size=25,
)


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(ops=_ops)
def test_invariants_under_random_sessions(tmp_path_factory: pytest.TempPathFactory, ops) -> None:
    d = tmp_path_factory.mktemp("h")
    with ReviewStore(d / "r.sqlite", create=True) as s:
        fill(s, d / "a.mcap", n_items=4)
        held: dict[str, int | None] = {"alice": None, "bob": None}
        for op, who in ops:
            if op == "claim":
                it = s.claim_next(who, who)
                held[who] = None if it is None else it.id
            elif op == "undo":
                s.undo_last(who)
            elif held[who] is not None:
                try:
                    s.decide(held[who], who, op, token=who)
                except ConflictError:
                    pass
                held[who] = None
        # invariants: at most one standing verdict per (item, reviewer); decided <=> a verdict
        for item in s.items():
            standing = s.decisions(item_id=item.id, standing_only=True)
            reviewers = [x.reviewer for x in standing]
            assert len(reviewers) == len(set(reviewers))
            decisive = [x for x in standing if x.verdict != "skip"]
            assert (item.status == "decided") == bool(decisive)
            if decisive:
                assert item.verdict == decisive[0].verdict
        # every undo row supersedes exactly one decision
        all_d = s.decisions()
        undo_ids = [x.id for x in all_d if x.verdict == "undo"]
        assert sorted(x.superseded_by for x in all_d if x.superseded_by) == sorted(undo_ids)


def test_empty_or_foreign_files_are_refused_unless_creating(tmp_path: Path) -> None:
    empty = tmp_path / "empty.sqlite"
    empty.touch()
    with pytest.raises(ReviewError, match="an empty file, not a review database"):
        ReviewStore(empty)
    assert empty.stat().st_size == 0  # nothing written into it
    with pytest.raises(ReviewError, match="an empty file"):
        ReviewStore(empty, read_only=True)
    ReviewStore(empty, create=True).close()  # `score` may create the store in it
    assert ReviewStore(empty).progress()["remaining"] == 0


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        ("DROP TABLE decisions", "table 'decisions' is missing"),
        ("DROP TABLE reviewer_names", "table 'reviewer_names' is missing"),
        ("DROP INDEX items_queue", "items_queue missing"),
        ("ALTER TABLE items DROP COLUMN claimed_by", "table 'items' lacks column(s) claimed_by"),
    ],
)
def test_a_damaged_schema_is_refused(tmp_path: Path, damage: str, message: str) -> None:
    p = tmp_path / "review.sqlite"
    with ReviewStore(p, create=True) as s:
        fill(s, tmp_path / "a.mcap", n_items=1)
    raw = sqlite3.connect(p)
    if "claimed_by" in damage:
        raw.execute("DROP INDEX items_claim")  # SQLite drops no column an index uses...
        raw.execute(damage)
        raw.execute("CREATE INDEX items_claim ON items (claim_token)")  # ...so only it is gone
    else:
        raw.execute(damage)
    raw.commit()
    raw.close()
    for read_only in (False, True):
        with pytest.raises(ReviewError, match="damaged review database") as err:
            ReviewStore(p, read_only=read_only)
        assert message in str(err.value) and str(p) in str(err.value)


def test_decide_on_a_full_disk_leaves_the_database_as_it_was(
    store: ReviewStore, tmp_path: Path
) -> None:
    fill(store, tmp_path / "a.mcap", n_items=2)
    item = store.claim_next("alice", "t")
    before = store.progress()
    # The fault: SQLite may not grow the file by a single page (SQLITE_FULL, as on a full disk).
    db = store.conn._db
    pages = db.execute("PRAGMA page_count").fetchone()[0]
    db.execute(f"PRAGMA max_page_count={pages}")
    with pytest.raises(ReviewError, match="disk full") as err:
        store.decide(item.id, "alice", "invalid", note="x" * 50_000, token="t")
    assert str(store.path) in str(err.value) and "rollback" not in str(err.value)
    assert store.decisions() == [] and store.progress() == before
    assert store.item(item.id).status == "open" and store.item(item.id).claimed_by == "alice"
    assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    db.execute(f"PRAGMA max_page_count={2**30}")  # space again: the same click now saves
    d = store.decide(item.id, "alice", "invalid", note="x" * 50_000, token="t")
    assert [x.id for x in store.decisions()] == [d.id]


def test_read_only_open_reads_and_refuses_writes(tmp_path: Path) -> None:
    p = tmp_path / "review.sqlite"
    with ReviewStore(p, create=True) as s:
        fill(s, tmp_path / "a.mcap", n_items=2)
    undo = _make_read_only(p)
    try:
        with ReviewStore(p, read_only=True) as s:
            assert s.progress()["remaining"] == 2 and len(s.frames(s.recordings()[0].id)) == 60
            with pytest.raises(ReviewError, match="opened read-only"):
                s.claim_next("alice", "t")
    finally:
        undo()


def test_a_decision_needs_a_reviewer_name(store: ReviewStore, tmp_path: Path) -> None:
    fill(store, tmp_path / "a.mcap", n_items=1)
    item = store.claim_next("alice", "t")
    for name in ("", "   ", "x" * 81, "a\nb"):
        with pytest.raises(ReviewError, match="reviewer name"):
            store.decide(item.id, name, "valid", token="t")
    assert store.decisions() == []
    assert store.decide(item.id, " alice ", "valid", token="t").reviewer == "alice"
