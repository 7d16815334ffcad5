"""The goal path against its references: the goal frame (8) and the goal measurements of the position
system (in the DMP step, wbc_dmp.dmp.core) against the oracle (tests/oracle/dmp_step.py, the numpy code
they replaced), and the front-end's compiled Kalman update and goal governor (wbc_dmp.dmp._goal) against
their Python reference, on the same inputs."""

from __future__ import annotations

import copy
import math
import pickle

import numpy as np
import pytest

from oracle.dmp_step import OracleExecution
from wbc_dmp.dmp import Dmp, DmpConfig, compiled
from wbc_dmp.robot import load_ur5
from wbc_dmp.robot.workspace import reach_shell
from wbc_dmp.tracking import FrontEndConfig, TrackerFrontEnd

needs_goal = pytest.mark.skipif(
    compiled._goal is None or not compiled.ACCELERATED, reason="wbc_dmp.dmp._goal not built or not selected"
)


def _demo(n=200, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n)
    s = 3 * t**2 - 2 * t**3
    x = np.outer(s, [0.3, -0.2, 0.1]) + 0.01 * np.sin(np.outer(t, rng.uniform(2, 6, 3)) * np.pi)
    return t, x


def _position_pair(cfg):
    """(dmp, the position system of an execution, the oracle's position system) of one execution each."""
    t, x = _demo()
    dmp = Dmp.fit(t, x, cfg)
    return dmp, dmp.start(1.0).position, OracleExecution(dmp, 1.0).position


def _close(a, b, scale=None):
    a, b = np.asarray(a, float), np.asarray(b, float)
    sc = max(1.0, float(np.max(np.abs(b)))) if scale is None else scale
    assert np.max(np.abs(a - b), initial=0.0) <= 1e-12 * sc, (a, b)


def test_the_switch_selects_the_kernels():
    with compiled.python_step():
        assert compiled.goal_kernels() is None
    assert (compiled.goal_kernels() is not None) == (compiled._goal is not None and compiled.ACCELERATED)


def test_goal_frame_matches_the_oracle_on_random_goals():
    dmp, pc, pr = _position_pair(DmpConfig())
    rng = np.random.default_rng(4)
    delta_demo = dmp.goal_demo - dmp.x0_demo
    goals = [pc.x0 + rng.normal(0.0, s, 3) for s in (1e-6, 1e-3, 0.1, 1.0, 100.0) for _ in range(20)]
    goals += [pc.x0 + 2.0 * delta_demo, pc.x0 + 1e-9 * delta_demo, pc.x0.copy()]  # parallel, tiny, zero
    goals += [pc.x0 - 0.5 * delta_demo]  # antiparallel: the generic (8) on both
    for g in goals:
        for p in (pc, pr):
            p.goal[:] = g
            p._set_goal_frame(g.tolist())
        for name in ("_SBT", "_S_aug", "_delta", "_zf"):
            _close(getattr(pc, name), getattr(pr, name))
        _close([pc._tol2, pc._delta_norm], [pr._tol2, pr._delta_norm])
        assert not pc._Fa_valid and not pr._Fa_valid


def test_goal_frame_copies_are_bound_to_their_own_arrays():
    t, x = _demo()
    ex = Dmp.fit(t, x, DmpConfig()).start(1.0)
    p = ex.position
    for c in (copy.deepcopy(ex).position, pickle.loads(pickle.dumps(ex)).position):
        assert c.clock.data is not p.clock.data
        before = p._SBT.copy()
        g = (c.goal + 0.05).tolist()
        c._set_goal_frame(g)
        np.testing.assert_array_equal(p._SBT, before)  # the original is untouched
        assert not np.array_equal(c._SBT, before)


def test_the_step_rejects_a_block_of_the_wrong_shape():
    t, x = _demo()
    ex = Dmp.fit(t, x, DmpConfig()).start(1.0)
    c = ex.clock
    with pytest.raises(ValueError, match="out"):
        c.core.position_advance(c.model, c.data, np.zeros((3, 2)))
    with pytest.raises(ValueError, match="out"):
        c.core.step(c.model, c.data, 0.01, 1.0, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="law"):
        c.core.Model(**{**_model_args(c.model), "law": 7})


def _model_args(m) -> dict:
    names = ("law", "poly", "literal", "every_step", "analytic", "first_order", "scaled_fb", "roto3", "alpha", "delta")
    names += ("alpha_prime", "tau_min", "tau_max", "theta_max", "max_rate", "k_tau", "tau_demo", "duration", "K", "D")
    names += ("mu", "axis_tol", "expo", "BT", "s_table", "r_table", "x0", "demo_unit")
    return {n: getattr(m, n) for n in names}


@needs_goal
@pytest.mark.parametrize("estimator", ["kalman_ca", "kalman_cv"])
def test_tracked_samples_at_irregular_times_match_the_python_kalman_update(estimator):
    """A Kalman track fed at irregular intervals (every one a new _q), with ticks between: the
    compiled sample path's filter state, covariance and noise cache against the Python path's."""
    fe, ref = _frontend_pair(FrontEndConfig(estimator=estimator))
    rng = np.random.default_rng(1)
    x0, t = rng.normal(0.0, 0.3, 3), 0.0
    n_compiled = 0
    for _ in range(400):
        t += float(rng.choice([1 / 60, 1 / 30, rng.uniform(1e-3, 0.12)]))
        x = x0 + 0.01 * t + rng.normal(0.0, 2.5e-4, 3)
        ka, kb = fe._kf, ref._kf
        n_compiled += fe._sample_c is not None and fe._valid and not fe._lost
        assert fe.sample(t, x) == ref.sample(t, x)
        for name in ("_p", "_v", "_a", "P6"):
            _close(getattr(ka, name), getattr(kb, name), scale=max(1.0, *map(abs, getattr(kb, name))))
        assert hasattr(ka, "_Q") == hasattr(kb, "_Q") and (ka._dt == kb._dt or math.isnan(kb._dt))
        if hasattr(kb, "_Q"):  # (set by the first update)
            _close(ka._Q, kb._Q, scale=max(map(abs, kb._Q)))
        for name in ("_p", "_v", "_a", "_raw"):
            _close(getattr(fe, name), getattr(ref, name))
        assert fe._t_last == ref._t_last and fe._fresh == ref._fresh
        assert fe.tick(t, 0.002, 10.0, 3.0) == ref.tick(t, 0.002, 10.0, 3.0)
        _close(fe.goal, ref.goal)
        _close(fe.goal_velocity, ref.goal_velocity)
    assert n_compiled > 300


def _frontend_pair(cfg, workspace=None):
    fe = TrackerFrontEnd(3, cfg, workspace=workspace)
    with compiled.python_step():
        ref = TrackerFrontEnd(3, cfg, workspace=workspace)
    assert fe._cc and not ref._cc
    return fe, ref


def _samples(n, seed):
    """A moving target with noise, dropouts, NaN samples, a jump and an unreachable stretch."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        t = k / 60.0
        x = np.array([0.4 + 0.03 * math.sin(0.4 * t), 0.1 * math.cos(0.3 * t), 0.3]) + rng.normal(0.0, 2.5e-4, 3)
        if 200 <= k < 260:
            x += [0.5, 0.0, 0.0]  # a jump, re-acquired
        if 400 <= k < 460:
            x *= 3.0  # far outside the workspace
        if k % 37 == 5:
            x = np.array([math.nan, 0.0, 0.0])
        if 600 <= k < 640 or k % 11 == 3:
            x = None  # dropout (a lost tracker for the long one) and sample loss
        out.append((t, x))
    return out


@needs_goal
@pytest.mark.parametrize(
    "cfg",
    [
        FrontEndConfig(),
        FrontEndConfig(feedback="none"),
        FrontEndConfig(feedback="measured", goal_speed_max=0.05),
        FrontEndConfig(estimator="lowpass", prediction="eq22"),
        FrontEndConfig(estimator="kalman_cv", goal_accel_max=None),
        FrontEndConfig(goal_accel_feedback=False),
    ],
    ids=["default", "feedback-none", "measured-slow", "lowpass-eq22", "cv-ungoverned", "no-accel-feedback"],
)
@pytest.mark.parametrize("T0", [8.0, 300.0], ids=["short", "long"])  # long: (22)'s horizon bound at work
def test_front_end_matches_the_python_front_end_tick_by_tick(cfg, T0):
    ws = reach_shell(load_ur5())
    fe, ref = _frontend_pair(cfg, ws)
    smp = _samples(900, seed=2)
    dt = 0.002
    j = 0
    for k in range(int(900 / 60 / dt)):
        t = k * dt
        while j < len(smp) and smp[j][0] <= t:
            ra, rb = fe.sample(*smp[j]), ref.sample(*smp[j])
            assert ra == rb
            j += 1
        T = T0 * (1.0 + 0.25 * math.sin(0.2 * t))
        tau = None if k % 7 == 0 else 2.0 + math.sin(t)  # None: the hand-over's 1 ms floor
        taudot = math.cos(t)
        assert fe.tick(t, dt, T, tau, taudot) == ref.tick(t, dt, T, tau, taudot), t
        _close(fe.goal, ref.goal)
        _close(fe.goal_velocity, ref.goal_velocity)
        _close(fe.feed_velocity, ref.feed_velocity)  # (with the goal acceleration feedback)
        _close(fe._gacc, ref._gacc)
        _close(fe.position, ref.position)
        _close(fe.velocity, ref.velocity)
        assert not np.any(np.isnan(fe.goal_velocity))
    e, r = fe.events, ref.events
    assert (e.governor_ticks, e.projected_samples, e.reacquisitions, e.lost_count) == (
        r.governor_ticks,
        r.projected_samples,
        r.reacquisitions,
        r.lost_count,
    )
    assert (e.governor_ticks > 0 or cfg.goal_accel_max is None) and e.reacquisitions > 0 and e.lost_count > 0


@needs_goal
def test_fast_paths_refuse_bad_arguments_or_hand_over_instead_of_crashing():
    from wbc_dmp.dmp import _goal

    fe = TrackerFrontEnd(3, FrontEndConfig())
    with pytest.raises(ValueError, match="consts"):
        _goal.tracked_sample(fe, (1.0, 2.0), 0.0, np.zeros(3))
    with pytest.raises(ValueError, match="consts"):
        _goal.governed_tick(fe, (1.0,) * 3, 0.0, 0.002, 1.0, None, 0.0)
    assert fe._tick_c(0.0, 0.002, 1.0, None, 0.0) == -1  # no track yet
    assert fe._sample_c(0.0, np.zeros(3)) == -1  # no track yet: the Python path
    fe.sample(0.0, np.zeros(3))
    fe.tick(0.0, 0.002, 1.0)
    for x in (np.zeros(3, dtype=np.float32), [0.0, 0.0, 0.0], np.zeros(4), np.array([np.nan, 0.0, 0.0]), None, "x"):
        assert fe._sample_c(0.01, x) == -1  # read_sample's cases: the Python path
    for bad in ((math.nan, 0.002, 1.0), (0.01, 0.0, 1.0), (0.01, 0.002, math.inf), (0.01, 0.002, 50.0)):
        assert fe._tick_c(*bad, None, 0.0) == -1  # bad clock or a deadline jump
    fe._gc = ["a"] * 3
    assert fe._tick_c(0.002, 0.002, 1.0, None, 0.0) == -1  # not its state: nothing done


def test_goal_measurements_match_the_oracle():
    """PositionSystem.take_goal (the step's take_measurements / use_goal and the goal frame) against the
    oracle's, measurement by measurement: new and repeated goals and velocities, a non-finite goal and a
    non-finite velocity (held over, counted), float32 and list inputs, an antiparallel goal (the generic
    goal frame)."""
    dmp, pc, pr = _position_pair(DmpConfig(goal_estimate="external"))
    rng = np.random.default_rng(8)
    g0, dd = pc.goal.copy(), dmp.goal_demo - dmp.x0_demo
    seq = []
    for k in range(120):
        g = g0 + rng.normal(0.0, 0.02, 3) if k % 3 else None
        v = rng.normal(0.0, 0.05, 3) if k % 4 else None
        if k == 30:
            g = np.array([np.nan, 0.0, 0.0])
        if k == 31:
            v = np.array([np.inf, 0.0, 0.0])
        if k == 40:
            g = (g0 + 0.01).astype(np.float32)
        if k == 41:
            g = (g0 - 0.01).tolist()
        if k == 50:
            g = pc.x0 - 0.7 * dd  # antiparallel to the demonstration
        if k in (60, 61):
            g, v = g0 + 0.03, np.zeros(3)  # the same twice
        seq.append((g, v))
    for g, v in seq:
        for p in (pc, pr):
            p.take_goal(0.002, 1.0, None if g is None else (g.copy() if hasattr(g, "copy") else list(g)), v)
        _close(np.asarray(pc.clock.data.gd), pr._gd)
        for name in ("goal", "_SBT", "_S_aug", "_delta", "_zf"):
            _close(getattr(pc, name), getattr(pr, name))
        for name in ("_has_gd", "_Fa_valid", "goal_faults"):
            assert getattr(pc, name) == getattr(pr, name), name
        _close([pc._tol2, pc._delta_norm], [pr._tol2, pr._delta_norm])
    assert pc.goal_faults == 2


def test_ci_builds_the_goal_module():
    """In CI the extension must have been built: a silent fallback would hide a missing compiler."""
    import os

    if not os.environ.get("CI") and compiled._goal is None:
        pytest.skip("wbc_dmp.dmp._goal is not built here; outside CI it is optional")
    assert compiled._goal is not None, "wbc_dmp.dmp._goal was not built (no C compiler or Python headers?)"
