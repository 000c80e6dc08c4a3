"""Tiny simulated captures (markers always, never) labelled for real, small checkpoints, and the
CLI's audit of one, written once per session."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

from inspector.geometry.rig import StereoRig
from inspector.labelling.pipeline import label_capture
from inspector.recording import SequenceReader
from inspector.synth import SequenceSimulator, SynthConfig

NUM_FRAMES = 6
#: wrist_twists with controller v3 turns the constellation towards the cameras.
BASE = SynthConfig(
    user=17,
    pattern="wrist_twists",
    controller="v3",
    frames=NUM_FRAMES,
    seed=5,
    size=(320, 240),
    lighting="normal",
    handeye_views=8,
)


@dataclass(frozen=True)
class AuditFixture:
    seq: Path  # markers "always": every in-view marker visible
    seq_never: Path  # the same capture with no marker drawn
    rig: StereoRig
    ckpt_stereo: Path
    ckpt_2d: Path
    sequence_id: str
    sequence_id_never: str


@pytest.fixture(autouse=True)
def _one_torch_thread() -> Iterator[None]:
    """Every audit test runs torch on one intra-op thread (restored after): fixed results, and
    on a loaded two-core machine two OpenMP threads spin-wait for each other, which cost the
    sliced-network test 12 s of CPU instead of 0.6 s."""
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(prev)


def write_checkpoint(path: Path, variant: str, seed: int) -> Path:
    from model.checkpoint import save_checkpoint
    from model.variants import ModelConfig, build

    torch.manual_seed(seed)
    parts = build(ModelConfig(variant))
    parts.model.eval()
    save_checkpoint(path, parts)
    return path


def _labelled(d: Path, name: str, markers: str) -> tuple[Path, str]:
    from dataclasses import replace

    raw = d / f"raw_{name}.mcap"
    SequenceSimulator(replace(BASE, markers=markers)).write(raw)
    out = d / f"{name}.mcap"
    label_capture(raw, out)
    with SequenceReader(out) as r:
        return out, r.sequence_id


@pytest.fixture(scope="session")
def audit_fixture(tmp_path_factory: pytest.TempPathFactory) -> AuditFixture:
    d = tmp_path_factory.mktemp("audit")
    seq, sid = _labelled(d, "seq", "always")
    never, sid_never = _labelled(d, "seq_never", "never")
    with SequenceReader(seq) as r:
        rig = r.rig
    return AuditFixture(
        seq=seq,
        seq_never=never,
        rig=rig,
        ckpt_stereo=write_checkpoint(d / "stereo3d.pt", "stereo3d", 0),
        ckpt_2d=write_checkpoint(d / "2d.pt", "2d", 1),
        sequence_id=sid,
        sequence_id_never=sid_never,
    )


AUDIT_ARGS = ["--frames", "0:4", "--steps", "4", "--max-steps", "8", "--null-sets", "8"]


@pytest.fixture(scope="session")
def audit_file(audit_fixture: AuditFixture, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The CLI's audit of frames 0..3 (default targets, 4..8 steps, 8 null sets)."""
    from inspector.cli import main

    out = tmp_path_factory.mktemp("out") / "seq.audit-stereo.mcap"
    rc = main(
        [
            "audit",
            str(audit_fixture.seq),
            "--ckpt",
            str(audit_fixture.ckpt_stereo),
            *AUDIT_ARGS,
            "--threads",
            "1",
            "-o",
            str(out),
        ]
    )
    assert rc == 0
    return out
