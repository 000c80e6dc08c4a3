"""Image pairs as the network's input: resizing (``cv2.INTER_AREA``) and scaling to [0, 1].

Without torch, so a decoding worker (``inspector.cluster.score``) does not import it; the
preprocessing matches ``model.data`` (what the network saw in training).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ["preprocess_pairs", "resize_pairs", "scale_pairs"]


def resize_pairs(
    images: NDArray[np.uint8], *, input_size: tuple[int, int], stereo: bool
) -> NDArray[np.uint8]:
    """Image pairs at the network's input size (the first half of :func:`preprocess_pairs`).

    Args:
        images: (B, 2, H, W) uint8 pairs (cam0, cam1) in the recording's pixels.
        input_size: (h, w) of the network input.
        stereo: both images; else cam0's alone.

    Returns:
        (B, C, h, w) uint8, C = 2 (stereo) or 1, each image downscaled with ``cv2.INTER_AREA``.
    """
    h, w = input_size
    imgs = images if stereo else images[:, :1]
    if imgs.shape[2:] != (h, w):
        out = np.empty((*imgs.shape[:2], h, w), np.uint8)
        for b in range(imgs.shape[0]):
            for c in range(imgs.shape[1]):
                out[b, c] = cv2.resize(imgs[b, c], (w, h), interpolation=cv2.INTER_AREA)
        imgs = out
    return np.ascontiguousarray(imgs)


def scale_pairs(resized: NDArray[np.uint8]) -> NDArray[np.float32]:
    """:func:`resize_pairs`' output as the network input: float32 in [0, 1]."""
    return resized.astype(np.float32) / np.float32(255.0)


def preprocess_pairs(
    images: NDArray[np.uint8], *, input_size: tuple[int, int], stereo: bool
) -> NDArray[np.float32]:
    """Image pairs as the network's input (what ``model.data`` feeds it in training).

    Args:
        images: (B, 2, H, W) uint8 pairs (cam0, cam1) in the recording's pixels.
        input_size: (h, w) of the network input.
        stereo: both images as two channels; else cam0's alone.

    Returns:
        (B, C, h, w) float32 in [0, 1], C = 2 (stereo) or 1: :func:`resize_pairs` then
        :func:`scale_pairs` (``inspector.cluster`` runs the first in a decoding task and the
        second in the inference actor: a quarter of the bytes between them). No torch.
    """
    return scale_pairs(resize_pairs(images, input_size=input_size, stereo=stereo))
