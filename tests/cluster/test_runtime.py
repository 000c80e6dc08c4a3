"""`--ray ADDRESS` parsing and the errors a user sees: one line, exit 2, no Ray instance needed."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from inspector.cli import main
from inspector.cluster.runtime import RayAddress
from inspector.errors import InputError


def test_addresses_parse() -> None:
    assert RayAddress.parse(None).kind == "local"
    assert RayAddress.parse("local").kind == "local"
    assert RayAddress.parse("auto").kind == "auto"
    a = RayAddress.parse("ray://head.example:10001")
    assert (a.kind, a.host, a.port) == ("client", "head.example", 10001)
    g = RayAddress.parse("10.0.0.5:6379")
    assert (g.kind, g.host, g.port) == ("gcs", "10.0.0.5", 6379)
    assert RayAddress.parse("[::1]:6379").host == "::1"
    for bad in ("head", "ray://head", "http://head:80", "head:0", "head:99999", ""):
        with pytest.raises(InputError, match="--ray"):
            RayAddress.parse(bad)


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # nothing listens there once closed


@pytest.mark.parametrize("scheme", ["", "ray://"])
def test_a_bad_address_is_one_line_and_exit_2(
    scheme: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("ray")
    address = f"{scheme}127.0.0.1:{_closed_port()}"
    argv = ["synth-dataset", str(tmp_path / "ds"), "--users", "1", "--ray", address]
    assert main([*argv, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith(
        f"inspector synth-dataset: error: field 'ray': --ray {address}: cannot reach a Ray"
    )
    assert not (tmp_path / "ds").exists()  # refused before any work


def test_a_malformed_address_is_one_line_and_exit_2(tmp_path: Path, capsys) -> None:
    argv = ["label", str(tmp_path), "-o", str(tmp_path / "out"), "--ray", "nowhere"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "inspector label: error: field 'ray': --ray 'nowhere': expected no address (a local "
        "instance), 'auto', ray://HOST:PORT or HOST:PORT"
    ]


def test_without_ray_installed_ray_is_a_one_line_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # the fault: `import ray` fails
    argv = ["synth-dataset", str(tmp_path / "ds"), "--users", "1", "--ray", "--no-progress"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'install the cluster extra (pip install -e ".[cluster]")' in err[0]


def test_the_commands_do_not_import_ray_without_ray() -> None:
    code = (
        "import sys; from inspector.cli import build_parser; "
        "[build_parser(c) for c in ('score', 'eval', 'label', 'synth-dataset')]; "
        "import inspector.cluster; print('ray' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_ray_failures_become_one_line_errors() -> None:
    ray = pytest.importorskip("ray")
    from inspector.cluster.runtime import ray_errors
    from inspector.errors import ClusterError

    cause = InputError("no labels", path="x.mcap")
    wrapped = ray.exceptions.RayTaskError("label_job", "Traceback...\n  many lines", cause)
    with pytest.raises(InputError) as got, ray_errors(ray):
        raise wrapped
    assert str(got.value) == "x.mcap: no labels"  # the worker's own error, not Ray's wrapper
    with pytest.raises(ClusterError, match=r"failed again after 3 retries \(RayActorError"):
        with ray_errors(ray):
            raise ray.exceptions.RayActorError()


def test_workers_run_at_the_commands_priority(ray_instance) -> None:
    # The package's instance has a local instance's settings (runtime.LOCAL_SYSTEM_CONFIG):
    # Ray's default would run this task 15 nice levels below the driver (nice 19 at most).
    # (A lambda: cloudpickle sends it by value; the workers cannot import this test module.)
    task = ray_instance.remote(num_cpus=1)(lambda: os.nice(0))
    assert ray_instance.get(task.remote()) == os.nice(0)
