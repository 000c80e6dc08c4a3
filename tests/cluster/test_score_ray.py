"""`inspector score --ray` on a local Ray instance: the review database of the local command,
also when an inference actor is killed mid-run (restarted by Ray: nothing lost or doubled),
with stored predictions (--pred) and without a model (--no-model); the progress a log sees."""

from __future__ import annotations

import os
import re
import shutil
import signal
import sqlite3
import threading
import time
from pathlib import Path

import psutil
import pytest

from inspector.cli import main

from .conftest import FRAMES, ray_worker_pids, review_tables

pytestmark = pytest.mark.slow


def _score(db: Path, recordings: list[Path], ckpt: Path, *extra: str, batch: int = 4) -> int:
    argv = ["score", *map(str, recordings), "--ckpt", str(ckpt), "--db", str(db)]
    return main([*argv, "--batch-size", str(batch), "--threads", "1", *extra])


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
                pids = ray_worker_pids("ScoreActor")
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
    # Batches of 2 frames: 4 chunks of 4 batches for 2 actors, so work is left when the first
    # chunk is committed and the killer strikes, however fast the machine (with 2 chunks both
    # actors could finish together, leaving nothing to re-run).
    local = tmp_path / "local.sqlite"
    assert _score(local, labelled, ckpt, batch=2) == 0
    capsys.readouterr()
    db = tmp_path / "ray.sqlite"
    killer = ActorKiller(db)
    killer.start()
    try:
        assert _score(db, labelled, ckpt, "--ray", "--workers", "2", batch=2) == 0
    finally:
        killer.stop.set()
        killer.join()
    captured = capsys.readouterr()
    out = captured.out
    assert killer.killed is not None and _gone(killer.killed)
    # stderr is no terminal: plain progress lines (no bar), counted once despite the re-run
    # chunk, at whole batches, and a last line at 100 %.
    assert "\r" not in captured.err
    lines = [ln for ln in captured.err.splitlines() if ln.startswith("score: ")]
    counts = [int(m[1]) for ln in lines if (m := re.match(r"score: (\d+)/32 frames", ln))]
    assert len(counts) == len(lines) >= 4, captured.err
    assert counts == sorted(set(counts)) and all(c % 2 == 0 for c in counts)
    assert re.fullmatch(r"score: 32/32 frames \(100 %\) in \d+\.\d s", lines[-1])
    assert killer.scored_at_kill < 2 * FRAMES  # killed mid-run
    want, got = review_tables(local), review_tables(db)
    assert len(got["frame_scores"]) == 2 * FRAMES  # every kept frame, once
    assert got["items"], "the planted label faults are queued"
    assert got == want  # scores, boxes, orientations, items, priorities: all equal
    for rec in labelled:
        assert f"{rec}: {FRAMES} kept frames ({FRAMES} predicted, 0 already scored)" in out
    # Run again (resume): nothing left to predict; the queue re-synced as a local rerun does.
    assert _score(db, labelled, ckpt, "--ray", batch=2) == 0
    assert f"{FRAMES} kept frames (0 predicted, {FRAMES} already scored)" in capsys.readouterr().out
    shutil.copyfile(local, tmp_path / "again.sqlite")
    assert _score(tmp_path / "again.sqlite", labelled, ckpt, batch=2) == 0
    assert review_tables(db) == review_tables(tmp_path / "again.sqlite")


@pytest.mark.parametrize("model", ["--pred", "--no-model"])
def test_score_on_ray_without_a_network_equals_the_local_command(
    ray_instance, labelled: list[Path], predictions: list[Path], model: str, tmp_path: Path, capsys
) -> None:
    extra = ["--pred", *map(str, predictions)] if model == "--pred" else ["--no-model"]
    local, db = tmp_path / "local.sqlite", tmp_path / "ray.sqlite"
    base = ["score", *map(str, labelled), *extra, "--batch-size", "4"]
    assert main([*base, "--db", str(local)]) == 0
    want_out = capsys.readouterr().out
    assert main([*base, "--db", str(db), "--ray"]) == 0
    got_out = capsys.readouterr().out
    tables = review_tables(db)
    assert tables == review_tables(local)  # recordings, frames, scores, items: all equal
    assert tables["items"], "the planted label faults are queued"
    assert len(tables["frame_scores"]) == (2 * FRAMES if model == "--pred" else 0)
    assert got_out.splitlines()[:2] == want_out.splitlines()[:2]  # the same summary lines
    # Resumed: nothing predicted again, the same queue.
    assert main([*base, "--db", str(db), "--ray"]) == 0
    assert main([*base, "--db", str(local)]) == 0
    assert review_tables(db) == review_tables(local)


def test_score_on_ray_refuses_a_predictions_file_of_another_recording(
    labelled: list[Path], predictions: list[Path], tmp_path: Path, capsys
) -> None:
    argv = ["score", str(labelled[0]), "--pred", str(predictions[1]), "--ray"]
    assert main([*argv, "--db", str(tmp_path / "r.sqlite")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"inspector score: error: {labelled[0]}: no --pred file for sequence seq-0; pass the "
        "predictions file made for this recording"
    ]
    assert not (tmp_path / "r.sqlite").exists()  # refused before any work


def test_score_on_ray_refuses_workers_without_a_network(
    labelled: list[Path], tmp_path: Path, capsys
) -> None:
    argv = ["score", str(labelled[0]), "--no-model", "--ray", "--workers", "2"]
    assert main([*argv, "--db", str(tmp_path / "r.sqlite")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--pred / --no-model run no network: drop --workers" in err[0]
