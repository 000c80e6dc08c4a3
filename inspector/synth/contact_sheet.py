"""A contact sheet: one frame of each movement pattern in a labelled grid, to judge the look."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from .controller import VERSIONS
from .patterns import PATTERNS
from .sequence import SequenceSimulator, SynthConfig

_FRAMES = 75


def contact_sheet(
    *,
    seed: int = 0,
    size: tuple[int, int] = (640, 480),
    cell_width: int = 480,
    columns: int = 4,
    both_cameras: bool = False,
) -> NDArray[np.uint8]:
    """Renders frame 60 (2 s in) of each of the 13 patterns, users and controllers varying.

    Returns:
        (H, W) uint8 grid image, each cell labelled with pattern, user, controller and lighting.
    """
    cells = []
    for k, pattern in enumerate(PATTERNS):
        cfg = SynthConfig(
            user=(k * 7) % 20 + 1,
            pattern=pattern,
            controller=VERSIONS[k % 3],
            frames=_FRAMES,
            seed=seed + k,
            size=size,
        )
        sim = SequenceSimulator(cfg)
        fr = sim.render_frame(60)
        img = np.hstack([fr.image0, fr.image1]) if both_cameras else fr.image0
        w = cell_width * (2 if both_cameras else 1)
        h = int(round(img.shape[0] * w / img.shape[1]))
        cell = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
        vis = sum(m["visible0"] for m in fr.truth["markers"])
        label = f"{pattern}  u{cfg.user:02d} {cfg.controller} {sim.lighting.name}  markers:{vis}"
        cv2.rectangle(cell, (0, 0), (w, 22), 0, -1)
        cv2.putText(cell, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, 255, 1, cv2.LINE_AA)
        cells.append(cell)
    rows = -(-len(cells) // columns)
    h, w = cells[0].shape
    sheet = np.zeros((rows * h, columns * w), np.uint8)
    for i, cell in enumerate(cells):
        r, c = divmod(i, columns)
        sheet[r * h : (r + 1) * h, c * w : (c + 1) * w] = cell
    return sheet


def save_contact_sheet(path: str | Path, **kwargs: Any) -> Path:
    """Renders the contact sheet (``kwargs``: :func:`contact_sheet`'s) and writes it as PNG.

    Raises:
        InputError: the path cannot be written (checked before rendering).
        OutputError: the file system failed (disk full...); nothing is replaced.
    """
    from inspector.outputs import check_output, write_bytes

    path = Path(path)
    check_output(path)
    sheet = contact_sheet(**kwargs)
    ok, buf = cv2.imencode(".png", sheet)
    write_bytes(path, buf.tobytes())
    return path
