"""An in-memory set of labelled frames at the network's input size, and batching.

``FrameSet`` holds every frame's stereo pair (uint8, downscaled to the input size) with its
targets (``model.targets``) and where it came from (sequence, user, frame index, timestamp).
Loading it from labelled recordings is ``model.data``; this module has no I/O but ``.npz``
caching.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import torch
from numpy.typing import NDArray

from .loss import Target

__all__ = ["FrameSet", "SequenceInfo", "augment_photometric", "to_input"]

# Per-frame targets, as ``model.targets.frame_targets`` returns them (one place for the list).
TARGET_FIELDS = (
    "has_box",
    "box_xyxy",
    "tip_uv",
    "tip_z",
    "tip_range",
    "q_xyzw",
    "ypr",
    "ypr_ray",
    "keypoints_uvz",
    "T_cam0_tip",
)
# Per-camera targets handed to the loss (``model.loss.Target``), camera axis second.
PER_CAMERA_TARGETS = ("tip_uv", "tip_z", "tip_range", "q_xyzw", "ypr", "ypr_ray", "keypoints_uvz")
_ARRAYS = ("images", *TARGET_FIELDS, "seq_index", "frame_index", "timestamp_ns")


@dataclass(frozen=True)
class SequenceInfo:
    """Where a sequence's frames came from.

    Attributes:
        path: the labelled recording.
        sequence_id: its id (metadata ``hmd_inspector.sequence_id``).
        user: the session's user (metadata ``session.user``), -1 when unknown.
        rig: ``StereoRig.to_dict()`` of the recording (its own pixel size).
        width, height: the recording's image size, pixels.
    """

    path: str
    sequence_id: str
    user: int
    rig: dict[str, Any]
    width: int
    height: int

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass
class FrameSet:
    """Frames with targets, all in pixels of the network input (see ``model.targets``).

    Attributes:
        images: (N, 2, H, W) uint8 cam0 and cam1 images at the input size.
        has_box: (N, 2) bool, the frame has a GT box in cam0 / cam1 (cam0's decides whether a
            stereo sample is a positive); box_xyxy (N, 2, 4) per camera (NaN without);
            tip_uv (N, 2, 2); tip_z (N, 2); tip_range (N, 2); q_xyzw (N, 2, 4); ypr (N, 2, 3);
            ypr_ray (N, 2, 3); keypoints_uvz (N, 2, K, 3); T_cam0_tip (N, 4, 4) (float64).
        seq_index: (N,) int index into ``sequences``; frame_index (N,), timestamp_ns (N,) int64.
        sequences: the sequences the frames came from.
    """

    images: NDArray[np.uint8]
    has_box: NDArray[np.bool_]
    box_xyxy: NDArray[np.float64]
    tip_uv: NDArray[np.float64]
    tip_z: NDArray[np.float64]
    tip_range: NDArray[np.float64]
    q_xyzw: NDArray[np.float64]
    ypr: NDArray[np.float64]
    ypr_ray: NDArray[np.float64]
    keypoints_uvz: NDArray[np.float64]
    T_cam0_tip: NDArray[np.float64]
    seq_index: NDArray[np.int64]
    frame_index: NDArray[np.int64]
    timestamp_ns: NDArray[np.int64]
    sequences: list[SequenceInfo] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.images.shape[0])

    @property
    def input_size(self) -> tuple[int, int]:
        return int(self.images.shape[2]), int(self.images.shape[3])

    @property
    def users(self) -> NDArray[np.int64]:
        """(N,) user of each frame."""
        per_seq = np.array([s.user for s in self.sequences], dtype=np.int64)
        return per_seq[self.seq_index] if len(self) else np.zeros(0, np.int64)

    def subset(self, idx: NDArray[np.integer] | NDArray[np.bool_]) -> FrameSet:
        """The frames at ``idx`` (same sequence list)."""
        arrays = {k: getattr(self, k)[idx] for k in _ARRAYS}
        return FrameSet(**arrays, sequences=list(self.sequences))

    def split_by_user(self, test_users: list[int]) -> tuple[FrameSet, FrameSet]:
        """(train, test): the frames of ``test_users`` are held out, as the paper splits."""
        test = np.isin(self.users, np.asarray(test_users, dtype=np.int64))
        return self.subset(~test), self.subset(test)

    @staticmethod
    def concatenate(sets: list[FrameSet]) -> FrameSet:
        """One set from several (sequence lists are joined, indices shifted)."""
        seqs: list[SequenceInfo] = []
        parts: dict[str, list[np.ndarray]] = {k: [] for k in _ARRAYS}
        for s in sets:
            for k in _ARRAYS:
                v = getattr(s, k)
                parts[k].append(v + len(seqs) if k == "seq_index" else v)
            seqs.extend(s.sequences)
        arrays = {k: np.concatenate(v) for k, v in parts.items()}
        return FrameSet(**arrays, sequences=seqs)

    def save_npz(self, path: str | Path | BinaryIO) -> None:
        """Caches the set (images compressed) so later runs skip decoding the recordings.

        ``path``: a file name (numpy adds ``.npz`` when it lacks one) or an open binary file."""
        import json

        np.savez_compressed(
            path,
            **{k: getattr(self, k) for k in _ARRAYS},
            sequences=np.array(json.dumps([s.to_dict() for s in self.sequences])),
        )

    @classmethod
    def load_npz(cls, path: str | Path) -> FrameSet:
        import json

        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in _ARRAYS if k not in z.files]
            if missing:
                from inspector.errors import ModelError

                raise ModelError(
                    f"frame cache lacks {', '.join(missing)} (written by an older version): "
                    "delete it to rebuild it",
                    path=path,
                )
            arrays = {k: z[k] for k in _ARRAYS}
            seqs = [SequenceInfo(**d) for d in json.loads(str(z["sequences"]))]
        return cls(**arrays, sequences=seqs)

    # ----------------------------------------------------------------------------------------
    # Batching

    def batch(
        self,
        idx: NDArray[np.integer],
        *,
        stereo: bool,
        cams: NDArray[np.integer] | None = None,
    ) -> tuple[torch.Tensor, list[Target]]:
        """Network input and targets for frames ``idx``.

        Args:
            idx: (B,) frame indices.
            stereo: True stacks cam0 and cam1 as 2 channels; False takes one image.
            cams: (B,) for mono input, which camera each sample's image is (default cam0); its
                labels then fill the targets' camera slot 0 (a mono model sees one camera).

        Returns:
            (B, C, H, W) float32 images in [0, 1], and B targets (``model.loss.Target``).
        """
        idx = np.asarray(idx)
        if stereo:
            images = self.images[idx]
            cams = np.zeros(len(idx), np.int64)
        else:
            cams = np.zeros(len(idx), np.int64) if cams is None else np.asarray(cams)
            images = self.images[idx, cams][:, None]
        x = torch.from_numpy(np.ascontiguousarray(images)).float().div_(255.0)
        targets = []
        for i, c in zip(idx, cams, strict=True):
            order = [int(c), 1 - int(c)]
            has, box = bool(self.has_box[i, c]), self.box_xyxy[i, c]
            t: Target = {
                "boxes": torch.from_numpy(box[None].astype(np.float32))
                if has
                else torch.zeros((0, 4), dtype=torch.float32),
            }
            for k in PER_CAMERA_TARGETS:
                v = getattr(self, k)[i][order]
                t[k] = torch.from_numpy(np.ascontiguousarray(v[None]).astype(np.float32)).expand(
                    t["boxes"].shape[0], *v.shape
                )
            targets.append(t)
        return x, targets


def to_input(images: NDArray[np.uint8]) -> torch.Tensor:
    """(B, C, H, W) uint8 to float32 in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(images)).float().div_(255.0)


def augment_photometric(
    x: torch.Tensor,
    generator: torch.Generator,
    *,
    contrast: tuple[float, float] = (0.6, 1.4),
    brightness: float = 0.15,
) -> torch.Tensor:
    """Random contrast and brightness per sample (the same for both images of a pair).

    ``x' = clamp((x - mean) * c + mean + b, 0, 1)`` with c ~ U(contrast), b ~ U(-brightness,
    brightness); (B, C, H, W) float32 in [0, 1] in and out.
    """
    b = x.shape[0]
    c = torch.empty(b, 1, 1, 1).uniform_(*contrast, generator=generator)
    br = torch.empty(b, 1, 1, 1).uniform_(-brightness, brightness, generator=generator)
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    return ((x - mean) * c + mean + br).clamp_(0.0, 1.0)
