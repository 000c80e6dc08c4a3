"""Benchmark of ``inspector score --ray`` (issue 20) and the 547k-frame extrapolation.

What "N workers" means here. A worker is one CPU slot of the Ray instance: one inference actor
(half a CPU, torch on 1 thread) with its decoding actor (the other half), which is what
``score --ray --workers N`` starts. A scaling figure for N workers runs them on N CPUs and no
more, as on a node whose CPU slots are all busy: the local instance is sized ``num_cpus=N``
and this process is pinned (``os.sched_setaffinity``, every thread, before ``ray.init``) to N
cores, so the raylet and every worker it starts share those N cores, decoding and inference
alike. Without the pin, "1 worker" on a 2-core machine uses both cores (its decoding overlaps
inference on the second one) and the ratio measures that overlap as much as scaling.

(a) Scoring throughput on a local Ray instance (started per group, its start time printed
    apart), two groups per round:
    - pinned to 1 core (``num_cpus=1``): the single-process command (``score_recording`` as
      ``inspector score --threads 1`` runs it) and Ray with 1 worker;
    - all cores (``num_cpus`` = the cores, unpinned; 2 here): the single-process command, Ray
      with 1 worker and with 2 workers (the unpinned figures of session 3 and 4).
    Figures: 2 workers on 2 cores against 1 worker on 1 core (target >= 1.7 on 2 cores);
    Ray with 1 worker against the single-process command on the same core (target >= 0.85);
    the unpinned ratios beside them. The groups alternate, their modes run in a rotated
    order, ``--repeat`` rounds, each run on a fresh review database over the same recordings;
    each mode's figure is its median. Wall time covers the whole call (actors started and the
    checkpoint loaded, decoding, inference, commits, rules, queue); "steady" is the rate over
    the middle half of the frames (``Clock``: actor start-up and the pipeline's fill and drain
    left out).
(b) The extrapolation: time to simulate, label and score 547k stereo frames on N 16-core nodes
    from per-core rates: scoring's from (a) (the single-process command's frames per
    CPU-second times Ray's measured steady 1-worker overhead on one core), simulation's and
    labelling's given with ``--synth-fps`` / ``--label-fps`` (``bench/synth.py`` measures them,
    frames per second per core, end to end).

The recordings are ``bench/review.py``'s (640x480 textured PNG pairs, one label per frame); the
model is the bundled ``ssdaf-stereo3d`` checkpoint.

Usage: ``.venv/bin/python bench/cluster.py [--recordings 4] [--frames 96] [--repeat 3]
[--synth-fps F] [--label-fps F]``.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import uuid  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from review import checkpoint, write_recording  # noqa: E402  (bench/review.py)

from inspector.cluster.runtime import LOCAL_SYSTEM_CONFIG  # noqa: E402
from inspector.review.predictor import CheckpointPredictor  # noqa: E402
from inspector.review.scoring import score_recording  # noqa: E402
from inspector.review.sources import RecordingSource  # noqa: E402
from inspector.review.store import ReviewStore  # noqa: E402

DATASET_FRAMES = 547_000
FILE_FRAMES = 900  # synth-dataset's default frames per file
NODE_CORES = 16


class Clock:
    """Wall time of one run and its steady rate: frames per second over the middle half of the
    frames, from the commit that passes 25 % of them to the one that passes 75 %.

    The middle half, not "everything after the first commit": Ray's decoding actor decodes
    chunks ahead while the inference actor is still importing torch, and a chunk's batches are
    committed together, so the frames committed right after the first one were prepared during
    start-up and made that rate up to a third too high (a 1-worker run on 1 core looked faster
    than the single process on the same core). Between 25 % and 75 % the pipeline is full at
    both ends.
    """

    def __init__(self) -> None:
        self.t0 = time.perf_counter()
        self.ticks: list[tuple[float, int]] = []

    def tick(self, done: int) -> None:
        self.ticks.append((time.perf_counter(), done))

    def rates(self, frames: int) -> tuple[float, float]:
        wall = time.perf_counter() - self.t0
        steady = math.nan
        lo = next((t for t in self.ticks if t[1] >= 0.25 * frames), None)
        hi = next((t for t in self.ticks if t[1] >= 0.75 * frames), None)
        if lo is not None and hi is not None and hi[0] > lo[0]:
            steady = (hi[1] - lo[1]) / (hi[0] - lo[0])
        return frames / wall, steady


def run_local(db: Path, recs: list[Path], ckpt: Path, batch: int) -> tuple[float, float, float]:
    """(wall, steady, CPU) frames/s; CPU: frames per CPU-second of this process (its decode
    thread included): the per-core rate, unaffected by other jobs' load."""
    clock, done = Clock(), 0
    cpu0 = time.process_time()
    predictor = CheckpointPredictor(ckpt, threads=1)

    def step(n: int) -> None:
        nonlocal done
        done += n
        clock.tick(done)

    with ReviewStore(db, create=True) as store:
        for p in recs:
            src = RecordingSource(p)
            try:
                score_recording(store, src, predictor, batch_size=batch, progress=step)
            finally:
                src.close()
    return (*clock.rates(done), done / (time.process_time() - cpu0))


def run_ray(ray, db: Path, recs: list[Path], ckpt: Path, batch: int, workers: int):
    from inspector.cluster.score import score_on_ray

    clock, total = Clock(), [0]

    def step(done: int, n: int) -> None:
        total[0] = n
        clock.tick(done)

    with ReviewStore(db, create=True) as store:
        score_on_ray(
            ray, store, recs, ckpt, batch_size=batch, workers=workers, threads=1, progress=step
        )
    return (*clock.rates(total[0]), math.nan)


def extrapolate(score_fps: float, synth_fps: float | None, label_fps: float | None) -> None:
    print(
        f"\n(b) {DATASET_FRAMES} frames on N {NODE_CORES}-core nodes, from per-core rates "
        f"(frames/s/core): synth {synth_fps or float('nan'):.2f}, label "
        f"{label_fps or float('nan'):.2f}, score {score_fps:.2f}"
    )
    files = math.ceil(DATASET_FRAMES / FILE_FRAMES)
    print(f"    {files} files of {FILE_FRAMES} frames; one task per file (synth, label) ")
    print("    N   cores  synth+label h  (waves)   score h   total h")
    for n in (1, 2, 4, 8, 16, 32):
        cores = NODE_CORES * n
        waves = math.ceil(files / cores)
        per_file_s = 0.0
        if synth_fps and label_fps:
            per_file_s = FILE_FRAMES / synth_fps + FILE_FRAMES / label_fps
        sl_h = waves * per_file_s / 3600
        sc_h = DATASET_FRAMES / (score_fps * cores) / 3600
        print(f"  {n:3d} {cores:6d}  {sl_h:12.2f}  ({waves:4d})  {sc_h:9.2f}  {sl_h + sc_h:8.2f}")


def pin(cores: set[int]) -> None:
    """Every thread of this process (and so every process it starts from now on) on ``cores``."""
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setaffinity(int(tid), cores)
        except OSError:  # a thread that ended meanwhile
            pass


#: Measured modes: (name, label, cores of its group, Ray workers or 0 for the single process).
MODES = (
    ("local@1", "single process, 1 core", 1, 0),
    ("ray1@1", "Ray, 1 worker, 1 core", 1, 1),
    ("local", "single process, unpinned", 0, 0),
    ("ray1", "Ray, 1 worker, unpinned", 0, 1),
    ("ray2", "Ray, 2 workers, unpinned", 0, 2),
)


def run_group(ray, cores: int, tmp: Path, recs: list[Path], ckpt: Path, args, r: int, got, loads):
    """One group of a round: a Ray instance of ``cores`` CPUs (0: all, unpinned), its modes in
    a rotated order."""
    everything = os.sched_getaffinity(0)
    mask = set(sorted(everything)[:cores]) if cores else everything
    pin(mask)
    n_cpus = len(mask)
    try:
        t = time.perf_counter()
        ray.init(
            num_cpus=n_cpus,
            include_dashboard=False,
            log_to_driver=False,
            _system_config=dict(LOCAL_SYSTEM_CONFIG),  # as `--ray` starts one
        )
        print(
            f"  round {r + 1}: Ray instance of {n_cpus} CPUs on cores {sorted(mask)} started in "
            f"{time.perf_counter() - t:.1f} s (not counted)"
        )
        try:
            # The instance's first call starts its worker pool: not counted.
            run_ray(ray, tmp / f"warm-{uuid.uuid4().hex[:6]}.sqlite", recs[:1], ckpt, 16, 1)
            modes = [m for m in MODES if m[2] == cores]
            k = r % len(modes)
            for name, _label, _cores, workers in modes[k:] + modes[:k]:
                db = tmp / f"{name}-{r}-{uuid.uuid4().hex[:6]}.sqlite"
                if workers == 0:
                    got[name].append(run_local(db, recs, ckpt, args.batch_size))
                else:
                    got[name].append(run_ray(ray, db, recs, ckpt, args.batch_size, workers))
                loads.append(os.getloadavg()[0])
                print(
                    f"  round {r + 1} {name:8s}: {got[name][-1][0]:6.2f} frames/s wall, "
                    f"{got[name][-1][1]:6.2f} steady"
                )
        finally:
            ray.shutdown()
    finally:
        pin(everything)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recordings", type=int, default=4)
    ap.add_argument("--frames", type=int, default=96)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--ckpt", type=Path, default=None)
    ap.add_argument("--synth-fps", type=float, default=None, help="bench/synth.py's, per core")
    ap.add_argument("--label-fps", type=float, default=None, help="bench/synth.py's, per core")
    args = ap.parse_args()
    import ray

    cores = len(os.sched_getaffinity(0))
    print(
        f"machine: {platform.node()} {platform.machine()}, {os.cpu_count()} cores ({cores} "
        f"usable), Python {platform.python_version()}, Ray {ray.__version__}; load average "
        f"{os.getloadavg()[0]:.1f} at the start"
    )
    if cores < 2:
        sys.exit("bench/cluster.py needs 2 usable cores (the 2-worker figure)")
    got: dict[str, list[tuple[float, float, float]]] = {m[0]: [] for m in MODES}
    loads: list[float] = []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        ckpt, how = checkpoint(tmp, args.ckpt)
        recs = []
        for k in range(args.recordings):
            p = tmp / f"rec{k}.mcap"
            write_recording(p, args.frames)
            recs.append(p)
        frames = args.recordings * args.frames
        print(f"{args.recordings} recordings x {args.frames} frames 640x480 PNG, model {how}")
        for r in range(args.repeat):
            groups = (1, 0) if r % 2 == 0 else (0, 1)
            for g in groups:
                run_group(ray, g, tmp, recs, ckpt, args, r, got, loads)
    med = {
        m: (statistics.median(v[0] for v in got[m]), statistics.median(v[1] for v in got[m]))
        for m in got
    }
    print(
        f"\n(a) scoring {frames} frames, median of {args.repeat} interleaved rounds "
        f"(load average {min(loads):.1f}-{max(loads):.1f} during the rounds):"
    )
    for name, label, _c, _w in MODES:
        print(f"    {label:26s} {med[name][0]:6.2f} frames/s wall  {med[name][1]:6.2f} steady")

    def ratio(a: str, b: str) -> str:
        return f"{med[a][0] / med[b][0]:.2f} wall, {med[a][1] / med[b][1]:.2f} steady"

    print("  a worker = one CPU slot (the instance sized num_cpus=N, the bench pinned to N cores):")
    print(f"    2 workers (2 cores) / 1 worker (1 core): {ratio('ray2', 'ray1@1')} (target >= 1.7)")
    one = ratio("ray1@1", "local@1")
    print(f"    Ray 1 worker / single process, 1 core:   {one} (target >= 0.85)")
    print("  unpinned (1 worker's decoding overlaps its inference on the second core):")
    print(f"    2 workers / 1 worker:                    {ratio('ray2', 'ray1')}")
    print(f"    Ray 1 worker / single process:           {ratio('ray1', 'local')}")
    print(f"    Ray 2 workers / single process:          {ratio('ray2', 'local')}")
    cpu_fps = statistics.median(v[2] for v in got["local@1"])
    overhead = min(1.0, med["ray1@1"][1] / med["local@1"][1])
    print(
        f"    per core (CPU time of the single-process runs on 1 core): {cpu_fps:.2f} frames/s; "
        f"with Ray's measured steady overhead on 1 core ({overhead:.2f}): {cpu_fps * overhead:.2f}"
    )
    extrapolate(cpu_fps * overhead, args.synth_fps, args.label_fps)


if __name__ == "__main__":
    main()
