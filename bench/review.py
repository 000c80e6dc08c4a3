"""Benchmark of the review queue: scoring throughput and next-item fetch time.

(a) Scoring throughput: ``score_recording`` (decode the PNG pairs from the MCAP file and resize
    them on a background thread, model inference, per-batch commits of the scores, rules, queue
    update) over an N-frame labelled recording, in frames/s, divided by the bare inference
    (``CheckpointPredictor.infer`` on the same frames, already decoded and resized) in this run.
    Target >= 0.7. ``--image-format`` picks how the recording stores its images (png, jpeg, or
    raw: foxglove.RawImage mono8, nothing to decode).
(b) Next-item fetch: median time of ``claim_next`` (the write transaction that hands a tab its
    item) and of ``peek_next`` (the read alone) with 100,000 open items queued, divided by the
    same with 100 items. Target <= 2 (the queue index makes the fetch O(log n)).

The model is the bundled checkpoint (``model/weights/*stereo3d*.pt``) when one exists, else an
untrained stereo3d network of the same architecture (the same compute; the figure is a ratio).

Usage: ``.venv/bin/python bench/review.py [--frames 128] [--repeat 3] [--batch-size 16]
[--ckpt CKPT]``.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from inspector.geometry.rig import default_rig  # noqa: E402
from inspector.recording import SequenceWriter  # noqa: E402
from inspector.review.predictor import CheckpointPredictor  # noqa: E402
from inspector.review.scoring import score_recording  # noqa: E402
from inspector.review.sources import RecordingSource  # noqa: E402
from inspector.review.store import ReviewStore  # noqa: E402

FRAME_NS = 33_333_333


def textured(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """A camera-like mono8 image (smooth noise, gradient, fine texture) so PNG works as on data."""
    import cv2

    low = cv2.resize(rng.random((h // 16, w // 16)).astype(np.float32), (w, h))
    fine = rng.normal(0, 6, (h, w))
    yy, xx = np.mgrid[0:h, 0:w]
    img = 60 + 90 * low + 30 * xx / w + fine
    return np.clip(img, 0, 255).astype(np.uint8)


def write_recording(path: Path, n: int, image_format: str = "png") -> None:
    rig = default_rig()
    h, w = rig.cam0.height, rig.cam0.width
    rng = np.random.default_rng(0)
    pool = [textured(rng, h, w) for _ in range(8)]
    with SequenceWriter(path, kind="labelled", rig=rig, image_format=image_format) as wr:
        for i in range(n):
            ts = 10**9 + FRAME_NS * i
            wr.write_images(i, ts, pool[i % 8], pool[(i + 3) % 8])
            T = np.eye(4)
            T[:3, 3] = [0.03 * np.sin(i / 9), 0.1, 0.45]
            cam = {
                "tip_uv": [320.0, 300.0],
                "tip_z": 0.45,
                "tip_in_image": True,
                "box_xyxy": [280.0, 260.0, 360.0, 340.0],
            }
            wr.write_json(
                "/labels",
                ts,
                {
                    "frame_index": i,
                    "timestamp_ns": ts,
                    "kept": True,
                    "reasons": [],
                    "T_cam0_tip": T.ravel().tolist(),
                    "T_vicon_cam0": np.eye(4).ravel().tolist(),
                    "cams": [cam, dict(cam, tip_uv=[300.0, 300.0])],
                },
            )


def checkpoint(tmp: Path, given: Path | None) -> tuple[Path, str]:
    if given is not None:
        return given, "given"
    bundled = sorted((ROOT / "model" / "weights").glob("*stereo3d*.pt"))
    if bundled:
        return bundled[0], "bundled"
    from model.checkpoint import save_checkpoint
    from model.variants import build

    p = tmp / "untrained-stereo3d.pt"
    save_checkpoint(p, build("stereo3d"))
    return p, "untrained stereo3d (no bundled checkpoint yet)"


def bench_scoring(
    tmp: Path, frames: int, batch: int, ckpt: Path, repeat: int, image_format: str = "png"
) -> dict:
    """Best of ``repeat`` interleaved runs of each (the machine is shared: best-of is stabler).

    Bare inference runs at every torch thread count from 1 to the cores; its best is the
    baseline. Scoring runs at the same thread counts (its decode thread comes on top), and each
    is divided by that one baseline, so a thread count that leaves a core to decoding is not
    flattered by a slower baseline.
    """
    import torch

    rec = tmp / "bench.mcap"
    write_recording(rec, frames, image_format)
    pred = CheckpointPredictor(ckpt)
    src = RecordingSource(rec)
    pred.bind(src.rig)
    images = src.images(list(range(frames)))
    xs = [pred.preprocess(images[i : i + batch]) for i in range(0, frames, batch)]
    counts = sorted({1, torch.get_num_threads()})
    bare: dict[int, list[float]] = {n: [] for n in counts}
    scoring: dict[int, list[float]] = {n: [] for n in counts}
    for r in range(repeat):
        for n in counts:
            torch.set_num_threads(n)
            pred.infer(xs[0])  # warm-up at this thread count
            t = time.perf_counter()
            for x in xs:
                pred.infer(x)
            bare[n].append(frames / (time.perf_counter() - t))
            with ReviewStore(tmp / f"score{r}-{n}.sqlite", create=True) as store:
                t = time.perf_counter()
                s = score_recording(store, src, pred, batch_size=batch)
                scoring[n].append(frames / (time.perf_counter() - t))
            assert s.predicted == frames
    torch.set_num_threads(counts[-1])
    src.close()
    best_bare = max(max(v) for v in bare.values())
    return {
        "bare_fps": {n: max(v) for n, v in bare.items()},
        "scoring_fps": {n: max(v) for n, v in scoring.items()},
        "best_bare_fps": best_bare,
        "ratio": {n: max(v) / best_bare for n, v in scoring.items()},
    }


def fill(store: ReviewStore, n: int) -> None:
    (store.path.parent / "x.mcap").write_bytes(b"x")
    rec = store.add_recording(str(uuid.uuid4()), store.path.parent / "x.mcap", num_frames=n)
    rng = np.random.default_rng(1)
    pr = rng.random(n) * 10
    store.sync_items(
        rec.id,
        (
            dict(
                frame_start=i,
                frame_end=i,
                ts_start_ns=i,
                ts_end_ns=i,
                rules=["tip_error"],
                primary_rule="tip_error",
                error_mm=30 + float(pr[i]) * 10,
                priority=float(pr[i]),
            )
            for i in range(n)
        ),
        model_id=None,
    )


def time_fetch(store: ReviewStore, reps: int) -> tuple[float, float]:
    claim, peek = [], []
    for k in range(reps):
        t = time.perf_counter()
        it = store.claim_next(f"r{k % 4}", f"tab{k % 4}")
        claim.append(time.perf_counter() - t)
        assert it is not None
        t = time.perf_counter()
        store.peek_next("r", token="none")
        peek.append(time.perf_counter() - t)
    return statistics.median(claim), statistics.median(peek)


def bench_fetch(tmp: Path, reps: int = 300) -> dict:
    out = {}
    for n in (100, 100_000):
        d = tmp / f"q{n}"
        d.mkdir()
        with ReviewStore(d / "review.sqlite", create=True) as store:
            fill(store, n)
            time_fetch(store, 20)  # warm the page cache
            out[n] = time_fetch(store, reps)
    return {
        "claim_100_us": out[100][0] * 1e6,
        "claim_100k_us": out[100_000][0] * 1e6,
        "peek_100_us": out[100][1] * 1e6,
        "peek_100k_us": out[100_000][1] * 1e6,
        "claim_ratio": out[100_000][0] / out[100][0],
        "peek_ratio": out[100_000][1] / out[100][1],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=128)
    ap.add_argument("--batch-size", type=int, default=16)
    ap.add_argument("--ckpt", type=Path, default=None)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--image-format",
        choices=("png", "jpeg", "raw"),
        default="png",
        help="how the benchmark recording stores its images (the format allows all three)",
    )
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        ckpt, kind = checkpoint(tmp, args.ckpt)
        print(
            f"machine: {platform.machine()}, {platform.processor() or 'cpu'}, "
            f"python {platform.python_version()}; model: {kind}"
        )
        s = bench_scoring(
            tmp, args.frames, args.batch_size, ckpt, args.repeat, image_format=args.image_format
        )
        bare = ", ".join(f"{n} thread(s) {v:.1f}" for n, v in s["bare_fps"].items())
        print(f"(a) bare inference frames/s: {bare}; best {s['best_bare_fps']:.1f}")
        for n, v in s["scoring_fps"].items():
            print(
                f"    scoring, torch {n} thread(s) + decode thread: {v:.1f} frames/s: ratio to "
                f"the best bare {s['ratio'][n]:.2f} (target >= 0.7)"
            )
        f = bench_fetch(tmp)
        print(
            f"(b) claim_next  100: {f['claim_100_us']:.0f} us, 100,000: "
            f"{f['claim_100k_us']:.0f} us: ratio {f['claim_ratio']:.2f} (target <= 2)"
        )
        print(
            f"    peek_next   100: {f['peek_100_us']:.0f} us, 100,000: "
            f"{f['peek_100k_us']:.0f} us: ratio {f['peek_ratio']:.2f}"
        )


if __name__ == "__main__":
    main()
