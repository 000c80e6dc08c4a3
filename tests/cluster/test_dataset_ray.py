"""`synth-dataset --ray` and `label FOLDER --ray` on a local Ray instance: byte-identical
simulated files, labelled files equal to the local command's (all but their creation time),
a task killed mid-run re-run by Ray, and a rerun that resumes."""

from __future__ import annotations

import json
import os
import signal
import threading
from pathlib import Path

import pytest
from mcap.reader import make_reader

from inspector.cli import main
from inspector.recording import SequenceReader

from .conftest import ray_worker_pids

pytestmark = pytest.mark.slow

TINY = [
    "--users",
    "2",
    "--patterns",
    "pointing",
    "--controllers",
    "v1",
    "--frames-per-sequence",
    "8",
    "--size",
    "160x128",
    "--handeye-views",
    "6",
    "--no-progress",
]


@pytest.fixture(scope="module")
def local_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("local") / "ds"
    assert main(["synth-dataset", str(out), *TINY, "--workers", "1"]) == 0
    return out


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("*.mcap"))}


def _manifest(folder: Path) -> dict:
    body = json.loads((folder / "manifest.json").read_text())
    for entry in body["files"]:
        entry.pop("seconds")  # wall time of the worker
    return body


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    with open(path, "rb") as fh:
        return [(c.topic, m.log_time, m.data) for _s, c, m in make_reader(fh).iter_messages()]


class TaskKiller(threading.Thread):
    """SIGKILLs the first worker seen running a task named ``marker`` (Ray's process title)."""

    def __init__(self, marker: str) -> None:
        super().__init__(daemon=True)
        self.marker, self.killed = marker, None
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.wait(0.02):
            pids = ray_worker_pids(self.marker)
            if pids:
                os.kill(pids[0], signal.SIGKILL)
                self.killed = pids[0]
                return


def test_synth_dataset_on_ray_writes_the_local_files_byte_for_byte_despite_a_killed_task(
    ray_instance, local_dataset: Path, tmp_path: Path
) -> None:
    out = tmp_path / "ds"
    killer = TaskKiller("_job_task")
    killer.start()
    try:
        assert main(["synth-dataset", str(out), *TINY, "--ray"]) == 0
    finally:
        killer.stop.set()
        killer.join()
    assert killer.killed is not None, "no synth task was seen running"
    assert _files(out) == _files(local_dataset)
    assert _manifest(out) == _manifest(local_dataset)
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]  # the dead try's is gone


def test_label_folder_on_ray_equals_the_local_command(
    ray_instance, local_dataset: Path, tmp_path: Path, capsys
) -> None:
    local, remote = tmp_path / "local", tmp_path / "ray"
    assert main(["label", str(local_dataset), "-o", str(local), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["label", str(local_dataset), "-o", str(remote), "--ray"]) == 0
    captured = capsys.readouterr()
    assert "2 captures labelled, 0 already complete" in captured.out
    # The workers' progress, summed by the counting actor (stderr is no terminal: lines).
    assert "label: 16/16 frames (100 %) in " in captured.err and "\r" not in captured.err
    names = sorted(p.name for p in local.glob("*.mcap"))
    assert names == ["u01_pointing_v1.mcap", "u02_pointing_v1.mcap"]
    assert sorted(p.name for p in remote.glob("*.mcap")) == names
    for name in names:
        # Every message (labels, /tf, annotations, the copied streams) byte for byte; the
        # metadata too, but for the wall-clock creation time the local run also varies.
        assert _messages(remote / name) == _messages(local / name)
        with SequenceReader(local / name) as a, SequenceReader(remote / name) as b:
            meta_a, meta_b = dict(a.metadata), dict(b.metadata)
            for meta in (meta_a, meta_b):
                meta["hmd_inspector"] = {
                    k: v for k, v in meta["hmd_inspector"].items() if k != "created_utc"
                }
            assert meta_a == meta_b
    # A rerun keeps the complete outputs.
    (remote / names[1]).unlink()
    assert main(["label", str(local_dataset), "-o", str(remote), "--ray", "--no-progress"]) == 0
    assert "1 captures labelled, 1 already complete" in capsys.readouterr().out
    assert _messages(remote / names[1]) == _messages(local / names[1])
