"""Benchmark of ``inspector demo --web``: seconds until Chromium shows a frame with overlays.

Measured the way a user meets it: the clock starts when the command starts and stops at the first
screenshot in which the cam0 view shows the image with the ground truth's overlay
(``tests/views/rerun_web.py``: Chromium with SwiftShader, software WebGL, 1400x900). Each run is a
fresh command and a fresh browser (nothing cached). Configurations, interleaved and repeated:

- ``floor``: the browser's own start-up, the baseline of the same run: a recording of one image
  and one box (the GT colour) sent to the same ``rerun --serve-web`` viewer. No change to how
  hmd-inspector logs can beat it.
- ``demo``: ``inspector demo --web`` of this checkout (the committed sample, its predictions).
- ``before``: the same command of another checkout (``--before SRC``, e.g. an export of the
  commit before this work), run with this checkout's interpreter.

    python bench/webview.py --repeat 2 [--before /tmp/old-src] [--record]
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import signal
import statistics
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))


def floor_main(port: int) -> None:
    """The ``floor`` recording: one image and one GT-coloured box, then serve until killed."""
    import numpy as np
    import rerun as rr

    from inspector.views import rerun_sinks
    from inspector.views.rerun_blueprint import default_blueprint
    from inspector.views.style import GT_STYLE

    # SIGTERM (run_once stopping it) must reach the finally below, which stops the viewer.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    viewer = rerun_sinks.start_web_viewer(web_port=port)
    rec = rr.RecordingStream("hmd-inspector")
    rerun_sinks.connect(rec, viewer, default_blueprint(()))
    print(f"Rerun web viewer: {viewer.url}", flush=True)
    img = (np.random.default_rng(0).random((240, 320)) * 255).astype(np.uint8)
    rec.set_time("frame", sequence=0)
    rec.log("cam0/image", rr.Image(img))
    rec.log(
        "cam0/gt/box",
        rr.Boxes2D(array=[[100, 80, 200, 160]], array_format=rr.Box2DFormat.XYXY,
                   colors=list(GT_STYLE.color), radii=2.0),
    )  # fmt: skip
    rec.flush()
    try:
        while True:
            time.sleep(1)
    finally:
        viewer.close()


def run_once(browser, config: str, before: Path | None, timeout_s: float) -> tuple[float, float]:
    """(seconds to the printed URL, seconds to the frame with overlays) of one fresh run."""
    from views.rerun_web import VIEWPORT, wait_for_overlay

    from inspector.views.net import free_port

    port = free_port()
    env = dict(os.environ)
    if config == "floor":
        argv = [sys.executable, __file__, "--floor-port", str(port)]
    else:
        argv = [sys.executable, "-m", "inspector.cli", "demo", "--web", "--port", str(port)]
        env["PYTHONPATH"] = str(before if config == "before" else ROOT)
    t0 = time.monotonic()
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
        cwd=str(before if config == "before" else ROOT),
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        url = None
        for line in proc.stdout:
            m = re.search(r"http://\S+", line)
            if line.startswith("Rerun web viewer: ") and m:
                url = m.group(0)
                break
        if url is None:
            raise RuntimeError(f"{config}: no URL printed")
        t_url = time.monotonic() - t0
        page = browser.new_page(viewport=VIEWPORT)
        try:
            t_page, _ = wait_for_overlay(page, url, timeout_s=timeout_s)
        finally:
            page.close()
        return t_url, t_url + t_page
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--before", type=Path, default=None, help="source tree of the 'before' code")
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--record", action="store_true", help="append to bench/RESULTS.md")
    ap.add_argument("--floor-port", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.floor_port is not None:
        floor_main(args.floor_port)
        return
    from playwright.sync_api import sync_playwright
    from views.rerun_web import CHROMIUM, WEBGL_ARGS

    configs = ["floor", "demo"] + (["before"] if args.before else [])
    results: dict[str, list[tuple[float, float]]] = {c: [] for c in configs}
    loads = [os.getloadavg()[0]]
    with sync_playwright() as pw:
        for r in range(args.repeat):
            for c in configs:
                browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=WEBGL_ARGS)
                try:
                    t_url, t = run_once(browser, c, args.before, args.timeout)
                finally:
                    browser.close()
                results[c].append((t_url, t))
                loads.append(os.getloadavg()[0])
                print(f"repeat {r} {c:6s}: URL {t_url:5.1f} s, overlays {t:6.1f} s "
                      f"(load {loads[-1]:.1f})", flush=True)  # fmt: skip
    lines = [
        f"## inspector demo --web latency (bench/webview.py) — "
        f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC, {platform.machine()}, {os.cpu_count()} cores "
        "(a VM shared with other jobs), no GPU",
        "",
        f"`python bench/webview.py --repeat {args.repeat}"
        + (" --before SRC" if args.before else "")
        + "`: headless Chromium 1400x900 with SwiftShader (software WebGL), a fresh browser "
        "and command per run, configurations interleaved; seconds from starting the command "
        "to the first screenshot whose cam0 view shows the image and the GT overlay.",
        "",
        "| configuration | URL printed (s) | frame with overlays (s), median | runs |",
        "|---|---|---|---|",
    ]
    for c in configs:
        urls = [u for u, _ in results[c]]
        ts = [t for _, t in results[c]]
        lines.append(
            f"| {c} | {statistics.median(urls):.1f} | {statistics.median(ts):.1f} | "
            + ", ".join(f"{t:.1f}" for t in ts)
            + " |"
        )
    floor = statistics.median(t for _, t in results["floor"])
    demo = statistics.median(t for _, t in results["demo"])
    lines.append("")
    lines.append(
        f"- demo / floor (the browser's start-up with one image, same run): {demo / floor:.2f}"
    )
    if args.before:
        before = statistics.median(t for _, t in results["before"])
        lines.append(f"- before / demo: {before / demo:.2f}")
    lines.append(f"- load average (1 min) over the runs: {min(loads):.1f}-{max(loads):.1f}")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.record:
        with open(ROOT / "bench" / "RESULTS.md", "a", encoding="utf-8") as fh:
            fh.write("\n" + text)


if __name__ == "__main__":
    main()
