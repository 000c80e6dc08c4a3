"""Tiny labelled recordings written with the real SequenceWriter, for the review tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from inspector.geometry.rig import default_rig
from inspector.geometry.transforms import se3_apply
from inspector.recording import SequenceWriter
from inspector.review.scoring import PredictionBatch
from inspector.views.overlays import HAND_CUBE_CORNERS_TIP

FRAME_NS = 33_333_333


def tip_pose(i: int) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [0.04 * np.sin(i / 6), 0.08 + 0.02 * np.cos(i / 6), 0.42]
    return T


def cam_label(rig, T_cam0_tip: np.ndarray, cam: int) -> dict:
    T = T_cam0_tip if cam == 0 else rig.T_cam1_cam0 @ T_cam0_tip
    camera = rig.cam0 if cam == 0 else rig.cam1
    uv, ok = camera.project(T[:3, 3][None])
    corners = se3_apply(T, HAND_CUBE_CORNERS_TIP)
    cuv, cok = camera.project(corners)
    box = [
        float(cuv[:, 0].min()),
        float(cuv[:, 1].min()),
        float(cuv[:, 0].max()),
        float(cuv[:, 1].max()),
    ]
    return {
        "tip_uv": uv[0].tolist(),
        "tip_z": float(T[2, 3]),
        "tip_in_image": bool(ok[0]),
        "cube_uv": cuv.tolist(),
        "cube_valid": cok.tolist(),
        "box_xyxy": box,
        "box_clipped": False,
        "box_outside_circle": False,
    }


def write_labelled(
    path: Path,
    n: int = 30,
    *,
    t0_ns: int = 1_000_000_000,
    sequence_id: str | None = None,
    label_offsets_m: dict[int, float] | None = None,
    imu: bool = False,
) -> str:
    """A labelled recording of ``n`` frames (smooth synthetic images, a bright blob at the tip).

    ``label_offsets_m`` plants label faults: the label of frame i is moved along x by that many
    metres while the image keeps the true tip (as a Vicon glitch would). With ``imu`` the
    recording has a 200 Hz ``/imu/controller`` that felt the true motion (the Vicon frame is cam0
    here, z up, gravity along -z).
    """
    label_offsets_m = label_offsets_m or {}
    rig = default_rig()
    h, w = rig.cam0.height, rig.cam0.width
    yy, xx = np.mgrid[0:h, 0:w]
    base = ((xx / w) * 80 + (yy / h) * 40).astype(np.uint8)
    with SequenceWriter(path, kind="labelled", rig=rig, sequence_id=sequence_id) as wr:
        if imu:
            _write_imu(wr, t0_ns, n)
        for i in range(n):
            ts = t0_ns + FRAME_NS * i
            T = tip_pose(i)
            true_cams = [cam_label(rig, T, 0), cam_label(rig, T, 1)]
            imgs = []
            for c in true_cams:
                img = base.copy()
                u, v = (int(round(x)) for x in c["tip_uv"])
                img[max(v - 6, 0) : v + 6, max(u - 6, 0) : u + 6] = 230
                imgs.append(img)
            T = T.copy()
            T[0, 3] += label_offsets_m.get(i, 0.0)
            cams = [cam_label(rig, T, 0), cam_label(rig, T, 1)]
            wr.write_images(i, ts, imgs[0], imgs[1])
            wr.write_json(
                "/labels",
                ts,
                {
                    "frame_index": i,
                    "timestamp_ns": ts,
                    "kept": True,
                    "reasons": [],
                    "T_cam0_tip": T.ravel().tolist(),
                    "T_vicon_cam0": np.eye(4).ravel().tolist(),
                    "cams": cams,
                },
            )
        return wr.sequence_id


def _write_imu(wr, t0_ns: int, n: int) -> None:
    """``/imu/controller`` of the true track: no rotation, acceleration of ``tip_pose``."""
    h = 1e-3
    for t_ns in range(t0_ns - 50_000_000, t0_ns + FRAME_NS * n + 50_000_000, 5_000_000):
        x = (t_ns - t0_ns) / FRAME_NS
        dx = h * 1e9 / FRAME_NS  # h seconds in frames
        p = [tip_pose(x + k * dx)[:3, 3] for k in (-1, 0, 1)]
        acc = (p[0] - 2 * p[1] + p[2]) / (h * h)
        f = acc - np.array([0.0, 0.0, -9.80665])
        wr.write_json(
            "/imu/controller",
            t_ns,
            {"gyro_rad_s": [0.0, 0.0, 0.0], "accel_m_s2": [float(v) for v in f]},
        )


class BlobModel:
    """A real (if simple) stereo tip detector: the bright blob's centre in both images,
    triangulated with the rig; its box is the blob's bounding box in each image and its score
    the fraction of the blob found. Satisfies :class:`inspector.review.scoring.TipPredictor`
    (returns a :class:`~inspector.review.scoring.PredictionBatch`, position only)."""

    name = "blob-detector"

    def __init__(self, rig, sha: str = "b" * 64) -> None:
        self.rig = rig
        self.checkpoint_sha256 = sha

    def __call__(self, images: np.ndarray) -> PredictionBatch:
        uv = np.full((len(images), 2, 2), np.nan)
        out = PredictionBatch.tips_only(np.full((len(images), 3), np.nan))
        for k, pair in enumerate(images):
            found = []
            for c in range(2):
                ys, xs = np.nonzero(pair[c] > 200)
                found.append(len(xs))
                if len(xs):
                    uv[k, c] = [xs.mean(), ys.mean()]
                    lo, hi = (xs.min() - 0.5, ys.min() - 0.5), (xs.max() + 0.5, ys.max() + 0.5)
                    out.box_xyxy[k, c] = [*lo, *hi]
            out.score[k] = min(1.0, min(found) / 144.0)
        out.tip_cam0_m[:] = self.rig.triangulate(uv[:, 0], uv[:, 1]).points
        return out


def write_audit(rec_path: Path, frames: dict[int, int], sequence_id: str) -> Path:
    """``REC.audit-test.mcap`` with a cam0 attribution map (a bright square) for given frames.

    Args:
        frames: frame index -> timestamp_ns.
    """
    from inspector.audit.io import AUDIT_MAPS_SCHEMA, TOPIC_AUDIT_MAPS, encode_map
    from inspector.audit.records import AuditMeta

    meta = AuditMeta(
        sequence_id=sequence_id,
        source_path=str(rec_path),
        checkpoint="test.pt",
        checkpoint_sha256="0" * 64,
        variant="stereo3d",
        title="test",
        targets=("tip",),
        cams=(0, 1),
        steps=8,
        max_steps=8,
        baseline="blur",
        method="trapezoid",
        dilate_px=2.0,
        visibility="labels",
        marker_radius_m=0.002,
        input_size=(320, 240),
        image_size=(320, 240),
        completeness_rel_tol=0.05,
        null_sets=8,
        seed=0,
        reference="none",
    )

    out = rec_path.with_name(f"{rec_path.stem}.audit-test.mcap")
    heat = np.zeros((240, 320))
    heat[100:140, 150:200] = 1.0
    with SequenceWriter(
        out,
        kind="audit",
        sequence_id=sequence_id,
        metadata={"audit": meta.to_json()},
    ) as w:
        for i, ts in sorted(frames.items()):
            w.write_json(
                TOPIC_AUDIT_MAPS,
                ts,
                {
                    "frame_index": i,
                    "timestamp_ns": ts,
                    "maps": [
                        {"target": "tip", "cam": 0, **encode_map(heat)},
                        {"target": "tip", "cam": 1, **encode_map(-heat)},
                    ],
                },
                schema=AUDIT_MAPS_SCHEMA,
            )
    return out
