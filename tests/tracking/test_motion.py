"""The inertial motion model: exact IMU readings reproduce the relative motion, and the
error-state transition matches the propagation's numerical Jacobian."""

from __future__ import annotations

import numpy as np

from inspector.geometry.transforms import rotation_angle
from inspector.tracking import ConstantVelocityMotion, ImuMotion, TrackerParams
from inspector.tracking.state import DIM, NominalState

from .construct import _cam_pose, _tip_pose, construct


def _true_state(c, k: int) -> NominalState:
    h = 1e-4
    t = (c.inputs.t_ns[k] - c.inputs.t_ns[0]) * 1e-9 + np.array([-h, 0.0, h])
    Rc, pc = _cam_pose(t)
    _, pt = _tip_pose(t)
    rdot = ((pt[2] - pc[2]) - (pt[0] - pc[0])) / (2 * h)
    T = c.T_cam0_tip[k]
    return NominalState.at(T[:3, 3], T[:3, :3]).replace(v=Rc[1].T @ rdot)


def test_exact_imu_carries_the_tip_relative_to_the_moving_camera() -> None:
    c = construct(seconds=4.0)
    motion = ImuMotion(c.inputs.imu_tip, c.inputs.imu_cam, TrackerParams())
    x = _true_state(c, 0)
    for k in range(1, 120):  # 4 s without any detection
        prop = motion.propagate(x, int(c.inputs.t_ns[k - 1]), int(c.inputs.t_ns[k]))
        assert prop.model == "imu"
        x = prop.x
    T = c.T_cam0_tip[119]
    # Bound: 1 mm and 1e-4 rad after 4 s of pure integration (seen: 0.3 mm, 5e-6 rad).
    assert np.linalg.norm(x.p - T[:3, 3]) < 1e-3
    assert rotation_angle(x.R, T[:3, :3]) < 1e-4


def test_transition_is_the_propagation_jacobian() -> None:
    c = construct(seconds=2.0)
    motion = ImuMotion(c.inputs.imu_tip, c.inputs.imu_cam, TrackerParams())
    x = _true_state(c, 30).replace(
        b_gyro_tip=np.array([0.01, -0.02, 0.005]), b_accel_cam=np.array([0.05, 0.0, -0.03])
    )
    t0, t1 = int(c.inputs.t_ns[30]), int(c.inputs.t_ns[31])
    prop = motion.propagate(x, t0, t1)
    eps = 1e-6
    J = np.empty((DIM, DIM))
    for i in range(DIM):
        d = np.zeros(DIM)
        d[i] = eps
        J[:, i] = motion.propagate(x.inject(d), t0, t1).x.minus(prop.x) / eps
    np.testing.assert_allclose(prop.Phi, J, atol=2e-5)


def test_constant_velocity_model() -> None:
    motion = ConstantVelocityMotion(TrackerParams())
    x = NominalState.at(np.array([0.1, 0.0, 0.5])).replace(v=np.array([0.3, 0.0, -0.6]))
    prop = motion.propagate(x, 0, 100_000_000)
    np.testing.assert_allclose(prop.x.p, [0.13, 0.0, 0.44])
    assert prop.model == "constant_velocity"
    assert np.all(np.linalg.eigvalsh(prop.Q) >= -1e-18)


def test_an_imu_gap_falls_back_to_constant_velocity() -> None:
    c = construct(seconds=2.0)
    imu = c.inputs.imu_tip
    keep = (imu.t_ns < c.inputs.t_ns[20]) | (imu.t_ns > c.inputs.t_ns[30])
    from inspector.tracking import ImuSeries

    holed = ImuSeries(imu.t_ns[keep], imu.gyro_rad_s[keep], imu.accel_m_s2[keep], "tip")
    motion = ImuMotion(holed, c.inputs.imu_cam, TrackerParams())
    x = _true_state(c, 24)
    assert motion.propagate(x, int(c.inputs.t_ns[24]), int(c.inputs.t_ns[25])).model == (
        "constant_velocity"
    )
    assert motion.propagate(x, int(c.inputs.t_ns[40]), int(c.inputs.t_ns[41])).model == "imu"
