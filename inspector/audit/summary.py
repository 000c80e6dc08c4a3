"""``inspector audit --summary``: the verdicts of many audit files, and the frames to look at.

One row per audit file (its recording's verdict, the deciding component's numbers), the frames
pooled by controller version and by number of visible markers (the counterfactual's z-scores),
and the frames most worth a look: those where painting the markers out moved the prediction
most against the null (highest z), then those whose completeness did not hold.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .io import AuditReader
from .records import COMPONENTS, AuditFrame
from .verdict import AuditVerdict, recording_verdict

__all__ = ["AuditFile", "SummaryTable", "format_summary", "load_files", "summarize"]


@dataclass(frozen=True)
class AuditFile:
    """One audit file, read.

    Attributes:
        path: the file. sequence: its recording's file name. controller: controller version.
        checkpoint: the audited checkpoint's file name. frames: its records.
        verdict: its ``audit_result`` (recomputed from the records when absent).
    """

    path: str
    sequence: str
    controller: str
    checkpoint: str
    frames: list[AuditFrame]
    verdict: AuditVerdict


def load_files(paths: Iterable[str | Path]) -> list[AuditFile]:
    """Every audit file's records and verdict."""
    out = []
    for p in paths:
        with AuditReader(p) as r:
            recs = list(r.records)
            out.append(
                AuditFile(
                    path=str(p),
                    sequence=Path(r.meta.source_path).name,
                    controller=r.meta.controller_version or "?",
                    checkpoint=Path(r.meta.checkpoint).name,
                    frames=recs,
                    verdict=r.result
                    or recording_verdict(recs, image_width=int(r.meta.image_size[0])),
                )
            )
    return out


def _visibility_bucket(n: int) -> str:
    return "0" if n == 0 else ("1-2" if n <= 2 else "3+")


@dataclass(frozen=True)
class SummaryTable:
    """Per-file verdicts, grouped z-scores and the frames worth a look (``to_dict``: JSON)."""

    files: list[dict[str, Any]]
    by_controller: list[dict[str, Any]]
    by_visibility: list[dict[str, Any]]
    worth_a_look: list[dict[str, Any]]

    def to_dict(self) -> dict[str, Any]:
        return {
            "files": self.files,
            "by_controller": self.by_controller,
            "by_visibility": self.by_visibility,
            "worth_a_look": self.worth_a_look,
        }


def _group(files: Sequence[AuditFile], key) -> list[dict[str, Any]]:
    groups: dict[str, list[AuditFrame]] = defaultdict(list)
    for f in files:
        for r in f.frames:
            groups[key(f, r)].append(r)
    out = []
    for name in sorted(groups):
        g = groups[name]
        tested = [r for r in g if r.counterfactual.tested]
        row: dict[str, Any] = {"group": name, "frames": len(g), "tested": len(tested)}
        for c in COMPONENTS:
            z = [r.counterfactual.tests[c].z for r in tested if c in r.counterfactual.tests]
            row[f"median_z_{c}"] = float(np.median(z)) if z else None
        out.append(row)
    return out


def summarize(files: Sequence[AuditFile], *, top: int = 10) -> SummaryTable:
    """Tables of :func:`load_files`' result (module docstring)."""
    rows = []
    for f in files:
        v = f.verdict
        d = v.components.get(v.deciding) if v.deciding else None
        rows.append(
            {
                "file": f.path,
                "sequence": f.sequence,
                "controller": f.controller,
                "checkpoint": f.checkpoint,
                "verdict": v.verdict,
                "frames": v.frames_audited,
                "with_markers": v.frames_with_markers,
                "tested": v.frames_tested,
                "deciding": v.deciding,
                "median_effect": None if d is None else d.median_effect,
                "median_null": None if d is None else d.median_null,
                "median_z": None if d is None else d.median_z,
                "combined_p": None if d is None else d.combined_p,
            }
        )
    cand = []
    for f in files:
        for r in f.frames:
            cf = r.counterfactual
            if cf.tested and cf.tests:
                c, t = max(cf.tests.items(), key=lambda kv: kv[1].z)
                cand.append((t.z, f, r, c, t))
    cand.sort(key=lambda x: -x[0])
    look = [
        {
            "sequence": f.sequence,
            "frame_index": r.frame_index,
            "timestamp_ns": r.timestamp_ns,
            "component": c,
            "effect": t.effect,
            "null_median": t.null_median,
            "z": t.z,
            "p": t.p,
            "visible_markers": r.num_visible_markers,
            "why": "largest effect of the markers against the null",
        }
        for z, f, r, c, t in cand[:top]
    ]
    seen = {(x["sequence"], x["frame_index"]) for x in look}
    for f in files:
        for r in f.frames:
            if r.targets and not r.completeness_ok and (f.sequence, r.frame_index) not in seen:
                look.append(
                    {
                        "sequence": f.sequence,
                        "frame_index": r.frame_index,
                        "timestamp_ns": r.timestamp_ns,
                        "component": None,
                        "effect": None,
                        "null_median": None,
                        "z": None,
                        "p": None,
                        "visible_markers": r.num_visible_markers,
                        "why": "completeness did not hold (raise --max-steps)",
                    }
                )
    return SummaryTable(
        files=rows,
        by_controller=_group(files, lambda f, r: f.controller),
        by_visibility=_group(files, lambda f, r: _visibility_bucket(r.num_visible_markers)),
        worth_a_look=look,
    )


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def _table(title: str, rows: list[dict[str, Any]], cols: list[str]) -> list[str]:
    body = [[_fmt(r[c]) for c in cols] for r in rows]
    widths = [
        max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(cols)
    ]

    def line(cells: list[str]) -> str:
        return "  ".join(
            c.ljust(w) if i == 0 else c.rjust(w)
            for i, (c, w) in enumerate(zip(cells, widths, strict=True))
        )

    return [title, line(cols), line(["-" * w for w in widths]), *(line(b) for b in body), ""]


def format_summary(table: SummaryTable) -> str:
    """The tables as text for the terminal."""
    out = ["Verdicts (one audit file per row)", ""]
    for r in table.files:
        out.append(f"  {r['sequence']} ({r['controller']}, {r['checkpoint']}): {r['verdict']}")
    out.append("")
    out += _table(
        "Per file",
        table.files,
        ["sequence", "frames", "with_markers", "tested", "deciding", "median_effect",
         "median_null", "median_z", "combined_p"],
    )  # fmt: skip
    zc = [f"median_z_{c}" for c in COMPONENTS]
    out += _table("By controller version", table.by_controller, ["group", "frames", "tested", *zc])
    out += _table("By visible markers", table.by_visibility, ["group", "frames", "tested", *zc])
    out.append("Frames most worth a look")
    if not table.worth_a_look:
        out.append("  (none: no frame could be tested)")
    for x in table.worth_a_look:
        if x["component"] is None:
            out.append(f"  {x['sequence']} frame {x['frame_index']}: {x['why']}")
        else:
            out.append(
                f"  {x['sequence']} frame {x['frame_index']}: {x['component']} moved "
                f"{_fmt(x['effect'])} against {_fmt(x['null_median'])} (z {x['z']:+.1f}, "
                f"p {x['p']:.2g}), {x['visible_markers']} visible markers"
            )
    return "\n".join(out)
