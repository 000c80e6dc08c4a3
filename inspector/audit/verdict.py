"""The recording's verdict, in words, from its frames' counterfactual tests.

Each tested frame gives, per component (``score``, ``tip_uv_px``, ``tip_xyz_mm``), the markers'
effect against K null effects (:mod:`inspector.audit.counterfactual`): a z-score and an
empirical p-value. Over the recording, per component:

- the frames' p-values are combined with Fisher's method, ``X = −2 Σ ln p_f``, χ² with 2n
  degrees of freedom when the markers are no different from random hand and controller
  disks (the p-values are then uniform); its survival function has a closed form for even
  degrees of freedom;
- the median z says how large the effect is against the null's spread.

Verdict:

- ``not enough visible markers`` when fewer than ``MIN_TESTED_FRAMES`` frames could be tested
  (a visible marker, and room for the null disks);
- ``markers drive predictions`` when some component's combined p is below ``ALPHA`` divided by
  the number of components (Bonferroni), its median z is at least ``MIN_MEDIAN_Z`` **and** its
  median effect is one that matters for tracking (:func:`min_effects`): the class probability
  moved by at least ``MIN_EFFECT_SCORE``, the tip (u, v) by at least ``MIN_EFFECT_UV_FRACTION``
  of the image width (2.56 px at 320, 5.12 px at 640 wide), or the 3D tip by at least
  ``MIN_EFFECT_XYZ_MM``. The markers must move the prediction more than painting out the same
  area of the hand does, reliably, by a margin, and by an amount a tracker would notice: a
  model that responds to bright spots beside the tip by a pixel is not read as one that takes
  its answer from the markers. The thresholds were chosen on validation users 7 and 14 (ten
  captures, bench/audit.py ``--set validation``), before any held-out capture was audited
  with them: each is the geometric mean, rounded, of the largest significant median effect of
  the bundled SSD-AF-Stereo3D (tip 1.72 px at 320 wide, z +4.1; 3D tip 16.5 mm, z +2.6; its
  score never significant, at most 0.039) and the smallest of a model trained to read the
  markers where it was significant (tip 4.12 px, z +2.8; 3D tip 35.6 mm; score 0.075, z +3.4)
  (bench/RESULTS.md);
- ``no evidence that markers drive predictions`` otherwise; the reason says which condition
  failed.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .records import COMPONENT_UNITS, COMPONENTS, AuditFrame, Counterfactual

__all__ = [
    "ALPHA",
    "MIN_EFFECT_SCORE",
    "MIN_EFFECT_UV_FRACTION",
    "MIN_EFFECT_XYZ_MM",
    "MIN_MEDIAN_Z",
    "MIN_TESTED_FRAMES",
    "VERDICTS",
    "AuditVerdict",
    "ComponentSummary",
    "chi2_sf_even",
    "fisher_combined_p",
    "min_effects",
    "recording_verdict",
    "verdict_of",
]

MIN_TESTED_FRAMES = 5
ALPHA = 0.01
MIN_MEDIAN_Z = 2.0
#: Effects that matter for tracking (module docstring; chosen on validation users 7, 14): a
#: class probability of 0.05, 0.8 % of the image width for the tip (u, v), 25 mm for the 3D tip
#: (about four times the paper's label noise floor of 6.7 mm, Table 1).
MIN_EFFECT_SCORE = 0.05
MIN_EFFECT_UV_FRACTION = 0.008
MIN_EFFECT_XYZ_MM = 25.0
#: The width the tip (u, v) threshold is stated at when the image width is not known.
REFERENCE_WIDTH_PX = 640
DRIVE = "markers drive predictions"
NO_EVIDENCE = "no evidence that markers drive predictions"
TOO_FEW = "not enough visible markers"
VERDICTS = (DRIVE, NO_EVIDENCE, TOO_FEW)
_NAMES = {"score": "the score", "tip_uv_px": "the tip (u, v)", "tip_xyz_mm": "the 3D tip"}


def chi2_sf_even(x: float, dof: int) -> float:
    """P(χ²_dof > x) for an even number of degrees of freedom (closed form)."""
    if dof <= 0 or dof % 2:
        raise ValueError(f"dof must be a positive even number, got {dof}")
    if x <= 0:
        return 1.0
    half = x / 2.0
    term = total = 1.0
    for k in range(1, dof // 2):
        term *= half / k
        total += term
    return float(min(1.0, math.exp(-half) * total))


def min_effects(image_width: int | None) -> dict[str, float]:
    """The smallest median effect of each component that counts as driving (module docstring),
    for images ``image_width`` pixels wide (None: :data:`REFERENCE_WIDTH_PX`)."""
    w = REFERENCE_WIDTH_PX if image_width is None else int(image_width)
    return {
        "score": MIN_EFFECT_SCORE,
        "tip_uv_px": MIN_EFFECT_UV_FRACTION * w,
        "tip_xyz_mm": MIN_EFFECT_XYZ_MM,
    }


def fisher_combined_p(ps: Sequence[float]) -> float:
    """Fisher's combined p-value of independent p-values (1.0 for none)."""
    ps = [min(max(float(p), 1e-300), 1.0) for p in ps]
    if not ps:
        return 1.0
    return chi2_sf_even(-2.0 * sum(math.log(p) for p in ps), 2 * len(ps))


@dataclass(frozen=True)
class ComponentSummary:
    """One component over the tested frames.

    Attributes:
        component: ``score``, ``tip_uv_px`` or ``tip_xyz_mm``. frames: tested frames with it.
        median_effect, median_null: medians over frames of the markers' effect and of the
            null's median. median_z: median z. combined_p: Fisher's combined p.
        frames_below_005: frames whose own p <= 0.05 (1 in 20 expected by chance).
    """

    component: str
    frames: int
    median_effect: float
    median_null: float
    median_z: float
    combined_p: float
    frames_below_005: int

    def to_json(self) -> dict:
        return dict(self.__dict__)

    @classmethod
    def from_json(cls, d: dict) -> ComponentSummary:
        return cls(**{k: d[k] for k in cls.__dataclass_fields__})


@dataclass(frozen=True)
class AuditVerdict:
    """The recording's answer (``audit_result`` metadata, printed by ``inspector audit``).

    Attributes:
        verdict: one of :data:`VERDICTS`. reason: the sentence with the numbers behind it.
        frames_audited: frames in the file. frames_with_markers: with a visible marker.
        frames_tested: with a counterfactual test. untested: reason -> frames.
        components: per component, :class:`ComponentSummary`.
        deciding: the component the verdict rests on (None for too few markers).
        share_vs_null: per target, the median over frames of the markers' IG mass over the
            null disks' mean mass (1 = as much as random hand and controller pixels).
        completeness_ok, completeness_frames: frames whose every target's completeness held,
            of the attributed frames. steps_median, steps_max: IG steps finally used.
        fill_error_grey, reference_uv_px, inpainted_uv_px: medians of the inpainting check
            against the simulator's marker-free render (None without it).
        image_width: pixels of the recording's images (the tip (u, v) threshold's scale).
        min_effect: per component, the smallest median effect that counts as driving.
    """

    verdict: str
    reason: str
    frames_audited: int
    frames_with_markers: int
    frames_tested: int
    untested: dict[str, int]
    components: dict[str, ComponentSummary]
    deciding: str | None
    share_vs_null: dict[str, float | None] = field(default_factory=dict)
    completeness_ok: int = 0
    completeness_frames: int = 0
    steps_median: float | None = None
    steps_max: int | None = None
    fill_error_grey: float | None = None
    reference_uv_px: float | None = None
    inpainted_uv_px: float | None = None
    image_width: int | None = None
    min_effect: dict[str, float] = field(default_factory=dict)

    def to_json(self) -> dict:
        d = dict(self.__dict__)
        d["components"] = {k: v.to_json() for k, v in self.components.items()}
        return d

    @classmethod
    def from_json(cls, d: dict) -> AuditVerdict:
        kw: dict[str, Any] = {k: d[k] for k in cls.__dataclass_fields__ if k in d}
        kw["components"] = {k: ComponentSummary.from_json(v) for k, v in d["components"].items()}
        return cls(**kw)

    def lines(self) -> list[str]:
        """The verdict and its numbers, for the terminal and the panels."""
        out = [f"{self.verdict}: {self.reason}"]
        for c, s in self.components.items():
            u = COMPONENT_UNITS[c]
            need = self.min_effect.get(c)
            out.append(
                f"  {c}: markers {s.median_effect:.3g}{u} vs null {s.median_null:.3g}{u} "
                f"(median z {s.median_z:+.1f}, combined p {s.combined_p:.2g}, "
                f"{s.frames_below_005}/{s.frames} frames p <= 0.05"
                + ("" if need is None else f"; drives from {need:.3g}{u}")
                + ")"
            )
        if self.share_vs_null:
            cells = ", ".join(
                f"{t} {'-' if v is None else f'{v:.2f}'}" for t, v in self.share_vs_null.items()
            )
            out.append(f"  IG mass on markers / on the null disks (median): {cells}")
        if self.completeness_frames:
            out.append(
                f"  completeness held on {self.completeness_ok}/{self.completeness_frames} "
                f"attributed frames (IG steps median {self.steps_median:g}, max {self.steps_max})"
            )
        if self.fill_error_grey is not None:
            out.append(
                f"  inpainting vs the simulator's marker-free render: fill error "
                f"{self.fill_error_grey:.1f} grey levels; tip moves {self.inpainted_uv_px:.3g} px "
                f"inpainted vs {self.reference_uv_px:.3g} px marker-free (medians)"
            )
        if self.untested:
            out.append(
                "  not tested: "
                + "; ".join(f"{n} frame(s) {why}" for why, n in sorted(self.untested.items()))
            )
        return out


def _med(v: Sequence[float]) -> float | None:
    return float(np.median(v)) if len(v) else None


def recording_verdict(
    frames: Sequence[AuditFrame], *, image_width: int | None = None
) -> AuditVerdict:
    """The verdict of a recording's audited frames (module docstring); ``image_width``: pixels
    of the recording's images (None: the tip (u, v) threshold at :data:`REFERENCE_WIDTH_PX`)."""
    return verdict_of(
        [f.counterfactual for f in frames],
        frames_with_markers=sum(f.num_visible_markers > 0 for f in frames),
        attributed=[f for f in frames if f.targets],
        image_width=image_width,
    )


def verdict_of(
    cfs: Sequence[Counterfactual],
    *,
    frames_with_markers: int,
    attributed: Sequence[AuditFrame] = (),
    image_width: int | None = None,
) -> AuditVerdict:
    """The verdict of the counterfactual tests of a recording's frames (one per frame).

    Args:
        cfs: each audited frame's counterfactual (tested or not).
        frames_with_markers: frames with a visible marker among them.
        attributed: the frames attributed with IG (for the completeness and share lines).
        image_width: pixels of the recording's images (:func:`min_effects`).
    """
    tested = [c for c in cfs if c.tested]
    with_markers = int(frames_with_markers)  # plain JSON types in to_json
    untested = Counter(c.status.split(" (")[0] for c in cfs if not c.tested)
    comps: dict[str, ComponentSummary] = {}
    for c in COMPONENTS:
        ts = [f.tests[c] for f in tested if c in f.tests]
        if not ts:
            continue
        comps[c] = ComponentSummary(
            component=c,
            frames=len(ts),
            median_effect=float(np.median([t.effect for t in ts])),
            median_null=float(np.median([t.null_median for t in ts])),
            median_z=float(np.median([t.z for t in ts])),
            combined_p=fisher_combined_p([t.p for t in ts]),
            frames_below_005=sum(t.p <= 0.05 for t in ts),
        )
    names = [t.name for t in attributed[0].targets] if attributed else []
    svn = {
        n: _med(
            [
                t.share_vs_null.effect
                for f in attributed
                if (t := f.target(n)) is not None and t.share_vs_null is not None
            ]
        )
        for n in names
    }
    steps = [t.steps for f in attributed for t in f.targets]
    checks = [c for c in tested if c.inpaint_check is not None]
    inpaint = [ic for c in checks if (ic := c.inpaint_check) is not None]
    extra: dict[str, Any] = {
        "share_vs_null": svn,
        "completeness_ok": sum(f.completeness_ok for f in attributed),
        "completeness_frames": len(attributed),
        "steps_median": _med(steps),
        "steps_max": max(steps) if steps else None,
        "fill_error_grey": _med([ic.fill_error_grey for ic in inpaint]),
        "reference_uv_px": _med([ic.reference_effect.tip_uv_px for ic in inpaint]),
        "inpainted_uv_px": _med([c.effect.tip_uv_px for c in checks if c.effect is not None]),
    }
    base = {
        "frames_audited": len(cfs),
        "frames_with_markers": with_markers,
        "frames_tested": len(tested),
        "untested": dict(untested),
        "components": comps,
        "image_width": image_width,
        "min_effect": {c: v for c, v in min_effects(image_width).items() if c in comps},
    }
    if len(tested) < MIN_TESTED_FRAMES:
        reason = (
            f"{len(tested)} frame(s) could be tested ({with_markers} of {len(cfs)} audited "
            f"frames show a marker); at least {MIN_TESTED_FRAMES} are needed"
        )
        return AuditVerdict(TOO_FEW, reason, deciding=None, **base, **extra)
    alpha = ALPHA / max(len(comps), 1)
    need = base["min_effect"]
    significant = [
        c for c, s in comps.items() if s.combined_p < alpha and s.median_z >= MIN_MEDIAN_Z
    ]
    drives = [c for c in significant if comps[c].median_effect >= need[c]]
    # The deciding component: the strongest that drives, else the one closest to it.
    pool = drives or significant or list(comps)
    deciding = max(pool, key=lambda c: (comps[c].median_z, -comps[c].combined_p))
    s = comps[deciding]
    u = COMPONENT_UNITS[deciding]
    numbers = (
        f"painting the visible markers out moved {_NAMES[deciding]} by a median "
        f"{s.median_effect:.3g}{u}, painting out the same area of hand and controller by "
        f"{s.median_null:.3g}{u} (median z {s.median_z:+.1f}, combined p {s.combined_p:.2g} "
        f"over {s.frames} frames)"
    )
    rule = (
        f"drive = combined p < {alpha:.2g}, median z >= {MIN_MEDIAN_Z:g} and a median effect "
        "that matters for tracking: "
        + ", ".join(
            f"{_NAMES[c]} >= {v:.3g}{COMPONENT_UNITS[c]}"
            + (
                f" ({100 * MIN_EFFECT_UV_FRACTION:g} % of the "
                f"{REFERENCE_WIDTH_PX if image_width is None else int(image_width)} px width)"
                if c == "tip_uv_px"
                else ""
            )
            for c, v in need.items()
        )
    )
    if drives:
        return AuditVerdict(DRIVE, f"{numbers} ({rule})", deciding=deciding, **base, **extra)
    if significant:
        why = (
            f"; the markers move {_NAMES[deciding]} reliably but by less than the "
            f"{need[deciding]:.3g}{u} that matters for tracking ({rule})"
        )
    else:
        why = (
            f"; no component reaches combined p < {alpha:.2g} with a median z >= "
            f"{MIN_MEDIAN_Z:g} ({rule})"
        )
    return AuditVerdict(NO_EVIDENCE, numbers + why, deciding=deciding, **base, **extra)
