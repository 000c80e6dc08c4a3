from __future__ import annotations

import pytest
import torch

from inspector.errors import ModelError
from model.variants import VARIANTS, build

from .conftest import tiny_config

EXPECTED_FIELDS = {
    "2d": 2,
    "3d": 3,
    "stereo3d": 6,
    "stereo6d-quat": 14,
    "stereo6d-euler": 12,
    "binned27": 27,
    "binned512": 512,
    "3d-binned27": 30,
    "3d-binned512": 515,
    "3d-axisbinned": 63,
    "3d-raybinned": 63,
    "multipoint": 24,
    "stereo-tri": 8,
    "stereo-tri-raybinned": 68,
}


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_every_variant_builds_runs_forward_and_backward(variant, frames):
    parts = build(tiny_config(variant))
    assert parts.field_coder.num_fields == EXPECTED_FIELDS[variant]
    x, targets = frames.batch([0, 1, len(frames) - 1], stereo=parts.stereo)
    assert x.shape[1] == (2 if parts.stereo else 1)
    out = parts.model(x)
    a = parts.model.anchors.shape[0]
    assert out.bbox_regression.shape == (3, a, 4)
    assert out.cls_logits.shape == (3, a, 1)
    assert out.field_regression.shape == (3, a, EXPECTED_FIELDS[variant])
    lo = parts.loss(out, targets, parts.model.anchors)
    lo.total.backward()
    grads = [p.grad for p in parts.model.parameters() if p.grad is not None]
    assert grads and all(torch.isfinite(g).all() for g in grads)
    dets = parts.postprocess(out, parts.model.anchors)
    assert len(dets) == 3 and len(dets[0]) >= 1
    assert dets[0].scores[0] >= dets[0].scores[-1]


def test_full_size_default_boxes():
    parts = build("stereo3d")
    assert parts.model.feature_shapes == [(30, 40), (15, 20), (8, 10), (4, 5), (2, 3)]
    assert parts.model.anchors.shape == (6424, 4)


def test_unknown_variant_is_a_clear_error():
    with pytest.raises(ModelError, match="unknown variant 'stereo9d'"):
        build("stereo9d")
