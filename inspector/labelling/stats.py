"""Dataset statistics of labelled sequences (paper §3.4): heatmap, histograms, counts per rule.

Over the frames the cleaning rules keep:

- heatmap of the pixels occupied by the hand and controller, per camera: for each frame the
  region inside the hand cube's projection is filled and counted. The region is the convex hull
  of the cube's edges sampled and projected through the fisheye model (the same curves the
  annotations draw), clipped to the image; it is tighter than the 2D box, which also counts the
  box's empty corners;
- histograms of the cam0 2D box width and height (pixels), of the tip position x, y, z in cam0
  (metres), and of roll, pitch, yaw of ``T_cam0_tip`` (degrees; ``geometry.ypr_from_R``
  convention);
- counts of frames kept and dropped per rule over all frames.

``DatasetStats`` accumulates frame by frame, so memory does not grow with the dataset beyond one
float per frame per histogram.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from inspector.errors import RecordingError
from inspector.geometry.camera_model import CameraModel
from inspector.geometry.transforms import FloatArray, se3_apply, ypr_from_R
from inspector.recording.inputs import require_labels
from inspector.recording.records import FrameLabel

from .cleaning import REASONS
from .cube import CUBE_EDGES, HAND_CUBE_TIP

__all__ = ["HISTOGRAM_BINS", "DatasetStats", "accumulate", "write_figures"]

#: Bin edges of every histogram: name -> (edges, unit).
HISTOGRAM_BINS: dict[str, tuple[NDArray[np.float64], str]] = {
    "box_width": (np.arange(0.0, 641.0, 10.0), "px"),
    "box_height": (np.arange(0.0, 481.0, 10.0), "px"),
    "x": (np.linspace(-1.0, 1.0, 81), "m"),
    "y": (np.linspace(-1.0, 1.0, 81), "m"),
    "z": (np.linspace(-0.2, 1.2, 71), "m"),
    "roll": (np.linspace(-180.0, 180.0, 73), "deg"),
    "pitch": (np.linspace(-90.0, 90.0, 37), "deg"),
    "yaw": (np.linspace(-180.0, 180.0, 73), "deg"),
}

_s = np.linspace(0.0, 1.0, 8)
_CUBE_SURFACE_TIP = (
    HAND_CUBE_TIP[CUBE_EDGES[:, 0], None, :] * (1 - _s)[None, :, None]
    + HAND_CUBE_TIP[CUBE_EDGES[:, 1], None, :] * _s[None, :, None]
).reshape(-1, 3)


def _ypr_deg(T: NDArray[np.float64]) -> tuple[float, float, float]:
    y, p, r = ypr_from_R(T[:3, :3])
    return float(np.degrees(y)), float(np.degrees(p)), float(np.degrees(r))


@dataclass
class DatasetStats:
    """Accumulated statistics.

    Attributes:
        width, height: image size, pixels.
        heatmaps: (2, height, width) uint32, frames covering each pixel, cam0 and cam1.
        values: histogram name -> list of values of the kept frames.
        counts: rule -> frames carrying it, plus ``kept``, ``dropped``, ``total``.
        sequences: sequence ids accumulated.
    """

    width: int = 640
    height: int = 480
    heatmaps: NDArray[np.uint32] = field(init=False)  # (2, height, width): __post_init__
    values: dict[str, list[float]] = field(default_factory=lambda: {k: [] for k in HISTOGRAM_BINS})
    counts: dict[str, int] = field(
        default_factory=lambda: {**{r: 0 for r in REASONS}, "kept": 0, "dropped": 0, "total": 0}
    )
    sequences: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.heatmaps = np.zeros((2, self.height, self.width), dtype=np.uint32)

    def add(
        self,
        record: FrameLabel,
        cameras: tuple[CameraModel, CameraModel] | None = None,
        T_cam1_cam0: FloatArray | None = None,
    ) -> None:
        """Adds one ``/labels`` record.

        Args:
            record: the frame's label.
            cameras: (cam0, cam1) camera models to fill the cube hull with the sampled edges;
                None: the hull of the 8 projected corners stored in the record.
            T_cam1_cam0: (4, 4) float64, metres, required with ``cameras``.
        """
        if cameras is not None and T_cam1_cam0 is None:
            raise ValueError("DatasetStats.add: T_cam1_cam0 is required with cameras")
        self.counts["total"] += 1
        for r in record.reasons:
            if r in self.counts:
                self.counts[r] += 1
        if not record.kept:
            self.counts["dropped"] += 1
            return
        self.counts["kept"] += 1
        T = record.T_cam0_tip
        x, y, z = T[:3, 3]
        yaw, pitch, roll = _ypr_deg(T)
        for k, v in (("x", x), ("y", y), ("z", z), ("yaw", yaw), ("pitch", pitch), ("roll", roll)):
            self.values[k].append(float(v))
        box = record.cams[0].box_xyxy
        if box is not None:
            self.values["box_width"].append(float(box[2] - box[0]))
            self.values["box_height"].append(float(box[3] - box[1]))
        for k, cam in enumerate(record.cams[:2]):
            if cameras is not None:
                assert T_cam1_cam0 is not None, "checked on entry"
                Tk = T if k == 0 else T_cam1_cam0 @ T
                uv, ok = cameras[k].project(se3_apply(Tk, _CUBE_SURFACE_TIP))
            else:
                uv, ok = cam.cube_uv, cam.cube_valid
            ok = ok & np.all(np.isfinite(uv), axis=1)
            if ok.sum() < 3:
                continue
            hull = cv2.convexHull(np.round(uv[ok]).astype(np.int32))
            mask = np.zeros((self.height, self.width), dtype=np.uint8)
            cv2.fillConvexPoly(mask, hull, 1)
            self.heatmaps[k] += mask

    def add_reader(self, reader, *, use_camera_model: bool = True) -> None:
        """Adds every ``/labels`` record of a labelled ``SequenceReader``."""
        require_labels(reader)
        rig = reader.rig
        if (rig.cam0.width, rig.cam0.height) != (self.width, self.height):
            raise RecordingError(
                f"images are {rig.cam0.width}x{rig.cam0.height}, the other sequences "
                f"{self.width}x{self.height}: statistics need one image size",
                path=reader.path,
            )
        cams = (rig.cam0, rig.cam1) if use_camera_model else None
        for rec in reader.labels():
            self.add(rec, cams, rig.T_cam1_cam0)
        self.sequences.append(reader.sequence_id)

    def histograms(self) -> dict[str, dict[str, Any]]:
        """name -> {edges, counts, unit, n, mean, std, min, max, p05, p50, p95}."""
        out = {}
        for name, (edges, unit) in HISTOGRAM_BINS.items():
            v = np.asarray(self.values[name], dtype=np.float64)
            counts, _ = np.histogram(np.clip(v, edges[0], edges[-1]), bins=edges)
            d: dict[str, Any] = {
                "unit": unit,
                "edges": edges.tolist(),
                "counts": counts.tolist(),
                "n": int(v.size),
            }
            if v.size:
                d.update(
                    mean=float(v.mean()),
                    std=float(v.std()),
                    min=float(v.min()),
                    max=float(v.max()),
                    p05=float(np.percentile(v, 5)),
                    p50=float(np.percentile(v, 50)),
                    p95=float(np.percentile(v, 95)),
                )
            out[name] = d
        return out

    def to_json(self) -> dict[str, Any]:
        """Every number behind the figures (the heatmaps as summary numbers plus a 4x-downsampled
        grid, so the JSON stays small)."""
        heat = {}
        for k in range(2):
            h = self.heatmaps[k]
            hh, ww = (self.height // 4) * 4, (self.width // 4) * 4
            small = h[:hh, :ww].reshape(hh // 4, 4, ww // 4, 4).sum(axis=(1, 3))
            heat[f"cam{k}"] = {
                "max_frames": int(h.max()),
                "pixels_covered": int((h > 0).sum()),
                "fraction_covered": float((h > 0).mean()),
                "downsample": 4,
                "grid": small.tolist(),
            }
        return {
            "sequences": list(self.sequences),
            "image_size": [self.width, self.height],
            "counts": dict(self.counts),
            "histograms": self.histograms(),
            "heatmap_region": "convex hull of the hand cube's projected edges (fisheye model)",
            "heatmaps": heat,
        }


#: The files `write_figures` writes into its folder.
FIGURE_FILES = ("heatmap.png", "box_size.png", "position.png", "orientation.png", "stats.json")


def figure_paths(out_dir: str | Path) -> list[Path]:
    """The paths `write_figures` will write (to check them before any work)."""
    return [Path(out_dir) / name for name in FIGURE_FILES]


def write_figures(
    stats: DatasetStats, out_dir: str | Path, *, inputs: Iterable[str | Path] = ()
) -> list[Path]:
    """Writes the §3.4 figures as PNG and ``stats.json`` into ``out_dir`` (created); returns
    the paths. Each file is written atomically (`inspector.outputs`); none may be an input.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from inspector.outputs import atomic_output, check_outputs, write_json

    inputs = list(inputs)
    check_outputs(figure_paths(out_dir), inputs=inputs, parents=True)
    out = Path(out_dir)
    paths = []

    def save(fig: Any, path: Path) -> None:
        with atomic_output(path, inputs=inputs) as tmp:
            fig.savefig(tmp, dpi=100, format="png")

    kept = stats.counts["kept"]

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for k, ax in enumerate(axes):
        im = ax.imshow(stats.heatmaps[k], cmap="inferno", interpolation="nearest")
        ax.set_title(f"cam{k}: hand + controller pixels, {kept} frames", fontsize=10)
        ax.set_xlabel("u (px)")
        ax.set_ylabel("v (px)")
        fig.colorbar(im, ax=ax, label="frames")
    fig.tight_layout()
    paths.append(out / "heatmap.png")
    save(fig, paths[-1])
    plt.close(fig)

    hists = stats.histograms()
    groups = {
        "box_size.png": ("2D box size (cam0)", ("box_width", "box_height")),
        "position.png": ("tip position in cam0", ("x", "y", "z")),
        "orientation.png": ("tip orientation in cam0", ("roll", "pitch", "yaw")),
    }
    for fname, (title, names) in groups.items():
        fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.4))
        for ax, name in zip(np.atleast_1d(axes), names, strict=True):
            h = hists[name]
            edges = np.asarray(h["edges"])
            ax.bar(edges[:-1], h["counts"], width=np.diff(edges), align="edge", color="#3b7dd8")
            ax.set_xlabel(f"{name} ({h['unit']})")
            ax.set_ylabel("frames")
        fig.suptitle(f"{title}, {kept} kept frames")
        fig.tight_layout()
        paths.append(out / fname)
        save(fig, paths[-1])
        plt.close(fig)

    paths.append(out / "stats.json")
    write_json(paths[-1], stats.to_json(), inputs=inputs, indent=1)
    return paths


def accumulate(readers: Iterable) -> DatasetStats:
    """Statistics of several labelled readers (all of one image size)."""
    stats: DatasetStats | None = None
    for r in readers:
        require_labels(r)  # before the rig: a predictions file has none
        if stats is None:
            stats = DatasetStats(width=r.rig.cam0.width, height=r.rig.cam0.height)
        stats.add_reader(r)
    if stats is None:
        raise RecordingError("no labelled sequences given")
    return stats
