"""The label-error calibration: fitting, the file's round trip, refusal of a changed schema."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from inspector.errors import CalibrationError
from inspector.review.calibration import (
    BUNDLED_CALIBRATION,
    SUBSETS,
    Calibration,
    fit_calibration,
    subset_for,
)
from inspector.review.evidence_set import EVIDENCE_COLUMNS, EvidenceSet
from inspector.review.schema import _EVIDENCE_VALUE_COLUMNS


def synthetic_set(n: int, seed: int) -> tuple[EvidenceSet, np.ndarray]:
    """Evidence where faulty frames (every 10th) have large IMU / temporal / model residuals."""
    rng = np.random.default_rng(seed)
    bad = np.arange(n) % 10 == 3
    cols = {c: np.abs(rng.normal(0.0, 1.0, n)) for c in EVIDENCE_COLUMNS}
    cols["imu_gyro_rad_s"] = np.where(bad, 1.0, 0.02) * rng.uniform(0.5, 1.5, n)
    cols["imu_accel_m_s2"] = np.where(bad, 8.0, 0.4) * rng.uniform(0.5, 1.5, n)
    cols["temporal_mm"] = np.where(bad, 80.0, 2.0) * rng.uniform(0.5, 1.5, n)
    cols["model_mahalanobis"] = np.where(bad, 20.0, 2.0) * rng.uniform(0.3, 1.5, n)
    cols["tip_error_mm"] = np.where(bad, 100.0, 20.0) * rng.uniform(0.3, 1.5, n)
    ev = EvidenceSet(np.arange(n, dtype=np.int64), 1_000_000 * np.arange(n, dtype=np.int64), **cols)
    return ev, bad


def test_evidence_columns_are_the_schema_columns() -> None:
    assert EVIDENCE_COLUMNS == _EVIDENCE_VALUE_COLUMNS


def test_fit_separates_and_every_subset_is_fitted() -> None:
    sets, faulty = zip(*(synthetic_set(200, s) for s in range(3)), strict=True)
    cal = fit_calibration(list(sets), list(faulty), trained_on={"users": [1, 2]})
    assert set(cal.models) == set(SUBSETS)
    ev, bad = synthetic_set(200, 9)
    for name in SUBSETS:
        fp = cal.probability(ev, subset=name)
        assert fp.probability[bad].min() > 0.5 > fp.probability[~bad].max(), name
        m = cal.models[name]
        assert m.train["recall"] >= 0.97 and 0 < m.min_probability < 1
    assert subset_for(ev) == "imu+model"
    assert subset_for(ev.without_model()) == "imu"
    assert subset_for(ev.without_imu()) == "model"
    assert subset_for(ev.without_imu().without_model()) == "none"
    # Evidence weights are never negative (a residual never makes a label more likely right).
    for m in cal.models.values():
        for f, w in zip(m.features, m.weights, strict=True):
            assert f == "imu_motion" or w >= 0.0


def test_calibration_file_round_trips(tmp_path: Path) -> None:
    sets, faulty = zip(*(synthetic_set(150, s) for s in range(2)), strict=True)
    cal = fit_calibration(list(sets), list(faulty), trained_on={"users": [3]})
    path = cal.save(tmp_path / "cal.json")
    back = Calibration.load(path)
    assert back.to_json() == json.loads(path.read_text())
    ev, _ = synthetic_set(100, 5)
    assert np.allclose(back.probability(ev).probability, cal.probability(ev).probability, atol=1e-5)
    assert back.trained_on == {"users": [3]}


@pytest.mark.parametrize(
    ("edit", "field"),
    [
        (lambda o: o.update(format="something.else"), "format"),
        (lambda o: o.update(version=2), "version"),
        (lambda o: o["features"][0].update(scale=0.1), "features"),
        (lambda o: o["features"].pop(), "features"),
        (lambda o: o["models"].pop("imu"), "models"),
        (lambda o: o["models"]["imu"]["weights"].pop(), "models.imu"),
    ],
)
def test_changed_schema_is_refused(tmp_path: Path, edit, field: str) -> None:
    sets, faulty = zip(*(synthetic_set(150, s) for s in range(2)), strict=True)
    obj = fit_calibration(list(sets), list(faulty)).to_json()
    edit(obj)
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(obj))
    with pytest.raises(CalibrationError) as e:
        Calibration.load(path)
    assert str(e.value).startswith(f"{path}, field '{field}': ")


def test_unreadable_calibration_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="no such calibration file"):
        Calibration.load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(CalibrationError, match="unreadable calibration file"):
        Calibration.load(bad)


def test_bundled_calibration_loads_and_names_its_training_users() -> None:
    cal = Calibration.load()
    assert BUNDLED_CALIBRATION.is_file()
    users = cal.trained_on["users"]
    assert users and not {15, 16} & set(users)  # the held-out users were never fitted on
