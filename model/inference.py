"""Running a built variant over frames (torch or onnxruntime) and lifting its detections.

Lifting asks the variant's field components (``model.fields``), in order: position components
set the per-camera tips and the 3D tip with its validity flag (the one rule of
``inspector.geometry.lift``), orientation components the rotation.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from inspector.geometry.rig import StereoRig
from inspector.geometry.transforms import ypr_from_R

from .fields import LiftContext, Lifted, LiftState
from .frames import FrameSet
from .postprocess import Detections
from .ssd import SSDAFOutput
from .variants import SSDAFParts

__all__ = ["Runtime", "lift_detection", "run_frames", "torch_runtime"]

Runtime = Callable[[torch.Tensor], SSDAFOutput]


def torch_runtime(parts: SSDAFParts) -> Runtime:
    """The model itself, in eval mode, without autograd."""
    model = parts.model.eval()

    def run(x: torch.Tensor) -> SSDAFOutput:
        with torch.inference_mode():
            return model(x)

    return run


def run_frames(
    parts: SSDAFParts,
    frames: FrameSet,
    *,
    runtime: Runtime | None = None,
    batch_size: int = 16,
    cam: int = 0,
    top_k: int = 5,
) -> list[Detections]:
    """Detections of every frame (stereo input, or camera ``cam``'s image for mono variants).

    Returns:
        one ``Detections`` per frame, top ``top_k`` after NMS, pixels of the network input.
    """
    run = runtime or torch_runtime(parts)
    out: list[Detections] = []
    anchors = parts.model.anchors
    for start in range(0, len(frames), batch_size):
        idx = np.arange(start, min(len(frames), start + batch_size))
        x, _ = frames.batch(idx, stereo=parts.stereo, cams=np.full(len(idx), cam))
        out.extend(parts.postprocess(run(x), anchors, top_k=top_k))
    return out


def detection_fields(det: Detections, k: int) -> dict[str, np.ndarray]:
    """The decoded fields of detection ``k`` as numpy arrays."""
    return {name: v[k].detach().cpu().numpy() for name, v in det.fields.items()}


def lift_detection(
    parts: SSDAFParts, det: Detections, k: int, rig: StereoRig | LiftContext
) -> Lifted:
    """Detection ``k`` of a frame, lifted by the variant's components.

    Args:
        parts: the variant.
        det: one frame's detections.
        k: which detection.
        rig: the recording's rig scaled to the network input (or a ``LiftContext`` holding it,
            to set the range limit or the stereo depth mode).

    Returns:
        ``Lifted``: tips per camera (pixels of the network input), the 3D tip in cam0 (metres)
        with its flag, the orientation and per-component extras.
    """
    ctx = rig if isinstance(rig, LiftContext) else LiftContext(rig)
    fields = detection_fields(det, k)
    state = LiftState()
    for comp in parts.components:
        comp.lift(fields, ctx, state)
    R = state.R_cam0_tip
    return Lifted(
        tip_uv={c: np.asarray(v, np.float64) for c, v in state.tip_uv.items()},
        tip_z=dict(state.tip_z),
        tip_cam0_xyz=state.tip_cam0_xyz,
        tip_flag=state.tip_flag,
        R_cam0_tip=R,
        ypr=None if R is None else np.array(ypr_from_R(R), dtype=np.float64),
        extras=dict(state.extras),
    )
