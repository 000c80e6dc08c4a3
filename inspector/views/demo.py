"""``inspector demo``: the files a newcomer's first view needs, made with the real pipeline.

Uses the committed sample (``recordings/sample.mcap`` and its predictions) when it is there;
otherwise, or with ``simulate=True``, simulates a short capture (``inspector.synth``), labels it
(``inspector.labelling``) and runs the bundled checkpoint over it (``model.predict``), reusing
whatever a previous run left in the folder. This module only calls those packages' writers;
it reads no file itself.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from inspector.errors import InputError
from inspector.progress import Progress

__all__ = ["BUNDLED_CHECKPOINT", "SAMPLE", "DemoFiles", "prepare_demo"]

log = logging.getLogger(__name__)

_ROOT = Path(__file__).resolve().parents[2]
#: The checkpoint shipped with the package (``inspector predict``'s default).
BUNDLED_CHECKPOINT = _ROOT / "model" / "weights" / "ssdaf-stereo3d.pt"
#: The committed sample sequence (a few seconds, labelled) and its predictions.
SAMPLE = _ROOT / "recordings" / "sample.mcap"

_DEMO_CONFIG = {"user": 4, "pattern": "pointing", "controller": "v2", "seed": 7}


@dataclass(frozen=True)
class DemoFiles:
    """What the demo views.

    Attributes:
        sequence: the labelled sequence.
        predictions: its predictions file, or None when no checkpoint is available.
        made: the steps this run performed ("simulated", "labelled", "predicted").
    """

    sequence: Path
    predictions: Path | None
    made: tuple[str, ...] = ()


def _sample_predictions(sample: Path) -> Path | None:
    found = sorted(sample.parent.glob(f"{sample.stem}.pred-*.mcap"))
    return found[0] if found else None


def prepare_demo(
    folder: str | Path,
    *,
    frames: int = 150,
    simulate: bool = False,
    checkpoint: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
    bars: bool = False,
) -> DemoFiles:
    """Makes (or reuses) a labelled sequence and its predictions.

    Args:
        folder: where a simulated demo sequence lives (created if missing).
        frames: frames to simulate (30 per second).
        simulate: ignore the committed sample and simulate (reusing files already made in
            ``folder`` for the same number of frames).
        checkpoint: model checkpoint (default: the bundled one).
        progress: called with one line per step (the CLI prints them).
        bars: also show each step's frames on stderr (`inspector.progress.Progress`: a bar
            on a terminal, plain lines every 10 s / 10 % otherwise).

    Raises:
        InputError: ``folder`` is a file, or ``frames`` is not positive.
    """
    say = progress or (lambda msg: log.info("%s", msg))
    ckpt = Path(checkpoint) if checkpoint is not None else BUNDLED_CHECKPOINT
    if not simulate and SAMPLE.is_file():
        pred = _sample_predictions(SAMPLE)
        say(f"using the committed sample {SAMPLE}")
        return DemoFiles(SAMPLE, pred)
    if frames <= 0:
        raise InputError(f"--frames {frames}: must be positive", field="frames")
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise InputError("is not a folder", path=folder)
    folder.mkdir(parents=True, exist_ok=True)
    stem = f"demo-{frames}f"
    raw, seq = folder / f"{stem}.raw.mcap", folder / f"{stem}.mcap"
    made: list[str] = []
    if not seq.is_file():
        if not raw.is_file():
            from inspector.synth.sequence import SequenceSimulator, SynthConfig

            say(f"simulating {frames} frames ({frames / 30:.1f} s) -> {raw}")
            # The writer makes it under a temporary name and renames it when complete.
            with Progress(frames, desc="simulate", enabled=bars) as bar:
                SequenceSimulator(SynthConfig(frames=frames, **_DEMO_CONFIG)).write(
                    raw, keep_partial=False, progress=bar.to
                )
            made.append("simulated")
        from inspector.labelling.pipeline import label_capture

        say(f"labelling -> {seq}")
        with Progress(None, desc="label", enabled=bars) as bar:

            def labelled(done: int, total: int) -> None:
                if bar.total is None:
                    bar.set_total(total)
                bar.to(done)

            report = label_capture(raw, seq, progress=labelled)
        say(f"  {report.counts}")
        made.append("labelled")
    pred = None
    if ckpt.is_file():
        pred = folder / f"{stem}.pred-{ckpt.stem}.mcap"
        if not pred.is_file():
            from model.checkpoint import file_sha256, load_parts
            from model.predict import predict_recording

            say(f"predicting with {ckpt.name} -> {pred}")
            parts, _ = load_parts(ckpt)
            predict_recording(
                parts,
                seq,
                pred,
                model_name=ckpt.stem,
                checkpoint=ckpt,
                checkpoint_sha256=file_sha256(ckpt),
                progress=bars,
            )
            made.append("predicted")
    else:
        say(f"no checkpoint at {ckpt}: viewing the labels without predictions")
    return DemoFiles(seq, pred, tuple(made))
