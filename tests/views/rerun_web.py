"""Watching Rerun's web viewer in headless Chromium: when does it show a frame with overlays?

Rerun's web viewer draws everything into one WebGL canvas, so what the page shows is read
from screenshots. Chromium runs with SwiftShader (software WebGL), as on a machine without a
GPU. ``wait_for_overlay`` polls screenshots of the cam0 fisheye view (the top-left view of the
default blueprint) until that view holds both a camera image (grey levels that vary) and the
ground truth's overlay (pixels of ``GT_STYLE``'s colour): the condition a user means by "the
first frame with overlays". Used by ``test_web_latency`` and ``bench/webview.py``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from inspector.views.style import GT_STYLE

CHROMIUM = Path("/usr/bin/chromium")
#: Chromium with software WebGL (SwiftShader through ANGLE): Rerun's viewer needs WebGL 2.
WEBGL_ARGS = [
    "--no-sandbox",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
VIEWPORT = {"width": 1400, "height": 900}
#: The cam0 fisheye view in a 1400x900 page with Rerun 0.41's panels expanded (x0, y0, x1, y1).
CAM0_VIEW = (205, 70, 495, 295)
_GT_RGB = np.asarray(GT_STYLE.color, dtype=np.int16)


@dataclass(frozen=True)
class ViewState:
    """What one screenshot of the cam0 view shows.

    Attributes:
        overlay_px: pixels within 40 (sum of |dR|+|dG|+|dB|) of the ground truth's colour.
        image_std: standard deviation of the view's grey pixels (0 when no image is drawn).
    """

    overlay_px: int
    image_std: float

    @property
    def shows_frame_with_overlays(self) -> bool:
        return self.overlay_px >= 20 and self.image_std >= 8.0


def view_state(png: bytes) -> ViewState:
    """Reads a screenshot (PNG bytes of the cam0 view's clip) into a `ViewState`."""
    bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    rgb = bgr[:, :, ::-1].astype(np.int16)
    overlay = np.abs(rgb - _GT_RGB).sum(axis=2) < 40
    spread = rgb.max(axis=2) - rgb.min(axis=2)
    grey = rgb[..., 0][(spread < 6) & ~overlay]
    return ViewState(int(overlay.sum()), float(grey.std()) if grey.size else 0.0)


def wait_for_overlay(page: Any, url: str, *, timeout_s: float) -> tuple[float, ViewState]:
    """Opens ``url`` and waits until the cam0 view shows a frame with overlays.

    Returns:
        (seconds from the call to the first screenshot that shows it, that screenshot's state).

    Raises:
        TimeoutError: not shown within ``timeout_s``.
    """
    t0 = time.monotonic()
    page.goto(url)
    x0, y0, x1, y1 = CAM0_VIEW
    clip = {"x": x0, "y": y0, "width": x1 - x0, "height": y1 - y0}
    state = ViewState(0, 0.0)
    while time.monotonic() - t0 < timeout_s:
        left_ms = max(1000.0, (timeout_s - (time.monotonic() - t0)) * 1000.0)
        state = view_state(page.screenshot(clip=clip, timeout=left_ms))
        if state.shows_frame_with_overlays:
            return time.monotonic() - t0, state
    raise TimeoutError(f"no frame with overlays within {timeout_s:.0f} s (last: {state})")
