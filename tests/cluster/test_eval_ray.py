"""`inspector eval --ray`: the tables' JSON equals the local command's, with the torch runtime,
and with onnxruntime on the triangulation baseline (a mono checkpoint on both cameras)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from inspector.cli import main

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def mono_ckpt(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An untrained SSD-AF-2D checkpoint (fixed seed), for --triangulate."""
    import torch

    from model.checkpoint import save_checkpoint
    from model.variants import build

    torch.manual_seed(1)
    p = tmp_path_factory.mktemp("ckpt2d") / "2d.pt"
    save_checkpoint(p, build("2d"))
    return p


def _eval_json(ckpt: Path, data: list[Path], out: Path, *extra: str) -> bytes:
    argv = ["eval", "--ckpt", str(ckpt), "--data", *map(str, data), "--json", str(out)]
    assert main([*argv, *extra]) == 0
    return out.read_bytes()


def test_eval_on_ray_writes_the_local_json(
    ray_instance, labelled: list[Path], ckpt: Path, tmp_path: Path, capsys, monkeypatch
) -> None:
    local = _eval_json(ckpt, labelled, tmp_path / "local.json", "--threads", "1")
    assert json.loads(local)["frames"] == 32
    capsys.readouterr()
    # One batch (16 frames) per actor call: two chunks, put back in frame order.
    monkeypatch.setattr("inspector.cluster.evaluate.CHUNK_BATCHES", 1)
    assert _eval_json(ckpt, labelled, tmp_path / "ray.json", "--ray", "--workers", "1") == local
    # stderr is no terminal: the loading and the frames as plain lines, each with a last line.
    err = capsys.readouterr().err
    assert "load: 2/2 recordings (100 %) in " in err and "\r" not in err
    assert "eval: 32/32 frames (100 %) in " in err


def test_eval_on_ray_with_onnx_and_triangulation_writes_the_local_json(
    ray_instance, labelled: list[Path], mono_ckpt: Path, tmp_path: Path, capsys
) -> None:
    extra = ("--runtime", "onnx", "--triangulate")
    local = _eval_json(mono_ckpt, labelled, tmp_path / "local.json", *extra)
    body = json.loads(local)
    assert body["runtime"] == "onnx" and body["model"] == "SSD-AF-2D x2 + triangulation"
    capsys.readouterr()
    assert _eval_json(mono_ckpt, labelled, tmp_path / "ray.json", *extra, "--ray") == local
    assert "eval: 64/64 frames (100 %) in " in capsys.readouterr().err  # both cameras' images


def test_eval_on_ray_refuses_no_workers(labelled: list[Path], ckpt: Path, capsys) -> None:
    argv = ["eval", "--ckpt", str(ckpt), "--data", str(labelled[0]), "--ray", "--workers", "0"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--workers must be at least 1, got 0" in err[0]
