"""One local Ray instance for the tests of this package (``ray.init(num_cpus=2)``), started on
first use and stopped after the package's last test; skipped where Ray is not installed.

Commands run with ``--ray`` inside these tests join this instance (``ray_session`` uses the
process's running instance and leaves it running) instead of starting one each.
"""

from __future__ import annotations

import os
import sqlite3
import subprocess
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import pytest

#: Idle task workers Ray keeps (default: the CPU count, 2). Every inference actor is a fresh
#: process that counts towards that limit, so with the default the task workers that already
#: imported torch (eval's loading) are ended while actors run, and the next command pays the
#: import again (seconds each on a loaded machine).
IDLE_WORKERS = 6


@pytest.fixture(scope="package")
def ray_instance() -> Iterator[ModuleType]:
    """Ray's settings are a command's local instance's (``runtime.LOCAL_SYSTEM_CONFIG``: workers
    at this process's priority, not 15 nice levels below it, where two busy loops left them
    almost no CPU) and more idle task workers kept."""
    ray = pytest.importorskip("ray")
    from inspector.cluster.runtime import LOCAL_SYSTEM_CONFIG

    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        _system_config={**LOCAL_SYSTEM_CONFIG, "num_workers_soft_limit": IDLE_WORKERS},
    )
    # Ray's own processes (raylet, GCS, agents): ``shutdown`` waits a second for each after
    # SIGKILL; on a loaded machine one outlives that and its unwaited ``Popen`` warns
    # ("subprocess N is still running", an error under filterwarnings) when collected later.
    node = ray._private.worker._global_node
    procs = [i.process for infos in node.all_processes.values() for i in infos]
    try:
        yield ray
    finally:
        ray.shutdown()
        for proc in procs:
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:  # pragma: no cover - a process stuck in D state
                pass


@pytest.fixture(scope="package")
def ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained stereo3d checkpoint (fixed seed): real weights, real numbers."""
    import torch

    from model.checkpoint import save_checkpoint
    from model.variants import build

    torch.manual_seed(0)
    p = tmp_path_factory.mktemp("ckpt") / "stereo3d.pt"
    save_checkpoint(p, build("stereo3d"))
    return p


@pytest.fixture(scope="package")
def labelled(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Two tiny labelled recordings (the review tests' writer), 16 frames each, label faults
    planted (moved labels: queued items); the second has a controller IMU (its evidence)."""
    from tests.review.recordings import write_labelled

    d = tmp_path_factory.mktemp("labelled")
    paths = []
    for k in range(2):
        p = d / f"seq{k}.mcap"
        offsets = {5 + k: 0.08, 11: 0.1}
        write_labelled(p, FRAMES, sequence_id=f"seq-{k}", label_offsets_m=offsets, imu=k == 1)
        paths.append(p)
    return paths


@pytest.fixture(scope="package")
def predictions(labelled: list[Path], ckpt: Path) -> list[Path]:
    """``inspector predict`` files of the ``labelled`` recordings (the local command)."""
    from inspector.cli import main

    out = []
    for rec in labelled:
        p = rec.with_name(f"{rec.stem}.pred.mcap")
        argv = ["predict", str(rec), "--ckpt", str(ckpt), "-o", str(p), "--threads", "1"]
        assert main(argv) == 0
        out.append(p)
    return out


def _children(pid: int) -> list[int]:
    """Child pids of ``pid`` (Linux's per-thread ``children`` lists), [] once it is gone."""
    out: list[int] = []
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            try:
                with open(f"/proc/{pid}/task/{tid}/children") as fh:
                    out.extend(int(c) for c in fh.read().split())
            except OSError:
                continue
    except OSError:
        pass
    return out


def _title(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def ray_worker_pids(marker: str) -> list[int]:
    """Pids of this process's Ray workers whose title (``ray::ScoreActor.predict``...) holds
    ``marker``: the children of the raylet this process started, read from ``/proc``.

    psutil's ``children()`` reads every process of the machine each call (4 ms with ~90
    processes); the kill tests poll at 50 Hz, which made them a fifth of a core's load.
    """
    raylets = [c for c in _children(os.getpid()) if "raylet/raylet" in _title(c)]
    return [w for r in raylets for w in _children(r) if marker in _title(w)]


#: Frames of each of the ``labelled`` recordings.
FRAMES = 16
#: Columns of the review tables that hold the wall-clock time of a write.
TIME_COLUMNS = {"created_ns", "updated_ns", "added_ns"}


def review_tables(db: Path) -> dict[str, list[tuple]]:
    """Every row of the tables scoring writes, sorted, without wall-clock columns."""
    con = sqlite3.connect(db)
    try:
        out = {}
        for table in ("recordings", "frames", "models", "frame_scores", "frame_evidence", "items"):
            cols = [r[1] for r in con.execute(f"PRAGMA table_info({table})")]
            keep = [c for c in cols if c not in TIME_COLUMNS]
            out[table] = sorted(con.execute(f"SELECT {', '.join(keep)} FROM {table}").fetchall())
        return out
    finally:
        con.close()
