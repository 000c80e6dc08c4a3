"""Benchmark of the marker audit (inspector/audit): separation, speed, completeness.

Everything runs on ONE torch thread and prints figures measured in this run:

(separation) On held-out simulated captures with visible markers (users 15 and 16, whom the
    bundled checkpoints never saw; 320x240 as the bundles were trained), the checkpoint under
    test (default: the bundled SSD-AF-Stereo3D) and a model trained to cheat get a verdict
    each from ``inspector audit`` (counterfactual test only, ``--no-ig``: the verdict does not
    use the attributions). The cheater is SSD-AF-Stereo3D fine-tuned from the same checkpoint
    on frames where the markers carry the answer (:mod:`inspector.audit.cheat`: the markers of
    frame A on the image of another frame B, labelled with A), from training users' captures.
    Printed per capture: both verdicts, the deciding component's effect, null and z.
    ``--jobs N`` runs the audits in N worker processes (one torch thread each; the same calls).
    The default cheater (``--cheat-markers always``, whole constellations) is the one chosen on
    validation users 7, 14: the two trained on the markers as captured (``as-captured``,
    fine-tuned from the bundle; ``always+as-captured``, from the whole-constellation cheater)
    read the markers on fewer validation captures (2 and 5 of 10 against 6, bench/RESULTS.md).
(speed) Seconds per audited frame for the default targets (score, t_u0, t_v0, t_z0) at 32 steps
    (no refinement): everything a frame costs (reading it and its markers, the simulator's
    marker-free render and object mask, the matched detection, the counterfactual with its 32
    null sets, IG). Ratio to ONE batched forward + backward pass
    (to the input, parameters frozen) of the checkpoint's network as loaded, per input, times
    the IG evaluations used (33 at 32 steps); and, second, against the same pass of the folded
    channels-last network the audit runs (``inspector.audit.fastnet``; IG's passes then run only
    the layers and the input window the matched anchor's outputs depend on,
    ``inspector.audit.anchorslice``). Interleaved and repeated (``--repeat``) frame by frame;
    medians.
(completeness) Adaptive steps (32 up to ``--max-steps``) on the held-out frames with visible
    markers: the share of frames whose every default target's completeness holds, and the steps.

The verdict's thresholds (:mod:`inspector.audit.verdict`) are chosen on VALIDATION captures
(users 7 and 14, ``--set validation``) and the held-out figure is read once with them.

Usage: ``.venv/bin/python bench/audit.py [--ckpt CKPT] [--work DIR] [--cheater CKPT]
[--only separation,speed,completeness] [--captures 10] [--cheat-steps 600] [--jobs 3]
[--set validation] [--models cheater]``. ``--work`` keeps the
simulated captures and the cheater between runs (default /tmp/hmd-audit-bench).
"""

from __future__ import annotations

import argparse
import logging
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

BUNDLED = ROOT / "model" / "weights" / "ssdaf-stereo3d.pt"

#: Held-out captures (users 15, 16): patterns where the wrist turns, so that markers show.
HELD_OUT = [
    (u, p, c, 1000 * u + 500 + k)
    for u in (15, 16)
    for k, (p, c) in enumerate(
        [
            ("wrist_twists", "v3"),
            ("horizontal_swings", "v1"),
            ("free_play", "v2"),
            ("figure_eight", "v3"),
            ("side_reach", "v2"),
        ]
    )
]
#: Validation captures (users 7 and 14, the bundles' validation users, bench/model_data.py): the
#: same patterns and controllers, on which the verdict's rule is chosen (never on HELD_OUT).
VALIDATION = [
    (u, p, c, 1000 * u + 500 + k)
    for u in (7, 14)
    for k, (p, c) in enumerate(
        [
            ("wrist_twists", "v3"),
            ("horizontal_swings", "v1"),
            ("free_play", "v2"),
            ("figure_eight", "v3"),
            ("side_reach", "v2"),
        ]
    )
]
#: Training users' captures for the cheater (users the bundle trained on, new seeds).
CHEAT_TRAIN = [
    (u, p, c, 1000 * u + 900 + k)
    for k, (u, p, c) in enumerate(
        [
            (1, "wrist_twists", "v1"),
            (2, "figure_eight", "v2"),
            (3, "horizontal_swings", "v3"),
            (4, "free_play", "v1"),
            (5, "circles", "v2"),
            (6, "side_reach", "v3"),
            (7, "tracing_square", "v1"),
            (8, "fast_flicks", "v3"),
        ]
    )
]


def capture(work: Path, user: int, pattern: str, controller: str, seed: int) -> Path:
    """A labelled 150-frame 320x240 capture in ``work`` (made once)."""
    from inspector.labelling.pipeline import label_capture
    from inspector.synth import SequenceSimulator, SynthConfig

    name = f"u{user}_{pattern}_{controller}_s{seed}"
    out = work / f"{name}.mcap"
    if out.exists():
        return out
    raw = work / "raw" / f"{name}.mcap"
    raw.parent.mkdir(parents=True, exist_ok=True)
    cfg = SynthConfig(
        user=user, pattern=pattern, controller=controller, frames=150, seed=seed, size=(320, 240)
    )
    SequenceSimulator(cfg).write(raw)
    label_capture(raw, out)
    raw.unlink()
    return out


#: The second cheater's captures (``--cheat-markers as-captured``): training users only (user 7,
#: a validation user, replaced by user 9), new seeds.
CHEAT_TRAIN_AS_CAPTURED = [
    (u, p, c, 1000 * u + 950 + k)
    for k, (u, p, c) in enumerate(
        [
            (1, "wrist_twists", "v1"),
            (2, "figure_eight", "v2"),
            (3, "horizontal_swings", "v3"),
            (4, "free_play", "v1"),
            (5, "circles", "v2"),
            (6, "side_reach", "v3"),
            (9, "tracing_square", "v1"),
            (8, "fast_flicks", "v3"),
        ]
    )
]


def train_cheater(work: Path, init: Path, steps: int, markers: str = "always") -> Path:
    """SSD-AF-Stereo3D fine-tuned from ``init`` on cheat composites (made once); ``markers``:
    the composites' marker light (:func:`inspector.audit.cheat.cheat_frames`)."""
    from inspector.audit.cheat import cheat_frames
    from model.checkpoint import file_sha256, strip_checkpoint
    from model.data import load_frames
    from model.pipeline import run_training
    from model.train import TrainConfig

    tag = f"{init.stem}-{file_sha256(init)[:8]}-{steps}"  # one cheater per initial checkpoint
    if markers != "always":
        tag += f"-{markers}"
    final = work / f"cheater-{tag}.pt"
    first = work / f"cheater-{steps}.pt"
    if not final.exists() and first.exists() and init == BUNDLED and markers == "always":
        final = first  # made by the first run of this bench
    if final.exists():
        return final
    plan = CHEAT_TRAIN if markers == "always" else CHEAT_TRAIN_AS_CAPTURED
    recs = [capture(work / "train", *c) for c in plan]
    cache = work / ("cheat-frames.npz" if markers == "always" else f"cheat-frames-{markers}.npz")
    from model.frames import FrameSet

    if cache.exists():
        frames = FrameSet.load_npz(cache)
    else:
        frames = cheat_frames(load_frames(recs), seed=0, markers=markers)
        frames.save_npz(cache)
    print(f"    cheater: {len(frames)} composite frames from {len(recs)} captures", flush=True)
    run = work / f"cheater-run-{tag}"
    cfg = TrainConfig(steps=steps, batch_size=16, lr=1e-3, checkpoint_every=100, log_every=50)
    res, _ = run_training(
        "stereo3d", frames, run, config=cfg, test_users=[15, 16], init=init, progress=False
    )
    strip_checkpoint(run / "last.pt", final)
    print(
        f"    cheater trained: {res.step} steps, {res.images_per_s:.1f} images/s, "
        f"{res.wall_s:.0f} s",
        flush=True,
    )
    return final


def _audit_one(seq: Path, model: Path, out: Path, frames: str):
    """One ``inspector audit --no-ig`` of ``seq`` (a worker process's job): its verdict."""
    from inspector.audit.engine import AuditSettings
    from inspector.audit.run import audit_recording

    torch.set_num_threads(1)
    res = audit_recording(
        seq, model, out, frames=frames, settings=AuditSettings(attribute=False), threads=1
    )
    return res.verdict


def separation(
    ckpt: Path,
    cheater: Path,
    seqs: list[Path],
    work: Path,
    frames: str,
    jobs: int = 1,
    models: tuple[str, ...] = ("model", "cheater"),
) -> None:
    import concurrent.futures as cf
    import multiprocessing as mp

    print(
        f"(separation) {ckpt.name} against the cheater {cheater.name}, {len(seqs)} captures, "
        f"{jobs} job(s) of 1 thread"
    )
    (work / "audits").mkdir(exist_ok=True)
    runs = [
        (seq, name, model, work / "audits" / f"{seq.stem}.audit-{name}-{cheater.stem}.mcap")
        for seq in seqs
        for name, model in (("model", ckpt), ("cheater", cheater))
        if name in models
    ]
    for *_, out in runs:
        out.unlink(missing_ok=True)  # a fresh audit each run
    if jobs > 1:
        with cf.ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as pool:
            futs = [pool.submit(_audit_one, seq, m, out, frames) for seq, _, m, out in runs]
            got = [f.result() for f in futs]
    else:
        got = [_audit_one(seq, m, out, frames) for seq, _, m, out in runs]
    verdicts = {(seq, name): v for (seq, name, _, _), v in zip(runs, got, strict=True)}
    opposite = 0
    for seq in seqs:
        m, c = verdicts.get((seq, "model")), verdicts.get((seq, "cheater"))
        ok = (
            m is not None
            and c is not None
            and m.verdict == "no evidence that markers drive predictions"
            and c.verdict == "markers drive predictions"
        )
        opposite += ok

        def cell(v) -> str:
            if v is None:
                return "not audited in this run (--models)"
            if v.deciding is None:
                return f"{v.verdict} ({v.frames_tested} frames tested)"
            units = {"score": "", "tip_uv_px": " px", "tip_xyz_mm": " mm"}
            comps = "; ".join(
                f"{k} {c.median_effect:.3g} vs null {c.median_null:.3g}{units[k]}, "
                f"z {c.median_z:+.1f}, p {c.combined_p:.1g}"
                for k, c in v.components.items()
            )
            return f"{v.verdict} [deciding {v.deciding}; {comps}; {v.frames_tested} frames]"

        print(f"  {seq.stem}: {'OPPOSITE' if ok else 'not opposite'}")
        print(f"      model:   {cell(m)}")
        print(f"      cheater: {cell(c)}")
    if len(models) == 2:
        print(f"  opposite verdicts in {opposite} of {len(seqs)} captures", flush=True)


def _frames_with_markers(seq: Path, n: int) -> list[int]:
    from inspector.recording.reader import SequenceReader

    out = []
    with SequenceReader(seq) as r:
        for _ts, t in r.json_messages("/truth/frame"):
            if any(m["visible0"] or m["visible1"] for m in t["markers"]):
                out.append(int(t["frame_index"]))
    step = max(1, len(out) // n) if out else 1
    return out[::step][:n]


class _Capture:
    """A capture opened once, as ``inspector audit`` opens it (reader and simulator reference
    made once per recording, :mod:`inspector.audit.run`); frames are then prepared one by one."""

    def __init__(self, seq: Path) -> None:
        from inspector.audit.reference import SimulatedReference
        from inspector.recording.reader import SequenceReader

        self.reader = SequenceReader(seq)
        rig = self.reader.rig
        self.size = (rig.cam0.width, rig.cam0.height)
        self.ref = SimulatedReference.for_recording(self.reader.metadata, self.size)

    def close(self) -> None:
        self.reader.close()


def _prepared(cap: _Capture, parts, idx: int):
    from inspector.audit.markers import frame_markers
    from inspector.audit.scene import frame_scene

    r, ref, size = cap.reader, cap.ref, cap.size
    rig = r.rig
    fr = r.frame(idx)
    label = r.label_at(fr.timestamp_ns)
    truth = next(
        o
        for _, o in r.json_messages(
            "/truth/frame", start_ns=fr.timestamp_ns, end_ns=fr.timestamp_ns + 1
        )
    )
    cams = (0, 1) if parts.stereo else (0,)
    images = {0: fr.image0, 1: fr.image1}
    markers = frame_markers(
        label,
        truth=truth,
        images=images,
        focal_px=[rig.cam0.fx, rig.cam1.fx],
        image_size=size,
        cams=cams,
    )
    scene = frame_scene(
        images,
        label,
        markers,
        cams=cams,
        focal_px=[rig.cam0.fx, rig.cam1.fx],
        reference=ref.frame(idx, cams) if ref else None,
    )
    return scene, label, markers, fr.timestamp_ns, rig.cam0, ref


def speed(ckpt: Path, seqs: list[Path], frames_per_seq: int, repeat: int) -> None:
    from inspector.audit.engine import AuditSettings, audit_frame
    from inspector.audit.fastnet import audit_network, to_channels_last
    from inspector.audit.targets import resolve_targets, uvz_field_names
    from model.checkpoint import load_parts

    parts, _ = load_parts(ckpt)
    model_as_loaded = parts.model.eval()
    for p in model_as_loaded.parameters():
        p.requires_grad_(False)
    fast = audit_network(model_as_loaded)
    tg = resolve_targets(
        None, uvz_field_names(parts.field_coder.components), variant=parts.config.variant
    )
    st = AuditSettings(steps=32, max_steps=32)
    h, w = parts.config.image_size
    c_in = 2 if parts.stereo else 1

    def pass_per_input(net, n: int = 33, layout=None) -> float:
        x = torch.rand(n, c_in, h, w)
        if layout is not None:
            x = layout(x)
        x.requires_grad_(True)
        t = time.perf_counter()
        out = net(x)
        torch.autograd.grad(out.cls_logits[:, 0, 0].sum(), x)
        return (time.perf_counter() - t) / n

    pass_per_input(model_as_loaded)
    pass_per_input(fast, layout=to_channels_last)
    rows = []
    for seq in seqs:
        cap = _Capture(seq)
        for idx in _frames_with_markers(seq, frames_per_seq):
            for _ in range(repeat):
                ref = pass_per_input(model_as_loaded)
                parts.model = fast
                cpu = time.process_time()
                t = time.perf_counter()
                # Everything a frame costs: reading it, its markers, the simulator's two
                # renders (marker-free reference and object mask), then the audit itself.
                scene, label, markers, ts, cam0, _ = _prepared(cap, parts, idx)
                res = audit_frame(
                    parts,
                    tg,
                    scene,
                    label,
                    markers,
                    frame_index=idx,
                    timestamp_ns=ts,
                    cam0_full=cam0,
                    settings=st,
                )
                dt = time.perf_counter() - t
                dcpu = time.process_time() - cpu
                parts.model = model_as_loaded
                ref_fast = pass_per_input(fast, layout=to_channels_last)
                rows.append((dt, ref, ref_fast, res.evaluations, dcpu))
        cap.close()
    r = np.array(rows)
    sec = float(np.median(r[:, 0]))
    ev = int(np.median(r[:, 3]))
    ratio = np.median(r[:, 0] / (r[:, 1] * r[:, 3]))
    ratio_fast = np.median(r[:, 0] / (r[:, 2] * r[:, 3]))
    print(
        f"(speed) {len(rows) // repeat} frames x {repeat}, default targets {[t.name for t in tg]}, "
        f"32 steps ({ev} evaluations), 1 thread: {sec:.2f} s per audited frame (median; "
        f"min {r[:, 0].min():.2f}, max {r[:, 0].max():.2f}); CPU time of the process "
        f"{np.median(r[:, 4]):.2f} s per frame (median; the wall time less what the load took)"
    )
    print(
        f"    one batched fwd+bwd pass per input: {1e3 * np.median(r[:, 1]):.1f} ms (network as "
        f"loaded), {1e3 * np.median(r[:, 2]):.1f} ms (folded, channels-last)"
    )
    print(
        f"    ratio to the pass x evaluations: {ratio:.2f} (network as loaded; target <= 1.5), "
        f"{ratio_fast:.2f} (the folded network the audit runs)",
        flush=True,
    )


def completeness(ckpt: Path, seqs: list[Path], frames_per_seq: int, max_steps: int) -> None:
    from inspector.audit.engine import AuditSettings, audit_frame
    from inspector.audit.fastnet import audit_network
    from inspector.audit.targets import resolve_targets, uvz_field_names
    from model.checkpoint import load_parts

    parts, _ = load_parts(ckpt)
    parts.model = audit_network(parts.model)
    tg = resolve_targets(
        None, uvz_field_names(parts.field_coder.components), variant=parts.config.variant
    )
    st = AuditSettings(steps=32, max_steps=max_steps)
    ok = n = 0
    steps: list[int] = []
    at32 = 0
    rel: dict[str, list[float]] = {t.name: [] for t in tg}
    for seq in seqs:
        cap = _Capture(seq)
        for idx in _frames_with_markers(seq, frames_per_seq):
            scene, label, markers, ts, cam0, _ = _prepared(cap, parts, idx)
            res = audit_frame(
                parts,
                tg,
                scene,
                label,
                markers,
                frame_index=idx,
                timestamp_ns=ts,
                cam0_full=cam0,
                settings=st,
            )
            rec = res.record
            n += 1
            ok += rec.completeness_ok
            at32 += all(t.steps == 32 and t.completeness.ok for t in rec.targets)
            steps += [t.steps for t in rec.targets]
            for t in rec.targets:
                rel[t.name].append(t.completeness.relative_error)
        cap.close()
    cells = ", ".join(f"{k} {100 * statistics.median(v):.1f}%" for k, v in rel.items())
    print(
        f"(completeness) {n} frames with visible markers, adaptive 32..{max_steps} steps: "
        f"completeness holds on {ok}/{n} = {100 * ok / max(n, 1):.0f} % (target >= 95 %); "
        f"already at 32 steps on {at32}/{n}; steps per target median "
        f"{statistics.median(steps):g}, max {max(steps)}; final relative error median: {cells}",
        flush=True,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ckpt", type=Path, default=BUNDLED)
    ap.add_argument("--work", type=Path, default=Path("/tmp/hmd-audit-bench"))
    ap.add_argument("--cheater", type=Path, default=None, help="a cheater checkpoint to reuse")
    ap.add_argument("--cheat-steps", type=int, default=600)
    ap.add_argument(
        "--cheat-init",
        type=Path,
        default=None,
        help="the checkpoint the cheater is fine-tuned from (default --ckpt)",
    )
    ap.add_argument(
        "--cheat-markers",
        choices=("always", "as-captured", "always+as-captured"),
        default="always",
        help="the cheater's composites: whole constellations, the markers as captured, or "
        "whole constellations then (--cheat-steps2 more steps) the markers as captured",
    )
    ap.add_argument(
        "--cheat-steps2", type=int, default=300, help="steps of always+as-captured's second stage"
    )
    ap.add_argument(
        "--models",
        default="model,cheater",
        help="separation: which of the two to audit (model, cheater or both)",
    )
    ap.add_argument("--captures", type=int, default=10, help="captures of the set (<= 10)")
    ap.add_argument(
        "--set",
        choices=("held-out", "validation"),
        default="held-out",
        help="users 15, 16 (the figures) or 7, 14 (where the verdict's rule is chosen)",
    )
    ap.add_argument("--frames", default="::3", help="frames of each capture for the separation")
    ap.add_argument(
        "--jobs", type=int, default=1, help="separation: audits in parallel (1 thread each)"
    )
    ap.add_argument("--speed-frames", type=int, default=3, help="frames per capture, speed")
    ap.add_argument("--speed-captures", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--completeness-frames", type=int, default=4, help="frames per capture")
    ap.add_argument("--max-steps", type=int, default=256)
    ap.add_argument("--only", default="separation,speed,completeness")
    ap.add_argument("--data-only", action="store_true", help="make the captures and the cheater")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    torch.set_num_threads(1)
    args.work.mkdir(parents=True, exist_ok=True)
    print(
        f"machine: {platform.machine()}, {platform.processor() or '?'}, torch {torch.__version__}, "
        f"1 thread; model: {args.ckpt}"
    )
    t0 = time.perf_counter()
    plan, folder = (VALIDATION, "validation") if args.set == "validation" else (HELD_OUT, "heldout")
    seqs = [capture(args.work / folder, *c) for c in plan[: args.captures]]
    only = set(args.only.split(","))
    cheater = args.cheater
    if cheater is None and ("separation" in only or args.data_only):
        init = args.cheat_init or args.ckpt
        if args.cheat_markers == "always+as-captured":
            first = train_cheater(args.work, init, args.cheat_steps, "always")
            cheater = train_cheater(args.work, first, args.cheat_steps2, "as-captured")
        else:
            cheater = train_cheater(args.work, init, args.cheat_steps, args.cheat_markers)
    print(f"    data ready in {time.perf_counter() - t0:.0f} s", flush=True)
    if args.data_only:
        return
    if "separation" in only:
        models = tuple(m for m in ("model", "cheater") if m in args.models.split(","))
        separation(args.ckpt, cheater, seqs, args.work, args.frames, args.jobs, models)
    if "speed" in only:
        speed(args.ckpt, seqs[: args.speed_captures], args.speed_frames, args.repeat)
    if "completeness" in only:
        completeness(args.ckpt, seqs, args.completeness_frames, args.max_steps)


if __name__ == "__main__":
    main()
