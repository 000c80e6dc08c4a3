"""`inspector audit` and `inspector audit --summary`: wiring only (logic in inspector/audit)."""

from __future__ import annotations

import argparse
from pathlib import Path

from inspector.errors import InputError


def configure(name: str, parser: argparse.ArgumentParser) -> None:
    from inspector.audit.counterfactual import DEFAULT_NULL_SETS
    from inspector.audit.share import DEFAULT_DILATE_PX
    from inspector.audit.targets import DEFAULT_TARGETS

    parser.add_argument(
        "inputs",
        nargs="+",
        type=Path,
        help="the labelled sequence REC.mcap; with --summary, audit files REC.audit-*.mcap",
    )
    parser.add_argument("--ckpt", type=Path, default=None, help="SSD-AF checkpoint to audit")
    parser.add_argument("-o", "--out", type=Path, default=None, help="audit file to write")
    parser.add_argument("--frames", default=None, help="frames A:B (B exclusive), A:B:S or N")
    parser.add_argument(
        "--steps", type=int, default=32, help="integration steps to start from (default 32)"
    )
    parser.add_argument(
        "--max-steps",
        type=int,
        default=256,
        help="steps a target is refined up to (doubling) until its completeness holds "
        "(default 256; frames where it does not are reported)",
    )
    parser.add_argument(
        "--baseline",
        choices=["black", "blur", "noise"],
        default="blur",
        help="IG reference x': blur (default: Gaussian, sigma 8 px, removes markers and edges, "
        "keeps the lighting), black, or uniform noise",
    )
    parser.add_argument(
        "--dilate-px",
        type=float,
        default=DEFAULT_DILATE_PX,
        help="marker-share disk dilation, pixels of the model input "
        f"(default {DEFAULT_DILATE_PX:g})",
    )
    parser.add_argument(
        "--targets",
        default=None,
        help=f"comma-separated targets (default {','.join(DEFAULT_TARGETS)}: the matched "
        "detection's score and cam0 tip), or 'all' (score and every tip field of every camera)",
    )
    parser.add_argument(
        "--visibility",
        choices=["auto", "truth", "detected", "all"],
        default="auto",
        help="marker visibility: simulator truth, bright-blob detection, or every in-image marker",
    )
    parser.add_argument(
        "--null-sets",
        type=int,
        default=DEFAULT_NULL_SETS,
        help=f"random disk sets per frame for the null distribution (default {DEFAULT_NULL_SETS})",
    )
    parser.add_argument(
        "--null",
        choices=["matched", "near-tip"],
        default="near-tip",
        help="where the null disks go on the hand and controller: near-tip (default: anywhere "
        "within 10 cm of the tip) or matched (each as far from the tip as its marker)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the null disks (default 0)")
    parser.add_argument(
        "--reference",
        choices=["auto", "sim", "none"],
        default="auto",
        help="check the inpainting against the simulator's marker-free render: auto (when the "
        "sequence is simulated), sim (required), none",
    )
    parser.add_argument(
        "--every-frame",
        action="store_true",
        help="also attribute frames that show no marker (default: only frames with one)",
    )
    parser.add_argument(
        "--no-ig",
        action="store_true",
        help="the counterfactual test and the verdict only, no integrated gradients (faster; "
        "the verdict does not use the attributions)",
    )
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    parser.add_argument(
        "--summary", action="store_true", help="summarise audit files instead of auditing"
    )
    parser.add_argument("--top", type=int, default=10, help="frames worth a look to list")
    parser.add_argument("--json", type=Path, default=None, help="also write the summary as JSON")
    parser.set_defaults(func=run)


def _summary(args: argparse.Namespace) -> int:
    from inspector.audit.summary import format_summary, load_files, summarize
    from inspector.outputs import check_output, write_json

    for p in args.inputs:
        if not p.is_file():
            raise InputError("audit file not found", path=p)
    if args.json is not None:
        check_output(args.json, inputs=args.inputs)
    table = summarize(load_files(args.inputs), top=args.top)
    print(format_summary(table))
    if args.json is not None:
        write_json(args.json, table.to_dict(), inputs=args.inputs)
    return 0


def run(args: argparse.Namespace) -> int:
    if args.summary:
        return _summary(args)
    from inspector.audit.engine import AuditSettings
    from inspector.audit.run import audit_recording

    if len(args.inputs) != 1:
        raise InputError(
            f"audit takes one sequence, got {len(args.inputs)} (use --summary for many)"
        )
    if args.ckpt is None:
        raise InputError("--ckpt is required (the checkpoint to audit)")
    src = args.inputs[0]
    out = args.out
    if out is None:
        out = src.with_name(f"{src.name.removesuffix('.mcap')}.audit-{args.ckpt.stem}.mcap")
    targets: list[str] | str | None = None
    if args.targets is not None:
        targets = (
            "all"
            if args.targets.strip() == "all"
            else [t.strip() for t in args.targets.split(",") if t.strip()]
        )
    settings = AuditSettings(
        steps=args.steps,
        max_steps=args.max_steps,
        baseline=args.baseline,
        dilate_px=args.dilate_px,
        null_sets=args.null_sets,
        null_placement=args.null,
        seed=args.seed,
        every_frame=args.every_frame,
        attribute=not args.no_ig,
    )
    res = audit_recording(
        src,
        args.ckpt,
        out,
        frames=args.frames,
        settings=settings,
        targets=targets,
        visibility=args.visibility,
        reference=args.reference,
        threads=args.threads or None,
        progress=True,
    )
    per = res.seconds / max(res.frames, 1)
    print(f"{out}: {res.frames} frames audited in {res.seconds:.1f} s ({per:.2f} s/frame)")
    print("\n".join(res.verdict.lines()))
    return 0
