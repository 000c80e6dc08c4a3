"""The calibrated label-error probability: a logistic model over the per-frame evidence.

A frame's *label error* is a tip label more than ``fault_mm`` (3 cm) from the truth. The
probability of one is a logistic regression on transformed evidence (:data:`FEATURES`: each
stored value ``x`` enters as ``log1p(max(x, 0) / scale)``, a missing value as 0, "nothing
seen"), fitted on simulated captures whose truth is known (``inspector score-calibrate``), so
that 0.9 means about nine in ten such frames are faulty on captures like those.

Which evidence exists differs between recordings (no ``/imu/controller``; ``score --no-model``),
so the file holds one model per combination (:data:`SUBSETS`): ``imu+model``, ``imu``,
``model`` and ``none`` (temporal consistency and the label rules alone). Each carries the
operating point ``score`` queues at by default (``min_probability``: chosen on the training
captures for a recall of at least ``target_recall``).

The file (``model/weights/label_error_calibration.json`` is the bundled one) is versioned:
``format`` and ``version`` name it, and ``features`` repeats the feature definitions it was fitted
with; a file whose features differ from this code's is refused (refit it) rather than silently
misread.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from inspector.errors import CalibrationError

from .evidence_set import EvidenceSet

__all__ = [
    "BUNDLED_CALIBRATION",
    "FEATURES",
    "FORMAT",
    "SUBSETS",
    "VERSION",
    "Calibration",
    "Feature",
    "FrameProbability",
    "SubsetModel",
    "fit_calibration",
    "subset_for",
]

FloatArray = NDArray[np.float64]

FORMAT = "hmd.label_error_calibration"
VERSION = 1
BUNDLED_CALIBRATION = (
    Path(__file__).resolve().parents[2] / "model" / "weights" / "label_error_calibration.json"
)


@dataclass(frozen=True)
class Feature:
    """One input of the logistic model.

    Attributes:
        name: the feature (and evidence-source) name shown to reviewers.
        column: the :class:`EvidenceSet` column it reads.
        scale: the column's value that counts as "one unit" (``log1p(x / scale)``).
        source: the evidence group: ``imu``, ``model`` or ``label`` (always available).
    """

    name: str
    column: str
    scale: float
    source: str

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "column": self.column,
            "scale": self.scale,
            "source": self.source,
        }

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> Feature:
        return cls(str(obj["name"]), str(obj["column"]), float(obj["scale"]), str(obj["source"]))


#: The features, in order. Scales are a typical "clearly off" size of each residual.
FEATURES: tuple[Feature, ...] = (
    Feature("imu_gyro", "imu_gyro_rad_s", 0.05, "imu"),
    Feature("imu_accel", "imu_accel_m_s2", 0.5, "imu"),
    Feature("imu_motion", "imu_motion_rad_s", 1.0, "imu"),
    Feature("imu_orient", "imu_orient_deg", 1.0, "imu"),
    Feature("imu_position", "imu_position_mm", 5.0, "imu"),
    Feature("head_orient", "head_orient_deg", 1.0, "imu"),
    Feature("head_position", "head_position_mm", 5.0, "imu"),
    Feature("temporal", "temporal_mm", 5.0, "label"),
    Feature("label_jump", "label_jump", 1.0, "label"),
    Feature("stereo", "stereo", 1.0, "label"),
    Feature("model", "model_mahalanobis", 1.0, "model"),
    Feature("tip_error", "tip_error_mm", 30.0, "model"),
)
#: Evidence combinations, each with the sources it uses.
SUBSETS: dict[str, frozenset[str]] = {
    "imu+model": frozenset({"imu", "model", "label"}),
    "imu": frozenset({"imu", "label"}),
    "model": frozenset({"model", "label"}),
    "none": frozenset({"label"}),
}
#: Features that are covariates (they say how noisy the others are, never "this label is off").
COVARIATES = frozenset({"imu_motion"})


def subset_for(ev: EvidenceSet) -> str:
    """The combination of evidence a recording's set has: ``imu+model``, ``imu``, ``model`` or
    ``none``."""
    return {
        (True, True): "imu+model",
        (True, False): "imu",
        (False, True): "model",
        (False, False): "none",
    }[(ev.has_imu, ev.has_model)]


def feature_matrix(ev: EvidenceSet, features: Sequence[Feature]) -> FloatArray:
    """(N, F) float64 transformed features (missing values 0)."""
    cols = []
    for f in features:
        x = np.asarray(ev.column(f.column), np.float64)
        cols.append(np.log1p(np.nan_to_num(np.maximum(x, 0.0), nan=0.0) / f.scale))
    return np.stack(cols, axis=1) if cols else np.zeros((len(ev), 0))


@dataclass(frozen=True)
class SubsetModel:
    """The logistic model of one evidence combination.

    Attributes:
        features: its feature names (a subset of :data:`FEATURES`, in that order).
        weights: one per feature; ``bias`` the intercept (log-odds).
        min_probability: the default operating point (queue frames at or above it).
        train: figures on the training captures (frames, faulty, recall, precision at the point).
    """

    features: tuple[str, ...]
    weights: tuple[float, ...]
    bias: float
    min_probability: float
    train: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "features": list(self.features),
            "weights": [round(w, 6) for w in self.weights],
            "bias": round(self.bias, 6),
            "min_probability": self.min_probability,
            "train": dict(self.train),
        }

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> SubsetModel:
        return cls(
            tuple(str(f) for f in obj["features"]),
            tuple(float(w) for w in obj["weights"]),
            float(obj["bias"]),
            float(obj["min_probability"]),
            {str(k): float(v) for k, v in dict(obj.get("train", {})).items()},
        )


@dataclass(frozen=True, eq=False)
class FrameProbability:
    """The label-error probability of each frame and why.

    Attributes:
        probability: (N,) float64 in [0, 1].
        contributions: feature name -> (N,) float64 its term of the log-odds (weight x value).
        subset: the evidence combination used.
        min_probability: that combination's default operating point.
    """

    probability: FloatArray
    contributions: dict[str, FloatArray]
    subset: str
    min_probability: float


@dataclass(frozen=True)
class Calibration:
    """A fitted calibration file (module docstring).

    Attributes:
        fault_mm: a label this far from the truth counts as an error.
        models: one :class:`SubsetModel` per name of :data:`SUBSETS`.
        trained_on: provenance (users, captures, the command that made it).
    """

    fault_mm: float
    models: dict[str, SubsetModel]
    trained_on: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "fault_mm": self.fault_mm,
            "features": [f.to_json() for f in FEATURES],
            "models": {k: m.to_json() for k, m in self.models.items()},
            "trained_on": self.trained_on,
        }

    @classmethod
    def from_json(cls, obj: Any, *, path: str | Path | None = None) -> Calibration:
        """Raises CalibrationError naming the field for a file of another format, version or
        feature set."""
        if not isinstance(obj, dict) or obj.get("format") != FORMAT:
            raise CalibrationError(
                f"not a label-error calibration (expected format {FORMAT!r})",
                path=path,
                field="format",
            )
        if obj.get("version") != VERSION:
            raise CalibrationError(
                f"calibration version {obj.get('version')!r}, this inspector reads version "
                f"{VERSION}: refit it with `inspector score-calibrate`",
                path=path,
                field="version",
            )
        want = [f.to_json() for f in FEATURES]
        got = obj.get("features")
        if got != want:
            names = [g.get("name") for g in got] if isinstance(got, list) else got
            raise CalibrationError(
                f"fitted for features {names!r}, this inspector computes "
                f"{[f.name for f in FEATURES]!r} (or other scales): refit it with "
                "`inspector score-calibrate`",
                path=path,
                field="features",
            )
        try:
            models = {str(k): SubsetModel.from_json(v) for k, v in obj["models"].items()}
            fault_mm = float(obj["fault_mm"])
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise CalibrationError(
                f"malformed model entry ({exc})", path=path, field="models"
            ) from None
        names = {f.name for f in FEATURES}
        for k, m in models.items():
            if k not in SUBSETS:
                raise CalibrationError(f"unknown evidence subset {k!r}", path=path, field="models")
            if len(m.weights) != len(m.features) or not set(m.features) <= names:
                raise CalibrationError(
                    f"subset {k!r}: {len(m.weights)} weights for features {list(m.features)}",
                    path=path,
                    field=f"models.{k}",
                )
        missing = sorted(set(SUBSETS) - set(models))
        if missing:
            raise CalibrationError(
                f"no model for evidence subset(s) {missing}", path=path, field="models"
            )
        return cls(fault_mm, models, dict(obj.get("trained_on", {})))

    @classmethod
    def load(cls, path: str | Path | None = None) -> Calibration:
        """Read a calibration file (default: the bundled one)."""
        p = Path(path) if path is not None else BUNDLED_CALIBRATION
        try:
            obj = json.loads(p.read_text())
        except FileNotFoundError:
            raise CalibrationError("no such calibration file", path=p) from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise CalibrationError(f"unreadable calibration file ({exc})", path=p) from None
        return cls.from_json(obj, path=p)

    def save(self, path: str | Path) -> Path:
        from inspector.outputs import write_json

        return write_json(path, self.to_json())

    def probability(self, ev: EvidenceSet, *, subset: str | None = None) -> FrameProbability:
        """The label-error probability of each frame of ``ev`` with the model its evidence
        allows (or ``subset``)."""
        name = subset or subset_for(ev)
        m = self.models[name]
        feats = [f for f in FEATURES if f.name in m.features]
        X = feature_matrix(ev, feats)
        w = np.asarray(m.weights, np.float64)
        terms = X * w[None, :]
        p = _sigmoid(m.bias + terms.sum(axis=1))
        return FrameProbability(
            p, {f.name: terms[:, k] for k, f in enumerate(feats)}, name, m.min_probability
        )


def _fit_logistic(X: FloatArray, y: NDArray[np.bool_], *, ridge: float) -> tuple[FloatArray, float]:
    """Weights and bias by damped Newton steps (step halving on the penalised log-likelihood)
    with an L2 penalty ``ridge`` on the weights."""
    n, d = X.shape
    A = np.hstack([X, np.ones((n, 1))])
    yf = y.astype(np.float64)
    beta = np.zeros(d + 1)
    beta[-1] = math.log(max(yf.mean(), 1e-6) / max(1 - yf.mean(), 1e-6))
    P = np.eye(d + 1) * ridge
    P[-1, -1] = 0.0

    def loss(b: FloatArray) -> float:
        z = A @ b
        return float(np.sum(np.logaddexp(0.0, z) - yf * z) + 0.5 * b @ P @ b)

    cur = loss(beta)
    for _ in range(100):
        p = _sigmoid(A @ beta)
        g = A.T @ (p - yf) + P @ beta
        H = (A * (p * (1 - p))[:, None]).T @ A + P + 1e-9 * np.eye(d + 1)
        step = np.linalg.solve(H, g)
        t = 1.0
        while t > 1e-6:
            new = beta - t * step
            val = loss(new)
            if val <= cur:
                break
            t *= 0.5
        if t <= 1e-6:
            break
        beta, gain, cur = new, cur - val, val
        if gain < 1e-10 * max(1.0, abs(cur)):
            break
    return beta[:-1], float(beta[-1])


def _sigmoid(z: FloatArray) -> FloatArray:
    return 0.5 * (1.0 + np.tanh(0.5 * z))


def operating_point(
    p: FloatArray, y: NDArray[np.bool_], *, target_recall: float, min_precision: float = 0.9
) -> float:
    """The default threshold: the lowest one whose frame precision on (p, y) is still at least
    ``min_precision`` (as many errors found as a reviewer's time allows), but never above the
    highest one that keeps ``target_recall``; where no threshold is that precise, the latter."""
    pos = np.sort(p[y])[::-1]
    if len(pos) == 0:
        return 0.5
    k = min(int(math.ceil(target_recall * len(pos))), len(pos)) - 1
    t_recall = float(pos[k])
    order = np.argsort(-p, kind="stable")
    ps, ys = p[order], y[order]
    prec = np.cumsum(ys) / np.arange(1, len(ys) + 1)
    last = np.r_[ps[1:] != ps[:-1], True]  # the operating points (after ties)
    ok = last & (prec >= min_precision)
    t = float(ps[np.flatnonzero(ok)[-1]]) if ok.any() else t_recall
    return float(np.floor(min(t, t_recall) * 1e4) / 1e4)


def fit_calibration(
    sets: Sequence[EvidenceSet],
    faulty: Sequence[NDArray[np.bool_]],
    *,
    fault_mm: float = 30.0,
    target_recall: float = 0.99,
    min_precision: float = 0.9,
    ridge: float = 1.0,
    trained_on: dict[str, Any] | None = None,
) -> Calibration:
    """Fit every subset's model on recordings with known faulty frames.

    Args:
        sets: one :class:`EvidenceSet` per training recording, with IMU and model evidence (the
            smaller subsets are fitted on the same frames with those columns dropped).
        faulty: per recording, (N,) bool: the frame's label is more than ``fault_mm`` off.
        target_recall: the recall each subset's default operating point keeps on these frames.
        min_precision: the operating point is the lowest threshold still this precise there.
    """
    if len(sets) != len(faulty) or not sets:
        raise ValueError("one faulty mask per evidence set, at least one set")
    y = np.concatenate([np.asarray(f, bool) for f in faulty])
    if y.all() or not y.any():
        raise CalibrationError("the training frames must hold both faulty and good labels")
    models: dict[str, SubsetModel] = {}
    for name, sources in SUBSETS.items():
        feats = [f for f in FEATURES if f.source in sources]
        X = np.vstack([feature_matrix(ev, feats) for ev in sets])
        w, b = _fit_logistic(X, y, ridge=ridge)
        # A residual never makes a label more likely right: clamp negative evidence weights
        # to 0 and refit the rest (covariates may take any sign).
        dropped: set[int] = set()
        while True:
            neg = {k for k, f in enumerate(feats) if f.name not in COVARIATES and w[k] < 0}
            if not neg:
                break
            dropped |= neg
            keep = [k for k in range(len(feats)) if k not in dropped]
            w2, b = _fit_logistic(X[:, keep], y, ridge=ridge)
            w = np.zeros(len(feats))
            w[keep] = w2
        p = _sigmoid(b + X @ w)
        t = operating_point(p, y, target_recall=target_recall, min_precision=min_precision)
        q = p >= t
        models[name] = SubsetModel(
            tuple(f.name for f in feats),
            tuple(float(v) for v in w),
            b,
            t,
            {
                "frames": float(len(y)),
                "faulty": float(y.sum()),
                "recall": float((q & y).sum() / y.sum()),
                "precision": float((q & y).sum() / max(q.sum(), 1)),
            },
        )
    return Calibration(fault_mm, models, dict(trained_on or {}))
