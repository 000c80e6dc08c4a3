"""The completeness check of integrated gradients (torch-free, so that readers of audit files
need not import torch): Σ A against f(x) − f(x') with a stated tolerance."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["COMPLETENESS_ABS_TOL", "COMPLETENESS_REL_TOL", "Completeness"]

#: Completeness holds when |Σ A − (f(x) − f(x'))| ≤ REL_TOL · |f(x) − f(x')| + ABS_TOL.
#: 5 % relative: the quadrature error of 32 Gauss-Legendre nodes on a ReLU network, whose
#: integrand is only piecewise smooth, measured on the bundled SSD-AF (bench/audit.py, RESULTS.md).
COMPLETENESS_REL_TOL = 0.05
#: The absolute floor keeps a target that barely changes along the path (|Δf| ≈ 0) from failing
#: on float32 round-off alone; in units of the target (a logit, or an encoded field).
COMPLETENESS_ABS_TOL = 1e-3


@dataclass(frozen=True)
class Completeness:
    """The completeness check of one target: Σ A against f(x) − f(x').

    Attributes:
        f_input: f(x). f_baseline: f(x'). attribution_sum: Σ A over all input elements.
        delta: attribution_sum − (f_input − f_baseline).
        tolerance: REL_TOL · |f(x) − f(x')| + ABS_TOL, the bound |delta| must respect.
    """

    f_input: float
    f_baseline: float
    attribution_sum: float
    delta: float
    tolerance: float

    @property
    def ok(self) -> bool:
        return abs(self.delta) <= self.tolerance

    @property
    def relative_error(self) -> float:
        """|delta| / |f(x) − f(x')| (inf when the target does not change along the path)."""
        d = abs(self.f_input - self.f_baseline)
        return abs(self.delta) / d if d > 0 else (0.0 if self.delta == 0 else math.inf)

    @classmethod
    def from_dict(cls, d: dict) -> Completeness:
        return cls(
            f_input=float(d["f_input"]),
            f_baseline=float(d["f_baseline"]),
            attribution_sum=float(d["attribution_sum"]),
            delta=float(d["delta"]),
            tolerance=float(d["tolerance"]),
        )

    def to_dict(self) -> dict:
        return {
            "f_input": self.f_input,
            "f_baseline": self.f_baseline,
            "attribution_sum": self.attribution_sum,
            "delta": self.delta,
            # null when f(x) = f(x') (JSON has no infinity)
            "relative_error": self.relative_error if math.isfinite(self.relative_error) else None,
            "tolerance": self.tolerance,
            "ok": self.ok,
        }
