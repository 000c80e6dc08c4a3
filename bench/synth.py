"""Benchmark of the capture simulator: its renderer (issue 3) and the whole capture (issue 20).

Prints stereo pairs rendered per second on one core at 640x480 (target >= 25), and the ratio of
the render time to the PNG encode time of the same pair (OpenCV's default PNG settings, as the
recording writer uses). Then end to end: ``inspector synth`` (motion, render, Vicon, IMU,
truth, PNG / JSON encode, MCAP write, and the calibration captures) and ``inspector label`` of
one capture, in frames per second per core (the rates ``bench/cluster.py`` extrapolates from),
with the simulator's CPU time split by phase (exclusive time of each step's calls). Timing uses
the process's CPU time as well as wall time, because the machine may be shared; threads are
pinned to 1 before numpy and OpenCV load.

    .venv/bin/python bench/synth.py [--frames 40] [--size 640x480]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import contextlib  # noqa: E402
import platform  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Iterator  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402

cv2.setNumThreads(1)

from inspector.synth import SequenceSimulator, SynthConfig, parse_size  # noqa: E402

PATTERNS = ("pointing", "figure_eight", "reach_overhead", "free_play")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=40, help="frames rendered per pattern")
    ap.add_argument("--size", default="640x480")
    ap.add_argument("--write-frames", type=int, default=60, help="frames of the end-to-end run")
    args = ap.parse_args()
    size = parse_size(args.size)
    render_cpu = render_wall = encode_cpu = 0.0
    pairs = 0
    for k, pattern in enumerate(PATTERNS):
        sim = SequenceSimulator(
            SynthConfig(
                user=k + 2, pattern=pattern, controller="v2", frames=args.frames, seed=k, size=size
            )
        )
        sim.render_frame(0)  # warm-up (tables, caches)
        for i in range(1, args.frames):
            c0, w0 = time.process_time(), time.perf_counter()
            fr = sim.render_frame(i)
            c1, w1 = time.process_time(), time.perf_counter()
            cv2.imencode(".png", fr.image0)
            cv2.imencode(".png", fr.image1)
            c2 = time.process_time()
            render_cpu += c1 - c0
            render_wall += w1 - w0
            encode_cpu += c2 - c1
            pairs += 1
    per_pair_ms = 1000 * render_cpu / pairs
    print(
        f"machine: {platform.node()} {platform.machine()}, {os.cpu_count()} cores, "
        f"load {os.getloadavg()[0]:.1f}"
    )
    print(
        f"render {size[0]}x{size[1]}: {pairs} stereo pairs, {per_pair_ms:.1f} ms CPU per pair "
        f"-> {pairs / render_cpu:.1f} pairs/s per core (wall {pairs / render_wall:.1f} pairs/s); "
        f"target >= 25"
    )
    print(
        f"PNG encode of the same pairs: {1000 * encode_cpu / pairs:.1f} ms CPU per pair; "
        f"render / encode = {render_cpu / encode_cpu:.2f}"
    )
    end_to_end(size, args.write_frames)


class PhaseClock:
    """Exclusive CPU time per phase: each wrapped call's time, less that of wrapped calls
    inside it (a stack), so the phases add up to the time of the calls they cover."""

    def __init__(self) -> None:
        self.cpu: dict[str, float] = {}
        self._stack: list[list] = []

    def wrap(self, fn, phase: str):
        def timed(*a, **k):
            frame = [phase, time.process_time(), 0.0]
            self._stack.append(frame)
            try:
                return fn(*a, **k)
            finally:
                self._stack.pop()
                spent = time.process_time() - frame[1]
                self.cpu[phase] = self.cpu.get(phase, 0.0) + spent - frame[2]
                if self._stack:
                    self._stack[-1][2] += spent

        return timed


@contextlib.contextmanager
def phases(clock: PhaseClock) -> Iterator[None]:
    """The simulator's and the writer's steps timed, by patching their classes (restored)."""
    from inspector.recording import messages
    from inspector.recording import writer as writer_module
    from inspector.recording.writer import SequenceWriter
    from inspector.synth import imu, motion, render, scene, sequence

    sim = sequence.SequenceSimulator
    patches = [
        (motion.Motion, "evaluate", "motion"),
        (scene.SceneBuilder, "build", "render"),
        (render.Renderer, "render_full", "render"),
        (render.Renderer, "render", "render"),
        (sim, "render_frame", "truth"),  # its own time: poses, marker visibility, the record
        (sim, "_vicon_stream", "vicon"),
        (imu.ImuModel, "sample", "imu"),
        (messages.cv2, "imencode", "encode"),
        (writer_module.json, "dumps", "encode"),
        (SequenceWriter, "write_images", "write"),
        (SequenceWriter, "write_image", "write"),
        (SequenceWriter, "write_json", "write"),
        (SequenceWriter, "write_pose", "write"),
        (SequenceWriter, "close", "write"),
    ]
    saved = []
    for owner, name, phase in patches:
        if not hasattr(owner, name):
            continue
        saved.append((owner, name, owner.__dict__.get(name, getattr(owner, name))))
        setattr(owner, name, clock.wrap(getattr(owner, name), phase))
    try:
        yield
    finally:
        for owner, name, fn in reversed(saved):
            setattr(owner, name, fn)


def end_to_end(size: tuple[int, int], frames: int) -> None:
    """``inspector synth`` then ``inspector label`` of one capture, CPU time per phase."""
    from inspector.labelling.pipeline import label_capture

    cfg = SynthConfig(user=3, pattern="circles", controller="v1", frames=frames, seed=1, size=size)
    with tempfile.TemporaryDirectory() as tmp:
        raw, lab = Path(tmp) / "raw.mcap", Path(tmp) / "labelled.mcap"
        # Unpatched first: the rates; then patched: where the time goes.
        c0 = time.process_time()
        SequenceSimulator(cfg).write(raw)
        c1 = time.process_time()
        label_capture(raw, lab)
        c2 = time.process_time()
        clock = PhaseClock()
        with phases(clock):
            p0 = time.process_time()
            clock.wrap(lambda: SequenceSimulator(cfg).write(raw), "other")()
            p1 = time.process_time()
    synth_s, label_s = c1 - c0, c2 - c1
    print(
        f"end to end, {size[0]}x{size[1]}, {frames} frames + the calibration captures (24 "
        f"hand-eye views, tip pivot), 1 thread:"
    )
    print(
        f"  synth {synth_s:.1f} s CPU -> {frames / synth_s:.2f} frames/s per core; label "
        f"{label_s:.1f} s -> {frames / label_s:.2f} frames/s per core; synth + label "
        f"{frames / (synth_s + label_s):.2f} frames/s per core"
    )
    total = p1 - p0
    print(f"  synth by phase (timed run, {total:.1f} s CPU with the timers):")
    for phase in ("motion", "render", "truth", "vicon", "imu", "encode", "write", "other"):
        t = clock.cpu.get(phase, 0.0)
        share = 100 * t / total
        print(f"    {phase:7s} {t:6.2f} s  {share:5.1f} %  {1000 * t / frames:7.1f} ms/frame")
    print(
        "  (other: merging the streams, calibration-capture setup, the simulator's set-up; "
        "render includes the hand-eye and tip calibration images)"
    )


if __name__ == "__main__":
    main()
