"""`inspector eval --ray`: the tables' JSON equals the local command's."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from inspector.cli import main

pytestmark = pytest.mark.slow


def test_eval_on_ray_writes_the_local_json(
    ray_instance, labelled: list[Path], ckpt: Path, tmp_path: Path
) -> None:
    base = ["eval", "--ckpt", str(ckpt), "--data", *map(str, labelled)]
    assert main([*base, "--json", str(tmp_path / "local.json"), "--threads", "1"]) == 0
    assert main([*base, "--json", str(tmp_path / "ray.json"), "--ray", "--workers", "2"]) == 0
    local = (tmp_path / "local.json").read_bytes()
    assert json.loads(local)["frames"] == 32
    assert (tmp_path / "ray.json").read_bytes() == local


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--runtime", "onnx"], "--ray runs the torch runtime without --triangulate"),
        (["--triangulate"], "--ray runs the torch runtime without --triangulate"),
        (["--workers", "0"], "--workers must be at least 1, got 0"),
    ],
)
def test_eval_on_ray_refuses_what_it_cannot_run(
    labelled: list[Path], ckpt: Path, extra: list[str], message: str, capsys
) -> None:
    argv = ["eval", "--ckpt", str(ckpt), "--data", str(labelled[0]), "--ray", *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
