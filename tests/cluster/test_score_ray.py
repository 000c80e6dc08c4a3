"""`inspector score --ray` on a local Ray instance: the review database of the local command,
also when an inference actor is killed mid-run (restarted by Ray: nothing lost or doubled)."""

from __future__ import annotations

import os
import shutil
import signal
import sqlite3
import threading
import time
from pathlib import Path

import psutil
import pytest

from inspector.cli import main

from .conftest import FRAMES, review_tables

pytestmark = pytest.mark.slow


def _score(db: Path, recordings: list[Path], ckpt: Path, *extra: str) -> int:
    argv = ["score", *map(str, recordings), "--ckpt", str(ckpt), "--db", str(db)]
    return main([*argv, "--batch-size", "4", "--threads", "1", *extra])


def _score_actor_pids() -> list[int]:
    pids = []
    for p in psutil.Process(os.getpid()).children(recursive=True):
        try:
            if any("ScoreActor" in part for part in p.cmdline()):
                pids.append(p.pid)
        except psutil.Error:
            continue
    return pids


def _scored(db: Path) -> int:
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=0.1)
        try:
            return con.execute("SELECT COUNT(*) FROM frame_scores").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:
        return 0


class ActorKiller(threading.Thread):
    """Kills one ScoreActor process (SIGKILL) once the first batch is committed to ``db``."""

    def __init__(self, db: Path) -> None:
        super().__init__(daemon=True)
        self.db, self.killed, self.scored_at_kill = db, None, None
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.wait(0.02):
            n = _scored(self.db)
            if n:
                pids = _score_actor_pids()
                if pids:
                    os.kill(pids[0], signal.SIGKILL)
                    self.killed, self.scored_at_kill = pids[0], n
                    return


def _gone(pid: int, timeout_s: float = 30.0) -> bool:
    """The killed process has ended: no such pid, or a zombie its parent has not reaped yet
    (a condition with a deadline, not a fixed wait)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if psutil.Process(pid).status() == psutil.STATUS_ZOMBIE:
                return True
        except psutil.NoSuchProcess:
            return True
        time.sleep(0.1)
    return False


def test_score_on_ray_equals_the_local_command_with_an_actor_killed_mid_run(
    ray_instance, labelled: list[Path], ckpt: Path, tmp_path: Path, capsys
) -> None:
    local = tmp_path / "local.sqlite"
    assert _score(local, labelled, ckpt) == 0
    capsys.readouterr()
    db = tmp_path / "ray.sqlite"
    killer = ActorKiller(db)
    killer.start()
    try:
        assert _score(db, labelled, ckpt, "--ray", "--workers", "2") == 0
    finally:
        killer.stop.set()
        killer.join()
    out = capsys.readouterr().out
    assert killer.killed is not None and _gone(killer.killed)
    assert killer.scored_at_kill < 2 * FRAMES  # killed mid-run
    want, got = review_tables(local), review_tables(db)
    assert len(got["frame_scores"]) == 2 * FRAMES  # every kept frame, once
    assert got["items"], "the planted label faults are queued"
    assert got == want  # scores, boxes, orientations, items, priorities: all equal
    for rec in labelled:
        assert f"{rec}: {FRAMES} kept frames ({FRAMES} predicted, 0 already scored)" in out
    # Run again (resume): nothing left to predict; the queue re-synced as a local rerun does.
    assert _score(db, labelled, ckpt, "--ray") == 0
    assert f"{FRAMES} kept frames (0 predicted, {FRAMES} already scored)" in capsys.readouterr().out
    shutil.copyfile(local, tmp_path / "again.sqlite")
    assert _score(tmp_path / "again.sqlite", labelled, ckpt) == 0
    assert review_tables(db) == review_tables(tmp_path / "again.sqlite")


def test_progress_counts_each_batch_once(ray_instance, labelled: list[Path], ckpt: Path, tmp_path):
    from inspector.cluster.score import score_on_ray
    from inspector.review.store import ReviewStore

    seen: list[tuple[int, int]] = []
    with ReviewStore(tmp_path / "review.sqlite", create=True) as store:
        score_on_ray(
            ray_instance,
            store,
            labelled[:1],
            ckpt,
            batch_size=4,
            workers=1,
            progress=lambda done, total: seen.append((done, total)),
        )
    assert seen == [(4 * (k + 1), FRAMES) for k in range(FRAMES // 4)]
