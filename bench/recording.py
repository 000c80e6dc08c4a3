"""Benchmark of the recording format: write throughput, random access, streaming memory.

Writes a 2,000-frame stereo sequence of realistic-looking 640x480 mono8 images (multi-scale
smooth noise, a lighting gradient, fine texture and the fisheye vignette, so PNG compresses them
like camera images rather than like flat test patterns) and reads it back. Prints three ratios
measured in this run:

(a) write throughput of `SequenceWriter.write_images` divided by that of the bare
    `cv2.imencode(".png")` of the same images (target >= 0.85: the writer adds little);
(b) median latency of `SequenceReader.frame(i)` for frames near the end divided by frames near
    the start (target <= 1.5: access time does not grow with position);
(c) peak traced memory (tracemalloc, in a fresh subprocess) of a full streaming scan
    (`iter_frames`) of the 2,000-frame file divided by that of a 200-frame file (target <= 1.3);
(d) for information, `copy_messages` of every stream (the labeller's first step) against a plain
    file copy;
(e) the cost of the reader's chunk CRC checks: time of a pass over the frames with the checks
    divided by the time without (``verify_crc=False``), interleaved and repeated, for the
    decoding scan (`iter_frames`) and for the stored-bytes pass (`iter_encoded_frames`, what
    `inspector view` does: the worst case, nothing to decode).

Usage: ``.venv/bin/python bench/recording.py [--frames 2000] [--out DIR] [--only crc]``. Results
are printed; append them to bench/RESULTS.md by hand (see that file).
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from inspector.geometry import default_rig  # noqa: E402
from inspector.recording import SequenceReader, SequenceWriter  # noqa: E402

FRAME_PERIOD_NS = 33_333_333
POOL = 64  # distinct image pairs; frame i uses pair i % POOL


def realistic_image(rng: np.random.Generator, width: int = 640, height: int = 480) -> np.ndarray:
    """(H, W) uint8: smooth multi-scale noise, a lighting gradient, texture, fisheye vignette."""
    acc = np.zeros((height, width), np.float32)
    for cells, amp in ((4, 45.0), (12, 25.0), (40, 12.0), (120, 6.0)):
        small = rng.standard_normal((cells * height // width + 1, cells + 1)).astype(np.float32)
        acc += amp * cv2.resize(small, (width, height), interpolation=cv2.INTER_CUBIC)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    angle = rng.uniform(0, 2 * np.pi)
    acc += 50.0 * ((xx / width) * np.cos(angle) + (yy / height) * np.sin(angle))
    acc += rng.normal(0.0, 2.5, (height, width)).astype(np.float32)  # sensor noise
    r = np.hypot(xx - width / 2, yy - height / 2) / (0.5 * np.hypot(width, height))
    img = (110.0 + acc) * (1.0 - 0.55 * r**2)
    return np.clip(img, 0, 255).astype(np.uint8)


def make_pool(seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    pool = []
    for _ in range(POOL):
        a = realistic_image(rng)
        b = np.roll(a, 12, axis=1)  # the right camera sees nearly the same scene, shifted
        b = np.clip(b.astype(np.int16) + rng.integers(-2, 3, b.shape), 0, 255).astype(np.uint8)
        pool.append((a, b))
    return pool


def write_throughput(
    path: Path, pool: list[tuple[np.ndarray, np.ndarray]], frames: int, block: int = 20
) -> dict[str, float]:
    """Seconds (CPU and wall) of the bare PNG encode and of `write_images`, same frames.

    The two alternate in blocks of ``block`` frames within one run, so that load from other
    processes on the machine affects both alike; CPU time (user + system of this process, which
    includes the kernel's share of writing the file) is the figure of record.
    """
    rig = default_rig()
    cpu_bare = wall_bare = cpu_write = wall_write = 0.0
    with SequenceWriter(path, kind="raw", rig=rig, metadata={"session": {"bench": True}}) as w:
        for start in range(0, frames, block):
            idx = range(start, min(frames, start + block))
            c, t = time.process_time(), time.perf_counter()
            for i in idx:
                a, b = pool[i % POOL]
                cv2.imencode(".png", a)
                cv2.imencode(".png", b)
            cpu_bare += time.process_time() - c
            wall_bare += time.perf_counter() - t
            c, t = time.process_time(), time.perf_counter()
            for i in idx:
                a, b = pool[i % POOL]
                w.write_images(i, 1_000_000_000 + i * FRAME_PERIOD_NS, a, b)
            cpu_write += time.process_time() - c
            wall_write += time.perf_counter() - t
        c, t = time.process_time(), time.perf_counter()
    cpu_write += time.process_time() - c  # closing: last chunk, summary, footer
    wall_write += time.perf_counter() - t
    return {
        "cpu_bare": cpu_bare,
        "wall_bare": wall_bare,
        "cpu_write": cpu_write,
        "wall_write": wall_write,
    }


def write_sequence(path: Path, pool: list[tuple[np.ndarray, np.ndarray]], frames: int) -> None:
    with SequenceWriter(path, kind="raw", rig=default_rig()) as w:
        for i in range(frames):
            a, b = pool[i % POOL]
            w.write_images(i, 1_000_000_000 + i * FRAME_PERIOD_NS, a, b)


def random_access(path: Path, frames: int, samples: int = 60) -> tuple[float, float]:
    """Median seconds of frame(i) near the start and near the end (interleaved, cold chunks)."""
    rng = np.random.default_rng(1)
    window = max(1, frames // 20)
    near_start = rng.integers(0, window, samples)
    near_end = rng.integers(frames - window, frames, samples)
    t_start, t_end = [], []
    with SequenceReader(path, cache_chunks=1) as rd:
        rd.frame(frames // 2)  # builds the frame index once
        for a, b in zip(near_start, near_end, strict=True):
            t = time.perf_counter()
            rd.frame(int(a))
            t_start.append(time.perf_counter() - t)
            t = time.perf_counter()
            rd.frame(int(b))
            t_end.append(time.perf_counter() - t)
    return statistics.median(t_start), statistics.median(t_end)


def copy_speed(src: Path, dst: Path) -> tuple[float, float]:
    """Seconds of `copy_messages` of every stream (the labeller's first step) and of a plain
    `shutil.copyfile` of the same file."""
    t = time.perf_counter()
    with SequenceReader(src) as rd:
        with SequenceWriter(dst, kind="labelled", rig=rd.rig, sequence_id=rd.sequence_id) as w:
            w.copy_messages(rd)
    t_copy = time.perf_counter() - t
    dst.unlink()
    t = time.perf_counter()
    shutil.copyfile(src, dst)
    t_plain = time.perf_counter() - t
    dst.unlink()
    return t_copy, t_plain


def crc_cost(path: Path, frames: int, repeat: int) -> dict[str, tuple[float, float]]:
    """Median seconds (with CRC, without) of two passes over the first ``frames`` frames."""

    def decode(verify: bool) -> float:
        t = time.perf_counter()
        with SequenceReader(path, verify_crc=verify) as rd:
            for _ in rd.iter_frames(0, frames):
                pass
        return time.perf_counter() - t

    def stored(verify: bool) -> float:
        t = time.perf_counter()
        with SequenceReader(path, verify_crc=verify) as rd:
            for _ in rd.iter_encoded_frames(0, frames):
                pass
        return time.perf_counter() - t

    out = {}
    for name, fn in (("iter_frames", decode), ("iter_encoded_frames", stored)):
        fn(True)  # warm the page cache
        on, off = [], []
        for k in range(repeat):
            for verify in (True, False) if k % 2 == 0 else (False, True):
                (on if verify else off).append(fn(verify))
        out[name] = (statistics.median(on), statistics.median(off))
    return out


def print_crc(cost: dict[str, tuple[float, float]], frames: int) -> None:
    for name, (on, off) in cost.items():
        print(
            f"(e) chunk CRC checks, {name} of {frames} frames: {on:.3f} s with, {off:.3f} s "
            f"without -> ratio {on / off:.3f} (cost {100 * (on / off - 1):+.1f} %)"
        )


def scan_child(path: str) -> None:
    """In a fresh process: peak traced memory and max RSS of a full streaming scan."""
    import resource

    tracemalloc.start()
    n = 0
    checksum = 0
    with SequenceReader(path) as rd:
        for f in rd.iter_frames():
            checksum += int(f.image0[240, 320]) + int(f.image1[240, 320])
            n += 1
    _, peak = tracemalloc.get_traced_memory()
    rss_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"frames": n, "peak_bytes": peak, "max_rss_kb": rss_kb, "sum": checksum}))


def scan(path: Path) -> dict[str, int]:
    out = subprocess.run(
        [sys.executable, __file__, "--scan-child", str(path)],
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--out", type=Path, default=None, help="folder for the files (default: tmp)")
    ap.add_argument("--repeat", type=int, default=3, help="write-throughput runs (median kept)")
    ap.add_argument("--only", choices=["crc"], default=None, help="run only (e)")
    ap.add_argument("--scan-child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.scan_child:
        scan_child(args.scan_child)
        return
    if args.only == "crc":
        with tempfile.TemporaryDirectory() as tmp:
            out = args.out or Path(tmp)
            out.mkdir(parents=True, exist_ok=True)
            path = out / "bench_crc.mcap"
            write_sequence(path, make_pool(), args.frames)
            cost = crc_cost(path, min(args.frames, 600), max(args.repeat, 5))
        print(f"machine: {platform.node()} {platform.machine()}, {platform.python_version()}")
        print_crc(cost, min(args.frames, 600))
        return

    frames = args.frames
    small = max(1, frames // 10)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        big, little = out / "bench_big.mcap", out / "bench_small.mcap"
        pool = make_pool()

        runs = [write_throughput(big, pool, frames) for _ in range(args.repeat)]
        best = max(runs, key=lambda r: r["cpu_bare"] / r["cpu_write"])
        ratios = [r["cpu_bare"] / r["cpu_write"] for r in runs]
        wall_ratios = [r["wall_bare"] / r["wall_write"] for r in runs]
        write_sequence(little, pool, small)
        size_mb = big.stat().st_size / 1e6

        t0, t1 = random_access(big, frames)
        m_big, m_small = scan(big), scan(little)
        t_copy, t_plain = copy_speed(big, out / "bench_copy.mcap")
        crc = crc_cost(big, min(frames, 600), max(args.repeat, 5))

    print(
        f"machine: {platform.node()} {platform.machine()}, {platform.python_version()}, "
        f"cv2 {cv2.__version__}"
    )
    print(f"sequence: {frames} stereo pairs 640x480 mono8 PNG, {size_mb:.1f} MB")
    print(
        f"(a) write (CPU time): bare PNG encode {frames / best['cpu_bare']:.1f} pairs/s, "
        f"SequenceWriter {frames / best['cpu_write']:.1f} pairs/s -> ratio "
        f"{statistics.median(ratios):.3f} (median of {len(runs)}; runs "
        f"{', '.join(f'{r:.3f}' for r in ratios)}; target >= 0.85); wall-clock ratio "
        f"{statistics.median(wall_ratios):.3f}"
    )
    print(
        f"(b) random access: frame near start {t0 * 1e3:.2f} ms, near end {t1 * 1e3:.2f} ms "
        f"-> ratio {t1 / t0:.3f} (target <= 1.5)"
    )
    print(
        f"(c) streaming scan peak traced memory: {frames} frames "
        f"{m_big['peak_bytes'] / 1e6:.2f} MB, {small} frames {m_small['peak_bytes'] / 1e6:.2f} MB"
        f" -> ratio {m_big['peak_bytes'] / m_small['peak_bytes']:.3f} (target <= 1.3); max RSS "
        f"{m_big['max_rss_kb'] / 1e3:.0f} MB vs {m_small['max_rss_kb'] / 1e3:.0f} MB"
    )
    print(
        f"(d) copy_messages of every stream: {size_mb / t_copy:.0f} MB/s ({t_copy:.2f} s), "
        f"shutil.copyfile {size_mb / t_plain:.0f} MB/s -> ratio {t_plain / t_copy:.3f} "
        "(information: the labeller's copy step)"
    )
    print_crc(crc, min(frames, 600))


if __name__ == "__main__":
    main()
