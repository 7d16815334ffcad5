"""The compiled per-tick arithmetic (wbc_dmp.control._glue) against the numpy reference path:
same QP data, same torques, same fault handling, tick after tick."""

from __future__ import annotations

import math
import os
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from test_control_tsid import _config, _sample_states
from wbc_dmp.control import TickStatus, TsidController, tsid
from wbc_dmp.control.config import OrientationConfig
from wbc_dmp.robot import load_ur5
from wbc_dmp.sim.experiments import experiments, make_loop

needs_glue = pytest.mark.skipif(tsid._glue is None, reason="wbc_dmp.control._glue is not built")


@pytest.fixture(scope="module")
def robot():
    return load_ur5()


def _pair(robot, orientation=0.0, **kw):
    cfg = _config(orientation)
    return TsidController(robot, cfg, accelerated=False, **kw), TsidController(robot, cfg, accelerated=True, **kw)


def test_ci_builds_the_compiled_module():
    """In CI the extension must have been built: a silent fallback would hide a missing compiler."""
    if not os.environ.get("CI") and tsid._glue is None:
        pytest.skip(
            "wbc_dmp.control._glue is not built here (no C compiler or Python headers?); outside CI it is optional"
        )
    assert tsid._glue is not None, "wbc_dmp.control._glue was not built (no C compiler or Python headers?)"
    assert tsid.ACCELERATED


@needs_glue
@pytest.mark.parametrize("orientation", [0.0, 0.1])
def test_problem_data_match(robot, orientation):
    ref_ctrl, fast = _pair(robot, orientation)
    crossings = 0
    for q, v, x, xd, xdd in _sample_states(robot, 60, seed=11):
        a = ref_ctrl.build_problem(q, v, x, xd, xdd).copy()
        b = fast.build_problem(q, v, x, xd, xdd).copy()
        for name in ("H", "g", "C", "l", "u", "l_box", "u_box", "M", "h", "J", "Jdot_v", "a_task"):
            np.testing.assert_allclose(getattr(b, name), getattr(a, name), rtol=1e-12, atol=1e-9, err_msg=name)
        crossings = fast.bounds.crossings
    assert crossings == ref_ctrl.bounds.crossings
    np.testing.assert_allclose(fast.pid.integral, ref_ctrl.pid.integral, rtol=1e-12, atol=1e-15)


@needs_glue
@pytest.mark.parametrize("orientation", [0.0, 0.1])
def test_torques_and_statuses_match(robot, orientation):
    ref_ctrl, fast = _pair(robot, orientation)
    for q, v, x, xd, xdd in _sample_states(robot, 60, seed=12):
        ta = ref_ctrl.compute(q, v, x, xd, xdd)
        tb = fast.compute(q, v, x, xd, xdd)
        assert fast.status == ref_ctrl.status
        np.testing.assert_allclose(tb, ta, rtol=1e-6, atol=1e-6)
        assert np.all(np.abs(tb) <= np.asarray(robot.limits.tau_max))


@needs_glue
def test_faults_match(robot):
    ref_ctrl, fast = _pair(robot)
    q, v = robot.q0, np.zeros(6)
    x = robot.tool_position(q)
    z = np.zeros(3)
    for c in (ref_ctrl, fast):
        c.compute(q, v, x, z, z)
    I0 = fast.pid.integral
    cases = [
        ((np.full(6, np.nan), v, x, z, z), TickStatus.HOLD),
        ((q, np.array([0, 0, np.inf, 0, 0, 0.0]), x, z, z), TickStatus.HOLD),
        ((q, v, np.array([np.nan, 0, 0]), z, z), TickStatus.BRAKE),
        ((q, v, x, z, np.array([0, np.inf, 0.0])), TickStatus.BRAKE),
    ]
    for args, expected in cases:
        ta = ref_ctrl.compute(*args)
        tb = fast.compute(*args)
        assert ref_ctrl.status == fast.status == expected
        np.testing.assert_allclose(tb, ta, rtol=1e-9, atol=1e-9)
        assert np.all(np.isfinite(tb))
    np.testing.assert_array_equal(fast.pid.integral, I0)  # bad references never reach the integral
    # lists and integer arrays are accepted like by the numpy path; wrong shapes name the argument
    tb = fast.compute(list(q), [0] * 6, x, z, z)
    assert np.all(np.isfinite(tb))
    with pytest.raises(ValueError, match="q must have shape"):
        fast.compute(np.zeros(5), v, x, z, z)
    with pytest.raises(ValueError, match="v must have shape"):
        fast.compute(q, np.zeros(7), x, z, z)


@needs_glue
def test_control_period_change_rebinds_nothing(robot):
    """A new dt rebuilds the bound maps in place, so the compiled path sees them."""
    ref_ctrl, fast = _pair(robot)
    for k, (q, v, x, xd, xdd) in enumerate(_sample_states(robot, 20, seed=13)):
        dt = (0.002, 0.008, 1 / 60)[k % 3]
        ta = ref_ctrl.compute(q, v, x, xd, xdd, dt)
        tb = fast.compute(q, v, x, xd, xdd, dt)
        assert fast.status == ref_ctrl.status
        np.testing.assert_allclose(tb, ta, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(fast.bounds.hi, ref_ctrl.bounds.hi, rtol=1e-12, atol=1e-9)


@needs_glue
@pytest.mark.slow
def test_closed_loop_runs_match(robot):
    """Two seconds of E-3 at 500 Hz: the same motion with either path (the QP's tolerance apart)."""
    e = experiments()["E-3"]
    logs = [make_loop(500.0, 0, robot=robot, accelerated=acc).run(e.deadline, 2.0) for acc in (False, True)]
    a, b = logs
    assert np.max(np.abs(a.tool - b.tool)) < 1e-6
    np.testing.assert_array_equal(a.status, b.status)
    assert np.max(np.abs(a.tau - b.tau)) < 1e-3


@needs_glue
def test_crossed_bounds_are_resolved_alike(robot):
    """States outside the limits, moving fast: where lo > hi both paths resolve the same way."""
    ref_ctrl, fast = _pair(robot)
    L = robot.limits
    rng = np.random.default_rng(14)
    x = robot.tool_position(robot.q0)
    z = np.zeros(3)
    for _ in range(200):
        q = rng.uniform(L.q_min - 0.3, L.q_max + 0.3)
        v = rng.uniform(-3.0, 3.0, 6) * L.v_max
        ref_ctrl.compute(q, v, x, z, z)
        fast.compute(q, v, x, z, z)
        np.testing.assert_allclose(fast.bounds.lo, ref_ctrl.bounds.lo, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(fast.bounds.hi, ref_ctrl.bounds.hi, rtol=1e-12, atol=1e-9)
        assert np.all(fast.bounds.lo <= fast.bounds.hi)
        assert fast.status == ref_ctrl.status
    assert fast.bounds.crossings == ref_ctrl.bounds.crossings > 10


@needs_glue
def test_unbound_or_rebound_glue_refuses_instead_of_crashing(robot):
    """An uninitialised Glue raises; a second __init__ (which could leave pointers to arrays it no
    longer keeps alive) is refused."""
    from wbc_dmp.control import _glue

    g = _glue.Glue.__new__(_glue.Glue)
    with pytest.raises(RuntimeError, match="not bound"):
        g.task(np.zeros((6, 6)), np.zeros(6), np.zeros(3), np.zeros(9))
    ctrl = TsidController(robot, accelerated=True)
    with pytest.raises(TypeError, match="already bound"):
        ctrl._glue.__init__(2)


@needs_glue
def test_unusual_layouts_are_copied_not_misread(robot):
    """Byte-swapped, strided and packed inputs give the numpy path's torques (the compiled path
    reads only native float64 at whole-element strides; anything else is copied first)."""
    ref_ctrl, fast = _pair(robot)
    rec = np.zeros(6, dtype=[("q", "<f8"), ("pad", "i4")])  # packed: stride 12 bytes
    for q, v, x, xd, xdd in _sample_states(robot, 6, seed=15):
        rec["q"] = q
        ref = np.stack([x, xd, xdd])
        ta = ref_ctrl.compute(q, v, x, xd, xdd)
        for qq, vv, rr in (
            (q.astype(">f8"), v, ref),
            (rec["q"], v[::-1][::-1], ref.T.copy().T),
            (list(q), v.astype(np.float32).astype(float), ref.astype(">f8")),
        ):
            tb = fast.compute_stacked(qq, vv, rr)
            np.testing.assert_allclose(tb, ta, rtol=1e-6, atol=1e-6)
            fast.pid.reset()
            fast.reset(robot.q0)
        ref_ctrl.pid.reset()
        ref_ctrl.reset(robot.q0)
    # the numpy path's broadcasting rules hold on both paths
    x = robot.tool_position(robot.q0)
    z = np.zeros(3)
    for c in (ref_ctrl, fast):
        assert np.all(np.isfinite(c.compute(robot.q0[None, :], 0.0, x, z, z)))


@needs_glue
@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # numpy's overflow warnings on absurd values
def test_overflowing_but_finite_state_is_not_a_fault_on_either_path(robot):
    """Finiteness is per element: huge finite values whose sum overflows are not called NaN."""
    ref_ctrl, fast = _pair(robot)
    q = np.array([1e308, 1e308, 0.0, 0.0, 0.0, 0.0])
    v = -q
    x = robot.tool_position(robot.q0)
    z = np.zeros(3)
    ta = ref_ctrl.compute(q, v, x, z, z)
    tb = fast.compute(q, v, x, z, z)
    assert ref_ctrl.status == fast.status
    np.testing.assert_array_equal(np.isfinite(ta), np.isfinite(tb))


def test_without_the_compiled_module_the_numpy_path_is_used():
    """A machine without a C compiler: importing works, the default is the numpy path, and asking
    for the compiled one is a clear error (run in a fresh interpreter with _glue hidden)."""
    import subprocess
    import sys

    code = """
import sys
sys.modules["wbc_dmp.control._glue"] = None   # as if the extension had not been built
import numpy as np
from wbc_dmp.control import TsidController, tsid
from wbc_dmp.robot import load_ur5
assert tsid._glue is None and not tsid.ACCELERATED
robot = load_ur5()
c = TsidController(robot)
assert not c.accelerated
x = robot.tool_position(robot.q0)
tau = c.compute(robot.q0, np.zeros(6), x, np.zeros(3), np.zeros(3))
assert np.all(np.isfinite(tau))
try:
    TsidController(robot, accelerated=True)
except ValueError as e:
    assert "not built" in str(e)
else:
    raise AssertionError("accelerated=True without the module must raise")
print("ok")
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")


def _rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return pin.exp3(axis * angle)


@needs_glue
@pytest.mark.parametrize(
    "angle", [0.0, 1e-12, 1e-8, 1e-5, 1e-3, 0.1, 1.0, 2.5, math.pi - 1e-2, math.pi - 1e-3, math.pi - 1e-6]
)
def test_orientation_task_matches_numpy_across_log3s_branches(robot, angle):
    """The compiled orientation task (its log3 on Pinocchio's nominal branch) against the numpy
    one with pin.log3, from a zero error through the series below prec to a half turn, where the
    compiled path hands over to numpy (Pinocchio's singular branch)."""
    ref_ctrl, fast = _pair(robot, 0.1)
    rng = np.random.default_rng(int(angle * 1e6) % 1000)
    for q, v, x, xd, xdd in _sample_states(robot, 8, seed=21):
        R = robot.tool_placement(q).rotation
        Rr = _rot(rng.normal(size=3), angle) @ R
        for c in (ref_ctrl, fast):
            c.set_orientation_reference(Rr)
        a = ref_ctrl.build_problem(q, v, x, xd, xdd).a_task.copy()
        b = fast.build_problem(q, v, x, xd, xdd).a_task.copy()
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(a).max()))
        np.testing.assert_allclose(fast._twist, ref_ctrl._twist, rtol=1e-12, atol=1e-14)


@needs_glue
def test_orientation_tracking_with_integral_matches_numpy(robot):
    """Tracking a moving orientation reference (feedforward ω_r, ω̇_r) with an integral term and
    its clamp: the same task accelerations and the same integral, tick after tick."""
    o = replace(OrientationConfig(), ki=(20.0, 20.0, 20.0), integral_limit=(0.002, 0.003, 0.004))
    cfg = replace(_config(0.1), orientation=o)
    ref_ctrl = TsidController(robot, cfg, accelerated=False)
    fast = TsidController(robot, cfg, accelerated=True)
    rng = np.random.default_rng(5)
    clamped = 0
    for k, (q, v, x, xd, xdd) in enumerate(_sample_states(robot, 60, seed=22)):
        if k % 3:
            qr = pin.Quaternion(_rot(rng.normal(size=3), rng.uniform(0.0, 0.3)) @ robot.tool_placement(q).rotation)
            ref = np.r_[qr.w, qr.x, qr.y, qr.z, rng.normal(0.0, 1.0, 3), rng.normal(0.0, 10.0, 3)]
            for c in (ref_ctrl, fast):
                c.set_orientation_target(ref)
        elif k % 5 == 0:
            for c in (ref_ctrl, fast):
                c.set_orientation_reference(robot.tool_placement(q).rotation)
        a = ref_ctrl.build_problem(q, v, x, xd, xdd).a_task.copy()
        b = fast.build_problem(q, v, x, xd, xdd).a_task.copy()
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(a).max()))
        np.testing.assert_allclose(fast.orientation_integral, ref_ctrl.orientation_integral, rtol=1e-12, atol=1e-16)
        clamped += int(np.any(np.abs(ref_ctrl.orientation_integral) == np.asarray(o.integral_limit)))
    assert clamped > 0  # the clamp was exercised


@needs_glue
def test_orientation_before_binding_refuses(robot):
    from wbc_dmp.control import _glue

    ctrl = TsidController(robot, accelerated=True)
    g = ctrl._glue
    with pytest.raises(ValueError, match="R"):
        g.orientation(np.zeros((6, 6)), np.zeros((3, 4)), 0.002, True, False)
    with pytest.raises(ValueError, match="twist"):
        g.bind_orientation(*([np.zeros(5)] + [np.zeros(3)] * 9))
    fresh = _glue.Glue.__new__(_glue.Glue)
    with pytest.raises(RuntimeError, match="not bound"):
        fresh.orientation(np.zeros((6, 6)), np.eye(3), 0.002, True, False)
    with pytest.raises(RuntimeError, match="not bound"):
        fresh.task_qp(np.zeros((6, 6)), np.zeros(6), np.zeros(3), np.zeros(9), None, 0.002, -1)


def _python_command(ref, nxt, inv_dt, safe, tick_ff):
    """The runner's Python lines (sim/runner.py) on copies: (finite, nxt, cmd, safe)."""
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


@needs_glue
@pytest.mark.parametrize("tick_ff", [True, False])
def test_loop_command_matches_the_python_lines(tick_ff):
    """_glue.command: the same command bit for bit, the same fallback for a non-finite or
    overflowing next reference (NaN, inf, 1e200 whose square overflows), the same safe position."""
    rng = np.random.default_rng(5)
    inv_dt = 500.0
    safe = np.array([0.1, -0.2, 0.3])
    for k in range(300):
        ref = rng.normal(size=(3, 3)) * 10.0 ** rng.integers(-3, 3)
        nxt = rng.normal(size=(3, 3))
        if k % 5 == 1:
            nxt.flat[rng.integers(9)] = (math.nan, math.inf, -math.inf, 1e200, 1e-310)[k // 5 % 5]
        if k % 17 == 0:
            nxt[:] = 0.0
        ok, want_nxt, want_cmd, want_safe = _python_command(ref, nxt, inv_dt, safe.tolist(), tick_ff)
        cmd = np.full(9, np.nan)
        got = tsid._glue.command(ref, nxt, inv_dt, cmd, safe, tick_ff)
        assert bool(got) == ok, (k, nxt)
        np.testing.assert_array_equal(nxt, want_nxt)
        np.testing.assert_array_equal(cmd, want_cmd)
        np.testing.assert_array_equal(safe, want_safe)


@needs_glue
def test_loop_command_refuses_bad_buffers_by_name():
    ref, nxt, cmd, safe = np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(9), np.zeros(3)
    with pytest.raises(ValueError, match="safe"):
        tsid._glue.command(ref, nxt, 500.0, cmd, np.zeros(4), True)
    with pytest.raises(ValueError, match="nxt"):
        tsid._glue.command(ref, nxt.astype(np.float32), 500.0, cmd, safe, True)
    with pytest.raises(ValueError, match="cmd"):
        tsid._glue.command(ref, nxt, 500.0, np.zeros(18)[::2], safe, True)
    with pytest.raises(TypeError):
        tsid._glue.command(ref, nxt, 500.0, cmd, safe)


@needs_glue
def test_closed_loop_command_paths_match(robot):
    """One second of E-3 with a reference fault injected: the compiled command and the runner's
    Python lines give the same run, bit for bit, and count the same faults."""
    from wbc_dmp.sim.faults import FaultPlan

    e = experiments()["E-3"]
    logs = []
    for compiled in (True, False):
        loop = make_loop(500.0, 0, robot=robot)
        if not compiled:
            loop.command = None
        logs.append(loop.run(e.deadline, 1.0, faults=FaultPlan(["dmp-nan:20@0.4"])))
    a, b = logs
    assert a.reference_faults == b.reference_faults > 0
    for name in ("tau", "ref_x", "ref_xd", "ff_xdd", "q"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@needs_glue
def test_orientation_target_matches_the_python_path(robot):
    """set_orientation_target through the glue and through its Python: the same R_ref, the same
    stored reference, the same tracking flag, for unit, unnormalised, zero and non-finite
    quaternions, huge values whose sum overflows, and strided or float32 input (the Python path)."""
    cfg = _config(0.1)
    ref_ctrl = TsidController(robot, cfg, accelerated=False)
    fast = TsidController(robot, cfg, accelerated=True)
    rng = np.random.default_rng(9)
    refs = [np.r_[rng.normal(size=4) * 10.0 ** rng.integers(-3, 3), rng.normal(size=6)] for _ in range(200)]
    refs[3][:4] = 0.0
    refs[5][2] = math.nan
    refs[7][8] = math.inf
    refs[9][4:6] = 1.7e308  # finite values, an infinite sum: kept out on both paths
    refs.append(np.r_[refs[0], refs[1]][::2].copy())
    refs.append(np.r_[refs[2], refs[2]][::2])  # strided
    refs.append(refs[4].astype(np.float32))
    for k, ref in enumerate(refs):
        for c in (ref_ctrl, fast):
            if k % 50 == 0:
                c.reset()
            c.set_orientation_target(ref)
        np.testing.assert_array_equal(fast._R_ref, ref_ctrl._R_ref, err_msg=str(k))
        np.testing.assert_array_equal(fast._ori_ref, ref_ctrl._ori_ref, err_msg=str(k))
        assert fast._tracking == ref_ctrl._tracking, k


@needs_glue
def test_loop_command_orientation_feedforward_matches_numpy():
    """_glue.command with the orientation pair: the angular tick-mean acceleration of
    runner.tick_mean_acceleration, bit for bit; the rest of the orientation command untouched."""
    from wbc_dmp.sim.runner import tick_mean_acceleration

    rng = np.random.default_rng(4)
    for tick_ff in (True, False):
        for _ in range(50):
            ref, nxt = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
            ori_cmd, ori_nxt = rng.normal(size=10), rng.normal(size=10)
            want = ori_cmd.copy()
            if tick_ff:
                tick_mean_acceleration(want[4:7], ori_nxt[4:7], 125.0, want[7:10])
            nxt_before = ori_nxt.copy()
            tsid._glue.command(ref, nxt, 125.0, np.zeros(9), np.zeros(3), tick_ff, ori_cmd, ori_nxt)
            np.testing.assert_array_equal(ori_cmd, want)
            np.testing.assert_array_equal(ori_nxt, nxt_before)
    with pytest.raises(ValueError, match="ori_nxt"):
        tsid._glue.command(ref, nxt, 125.0, np.zeros(9), np.zeros(3), True, ori_cmd, np.zeros(9))


@needs_glue
def test_full_pose_loop_paths_match(robot):
    """One second of E-3 with the shipped full-pose demonstration: the compiled command and orientation
    target against the runner's and the controller's Python, the same run bit for bit."""
    from wbc_dmp.sim.demos import REACH_POSE_CSV

    e = experiments()["E-3"]
    logs = []
    for compiled in (True, False):
        loop = make_loop(500.0, 0, robot=robot, demo=REACH_POSE_CSV)
        if not compiled:
            loop.command = None
            python_target = loop.ctrl.set_orientation_target
            # a list takes set_orientation_target's Python path (the orientation task stays compiled)
            loop.ctrl.set_orientation_target = lambda ref, f=python_target: f(ref.tolist())  # type: ignore[method-assign]
        logs.append(loop.run(e.deadline, 1.0))
    a, b = logs
    assert np.ptp(a.ref_w, axis=0).max() > 0.01  # the orientation reference turns: its feedforward is exercised
    for name in ("tau", "q", "ff_xdd", "tool_q"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
