"""`inspector audit` and `inspector audit --summary`: wiring only (logic in inspector/audit)."""

from __future__ import annotations

import argparse
from pathlib import Path

from inspector.errors import InputError


def configure(name: str, parser: argparse.ArgumentParser) -> None:
    from inspector.audit.share import DEFAULT_DILATE_PX
    from inspector.audit.summary import DEFAULT_THRESHOLD

    parser.add_argument(
        "inputs",
        nargs="+",
        type=Path,
        help="the labelled sequence REC.mcap; with --summary, audit files REC.audit-*.mcap",
    )
    parser.add_argument("--ckpt", type=Path, default=None, help="SSD-AF checkpoint to audit")
    parser.add_argument("-o", "--out", type=Path, default=None, help="audit file to write")
    parser.add_argument("--frames", default=None, help="frames A:B (B exclusive), A:B:S or N")
    parser.add_argument("--steps", type=int, default=32, help="integration steps (default 32)")
    parser.add_argument(
        "--baseline",
        choices=["black", "blur", "noise"],
        default="blur",
        help="IG reference x': blur (default: Gaussian, sigma 8 px, removes markers and edges, "
        "keeps the lighting), black, or uniform noise",
    )
    parser.add_argument(
        "--method",
        choices=["gausslegendre", "riemann_middle", "riemann_trapezoid"],
        default="gausslegendre",
        help="quadrature rule",
    )
    parser.add_argument(
        "--dilate-px",
        type=float,
        default=DEFAULT_DILATE_PX,
        help=f"marker disk dilation, pixels of the model input (default {DEFAULT_DILATE_PX:g})",
    )
    parser.add_argument(
        "--targets",
        default=None,
        help="comma-separated: score,t_u0,t_v0,t_z0,t_u1,t_v1,t_z1 (default: score and all fields)",
    )
    parser.add_argument(
        "--visibility",
        choices=["auto", "truth", "detected", "all"],
        default="auto",
        help="marker visibility: simulator truth, bright-blob detection, or every in-image marker",
    )
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    parser.add_argument(
        "--summary", action="store_true", help="summarise audit files instead of auditing"
    )
    parser.add_argument(
        "--threshold",
        type=float,
        default=DEFAULT_THRESHOLD,
        help=f"share flagging a frame (default {DEFAULT_THRESHOLD:g})",
    )
    parser.add_argument("--top", type=int, default=10, help="frames worth a look to list")
    parser.add_argument("--json", type=Path, default=None, help="also write the summary as JSON")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.summary:
        from inspector.audit.summary import format_summary, load_rows, summarize
        from inspector.outputs import check_output, write_json

        for p in args.inputs:
            if not p.is_file():
                raise InputError("audit file not found", path=p)
        if args.json is not None:
            check_output(args.json, inputs=args.inputs)  # by inode, before reading
        table = summarize(load_rows(args.inputs), threshold=args.threshold, top=args.top)
        print(format_summary(table))
        if args.json is not None:
            write_json(args.json, table.to_dict(), inputs=args.inputs, indent=2)
        return 0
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
    targets = (
        None if args.targets is None else [t.strip() for t in args.targets.split(",") if t.strip()]
    )
    res = audit_recording(
        src,
        args.ckpt,
        out,
        frames=args.frames,
        steps=args.steps,
        baseline=args.baseline,
        method=args.method,
        dilate_px=args.dilate_px,
        targets=targets,
        visibility=args.visibility,
        threads=args.threads or None,
        progress=True,
    )
    shares = ", ".join(
        f"{k} {'-' if v is None else f'{v:.2f}'}" for k, v in res.median_share.items()
    )
    print(
        f"{out}: {res.frames} frames in {res.seconds:.1f} s; median marker share: {shares}; "
        f"{res.undefined_share} frames without a visible marker; "
        f"{res.completeness_failures} completeness failures"
    )
    return 0
