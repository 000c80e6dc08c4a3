"""Fixtures of the integrity tests: one tiny simulated raw capture and its labelled sequence."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def synth_raw(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A raw capture by the simulator: 60 frames (2 s), 192x144 (4:3 like the model's input)."""
    from inspector.synth import SequenceSimulator, SynthConfig

    path = tmp_path_factory.mktemp("integrity") / "raw.mcap"
    cfg = SynthConfig(frames=60, size=(192, 144), handeye_views=12, seed=0)
    SequenceSimulator(cfg).write(path)
    return path


@pytest.fixture(scope="session")
def labelled(synth_raw: Path) -> Path:
    """`synth_raw` labelled by the real pipeline."""
    from inspector.labelling.pipeline import label_capture

    out = synth_raw.with_name("lab.mcap")
    label_capture(synth_raw, out)
    return out
