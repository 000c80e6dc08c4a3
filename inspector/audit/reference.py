"""The simulator's own marker-free render of a simulated frame, and its object mask.

A simulated capture's ``session`` metadata holds everything the frames were rendered from
(user, pattern, controller, lighting, frames, seed, size, marker mode); the simulator draws each
frame's sensor noise from a stream keyed by the frame index, so frame i renders the same on its
own. Rendering frame i again with ``markers="never"`` therefore gives the frame as it would have
been captured with no marker on the controller: the exact counterfactual that the audit's
inpainting approximates, and the check of that approximation. The same render's object mask
says which pixels are hand and controller (where the null disks go).

:meth:`SimulatedReference.frame` refuses (returns None with a reason) when the render does not
reproduce the recording away from the markers, e.g. a recording made by another version of the
simulator.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["ReferenceFrame", "SimulatedReference"]

log = logging.getLogger(__name__)

#: Object ids of the simulator's mask that the null disks may cover (right hand, controller).
HAND_IDS = (1, 2)
MARKER_ID = 3


@dataclass(frozen=True)
class ReferenceFrame:
    """The marker-free render of one frame.

    Attributes:
        images: {cam: (H, W) uint8} the frame rendered with no marker.
        captured: {cam: (H, W) uint8} the frame rendered as the recording was (to check that
            the render reproduces it).
        masks: {cam: (H, W) uint8} object ids of that render
            (:mod:`inspector.synth.render`: 1 hand, 2 controller, 3 marker).
    """

    images: dict[int, NDArray[np.uint8]]
    captured: dict[int, NDArray[np.uint8]]
    masks: dict[int, NDArray[np.uint8]]

    def mismatch(self, cam: int, recorded: NDArray[np.uint8]) -> float:
        """Largest |render - recording| of ``cam``, grey levels (0: reproduced exactly)."""
        d = np.abs(self.captured[cam].astype(np.int16) - recorded.astype(np.int16))
        return float(d.max()) if d.size else 0.0

    def surface(self, cam: int) -> NDArray[np.bool_]:
        """(H, W) bool: right hand and controller pixels of ``cam``."""
        return np.isin(self.masks[cam], HAND_IDS)

    def marker_pixels(self, cam: int) -> NDArray[np.bool_]:
        """(H, W) bool: pixels the renderer drew a marker on (coverage >= 0.5)."""
        return self.masks[cam] == MARKER_ID


class SimulatedReference:
    """Re-renders frames of a simulated capture.

    Args:
        session: the recording's ``session`` metadata (``simulated: true``).
        image_size: (width, height) of the recording's images.
    """

    def __init__(self, session: Mapping[str, Any], image_size: tuple[int, int]) -> None:
        from inspector.synth import SequenceSimulator, SynthConfig, parse_size

        size = parse_size(str(session["size"]))
        if size != tuple(image_size):
            raise ValueError(f"session size {size} but images {image_size}")
        cfg = SynthConfig(
            user=int(session["user"]),
            pattern=str(session["pattern"]),
            controller=str(session["controller"]),
            frames=int(session["frames"]),
            seed=int(session["seed"]),
            size=size,
            lighting=str(session["lighting"]),
            markers=str(session.get("markers", "as-captured")),
        )
        self.sim = SequenceSimulator(cfg)

    @classmethod
    def for_recording(
        cls, metadata: Mapping[str, Any], image_size: tuple[int, int]
    ) -> SimulatedReference | None:
        """The reference of a simulated recording, or None (not simulated, or unusable)."""
        session = metadata.get("session") or {}
        if not session.get("simulated"):
            return None
        try:
            return cls(session, image_size)
        except (KeyError, ValueError, TypeError) as exc:
            log.warning(
                "no simulator reference: the session metadata does not rebuild it (%s)", exc
            )
            return None
        except Exception as exc:  # an InputError of the simulator's validation
            log.warning("no simulator reference: %s", exc)
            return None

    def frame(self, index: int, cams: tuple[int, ...] = (0, 1)) -> ReferenceFrame:
        """Renders frame ``index`` with no marker (images) and as captured (masks)."""
        never = self.sim.render_frame(int(index), markers="never")
        masked = self.sim.render_frame(int(index), with_mask=True)
        images = {0: never.image0, 1: never.image1}
        captured = {0: masked.image0, 1: masked.image1}
        masks = {0: masked.mask0, 1: masked.mask1}
        return ReferenceFrame(
            {c: images[c] for c in cams},
            {c: captured[c] for c in cams},
            {c: m for c in cams if (m := masks[c]) is not None},
        )
