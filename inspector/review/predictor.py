"""The bundled model (``model/``) as a :class:`~inspector.review.scoring.TipPredictor`.

Preprocessing matches ``model.data``: each 640x480 image is downscaled to the network input with
``cv2.INTER_AREA`` and scaled to [0, 1]; stereo variants see both images as two channels, mono
variants cam0's. The top detection is lifted to 3D with the rig scaled to the input size
(``model.inference.lift_detection``), giving ``tip_cam0_xyz`` in metres; a tip that fails the
lifting rule (``inspector.geometry.lift``) is reported as none (NaN), never as a far-off tip.

Besides the tip, each frame's :class:`~inspector.review.scoring.PredictionBatch` row holds what
the review page draws: the top detection's score, its box in the recording's pixels and the
predicted orientation (None for position-only variants). The network predicts one box, in
cam0's image (``model.targets``: stereo variants are trained on cam0's box); cam1's box is that
box moved by the predicted stereo shift of the tip (``tip_uv1 - tip_uv0`` where the variant
predicts a cam1 tip, else the predicted 3D tip projected into both cameras), the same size.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from numpy.typing import NDArray

from inspector.errors import ModelError
from inspector.geometry.lift import scale_pixels
from inspector.geometry.rig import StereoRig
from inspector.geometry.transforms import q_wxyz_from_R, se3_apply

from .network_input import preprocess_pairs as preprocess_pairs
from .network_input import resize_pairs as resize_pairs
from .network_input import scale_pairs as scale_pairs
from .scoring import PredictionBatch

if TYPE_CHECKING:
    from model.fields import Lifted


@contextmanager
def _torch_threads(n: int | None) -> Iterator[None]:
    """torch's intra-op thread count set to ``n`` inside, the caller's restored after."""
    if n is None:
        yield
        return
    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


class CheckpointPredictor:
    """A trained checkpoint, bound to one recording's rig with :meth:`bind`.

    Args:
        ckpt: checkpoint file written by ``inspector train``.
        threads: torch intra-op threads while this predictor runs (None: torch's setting). The
            process-wide setting is restored after each call, so the caller's is never changed.

    Raises:
        ModelError: unreadable checkpoint, or a variant that does not predict a 3D tip.
    """

    def __init__(self, ckpt: str | Path, *, threads: int | None = None) -> None:
        from model.checkpoint import file_sha256, load_parts

        self.path = Path(ckpt)
        self.parts, payload = load_parts(self.path)
        if not self.parts.has_z:
            raise ModelError(
                f"variant {self.parts.config.variant!r} predicts no depth, so no 3D tip error "
                "can be computed; score with a 3D variant (e.g. stereo3d)",
                path=self.path,
            )
        self.name = str(payload.get("variant", self.parts.config.variant))
        self.checkpoint_sha256 = file_sha256(self.path)
        self.model = self.parts.model.eval()
        self.threads = int(threads) if threads else None
        self._rig_input: StereoRig | None = None
        self._rig: StereoRig | None = None

    @property
    def input_size(self) -> tuple[int, int]:
        return self.parts.config.image_size  # (height, width)

    def bind(self, rig: StereoRig) -> CheckpointPredictor:
        h, w = self.input_size
        self._rig_input = rig.scaled(w, h)
        self._rig = rig
        return self

    def _to_rec(self, uv: NDArray[np.floating]) -> NDArray[np.float64]:
        """(..., 2) pixels of the network input -> the recording's (pixel-centre convention)."""
        h, w = self.input_size
        assert self._rig is not None, "infer() checks bind(rig) first"
        s = np.array([w / self._rig.cam0.width, h / self._rig.cam0.height])
        return scale_pixels(uv, 1.0 / s)

    def _cam1_shift(self, lifted: Lifted) -> NDArray[np.float64] | None:
        """(2,) predicted move of the tip from cam0's image to cam1's, recording pixels."""
        uv = lifted.tip_uv
        if 0 in uv and 1 in uv:
            return self._to_rec(uv[1]) - self._to_rec(uv[0])
        xyz = lifted.tip_cam0_xyz
        if xyz is None or not lifted.tip_valid:
            return None
        assert self._rig is not None, "infer() checks bind(rig) first"
        p1 = se3_apply(self._rig.T_cam1_cam0, np.asarray(xyz, np.float64)[None])[0]
        uv0, ok0 = self._rig.cam0.project(np.asarray(xyz, np.float64)[None])
        uv1, ok1 = self._rig.cam1.project(p1[None])
        return uv1[0] - uv0[0] if ok0[0] and ok1[0] else None

    def preprocess(self, images: NDArray[np.uint8]) -> torch.Tensor:
        """(B, 2, H, W) uint8 -> (B, C, h, w) float32 network input."""
        return torch.from_numpy(
            preprocess_pairs(images, input_size=self.input_size, stereo=self.parts.stereo)
        )

    def infer(self, x: torch.Tensor) -> PredictionBatch:
        """Network input -> the top detection of each image (tip, score, boxes, orientation)."""
        from model.inference import lift_detection

        if self._rig_input is None or self._rig is None:
            raise ModelError("bind(rig) the predictor to a recording's rig first", path=self.path)
        with torch.inference_mode(), _torch_threads(self.threads):
            out = self.model(x)
        dets = self.parts.postprocess(out, self.parts.model.anchors, top_k=1)
        res = PredictionBatch.tips_only(np.full((len(dets), 3), np.nan))
        for b, det in enumerate(dets):
            if not len(det):
                continue
            lifted = lift_detection(self.parts, det, 0, self._rig_input)
            # A tip that fails the lifting rule (grazing incidence, too far...) is no
            # prediction: it must not queue a good label.
            if lifted.tip_valid:
                res.tip_cam0_m[b] = lifted.tip_cam0_xyz
            res.score[b] = float(det.scores[0])
            box0 = self._to_rec(det.boxes[0].detach().cpu().numpy().reshape(2, 2))
            res.box_xyxy[b, 0] = box0.reshape(4)
            shift = self._cam1_shift(lifted)
            if shift is not None:
                res.box_xyxy[b, 1] = (box0 + shift).reshape(4)
            if lifted.R_cam0_tip is not None:
                res.q_cam0_tip_wxyz[b] = q_wxyz_from_R(lifted.R_cam0_tip)
        return res

    def __call__(self, images: NDArray[np.uint8]) -> PredictionBatch:
        return self.infer(self.preprocess(images))
