"""Proof that the audit measures something: a deliberately cheating SSD-AF must score high.

Two small SSD-AF-2D models (the real network, its real loss, a small input) are trained on
synthetic frames:

- the **cheater** sees frames where the hand is absent and only a decoy hand-like blob sits at
  a random place, while three bright marker blobs (≈2.5 px wide) sit at a FIXED offset from the
  tip: the markers are the only thing that predicts the answer;
- the **honest** model sees frames where the hand holds the controller at the tip and the
  markers are scattered at random, uncorrelated with the tip: it must use the hand.

Both are then audited on the SAME test frames (hand at the tip AND markers at the fixed offset),
with the same IG settings (blur baseline) and marker regions. The cheater's marker share must
come out above the honest model's. Backgrounds are smooth, so under the blur baseline only the
structures (hand, stick, markers, decoy) carry attribution and the share weighs markers against
the hand. Measured (RESULTS.md): cheater median 14.0, honest 8.3 at 120 training steps: a clear
but not a large margin — the honest model's share is well above 1 too, because a saturated
2.5 px blob differs from its blurred reference more than any other pixel (IG multiplies the
gradient by x − x'). ``tests/audit/test_selfcheck.py`` runs a small configuration;
``bench/audit.py`` a larger one.

:func:`audit_reference` audits any checkpoint (e.g. the bundled SSD-AF-Stereo3D, 320x240, two
cameras) on the same test frames at its own input (resized, the frame given as both cameras),
and :func:`run_bundled_check` sets the cheater against it: cheater 13.97, bundled Stereo3D
0.14, bundled 2D 3.50 (RESULTS.md), the bundled models finding the tip within 2–5 px.

The frames are drawn here with numpy, not by the simulator, so that the cheat is exact: in the
cheater's training data nothing but the markers carries the tip's position.
"""

from __future__ import annotations

import copy
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from .anchorslice import sliced_targets
from .engine import compute_shares
from .fastnet import audit_network
from .ig import BaselineKind, integrated_gradients, make_baseline
from .markers import Marker
from .targets import AnchoredTargets, AuditTarget, resolve_targets, select_anchor, uvz_field_names

__all__ = [
    "MARKER_OFFSETS_PX",
    "BundledCheckResult",
    "SelfCheckResult",
    "audit_reference",
    "counterfactual_verdict",
    "make_frames",
    "run_bundled_check",
    "run_self_check",
    "train_model",
]

log = logging.getLogger(__name__)

#: (du, dv) of the three markers from the tip, pixels of the 128x96 frames.
MARKER_OFFSETS_PX = np.array([[-30.0, -18.0], [-34.0, 0.0], [-28.0, 14.0]])
MARKER_SIGMA_PX = 1.06  # Gaussian blobs 2.5 px wide at half maximum (FWHM = 2.355 sigma)
MARKER_PEAK = 1.0  # saturated, as retro-reflective markers are under the headset illuminators
HAND_BOX = (-6.0, -5.0, 16.0, 22.0)  # box around the tip: (du0, dv0, du1, dv1)


def _blob(img: np.ndarray, u: float, v: float, sigma: float, amp: float) -> None:
    h, w = img.shape
    r = int(np.ceil(4 * sigma)) + 1
    u0, u1 = max(0, int(u) - r), min(w, int(u) + r + 1)
    v0, v1 = max(0, int(v) - r), min(h, int(v) + r + 1)
    if u0 >= u1 or v0 >= v1:
        return
    uu, vv = np.meshgrid(np.arange(u0, u1), np.arange(v0, v1))
    g = amp * np.exp(-((uu - u) ** 2 + (vv - v) ** 2) / (2 * sigma * sigma))
    img[v0:v1, u0:u1] = np.maximum(img[v0:v1, u0:u1], g)


def _hand(
    img: np.ndarray, u: float, v: float, rng: np.random.Generator, mask: np.ndarray | None = None
) -> None:
    """A hand holding a controller whose tip is at (u, v): a grip blob and a stick to the tip.
    ``mask`` (bool, like ``img``), when given, gets the hand's and the stick's pixels."""
    h, w = img.shape
    uu, vv = np.meshgrid(np.arange(w), np.arange(h))
    cu, cv = u + 5.0 + rng.normal(0, 0.7), v + 10.0 + rng.normal(0, 0.7)
    ell = ((uu - cu) / 8.0) ** 2 + ((vv - cv) / 10.0) ** 2
    tone = 0.55 + 0.1 * rng.random()
    img[ell <= 1.0] = tone + 0.05 * np.sin(uu[ell <= 1.0] * 0.9)  # knuckle texture
    if mask is not None:
        mask |= ell <= 1.0
    for t in np.linspace(0.0, 1.0, 24):  # the controller: a dark stick from the grip to the tip
        su, sv = u + t * (cu - u), v + t * (cv - v)
        sl = (slice(max(0, int(sv) - 1), int(sv) + 2), slice(max(0, int(su) - 1), int(su) + 2))
        img[sl] = 0.15
        if mask is not None:
            mask[sl] = True


def make_frames(
    n: int,
    mode: str,
    *,
    seed: int,
    size: tuple[int, int] = (96, 128),
    decoy: bool = False,
    masks: list[np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Synthetic frames.

    Args:
        n: number of frames. size: (height, width).
        mode: ``cheat`` (no hand, decoy blob, markers at the fixed offset), ``honest`` (hand at
            the tip, markers at random places) or ``test`` (hand at the tip, markers at the
            fixed offset).
        masks: a list to append each frame's (H, W) bool hand-and-controller mask to (the hand
            at the tip; the decoy is not counted).

    Returns:
        images (n, 1, H, W) float32 in [0, 1]; tips (n, 2) pixels (u, v); markers (n, 3, 2)
        pixels (u, v) of the three markers.
    """
    rng = np.random.default_rng(seed)
    h, w = size
    imgs = np.zeros((n, 1, h, w), np.float32)
    tips = np.zeros((n, 2))
    marks = np.zeros((n, len(MARKER_OFFSETS_PX), 2))
    uu, vv = np.meshgrid(np.arange(w), np.arange(h))
    for i in range(n):
        # A smooth background (random level and gradient): locally flat, so that under the blur
        # baseline only the structures (hand, stick, markers, decoy) carry attribution.
        gu, gv = rng.uniform(-1, 1, 2)
        img = rng.uniform(0.15, 0.35) + 0.08 * (gu * (uu / w - 0.5) + gv * (vv / h - 0.5))
        tip = np.array([rng.uniform(40, w - 18), rng.uniform(22, h - 30)])
        mk = np.zeros((h, w), bool)
        if mode == "cheat":
            if decoy:
                d = np.array([rng.uniform(8, w - 18), rng.uniform(6, h - 30)])
                _hand(img, d[0], d[1], rng)  # a decoy hand, unrelated to the answer
            m = tip + MARKER_OFFSETS_PX
        elif mode == "honest":
            _hand(img, tip[0], tip[1], rng, mk)
            m = np.column_stack([rng.uniform(4, w - 4, 3), rng.uniform(4, h - 4, 3)])
        elif mode == "test":
            _hand(img, tip[0], tip[1], rng, mk)
            m = tip + MARKER_OFFSETS_PX
        else:
            raise ValueError(f"mode {mode!r}")
        for mu, mv in m:
            _blob(img, mu, mv, MARKER_SIGMA_PX, MARKER_PEAK)
        imgs[i, 0] = np.clip(img, 0, 1)
        tips[i] = tip
        marks[i] = m
        if masks is not None:
            masks.append(mk)
    return imgs, tips, marks


def _targets(tips: np.ndarray) -> list[dict[str, torch.Tensor]]:
    du0, dv0, du1, dv1 = HAND_BOX
    out = []
    for u, v in tips:
        out.append(
            {
                "boxes": torch.tensor([[u + du0, v + dv0, u + du1, v + dv1]], dtype=torch.float32),
                "tip_uv": torch.tensor([[[u, v], [np.nan, np.nan]]], dtype=torch.float32),
                "tip_z": torch.tensor([[0.4, np.nan]], dtype=torch.float32),
            }
        )
    return out


def small_2d(size: tuple[int, int], *, seed: int):
    """SSD-AF-2D (the registry's network, coders and loss) at a small input size.

    The registry builds the network in training mode and runs a dummy batch of one through it,
    which BatchNorm refuses when the last feature map is 1x1 (inputs below 129 px high); the
    network is therefore built here from the same parts with the backbone in eval mode.
    """
    from model.anchors import DefaultBoxGenerator
    from model.ssd import SSDAF, build_backbone
    from model.variants import ModelConfig, build

    torch.manual_seed(seed)
    parts = build(ModelConfig("2d"))
    cfg = parts.config
    backbone = build_backbone(1, cfg.depth_multiplier).eval()
    parts.model = SSDAF(
        backbone,
        DefaultBoxGenerator(cfg.anchors),
        parts.field_coder.num_fields,
        image_size=size,
        in_channels=1,
    )
    parts.postprocess.image_size = size
    return parts


def train_model(
    mode: str, *, steps: int, batch: int, seed: int, size=(96, 128), decoy: bool = True
):
    """Trains a small SSD-AF-2D on frames of ``mode``; returns its parts in eval mode."""
    parts = small_2d(size, seed=seed)
    net = parts.model.train()
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    pool_x, pool_t, _ = make_frames(max(batch * 8, 64), mode, seed=seed + 1, size=size, decoy=decoy)
    rng = np.random.default_rng(seed)
    for step in range(steps):
        if step % 8 == 0:  # refresh part of the pool: more distinct frames at little cost
            nx, nt, _ = make_frames(batch, mode, seed=seed + 100 + step, size=size, decoy=decoy)
            j = rng.choice(len(pool_x), batch, replace=False)
            pool_x[j], pool_t[j] = nx, nt
        idx = rng.choice(len(pool_x), batch, replace=False)
        x = torch.from_numpy(pool_x[idx])
        loss = parts.loss(net(x), _targets(pool_t[idx]), parts.anchors)
        opt.zero_grad()
        loss.total.backward()
        opt.step()
        if step % 40 == 0:
            log.info("%s step %d loss %.3f", mode, step, float(loss.total.detach()))
    net.eval()
    return parts


@dataclass(frozen=True)
class SelfCheckResult:
    """Marker share of both models on the same test frames (score, t_u0, t_v0; blur baseline).

    Attributes:
        cheat_shares, honest_shares: (n,) median over targets of each frame's share.
        cheat_tip_err_px, honest_tip_err_px: median |predicted − true tip| on the test frames.
        seconds: wall time of the whole check.
    """

    cheat_shares: np.ndarray
    honest_shares: np.ndarray
    cheat_tip_err_px: float
    honest_tip_err_px: float
    seconds: float

    @property
    def ratio(self) -> float:
        return float(np.median(self.cheat_shares) / np.median(self.honest_shares))


def _audit_frames(
    parts, imgs, marks, *, steps: int, dilate_px: float, baseline: BaselineKind = "blur"
) -> tuple[np.ndarray, np.ndarray]:
    net = parts.model
    fast = audit_network(net)  # IG on the folded, anchor-sliced network, as the audit runs it
    targets = [
        AuditTarget("score", None, None),
        AuditTarget("t_u0", 0, 0),
        AuditTarget("t_v0", 1, 0),
    ]
    shares, uvs = [], []
    h, w = imgs.shape[-2:]
    for x_np, m in zip(imgs, marks, strict=True):
        x = torch.from_numpy(x_np)
        with torch.no_grad():
            out = net(x[None])
        a, _ = select_anchor(out.cls_logits[0])
        dec = parts.field_coder.decode(out.field_regression[0, a : a + 1], parts.anchors[a : a + 1])
        uvs.append(dec["tip_uv0"][0].numpy())
        fn = sliced_targets(fast, a, targets) or AnchoredTargets(fast, a, targets)
        res = integrated_gradients(fn, x, make_baseline(x, baseline), steps=steps)
        markers = [
            Marker(0, k, (float(u), float(v)), 1.25, True, "truth") for k, (u, v) in enumerate(m)
        ]
        vals = []
        for t in range(len(targets)):
            s, _ = compute_shares(
                res.attributions[t].numpy(),
                markers,
                cams=(0,),
                image_size=(w, h),
                dilate_px=dilate_px,
            )
            vals.append(s["all"].value)
        shares.append(float(np.median(vals)))
    return np.array(shares), np.array(uvs)


def run_self_check(
    *,
    train_steps: int = 120,
    batch: int = 16,
    test_frames: int = 8,
    ig_steps: int = 16,
    dilate_px: float = 2.0,
    seed: int = 0,
    threads: int | None = 1,
) -> SelfCheckResult:
    """Trains the cheater and the honest model, audits both on the same test frames.

    ``threads``: torch threads while it runs (restored after); one thread is the fastest for
    these small batches on a shared 2-core machine and keeps the result reproducible.
    """
    prev = torch.get_num_threads()
    if threads:
        torch.set_num_threads(int(threads))
    try:
        return _run_self_check(train_steps, batch, test_frames, ig_steps, dilate_px, seed)
    finally:
        torch.set_num_threads(prev)


def _run_self_check(
    train_steps: int, batch: int, test_frames: int, ig_steps: int, dilate_px: float, seed: int
) -> SelfCheckResult:
    t0 = time.perf_counter()
    cheat = train_model("cheat", steps=train_steps, batch=batch, seed=seed)
    honest = train_model("honest", steps=train_steps, batch=batch, seed=seed + 7)
    imgs, tips, marks = make_frames(test_frames, "test", seed=seed + 999)
    cs, cuv = _audit_frames(cheat, imgs, marks, steps=ig_steps, dilate_px=dilate_px)
    hs, huv = _audit_frames(honest, imgs, marks, steps=ig_steps, dilate_px=dilate_px)
    return SelfCheckResult(
        cheat_shares=cs,
        honest_shares=hs,
        cheat_tip_err_px=float(np.median(np.linalg.norm(cuv - tips, axis=1))),
        honest_tip_err_px=float(np.median(np.linalg.norm(huv - tips, axis=1))),
        seconds=time.perf_counter() - t0,
    )


# ----------------------------------------------------------------------------------------
# The cheater against a given (e.g. the bundled) checkpoint, on the same frames


def _own_input(parts, h: int, w: int) -> tuple[Callable[[np.ndarray], torch.Tensor], float]:
    """How a checkpoint reads an (h, w) float test frame in [0, 1]: resized (bilinear) to its
    input size and, for a stereo variant, given as both cameras (a zero-disparity pair).

    Returns:
        (frame → (C, H, W) float32 input, the input's pixels per frame pixel, W / w).
    """
    H, W = parts.model.image_size  # the network's own (small_2d's config keeps the default)
    channels = 2 if parts.stereo else 1

    def prep(frame: np.ndarray) -> torch.Tensor:
        f = np.asarray(frame, np.float32)
        big = f if (H, W) == (h, w) else cv2.resize(f, (W, H), interpolation=cv2.INTER_LINEAR)
        return torch.from_numpy(np.repeat(big[None], channels, axis=0).copy())

    return prep, W / w


def audit_reference(
    parts, imgs: np.ndarray, marks: np.ndarray, *, steps: int, dilate_px: float
) -> tuple[np.ndarray, np.ndarray]:
    """Marker share of any SSD-AF checkpoint on the self-check's test frames, at ITS input.

    Each (1, h, w) test frame is resized (bilinear) to the checkpoint's input size and, for a
    stereo variant, given as both cameras (a zero-disparity pair). The marker disks are the
    same as the cheater's, in the frame's pixels (``compute_shares`` maps them to the input),
    and the dilation is scaled by the resize factor so that the regions cover the same part of
    the scene. Targets: the score and the cam0 tip fields (t_u0, t_v0), blur baseline.

    Returns:
        (n,) median over the targets of each frame's pooled share; (n, 2) its top box's tip
        (u, v), pixels of the test frames.
    """
    net = parts.model
    fast = audit_network(net)  # IG on the folded, anchor-sliced network, as the audit runs it
    H, W = parts.model.image_size
    h, w = imgs.shape[-2:]
    channels = 2 if parts.stereo else 1
    names = uvz_field_names(parts.field_coder.components)
    targets = resolve_targets(["score", "t_u0", "t_v0"], names, variant=parts.config.variant)
    scale = 0.5 * (W / w + H / h)
    prep, _ = _own_input(parts, h, w)
    out, uvs = [], []
    for x_np, m in zip(imgs, marks, strict=True):
        x = prep(x_np[0])
        with torch.no_grad():
            raw = net(x[None])
        a, _ = select_anchor(raw.cls_logits[0])
        dec = parts.field_coder.decode(raw.field_regression[0, a : a + 1], parts.anchors[a : a + 1])
        uvs.append(dec["tip_uv0"][0].numpy() * np.array([w / W, h / H]))
        fn = sliced_targets(fast, a, targets) or AnchoredTargets(fast, a, targets)
        res = integrated_gradients(fn, x, make_baseline(x, "blur"), steps=steps)
        markers = [
            Marker(c, k, (float(u), float(v)), 1.25, True, "truth")
            for c in range(channels)
            for k, (u, v) in enumerate(m)
        ]
        vals = []
        for t in range(len(targets)):
            sh, _ = compute_shares(
                res.attributions[t].numpy(),
                markers,
                cams=tuple(range(channels)),
                image_size=(w, h),
                dilate_px=dilate_px * scale,
            )
            vals.append(sh["all"].value)
        out.append(float(np.median(vals)))
    return np.array(out), np.array(uvs)


@dataclass(frozen=True)
class BundledCheckResult:
    """Marker share of the cheater and of a reference checkpoint on the same test frames.

    Attributes:
        cheat_shares, reference_shares: (n,) median over targets of each frame's share.
        cheat_tip_err_px, reference_tip_err_px: median |predicted − true tip| on the test
            frames, pixels of the frames (the cheater learned; the reference finds the hand).
        seconds: wall time (training included).
    """

    cheat_shares: np.ndarray
    reference_shares: np.ndarray
    cheat_tip_err_px: float
    reference_tip_err_px: float
    seconds: float

    @property
    def ratio(self) -> float:
        return float(np.median(self.cheat_shares) / np.median(self.reference_shares))


def run_bundled_check(
    reference,
    *,
    train_steps: int = 120,
    batch: int = 16,
    test_frames: int = 8,
    ig_steps: int = 16,
    dilate_px: float = 2.0,
    seed: int = 0,
    threads: int | None = 1,
) -> BundledCheckResult:
    """Trains the cheater and audits it and ``reference`` (parts of a checkpoint, e.g. the
    bundled SSD-AF-Stereo3D) on the same test frames (see :func:`audit_reference`)."""
    prev = torch.get_num_threads()
    if threads:
        torch.set_num_threads(int(threads))
    try:
        t0 = time.perf_counter()
        cheat = train_model("cheat", steps=train_steps, batch=batch, seed=seed)
        imgs, tips, marks = make_frames(test_frames, "test", seed=seed + 999)
        cs, cuv = _audit_frames(cheat, imgs, marks, steps=ig_steps, dilate_px=dilate_px)
        reference.model.eval()
        rs, ruv = audit_reference(reference, imgs, marks, steps=ig_steps, dilate_px=dilate_px)
        return BundledCheckResult(
            cheat_shares=cs,
            reference_shares=rs,
            cheat_tip_err_px=float(np.median(np.linalg.norm(cuv - tips, axis=1))),
            reference_tip_err_px=float(np.median(np.linalg.norm(ruv - tips, axis=1))),
            seconds=time.perf_counter() - t0,
        )
    finally:
        torch.set_num_threads(prev)


# ----------------------------------------------------------------------------------------
# The counterfactual test on the self-check's frames

#: Painted-out disk radius around the self-check's markers: 3 sigma of their Gaussian blob
#: (what is left outside is 1 % of the peak).
SELFCHECK_DISK_PX = 3.0 * MARKER_SIGMA_PX
#: Null disks within this distance of the tip (the markers sit 28-34 px from it).
SELFCHECK_NEAR_PX = 40.0


def counterfactual_verdict(
    parts,
    imgs: np.ndarray,
    tips: np.ndarray,
    marks: np.ndarray,
    masks: list[np.ndarray],
    *,
    null_sets: int = 32,
    seed: int = 0,
):
    """The recording-level verdict (:mod:`inspector.audit.verdict`) of a model on the
    self-check's test frames: the markers painted out against random disks of the hand and the
    stick (the frames' ``masks``), the matched detection overlapping the hand box (HAND_BOX).

    Any SSD-AF checkpoint reads the frames at its own input (:func:`audit_reference`'s
    resizing, both cameras for a stereo variant); the effects are in frame pixels, the
    verdict's tip threshold is read at the frames' width.

    Returns:
        (``AuditVerdict``, list of the frames' ``Counterfactual``).
    """
    from .counterfactual import FrameScene, run_counterfactual
    from .regions import DiskSet
    from .verdict import verdict_of

    parts.model.eval()
    # The folded copy the audit runs (exact to float32 round-off); the caller's parts unchanged.
    parts = copy.copy(parts)
    parts.model = audit_network(parts.model)
    h, w = np.asarray(imgs).shape[-2:] if len(imgs) else (0, 0)
    to_input, s = _own_input(parts, h, w)
    cfs = []
    for i, (x_np, tip, m, mask) in enumerate(zip(imgs, tips, marks, masks, strict=True)):
        img8 = np.clip(np.rint(x_np[0] * 255.0), 0, 255).astype(np.uint8)
        disks = DiskSet(0, np.asarray(m, np.float64), np.full(len(m), SELFCHECK_DISK_PX))
        scene = FrameScene(
            images={0: img8},
            visible={0: disks},
            all_markers={0: disks},
            surface={0: mask},
            tip_uv={0: np.asarray(tip, np.float64)},
            near_px={0: SELFCHECK_NEAR_PX},
            region_source="mask",
        )

        def prep(images) -> torch.Tensor:
            return to_input(images[0].astype(np.float32) / 255.0)

        du0, dv0, du1, dv1 = HAND_BOX
        box = [s * (tip[0] + du0), s * (tip[1] + dv0), s * (tip[0] + du1), s * (tip[1] + dv1)]
        cfs.append(
            run_counterfactual(
                parts,
                scene,
                box,
                cams=(0,),
                model_input=prep,
                scale=1.0 / s,
                cam0_full=None,
                null_sets=null_sets,
                rng=np.random.default_rng([seed, i]),
            )
        )
    width = int(np.asarray(imgs[0]).shape[-1]) if len(imgs) else None
    return verdict_of(cfs, frames_with_markers=len(cfs), image_width=width), cfs
