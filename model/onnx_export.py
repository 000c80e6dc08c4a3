"""ONNX export of the network and an onnxruntime runtime with the torch model's interface."""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from inspector.errors import ModelError

from .ssd import SSDAFOutput
from .variants import SSDAFParts

__all__ = ["OnnxRuntime", "export_onnx"]

OUTPUT_NAMES = ["bbox_regression", "cls_logits", "field_regression"]


def export_onnx(
    parts: SSDAFParts,
    path: str | Path,
    *,
    opset: int = 17,
    metadata: dict[str, Any] | None = None,
    inputs: Iterable[str | Path | None] = (),
) -> Path:
    """Writes the network (raw head outputs) as ONNX with a dynamic batch axis.

    Input ``images`` (B, C, H, W) float32 in [0, 1]; outputs as ``SSDAFOutput``. The model
    config (variant, anchors) is stored in the ONNX metadata ``hmd_ssdaf_config`` so the file
    is usable without the checkpoint. Written atomically (`inspector.outputs`); ``path`` must
    not be one of ``inputs`` (the checkpoint), compared by inode.

    Raises:
        InputError: ``path`` is an input, a folder or read-only.
        OutputError: the file system failed (disk full...); nothing is replaced.
    """
    from inspector.outputs import AtomicOutput

    path = Path(path)
    model = parts.model.eval()
    h, w = parts.config.image_size
    x = torch.zeros(1, model.in_channels, h, w)
    output = AtomicOutput(path, inputs=inputs)
    try:
        _export_to(output.tmp, model, x, opset, parts, metadata)
    except BaseException as exc:
        err = output.fail(exc)
        if err is not None:
            raise err from None
        raise
    output.commit()
    return path


def _export_to(tmp: Path, model, x, opset: int, parts, metadata) -> None:
    import onnx

    # The TorchScript exporter: the torch.export-based one needs onnxscript, absent here; it is
    # deprecated but exact for this plain convolutional network.
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            model,
            (x,),
            str(tmp),
            input_names=["images"],
            output_names=OUTPUT_NAMES,
            dynamic_axes={"images": {0: "batch"}, **{n: {0: "batch"} for n in OUTPUT_NAMES}},
            opset_version=opset,
            dynamo=False,
        )
    m = onnx.load(str(tmp))
    meta = {"hmd_ssdaf_config": json.dumps(parts.config.to_dict())}
    for k, v in (metadata or {}).items():
        meta[k] = str(v)
    for k, v in meta.items():
        p = m.metadata_props.add()
        p.key, p.value = k, v
    onnx.save(m, str(tmp))


class OnnxRuntime:
    """Runs an exported model with onnxruntime; called like the torch model.

    Args:
        path: the ``.onnx`` file.
        threads: intra-op threads (1 for the latency figures).

    Raises:
        ModelError: the file cannot be loaded.
    """

    def __init__(self, path: str | Path, *, threads: int = 1) -> None:
        import onnxruntime as ort

        self.path = Path(path)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(
                str(self.path), sess_options=opts, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:
            raise ModelError(
                f"onnxruntime cannot load it: {exc}".splitlines()[0], path=path
            ) from exc
        meta = self.session.get_modelmeta().custom_metadata_map
        self.config = json.loads(meta["hmd_ssdaf_config"]) if "hmd_ssdaf_config" in meta else None

    def run_numpy(self, images: np.ndarray) -> list[np.ndarray]:
        outs = self.session.run(OUTPUT_NAMES, {"images": np.ascontiguousarray(images, np.float32)})
        return [np.asarray(o) for o in outs]  # the graph's outputs are dense tensors

    def __call__(self, images: torch.Tensor) -> SSDAFOutput:
        outs = self.run_numpy(images.detach().cpu().numpy())
        return SSDAFOutput(*(torch.from_numpy(o) for o in outs))
