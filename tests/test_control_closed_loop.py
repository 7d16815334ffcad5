"""Closed loop (TsidController + Plant) on simple references: limits hold, no NaN torque.

The reference here is a minimum-jerk Cartesian path generated in the test (a DMP is plugged
in by the closed-loop runner, wbc_dmp.sim).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest

from wbc_dmp.control import TaskWeights, TickStatus, TsidConfig, TsidController
from wbc_dmp.robot import Plant, load_ur5


@pytest.fixture(scope="module")
def robot():
    return load_ur5()


def min_jerk(a, b, T):
    """Reference function t -> (x, xd, xdd) for a minimum-jerk segment a -> b in T seconds."""
    a, b = np.asarray(a, float), np.asarray(b, float)

    def ref(t):
        if t >= T:
            return b.copy(), np.zeros(3), np.zeros(3)
        s = max(t, 0.0) / T
        p = 10 * s**3 - 15 * s**4 + 6 * s**5
        pd = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
        pdd = (60 * s - 180 * s**2 + 120 * s**3) / T**2
        return a + p * (b - a), pd * (b - a), pdd * (b - a)

    return ref


@dataclass
class Run:
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    status: np.ndarray
    qdd: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    plant: Plant


def run(robot, ref, T_end, config=None, q0=None, v0=None):
    ctrl = TsidController(robot, config)
    plant = Plant(robot, q=q0, v=v0)
    ctrl.reset(plant.q)
    dt = ctrl.dt
    n = int(round(T_end / dt))
    log = {k: [] for k in ("t", "q", "v", "tau", "x", "x_ref", "status", "qdd", "lo", "hi")}
    tau = np.zeros(6)
    for k in range(n):
        t = k * dt
        q, v = plant.q, plant.v
        x_r, xd_r, xdd_r = ref(t)
        ctrl.compute(q, v, x_r, xd_r, xdd_r, dt, out=tau)
        for key, val in (
            ("t", t),
            ("q", q),
            ("v", v),
            ("tau", tau.copy()),
            ("x", robot.tool_position(q)),
            ("x_ref", x_r),
            ("status", int(ctrl.status)),
            ("qdd", ctrl.qdd),
            ("lo", ctrl.bounds.lo.copy()),
            ("hi", ctrl.bounds.hi.copy()),
        ):
            log[key].append(val)
        plant.step_to(t + dt, tau)
    return Run(**{k: np.array(v) for k, v in log.items()}, plant=plant)


def assert_limits_held(robot, r: Run, *, q_tol=1e-3):
    """Torques within the controller's limit (hence the drive's), no NaN, the plant never
    crossed a hard limit, and the controller's margined position/velocity limits held."""
    L, H = robot.limits, robot.hard_limits
    assert np.all(np.isfinite(r.tau)), "a NaN/inf torque left the controller"
    assert np.all(np.abs(r.tau) <= L.tau_max + 1e-9), (
        f"torque ratio {np.max(np.abs(r.tau) / L.tau_max):.4f} of the margined limit"
    )
    rec = r.plant.record
    assert not rec.any_violation, f"plant limit violation: {rec.summary()}"
    assert rec.nonfinite_commands == 0 and not rec.saturated_commands.any()
    assert np.all(np.abs(r.v) <= L.v_max * (1 + 1e-3)), (
        f"speed ratio {np.max(np.abs(r.v) / L.v_max):.4f} of the margined limit"
    )
    assert np.all(r.q <= L.q_max + q_tol) and np.all(r.q >= L.q_min - q_tol)
    assert np.all(np.abs(r.v) <= H.v_max)


def test_smooth_reference_is_tracked_within_limits(robot):
    x0 = robot.tool_position(robot.q0)
    ref = min_jerk(x0, x0 + np.array([0.15, 0.2, -0.1]), 1.5)
    r = run(robot, ref, 2.5)
    assert_limits_held(robot, r)
    assert np.all(r.status == TickStatus.SOLVED)
    err = np.linalg.norm(r.x - r.x_ref, axis=1)
    assert err.max() < 2e-3, f"tracking error {err.max():.2e} m"
    assert err[-1] < 1e-4, f"final error {err[-1]:.2e} m"


def test_smooth_reference_with_orientation_task(robot):
    cfg = replace(TsidConfig(), weights=replace(TaskWeights(), orientation=0.1))
    x0 = robot.tool_position(robot.q0)
    R0 = robot.tool_placement(robot.q0).rotation
    r = run(robot, min_jerk(x0, x0 + np.array([0.15, 0.2, -0.1]), 1.5), 2.5, config=cfg)
    assert_limits_held(robot, r)
    err = np.linalg.norm(r.x - r.x_ref, axis=1)
    assert err.max() < 3e-3
    import pinocchio as pin

    R_end = robot.tool_placement(r.q[-1]).rotation
    assert np.linalg.norm(pin.log3(R0.T @ R_end)) < 0.05, "the tool orientation should stay near its start"


def test_aggressive_reference_makes_the_limits_bind_and_they_hold(robot):
    """0.45 m in 0.15 s (peak 5.6 m/s, 115 m/s²): far beyond the arm; torque and velocity
    bounds must bind, and still nothing is exceeded."""
    x0 = robot.tool_position(robot.q0)
    seg1 = min_jerk(x0, x0 + np.array([-0.3, 0.3, 0.15]), 0.15)
    seg2 = min_jerk(x0 + np.array([-0.3, 0.3, 0.15]), x0 + np.array([0.1, -0.25, -0.1]), 0.15)
    ref = lambda t: seg1(t) if t < 0.6 else seg2(t - 0.6)  # noqa: E731
    r = run(robot, ref, 1.5)
    assert_limits_held(robot, r)
    L = robot.limits
    tau_ratio = np.max(np.abs(r.tau) / L.tau_max)
    v_ratio = np.max(np.abs(r.v) / L.v_max)
    acc_bound_active = np.any(np.isclose(r.qdd, r.hi, atol=1e-5) | np.isclose(r.qdd, r.lo, atol=1e-5))
    assert tau_ratio > 0.999, f"torque limit never reached (max ratio {tau_ratio:.3f})"
    assert acc_bound_active, "no joint acceleration bound was ever active"
    assert v_ratio > 0.9, f"speeds stayed low (max ratio {v_ratio:.3f})"
    # the QP kept solving (a cold retry is allowed, a braking fallback is not)
    assert np.all(r.status <= TickStatus.COLD_RETRY), np.bincount(r.status)


def test_unreachable_target_keeps_the_qp_solving_and_limits_hold(robot):
    """Target 2 m away (the UR5 reaches 0.85 m): the arm stretches towards it, the error
    saturates, the QP keeps solving, the integral stays clamped, the limits hold."""
    x0 = robot.tool_position(robot.q0)
    far = x0 + 2.0 * np.array([0.6, 0.8, 0.0])
    r = run(robot, min_jerk(x0, far, 1.0), 3.0)
    assert_limits_held(robot, r)
    assert np.all(r.status <= TickStatus.COLD_RETRY), np.bincount(r.status)
    d_end = np.linalg.norm(r.x[-1] - far)
    assert d_end < np.linalg.norm(x0 - far) - 0.2, "the arm should move towards the target"
    assert 1.0 < d_end, "it cannot reach it"


def test_position_limit_binds_and_holds(robot):
    """Shoulder pan near its (margined) upper limit, reference circling the base further:
    the viability bound must stop the joint at the limit."""
    L = robot.limits
    q0 = np.array(robot.q0)
    q0[0] = L.q_max[0] - 0.8
    x0 = robot.tool_position(q0)
    r_xy = np.hypot(x0[0], x0[1])
    phi0 = np.arctan2(x0[1], x0[0])

    def ref(t):
        T = 1.0
        s = min(t / T, 1.0)
        p = 10 * s**3 - 15 * s**4 + 6 * s**5
        pd = (30 * s**2 - 60 * s**3 + 30 * s**4) / T if t < T else 0.0
        pdd = (60 * s - 180 * s**2 + 120 * s**3) / T**2 if t < T else 0.0
        dphi = 1.6  # would take the pan 0.8 rad past the limit
        phi, w, wd = phi0 + dphi * p, dphi * pd, dphi * pdd
        c, sn = np.cos(phi), np.sin(phi)
        x = np.array([r_xy * c, r_xy * sn, x0[2]])
        xd = np.array([-r_xy * sn * w, r_xy * c * w, 0.0])
        xdd = np.array([-r_xy * (c * w**2 + sn * wd), r_xy * (-sn * w**2 + c * wd), 0.0])
        return x, xd, xdd

    r = run(robot, ref, 2.0, q0=q0)
    assert_limits_held(robot, r, q_tol=1e-4)
    assert r.q[:, 0].max() > L.q_max[0] - 0.02, "the pan should reach its limit"
    assert r.q[:, 0].max() <= L.q_max[0] + 1e-4


def test_start_beyond_the_braking_curve_recovers(robot):
    """Starting with the shoulder pan at full speed 0.2 rad before its margined limit (it cannot
    stop in time): the controller brakes as hard as it can; the overshoot stays inside the
    margin, so the hard limit is never touched."""
    L, H = robot.limits, robot.hard_limits
    q0 = np.array(robot.q0)
    q0[0] = L.q_max[0] - 0.2
    v0 = np.zeros(6)
    v0[0] = L.v_max[0]
    x0 = robot.tool_position(q0)
    r = run(robot, lambda t: (x0, np.zeros(3), np.zeros(3)), 1.0, q0=q0, v0=v0)
    assert np.all(np.isfinite(r.tau)) and np.all(np.abs(r.tau) <= L.tau_max + 1e-9)
    assert not r.plant.record.any_violation
    assert r.q[:, 0].max() < H.q_max[0]
    b = robot.brake_accel[0]
    overshoot = r.q[:, 0].max() - L.q_max[0]
    expected = L.v_max[0] ** 2 / (2 * b) - 0.2
    assert overshoot < expected + 0.05, f"overshoot {overshoot:.3f} rad, braking at b predicts {expected:.3f}"
    assert abs(r.v[-1, 0]) < 0.2
