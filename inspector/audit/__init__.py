"""The marker audit of SSD-AF: do the visible tracking markers drive its predictions?

`counterfactual` (markers painted out against random disks of hand and controller: the
effect, its null, z and p), `inpaint`, `regions` (where the null disks go), `reference` (the
simulator's marker-free render), `verdict` (the recording's answer in words), `adaptive`
(integrated gradients refined until completeness holds), `ig` (fixed-step IG, baselines),
`targets` (the matched detection's score and tip fields), `share` (marker share), `markers`
(marker positions and visibility), `scene` (a frame prepared for the audit), `engine` (one
frame), `fastnet` (the folded network), `records` (typed records), `io` (audit files), `run`
(`inspector audit`), `summary` (`inspector audit --summary`), `cheat` and `selfcheck` (models
that cheat, to prove the test tells them apart).
"""

from __future__ import annotations

from typing import Any

from .completeness import Completeness as Completeness
from .io import AuditReader as AuditReader
from .io import check_audit_matches as check_audit_matches
from .records import AuditFrame as AuditFrame
from .records import AuditMeta as AuditMeta
from .records import Counterfactual as Counterfactual
from .share import ShareResult as ShareResult
from .share import marker_share as marker_share
from .share import region_mask as region_mask
from .verdict import AuditVerdict as AuditVerdict
from .verdict import recording_verdict as recording_verdict

# Names whose modules import torch, loaded on first use (reading an audit file does not need it).
_LAZY = {
    "IGResult": "ig",
    "integrated_gradients": "ig",
    "make_baseline": "ig",
    "AnchoredTargets": "targets",
    "AuditTarget": "targets",
    "select_anchor": "targets",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
