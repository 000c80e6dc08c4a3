"""All the evidence of one recording's kept frames, as stored in ``frame_evidence``.

:func:`compute_evidence` runs every source of :mod:`inspector.review.evidence` and the queue
rules of :mod:`inspector.review.rules` on one recording's label arrays (and, when given, the
controller IMU and a model's predictions) and returns an :class:`EvidenceSet`: one value per kept
frame and source, NaN where the source is missing (no ``/imu/controller``, no model, no
neighbour). :mod:`inspector.review.calibration` turns a set into label-error probabilities.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
from numpy.typing import NDArray

from inspector.geometry.rig import StereoRig
from inspector.tracking.inputs import ImuSeries

from .evidence import imu_consistency, model_disagreement, robust_track_fit, stereo_sigmas_m
from .rules import (
    HUMAN_LIMITS,
    HumanLimits,
    label_jump_severity,
    stereo_severity,
    tip_error_mm,
)

__all__ = ["EVIDENCE_COLUMNS", "MODEL_TIP_SIGMA_PX_640", "EvidenceSet", "compute_evidence"]

FloatArray = NDArray[np.float64]

#: The bundled model's tip pixel error (one standard deviation) in a 640-pixel-wide image: its
#: held-out uv MAE (model/weights/ssdaf-stereo3d.md, 3.03 px). Scaled to the recording's width.
MODEL_TIP_SIGMA_PX_640 = 3.0


@dataclass(frozen=True, eq=False)
class EvidenceSet:
    """Per-frame evidence of one recording's kept frames (every array (N,) float64, NaN:
    missing).

    Attributes:
        frame_index: (N,) int64 kept frames, increasing.
        timestamps_ns: (N,) int64 camera clock.
        imu_gyro_rad_s: gyro residual (:class:`~.evidence.ImuConsistency`), rad/s.
        imu_accel_m_s2: specific-force residual, m/s².
        imu_motion_rad_s: the gyro's |rate| around the frame, rad/s (a covariate).
        imu_orient_deg: orientation error against the neighbours through the gyro, degrees.
        imu_position_mm: position error against the neighbours through the accelerometer, mm.
        head_orient_deg, head_position_mm: the same two checks of the headset's cam0 track
            (``T_vicon_cam0``) against ``/imu/headset``: a headset Vicon glitch moves the label
            in cam0 while the controller's track stays right.
        omega_label_rad_s: |angular velocity| the label track implies, rad/s.
        omega_imu_rad_s: |angular velocity| the gyro measured (bias removed), rad/s.
        temporal_mm: residual against the robust fit of the track (Vicon frame), mm.
        label_jump: severity of the label-jump rule (> 1: fired).
        stereo: severity of the stereo rule (> 1: fired).
        tip_error_mm: 3D tip error against the model's prediction, mm (the paper's rule 3).
        model_mahalanobis: the disagreement in units of the model's uncertainty.
        model_along_mm: its part along the viewing ray (signed), mm.
        model_across_mm: its part across the ray, mm.
    """

    frame_index: NDArray[np.int64]
    timestamps_ns: NDArray[np.int64]
    imu_gyro_rad_s: FloatArray
    imu_accel_m_s2: FloatArray
    imu_motion_rad_s: FloatArray
    imu_orient_deg: FloatArray
    imu_position_mm: FloatArray
    head_orient_deg: FloatArray
    head_position_mm: FloatArray
    omega_label_rad_s: FloatArray
    omega_imu_rad_s: FloatArray
    temporal_mm: FloatArray
    label_jump: FloatArray
    stereo: FloatArray
    tip_error_mm: FloatArray
    model_mahalanobis: FloatArray
    model_along_mm: FloatArray
    model_across_mm: FloatArray

    def __len__(self) -> int:
        return len(self.frame_index)

    @property
    def has_imu(self) -> bool:
        """Some frame has an IMU value (the recording has ``/imu/controller``)."""
        return bool(
            np.isfinite(self.imu_gyro_rad_s).any() or np.isfinite(self.imu_accel_m_s2).any()
        )

    @property
    def has_model(self) -> bool:
        """Some frame has a model prediction."""
        return bool(np.isfinite(self.tip_error_mm).any())

    def column(self, name: str) -> FloatArray:
        """One evidence column by its stored name (one of :data:`EVIDENCE_COLUMNS`)."""
        if name not in EVIDENCE_COLUMNS:
            raise KeyError(name)
        return getattr(self, name)

    def without_model(self) -> EvidenceSet:
        """The same evidence as if no model had run (its columns NaN)."""
        nan = np.full(len(self), np.nan)
        return replace(
            self,
            tip_error_mm=nan,
            model_mahalanobis=nan.copy(),
            model_along_mm=nan.copy(),
            model_across_mm=nan.copy(),
        )

    def without_imu(self) -> EvidenceSet:
        """The same evidence as if the recording had no ``/imu/controller``."""
        nan = np.full(len(self), np.nan)
        return replace(
            self,
            imu_gyro_rad_s=nan,
            imu_accel_m_s2=nan.copy(),
            imu_motion_rad_s=nan.copy(),
            imu_orient_deg=nan.copy(),
            imu_position_mm=nan.copy(),
            head_orient_deg=nan.copy(),
            head_position_mm=nan.copy(),
            omega_label_rad_s=nan.copy(),
            omega_imu_rad_s=nan.copy(),
        )


#: The stored columns, in order (every float field of :class:`EvidenceSet`).
EVIDENCE_COLUMNS: tuple[str, ...] = tuple(
    f.name for f in fields(EvidenceSet) if f.name not in ("frame_index", "timestamps_ns")
)


def compute_evidence(
    frame_index: NDArray[np.int64],
    timestamps_ns: NDArray[np.int64],
    *,
    tip_cam0_m: FloatArray,
    T_vicon_tip: FloatArray,
    tip_triangulated_m: FloatArray | None = None,
    imu: ImuSeries | None = None,
    T_vicon_cam0: FloatArray | None = None,
    imu_headset: ImuSeries | None = None,
    tip_pred_m: FloatArray | None = None,
    rig: StereoRig | None = None,
    stereo_threshold_mm: float = 10.0,
    limits: HumanLimits = HUMAN_LIMITS,
) -> EvidenceSet:
    """Every source's value for each kept frame.

    Args:
        frame_index, timestamps_ns: (N,) int64 kept frames and their camera-clock times.
        tip_cam0_m: (N, 3) float64 labelled tips in cam0, metres.
        T_vicon_tip: (N, 4, 4) float64 labelled tip poses in the Vicon frame (NaN: unknown).
        tip_triangulated_m: (N, 3) float64 the 2D labels triangulated in cam0, or None.
        imu: ``/imu/controller`` (tip frame, camera clock), or None: IMU evidence missing.
        T_vicon_cam0: (N, 4, 4) float64 the headset's cam0 poses of the labels, and
        imu_headset: ``/imu/headset`` (cam0 frame): the headset's checks (None: missing).
        tip_pred_m: (N, 3) float64 a model's tips in cam0 (NaN rows: no detection), or None:
            model evidence missing.
        rig: the recording's rig, for the model's per-frame uncertainty; without one the model
            counts through its 3D error alone (the Mahalanobis columns stay NaN).
    """
    n = len(frame_index)
    nan = np.full(n, np.nan)
    fit = robust_track_fit(timestamps_ns, T_vicon_tip)
    imu_ev = imu_consistency(timestamps_ns, T_vicon_tip, imu, accel_vicon_m_s2=fit.accel_vicon_m_s2)
    head = imu_consistency(
        timestamps_ns,
        T_vicon_cam0 if T_vicon_cam0 is not None else np.full((n, 4, 4), np.nan),
        imu_headset if T_vicon_cam0 is not None else None,
    )
    stereo = (
        stereo_severity(tip_cam0_m, tip_triangulated_m, threshold_mm=stereo_threshold_mm)
        if tip_triangulated_m is not None
        else nan.copy()
    )
    tip_err = maha = along = across = nan.copy()
    if tip_pred_m is not None:
        tip_err = tip_error_mm(tip_cam0_m, tip_pred_m)
    if tip_pred_m is not None and rig is not None:
        sigma_px = MODEL_TIP_SIGMA_PX_640 * rig.cam0.width / 640.0
        s_along, s_across = stereo_sigmas_m(
            tip_pred_m,
            focal_px=float(rig.cam0.fx),
            baseline_m=rig.baseline_m,
            sigma_px=sigma_px,
        )
        maha, along, across = model_disagreement(tip_cam0_m, tip_pred_m, s_along, s_across)
    return EvidenceSet(
        frame_index=np.asarray(frame_index, np.int64),
        timestamps_ns=np.asarray(timestamps_ns, np.int64),
        imu_gyro_rad_s=imu_ev.gyro_rad_s,
        imu_accel_m_s2=imu_ev.accel_m_s2,
        imu_motion_rad_s=imu_ev.motion_rad_s,
        imu_orient_deg=imu_ev.orient_deg,
        imu_position_mm=imu_ev.position_mm,
        head_orient_deg=head.orient_deg,
        head_position_mm=head.position_mm,
        omega_label_rad_s=imu_ev.omega_label_rad_s,
        omega_imu_rad_s=imu_ev.omega_imu_rad_s,
        temporal_mm=fit.residual_mm,
        label_jump=label_jump_severity(timestamps_ns, T_vicon_tip, limits=limits),
        stereo=stereo,
        tip_error_mm=tip_err,
        model_mahalanobis=maha,
        model_along_mm=along,
        model_across_mm=across,
    )
