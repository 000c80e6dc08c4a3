"""Shared simulated capture: one short 320x240 sequence, written once per test session."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from inspector.recording import SequenceReader
from inspector.synth import SequenceSimulator


@dataclass
class Capture:
    path: Path
    sim: SequenceSimulator
    reader: SequenceReader


@pytest.fixture(scope="session")
def capture(shared_capture: Path, shared_capture_config) -> Capture:
    # The simulator that wrote it (its truth, its rig); the file is simulated once per session.
    sim = SequenceSimulator(shared_capture_config)
    reader = SequenceReader(shared_capture)
    path = shared_capture
    yield Capture(path, sim, reader)
    reader.close()
