"""The bad-input sweep (bench/badinput.py), in this process, on a representative subset.

The bench runs every case in a fresh process (serve, review, score and export included); here
the cheap commands meet every kind of bad input, the model commands the most telling ones, and
every case must end in one clean line (or succeed where that is the command's job), without a
traceback and without changing any input.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CHEAP = {"info", "info --verify", "recover", "label", "stats", "view", "import", "synth"}
# The model commands: the outputs they must refuse before loading anything (the bench runs the
# rest, full disks after a whole evaluation or training step included).
MODEL = {"predict", "export-onnx", "eval"}
MODEL_KINDS = {"random bytes", "output = input (name)", "output = input (hard link)"}


def _load_sweep():
    spec = importlib.util.spec_from_file_location("badinput", ROOT / "bench" / "badinput.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["badinput"] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_every_bad_input_gives_one_clean_line(
    synth_raw: Path, labelled: Path, tmp_path_factory: pytest.TempPathFactory
) -> None:
    sweep = _load_sweep()
    fx = sweep.build_fixtures(
        tmp_path_factory.mktemp("sweep"),
        log=lambda _m: None,
        raw=synth_raw,
        labelled=labelled,
        review_and_audit=False,
    )
    try:
        cases = [
            c
            for c in sweep.build_cases(fx)
            if c.kind != "full disk"  # test_disk_full.py: each command once
            and c.expect == "error"  # the successes (stats of a bad image...) take the longest
            and not (c.command == "import" and c.kind == "wrong image size")
            and (c.command in CHEAP or (c.command in MODEL and c.kind in MODEL_KINDS))
        ]
        results = [sweep.run_case(c, inprocess=True) for c in cases]
    finally:
        sweep.release(fx)
    bad = [
        f"{r.case.command} {r.case.what} [{r.case.kind}]: exit {r.code}, "
        f"{'traceback, ' if r.traceback else ''}{'INPUT MODIFIED, ' if r.modified else ''}"
        f"{r.error_lines[:2]}"
        for r in results
        if not r.clean
    ]
    summary = sweep.summarize(results)
    assert summary["bad inputs tried"] >= 90
    assert not bad, "\n".join(bad)
    assert summary["tracebacks"] == summary["inputs modified"] == summary["hangs"] == 0
