"""The controller's per-tick arithmetic (wbc_dmp.control.tick_step, one implementation) against oracles:
numpy statements of the bounds, the PID, the QP data and the loop's command kept here, Pinocchio's log3,
and the quaternion formula; and the compiled module against its ``.py`` run as Python, tick after tick."""

from __future__ import annotations

import math
import os
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from test_control_tsid import _config, _sample_states
from wbc_dmp._compiled import PURE_PYTHON, load_python, select
from wbc_dmp.control import TickStatus, TsidController, tsid
from wbc_dmp.control.config import OrientationConfig
from wbc_dmp.robot import load_ur5
from wbc_dmp.sim.experiments import experiments, make_loop

PY = load_python("wbc_dmp.control.tick_step")
MODULES = [PY] + ([select("wbc_dmp.control.tick_step")] if tsid.ACCELERATED else [])
needs_compiled = pytest.mark.skipif(not tsid.ACCELERATED, reason="tick_step not compiled (or pure Python asked)")


@pytest.fixture(scope="module")
def robot():
    return load_ur5()


def oracle_bounds(q, v, dt, q_min, q_max, v_max, b):
    """The numpy reference of the joint acceleration bounds (as written before the single source)."""

    def upper(q, v, q_max):
        a_vel = (v_max - v) / dt
        a_pos = 2.0 * (q_max - q - dt * v) / dt**2
        disc = 2.0 * b * (q_max - q) - b * dt * v + 0.25 * (b * dt) ** 2
        a_via = (np.sqrt(np.maximum(disc, 0.0)) - v - 0.5 * b * dt) / dt
        return np.maximum(np.minimum(np.minimum(a_vel, a_pos), a_via), -b)

    hi = upper(q, v, q_max)
    lo = -upper(-q, -v, -q_min)
    cross = lo > hi
    brake = np.where(v > 0.0, hi, np.where(v < 0.0, lo, 0.5 * (lo + hi)))
    lo[cross] = brake[cross]
    hi[cross] = brake[cross]
    return lo, hi


@pytest.mark.parametrize("mod", MODULES, ids=lambda m: m.__name__)
def test_joint_bounds_match_the_numpy_oracle(robot, mod):
    L = robot.limits
    lim = [np.asarray(a, float) for a in (L.q_min, L.q_max, L.v_max, robot.brake_accel)]
    m, d = mod.BoundsModel(*lim), mod.BoundsData(6)
    rng = np.random.default_rng(0)
    span = lim[1] - lim[0]
    crossed = 0
    for _ in range(600):
        q = rng.uniform(lim[0] - 0.05 * span, lim[1] + 0.05 * span)
        v = rng.uniform(-1.3, 1.3, 6) * lim[2]
        dt = rng.choice([0.002, 0.008, 1 / 60])
        crossed += mod.joint_bounds(m, d, q, v, dt)
        lo, hi = oracle_bounds(q, v, dt, *lim)
        np.testing.assert_allclose(np.asarray(d.lo), lo, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(np.asarray(d.hi), hi, rtol=1e-12, atol=1e-9)
    assert crossed == d.crossings > 0


def _rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return pin.exp3(axis * angle)


@pytest.mark.parametrize("mod", MODULES, ids=lambda m: m.__name__)
def test_log3_is_pinocchios_on_both_branches(mod):
    rng = np.random.default_rng(1)
    for angle in (0.0, 1e-12, 1e-8, 1e-5, 1e-3, 0.1, 1.0, 2.5, math.pi - 1e-2, math.pi - 1e-3, math.pi - 1e-6, math.pi):
        for _ in range(20):
            R = _rot(rng.normal(size=3), angle)
            e = np.zeros(3)
            mod.log3(R, e)
            np.testing.assert_allclose(e, pin.log3(R), rtol=0, atol=1e-11, err_msg=str(angle))


def oracle_task(ctrl, p, x, xd, xdd, dt, I_pos, I_ori, R_ref, ori_ref, tracking):
    """a_task = [a*; ω̇*] and the QP data from the problem's kinematics, in numpy (the equations of
    control.tasks and control.problem); returns (a_task, H, g, l, u, I_pos, I_ori)."""
    cfg = ctrl.config
    J, jdv = p.J, p.Jdot_v
    q, v = ctrl.tick_data.q, ctrl.tick_data.v
    q, v = np.asarray(q), np.asarray(v)
    twist = J @ v
    tool = ctrl.tool_position
    e = x - tool
    pc = cfg.pid
    I_pos = np.clip(I_pos + dt * e, -np.array(pc.integral_limit), pc.integral_limit)
    a_pos = xdd + np.array(pc.kd) * (xd - twist[:3]) + np.array(pc.kp) * e + np.array(pc.ki) * I_pos
    o = cfg.orientation
    eo = pin.log3(R_ref @ ctrl.tool_rotation.T)
    I_ori = np.clip(I_ori + dt * eo, -np.array(o.integral_limit), o.integral_limit) if any(o.ki) else I_ori
    w_r, wd_r = (ori_ref[4:7], ori_ref[7:]) if tracking else (np.zeros(3), np.zeros(3))
    a_ori = wd_r + np.array(o.kd) * (w_r - twist[3:]) + np.array(o.kp) * eo + np.array(o.ki) * I_ori
    a_task = np.r_[a_pos, a_ori]
    w = cfg.weights
    W = np.diag([1.0] * 3 + [w.orientation / w.position] * 3)
    wq = w.posture / w.position
    qdd_post = cfg.posture.kp * (ctrl.robot.q0 - q) - cfg.posture.kd * v
    H = J.T @ W @ J + wq * np.eye(6)
    g = -J.T @ W @ (a_task - jdv) - wq * qdd_post
    tau_max = np.asarray(ctrl.robot.limits.tau_max)
    return a_task, H, g, -tau_max - p.h, tau_max - p.h, I_pos, I_ori


@pytest.mark.parametrize("accelerated", [False, True] if tsid.ACCELERATED else [False])
@pytest.mark.parametrize("orientation", [0.0, 0.1])
def test_problem_data_match_the_numpy_oracle(robot, accelerated, orientation):
    o = replace(OrientationConfig(), ki=(20.0, 20.0, 20.0), integral_limit=(0.002, 0.003, 0.004))
    cfg = replace(_config(orientation), orientation=o)
    ctrl = TsidController(robot, cfg, accelerated=accelerated)
    rng = np.random.default_rng(5)
    I_pos, I_ori = np.zeros(3), np.zeros(3)
    for k, (q, v, x, xd, xdd) in enumerate(_sample_states(robot, 40, seed=11)):
        if k % 3 and orientation:
            qr = pin.Quaternion(_rot(rng.normal(size=3), rng.uniform(0.0, 0.3)) @ robot.tool_placement(q).rotation)
            ctrl.set_orientation_target(
                np.r_[qr.w, qr.x, qr.y, qr.z, rng.normal(0.0, 1.0, 3), rng.normal(0.0, 10.0, 3)]
            )
        R_ref, ori_ref, tracking = ctrl.orientation_reference, ctrl.orientation_target, ctrl.tracking_orientation
        p = ctrl.build_problem(q, v, x, xd, xdd).copy()
        a, H, g, l, u, I_pos, I_ori2 = oracle_task(ctrl, p, x, xd, xdd, ctrl.dt, I_pos, I_ori, R_ref, ori_ref, tracking)
        if orientation:
            I_ori = I_ori2
            np.testing.assert_allclose(ctrl.orientation_integral, I_ori, rtol=1e-12, atol=1e-15)
        else:
            a[3:] = p.a_task[3:]  # the orientation task is off: its rows carry no weight
        np.testing.assert_allclose(p.a_task, a, rtol=1e-10, atol=1e-9)
        for name, want in (("H", H), ("g", g), ("l", l), ("u", u)):
            np.testing.assert_allclose(getattr(p, name), want, rtol=1e-10, atol=1e-8, err_msg=name)
        np.testing.assert_allclose(ctrl.pid.integral, I_pos, rtol=1e-12, atol=1e-15)


@needs_compiled
@pytest.mark.parametrize("orientation", [0.0, 0.1])
def test_compiled_and_python_controllers_agree_tick_after_tick(robot, orientation):
    py, fast = (TsidController(robot, _config(orientation), accelerated=a) for a in (False, True))
    L = robot.limits
    rng = np.random.default_rng(14)
    for k, (q, v, x, xd, xdd) in enumerate(_sample_states(robot, 60, seed=12)):
        if k % 5 == 0:  # states outside the limits, moving fast: crossed bounds
            q = rng.uniform(L.q_min - 0.3, L.q_max + 0.3)
            v = rng.uniform(-3.0, 3.0, 6) * L.v_max
        dt = (0.002, 0.008, 1 / 60)[k % 3]
        ta, tb = py.compute(q, v, x, xd, xdd, dt), fast.compute(q, v, x, xd, xdd, dt)
        assert fast.status == py.status
        np.testing.assert_allclose(tb, ta, rtol=1e-5, atol=1e-5)  # the QP's tolerance
        np.testing.assert_allclose(fast.bounds.lo, py.bounds.lo, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(fast.bounds.hi, py.bounds.hi, rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(fast.twist, py.twist, rtol=1e-9, atol=1e-12)
    assert fast.bounds.crossings == py.bounds.crossings > 0


@pytest.mark.parametrize("accelerated", [False, True] if tsid.ACCELERATED else [False])
def test_faults_degrade_and_keep_the_integral(robot, accelerated):
    ctrl = TsidController(robot, accelerated=accelerated)
    q, v = robot.q0, np.zeros(6)
    x = robot.tool_position(q)
    z = np.zeros(3)
    ctrl.compute(q, v, x, z, z)
    I0 = ctrl.pid.integral
    g = pin.computeGeneralizedGravity(robot.model, robot.create_data(), q)
    for args, expected in (
        ((np.full(6, np.nan), v, x, z, z), TickStatus.HOLD),
        ((q, np.array([0, 0, np.inf, 0, 0, 0.0]), x, z, z), TickStatus.HOLD),
        ((q, v, np.array([np.nan, 0, 0]), z, z), TickStatus.BRAKE),
        ((q, v, x, z, np.array([0, np.inf, 0.0])), TickStatus.BRAKE),
        ((q, v, x + 11.0, z, z), TickStatus.BRAKE),  # beyond REF_BOUND
    ):
        tau = ctrl.compute(*args)
        assert ctrl.status == expected
        assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= np.asarray(robot.limits.tau_max))
        if expected == TickStatus.HOLD:
            np.testing.assert_allclose(tau, g, atol=1e-9)  # the bias of the last valid state (at rest)
    np.testing.assert_array_equal(ctrl.pid.integral, I0)  # bad references never reach the integral
    # lists, integers, byte-swapped and strided arrays are read as their values; wrong shapes name the argument
    ta = ctrl.compute(q, v, x, z, z)
    for qq, vv in ((list(q), [0] * 6), (q.astype(">f8"), v), (np.repeat(q, 2)[::2], v[::-1][::-1])):
        ctrl.reset(robot.q0)
        np.testing.assert_allclose(ctrl.compute(qq, vv, x, z, z), ta, rtol=1e-6, atol=1e-6)
    with pytest.raises(ValueError, match="q must have shape"):
        ctrl.compute(np.zeros(5), v, x, z, z)
    with pytest.raises(ValueError, match="v must have shape"):
        ctrl.compute(q, np.zeros(7), x, z, z)


@pytest.mark.parametrize("accelerated", [False, True] if tsid.ACCELERATED else [False])
def test_orientation_target_is_the_quaternion_formula(robot, accelerated):
    """R_ref from a unit or unnormalised quaternion (against Pinocchio's), kept out when the sum is not
    finite or the quaternion is zero; lists, strided and float32 input read as their values."""
    ctrl = TsidController(robot, _config(0.1), accelerated=accelerated)
    rng = np.random.default_rng(9)
    for k in range(100):
        ref = np.r_[rng.normal(size=4) * 10.0 ** rng.integers(-3, 3), rng.normal(size=6)]
        given = (ref, list(ref), np.repeat(ref, 2)[::2], ref.astype(np.float32))[k % 4]
        ctrl.set_orientation_target(given)
        qn = np.asarray(given, dtype=float)[:4]
        want = pin.Quaternion(qn[0], qn[1], qn[2], qn[3]).normalized().toRotationMatrix()
        np.testing.assert_allclose(ctrl.orientation_reference, want, atol=1e-12)
        np.testing.assert_array_equal(ctrl.orientation_target, np.asarray(given, dtype=float))
        assert ctrl.tracking_orientation
    before = ctrl.orientation_reference
    for bad in (
        np.r_[np.zeros(4), np.ones(6)],
        np.r_[1.0, math.nan, np.zeros(8)],
        np.r_[1.0, np.zeros(3), [1.7e308] * 2, np.zeros(4)],
    ):
        ctrl.set_orientation_target(bad)
        np.testing.assert_array_equal(ctrl.orientation_reference, before)
    with pytest.raises(ValueError, match="ref must have shape"):
        ctrl.set_orientation_target(np.zeros(9))


def oracle_command(ref, nxt, inv_dt, safe, tick_ff):
    """The runner's Python lines before the single source, on copies: (finite, nxt, cmd, safe)."""
    nxt = nxt.copy()
    vals = nxt.ravel().tolist()
    h = math.hypot(*vals)
    if math.isfinite(h * h):
        safe = vals[:3]
    else:
        nxt[0] = safe
        nxt[1:] = 0.0
        vals = list(safe) + [0.0] * 6
    r = ref.ravel().tolist()
    cmd = r[:6] + [(b - a) * inv_dt for a, b in zip(r[3:6], vals[3:6], strict=True)] if tick_ff else r
    return math.isfinite(h * h), nxt, np.array(cmd), np.array(safe, dtype=float)


COMMANDS = [load_python("wbc_dmp.sim.loop_command")] + (
    [select("wbc_dmp.sim.loop_command")] if tsid.ACCELERATED else []
)


@pytest.mark.parametrize("mod", COMMANDS, ids=lambda m: m.__name__)
@pytest.mark.parametrize("tick_ff", [True, False])
def test_loop_command_matches_the_oracle(mod, tick_ff):
    rng = np.random.default_rng(5)
    inv_dt = 500.0
    safe = np.array([0.1, -0.2, 0.3])
    cmd = np.full(9, np.nan)
    step = mod.LoopCommand().step
    for k in range(300):
        ref = rng.normal(size=(3, 3)) * 10.0 ** rng.integers(-3, 3)
        nxt = rng.normal(size=(3, 3))
        if k % 5 == 1:
            nxt.flat[rng.integers(9)] = (math.nan, math.inf, -math.inf, 1e200, 1e-310)[k // 5 % 5]
        if k % 17 == 0:
            nxt[:] = 0.0
        ok, want_nxt, want_cmd, want_safe = oracle_command(ref, nxt, inv_dt, safe.tolist(), tick_ff)
        assert bool(step(ref, nxt, inv_dt, cmd, safe, tick_ff)) == ok, (k, nxt)
        np.testing.assert_array_equal(nxt, want_nxt)
        np.testing.assert_allclose(cmd, want_cmd, rtol=1e-15, atol=0)
        np.testing.assert_array_equal(safe, want_safe)
    ori_cmd, ori_nxt = rng.normal(size=10), rng.normal(size=10)
    want = ori_cmd.copy()
    if tick_ff:
        want[7:] = (ori_nxt[4:7] - ori_cmd[4:7]) * 125.0
    step(ref, rng.normal(size=(3, 3)), 125.0, cmd, safe, tick_ff, ori_cmd, ori_nxt)
    np.testing.assert_array_equal(ori_cmd, want)
    with pytest.raises(ValueError, match="safe"):
        step(ref, nxt, 500.0, cmd, np.zeros(4), True)


@needs_compiled
def test_closed_loop_paths_match(robot):
    """One second of E-3 (with a reference fault) and of the full-pose demonstration: the compiled
    arithmetic and its Python give the same run (the QP's tolerance apart) and count the same faults."""
    from wbc_dmp.sim.demos import REACH_POSE_CSV
    from wbc_dmp.sim.faults import FaultPlan

    e = experiments()["E-3"]
    for demo, faults in ((None, ["dmp-nan:20@0.4"]), (REACH_POSE_CSV, [])):
        a, b = (
            make_loop(500.0, 0, robot=robot, accelerated=acc, demo=demo).run(e.deadline, 1.0, faults=FaultPlan(faults))
            for acc in (False, True)
        )
        assert a.reference_faults == b.reference_faults
        np.testing.assert_array_equal(a.status, b.status)
        assert np.max(np.abs(a.tool - b.tool)) < 1e-7
        assert np.max(np.abs(a.tau - b.tau)) < 1e-4


def test_ci_builds_the_compiled_modules():
    """In CI the modules must have been compiled: a silent fallback would hide a missing compiler."""
    if PURE_PYTHON:
        assert not tsid.ACCELERATED
        return
    if not os.environ.get("CI") and not tsid.ACCELERATED:
        pytest.skip("wbc_dmp.control.tick_step is not compiled here; outside CI it is optional")
    assert tsid.ACCELERATED, "wbc_dmp.control.tick_step was not compiled (no Cython or C compiler?)"
