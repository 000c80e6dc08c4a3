from __future__ import annotations

import json

import numpy as np
import pytest

from inspector.errors import InputError, ModelError
from model.data import load_frames, resolve_data

from .conftest import TINY_SIZE, tiny_frames, write_labelled


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    d = tmp_path_factory.mktemp("recs")
    f0 = tiny_frames(6, seed=3, negatives=1)
    f1 = tiny_frames(5, seed=4, negatives=0)
    kept = [True, True, False, True, True, True]
    s0 = write_labelled(d / "user0.mcap", f0, user=0, kept=kept)
    s1 = write_labelled(d / "user1.mcap", f1, user=1)
    (d / "raw").mkdir()
    write_labelled(d / "raw" / "raw.mcap", f1, kind="raw")
    return d, f0, f1, s0, s1


def test_labelled_recordings_load_downscaled_with_labels(recordings):
    d, f0, f1, s0, s1 = recordings
    frames = load_frames([d / "user0.mcap", d / "user1.mcap"], input_size=TINY_SIZE)
    assert len(frames) == 5 + 5  # frame 2 of user 0 has kept = false
    assert frames.images.shape[1:] == (2, *TINY_SIZE)
    assert sorted(set(frames.users.tolist())) == [0, 1]
    keep = [0, 1, 3, 4, 5]
    np.testing.assert_allclose(frames.tip_uv[:5], f0.tip_uv[keep], atol=1e-9)
    np.testing.assert_allclose(frames.tip_z[:5], f0.tip_z[keep])
    assert frames.has_box[:5, 0].tolist() == [True, True, True, True, False]  # last: negative
    np.testing.assert_allclose(frames.box_xyxy[0, 0], f0.box_xyxy[0, 0], atol=1e-9)
    np.testing.assert_array_equal(frames.images[0], f0.images[0])  # 2x nearest up, area down
    train, test = frames.split_by_user([1])
    assert len(train) == 5 and len(test) == 5 and set(test.users.tolist()) == {1}


def test_a_manifest_excludes_frames_and_names_absent_ones(recordings, tmp_path):
    d, f0, f1, s0, s1 = recordings
    recs, _ = resolve_data(d / "user0.mcap")
    ts1 = 1_000_000_000 + 1 * 33_333_333
    man = tmp_path / "manifest.json"
    man.write_text(
        json.dumps(
            {
                "sequences": [{"sequence_id": s0, "recording": str(d / "user0.mcap")}],
                "exclude": [{"sequence_id": s0, "timestamp_ns": ts1, "reason": "tip_error"}],
            }
        )
    )
    recs, manifest = resolve_data(man)
    frames = load_frames(recs, manifest=manifest, input_size=TINY_SIZE)
    assert frames.frame_index.tolist() == [0, 3, 4, 5]
    man.write_text(json.dumps({"exclude": [{"sequence_id": s0, "timestamp_ns": ts1 + 5}]}))
    recs, manifest = resolve_data(d / "user0.mcap", manifest=man)
    with pytest.raises(InputError, match=f"manifest excludes t={ts1 + 5} ns of sequence {s0}"):
        load_frames(recs, manifest=manifest, input_size=TINY_SIZE)
    man.write_text(json.dumps({"exclude": [{"sequence_id": "nope", "timestamp_ns": ts1}]}))
    recs, manifest = resolve_data(d / "user0.mcap", manifest=man)
    with pytest.raises(InputError, match="sequence nope"):
        load_frames(recs, manifest=manifest, input_size=TINY_SIZE)


def test_data_without_labels_is_a_clear_error(recordings):
    d = recordings[0]
    with pytest.raises(
        ModelError, match="a raw capture \\(kind raw\\) has no /labels: run `inspector label`"
    ):
        load_frames([d / "raw" / "raw.mcap"], input_size=TINY_SIZE)
    (d / "empty").mkdir()
    with pytest.raises(InputError, match="no .mcap recordings"):
        resolve_data(d / "empty")
