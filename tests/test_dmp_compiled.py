"""The DMP step, written once (wbc_dmp.dmp.core), against the oracle (tests/oracle/dmp_step.py, the numpy
step it replaced): the same states and outputs to 1e-11 of each quantity's range over the run (1e-9 for the
exponential laws, see TOL_EXP), step after step, over random demonstrations, deadline profiles, goal changes,
sub-stepping, both phase systems, every law, position and full pose.

The path under test is the one this process runs: the compiled module, or, under ``WBC_DMP_PURE_PYTHON=1``
(or without a compiler), the same ``.py`` run as Python; CI runs the suite both ways.
"""

from __future__ import annotations

import copy
import dataclasses
import os
import pickle
import zlib

import numpy as np
import pytest

from oracle.dmp_step import OracleExecution
from wbc_dmp import _compiled
from wbc_dmp.bench.dmp_step import demo_pose
from wbc_dmp.dmp import Dmp, Reference, compiled
from wbc_dmp.dmp.orientation import OrientationReference, quat_exp
from wbc_dmp.dmp.timing import LAWS

#: of each quantity's range over the run. Over 25 seeds x every law x every profile (plus this file's fixed
#: seeds) the numpy step and its compiled twin agreed to <= 1e-12 except where the time scaling is extreme:
#: 1.3e-12 (the acceleration output, literal reading at a late cut, tau = 0.19 s) and 5.8e-12 (the state,
#: exponential system with the direct response, tau at its 100x clamp near the end of the phase): round-off
#: amplified by the problem, the same formulas in another order
TOL = 1e-11
#: tau relative to itself: over 25 seeds x every law x profile the worst was ~3e-10 (exponential system, direct
#: response, tau at 200x... near the end of the phase, where the law is ill-conditioned in s)
TOL_TAU = 1e-9
#: the exponential laws near the end of the phase: the adaptive and the exact law divide by ln(s / s_end),
#: which loses ~eps / |ln(s / s_end)| as s -> s_end; with the direct response tau then sits at its 100x
#: clamp and the outputs inherit up to ~2e-10 of their scale (measured)
TOL_EXP = 1e-9

LAW_CONFIGS = [
    dict(system="polynomial"),
    dict(system="polynomial", tau_update="every_step"),
    dict(system="polynomial", tau_reading="literal"),
    dict(system="polynomial", law="constant"),
    dict(system="exponential"),
    dict(system="exponential", tau_response="direct", desired_phase="integrated"),
    dict(system="exponential", law="exponential_exact"),
    dict(system="exponential", law="constant"),
    dict(system="exponential", law="forward_simulation"),
]


def test_ci_builds_the_compiled_step():
    """In CI the extension must have been built: a silent fallback would hide a missing compiler (the
    pure-Python leg sets WBC_DMP_PURE_PYTHON=1 and gets the .py on purpose)."""
    built = _compiled.is_compiled(__import__("wbc_dmp.dmp.core", fromlist=["core"]))
    if not os.environ.get("CI") and not built:
        pytest.skip("wbc_dmp.dmp.core is not compiled here (no C compiler?); outside CI it is optional")
    assert built
    assert compiled.ACCELERATED == (not _compiled.PURE_PYTHON)
    assert dmp_start_is_compiled() == compiled.ACCELERATED


def dmp_start_is_compiled() -> bool:
    t, Y = _random_demo(np.random.default_rng(0), 2)
    return Dmp.fit(t, Y).start().compiled


def test_every_law_is_covered():
    assert {c.get("law", "auto") for c in LAW_CONFIGS} | {"adaptive", "polynomial"} >= LAWS


def _random_demo(rng, d, n=120, duration=None):
    duration = float(rng.uniform(0.8, 3.0)) if duration is None else duration
    t = np.linspace(0.0, duration, n)
    p = t / duration
    start, goal = rng.normal(size=d), rng.normal(size=d)
    wig = rng.normal(scale=0.2, size=(3, d))
    Y = start + np.outer(p, goal - start) + sum(np.outer(np.sin((k + 1) * np.pi * p), wig[k]) for k in range(3))
    return t, Y


def _start(dmp, oracle: bool, **kw):
    """The execution under test (``dmp.start``) or the oracle's."""
    if oracle:
        return OracleExecution(dmp, kw.pop("deadline"), **kw)
    return dmp.start(**kw)


def _snapshot(ex, ref, dt) -> dict:
    c, p = ex.clock, ex.position
    snap = {
        # taudot is a difference quotient of tau over the step: its round-off is eps tau / dt, so it is
        # compared as taudot dt / tau, the relative change of tau in the step
        "clock": np.array(
            [c.t, c.s, c.s_start, c.taudot * dt / c.tau, c.n_sub, c.h, c._last_deadline, c._s_hat]
            + [float(c.deadline_missed), float(c.converged), c.final_time or -1.0, c.substeps_taken]
        ),
        "s_sub": np.array(c.s_sub[: c.n_sub]),
        # tau is the law's output, compared relatively (TOL_TAU): the exponential laws divide by ln(s / s_end),
        # so near the end of the phase tau grows to 100x its start and its round-off with it
        "tau": np.array([c.tau, c.tau_start, *c.tau_sub[: c.n_sub]]),
        "zf": p._zf.copy(),
        "x": p.x.copy(),
        "goal": p.goal.copy(),
        "ref": np.concatenate([ref.x, ref.xd, ref.xdd]),
    }
    o = ex.orientation
    if o is not None:
        snap["ori"] = np.array([*o._z, *o.zeta, *o._Fa, *o.goal])
        snap["ori_out"] = o.out.block.copy()
    return snap


def _run(dmp, oracle, dt, n, deadline, goal=None, goal_velocity=None, events=None, start=None):
    """n steps; deadline(k), goal(k), goal_velocity(k) per step; events[k](ex) before step k."""
    ex = _start(dmp, oracle, deadline=deadline(0), **(start or {}))
    ref = Reference.zeros(ex.d)
    out = []
    for k in range(n):
        if events and k in events:
            ex = events[k](ex) or ex
        g = None if goal is None else goal(k)
        gv = None if goal_velocity is None else goal_velocity(k)
        ex.step(dt, deadline(k), g, gv, out=ref)
        out.append(_snapshot(ex, ref, dt))
    return out


def _assert_same(a: list, b: list, tol: float = TOL):
    assert len(a) == len(b)
    for key in b[0]:
        A = [s[key] for s in a]
        B = [s[key] for s in b]
        assert [x.shape for x in A] == [x.shape for x in B], key
        A, B = np.concatenate([x.ravel() for x in A]), np.concatenate([x.ravel() for x in B])
        assert np.all(np.isfinite(A)), key
        if key == "tau":
            rel = float(np.max(np.abs(A - B) / np.abs(B))) if A.size else 0.0
            assert rel <= TOL_TAU, f"tau: the step and the oracle differ by {rel:.3g} relative"
            continue
        scale = max(1.0, float(np.max(np.abs(B))))
        err = float(np.max(np.abs(A - B))) if A.size else 0.0
        assert err <= tol * scale, f"{key}: the step and the oracle differ by {err:.3g} (scale {scale:.3g})"


def _both(dmp, *args, tol: float = TOL, **kw):
    a = _run(dmp, False, *args, **kw)
    b = _run(dmp, True, *args, **kw)
    _assert_same(a, b, tol)
    return a


def _profile(kind, T, dt):
    if kind == "static":
        return lambda k: T
    if kind == "ramp":  # a smoothly moving deadline: T -> 0.6 T, then back up
        return lambda k: T * (1.0 - 0.4 * np.sin(min(k * dt / T, 1.0) * np.pi))
    if kind == "jumps":  # a late cut, then a past deadline (missed), then a later one
        return lambda k: T if k * dt < 0.3 * T else (0.45 * T if k * dt < 0.7 * T else 1.3 * T)
    raise ValueError(kind)


@pytest.mark.parametrize("cfg", LAW_CONFIGS, ids=lambda c: "-".join(c.values()))
@pytest.mark.parametrize("profile", ["static", "ramp", "jumps"])
def test_random_demos_every_law_every_profile(cfg, profile):
    rng = np.random.default_rng(zlib.crc32(repr((tuple(cfg.values()), profile)).encode()))  # not hash(): salted
    d = int(rng.integers(1, 4))
    t, Y = _random_demo(rng, d)
    dmp = Dmp.fit(t, Y, n_kernels=int(rng.integers(20, 120)), **cfg)
    T = float(t[-1])
    dt = 0.01 if cfg.get("law") == "forward_simulation" else float(rng.choice([0.002, 0.01]))
    n = int(1.4 * T / dt) if cfg.get("law") != "forward_simulation" else 40
    _both(dmp, dt, n, _profile(profile, T, dt), tol=TOL_EXP if cfg["system"] == "exponential" else TOL)


@pytest.mark.parametrize("cfg", LAW_CONFIGS[:7], ids=lambda c: "-".join(c.values()))
@pytest.mark.parametrize("estimate", ["eq22", "external"])
def test_moving_goal_and_goal_velocity(cfg, estimate):
    rng = np.random.default_rng(7)
    t, Y = _random_demo(rng, 3, duration=2.0)
    dmp = Dmp.fit(t, Y, goal_estimate=estimate, **cfg)
    g0, dt = Y[-1], 0.002
    w = rng.normal(size=3)

    def goal(k):
        if k % 8:  # a 60 Hz-like sensor: most steps carry no measurement
            return None
        if k == 400:
            return np.array([np.nan, 0.0, 0.0])  # a faulty one: held, counted
        return g0 + 0.1 * np.sin(w * k * dt)

    def gvel(k):
        return None if k % 8 else 0.1 * w * np.cos(w * k * dt)

    a = _both(dmp, dt, 1400, _profile("jumps", 2.0, dt), goal, gvel)
    assert a[-1]["clock"][0] > 2.7


@pytest.mark.parametrize("system", ["polynomial", "exponential"])
def test_substeps_and_many_kernels(system):
    """A deadline cut to a fraction of one step (tau near tau_min: many sub-steps), 1000 kernels,
    phases far below every centre: no NaN, the same as the oracle. Run as Python (the plain-Python leg),
    up to 1000 sub-steps of 1000 kernels a step is ~6 s a step: that leg checks 300 kernels, 10 steps past
    the cut."""
    rng = np.random.default_rng(3)
    t, Y = _random_demo(rng, 3, n=400, duration=2.0)
    n_k, n = (1000, 400) if compiled.ACCELERATED else (300, 60)
    dmp = Dmp.fit(t, Y, system=system, n_kernels=n_k, tau_min_ratio=0.001)
    a = _both(dmp, 0.01, n, lambda k: 2.0 if k < 50 else 0.52)
    assert max(s["clock"][4] for s in a) > 1  # sub-steps were taken (n_sub)
    dmp2 = Dmp.fit(t, Y, system=system, substep_theta=1e-3)
    _both(dmp2, 0.01, 300, lambda k: 2.0)


def _pose_dmp(**cfg):
    t, Y, Q = demo_pose()
    return Dmp.fit(t, Y, orientation=Q, **cfg), Y, Q


@pytest.mark.parametrize("cfg", LAW_CONFIGS[:7], ids=lambda c: "-".join(c.values()))
def test_full_pose_with_goal_changes(cfg):
    dmp, Y, Q = _pose_dmp(**cfg)
    dt = 0.002
    turn = quat_exp((0.3, -0.2, 0.4))

    def new_goal_orientation(ex):
        ex.set_goal_orientation(turn)

    _both(
        dmp,
        dt,
        1400,
        _profile("ramp", 2.0, dt),
        goal=lambda k: Y[-1] + 0.05 * np.sin(0.002 * k) if k % 8 == 0 else None,
        events={300: new_goal_orientation},
    )


def test_copies_and_perturbations_mid_run():
    """A written phase is seen (the cached inputs dropped); a deep copy and a pickled copy step on as the
    original would (each bound to its own data)."""
    dmp, Y, Q = _pose_dmp(system="exponential")
    dt = 0.01

    def perturb(ex):
        ex.s = ex.s * 0.9

    def deep_copy(ex):
        c = copy.deepcopy(ex)
        if not isinstance(ex, OracleExecution):
            assert c.compiled == ex.compiled and c.clock.data is not ex.clock.data
        return c

    def pickled(ex):
        return ex if isinstance(ex, OracleExecution) else pickle.loads(pickle.dumps(ex))

    events = {20: perturb, 40: deep_copy, 60: pickled}
    a = _run(dmp, False, dt, 200, _profile("ramp", 2.0, dt), events=events)
    b = _run(dmp, True, dt, 200, _profile("ramp", 2.0, dt), events=events)
    _assert_same(a, b)


def test_outputs_without_a_block_and_orientation_out():
    dmp, Y, Q = _pose_dmp()
    res = []
    for oracle in (False, True):
        ex = _start(dmp, oracle, deadline=2.0)
        ref = dataclasses.replace(Reference.zeros(3), x=np.zeros(3))  # rows no longer of one block
        assert ref.block is None
        oo = OrientationReference()
        rows = []
        for _ in range(150):
            r = ex.step(0.01, 1.5, out=ref, orientation_out=oo)
            assert r is ref
            rows.append(np.concatenate([ref.x, ref.xd, ref.xdd, oo.block, ex.x]))
        res.append(np.array(rows))
    np.testing.assert_allclose(res[0], res[1], rtol=0, atol=TOL * max(1.0, float(np.max(np.abs(res[1])))))


@pytest.mark.skipif(not compiled.ACCELERATED, reason="the compiled step is not built or not selected")
def test_the_python_twin_of_the_compiled_step_is_the_same_step():
    """Where the module is compiled, its .py run as Python in the same process (compiled.python_step) gives
    the same run to round-off: one source, two builds."""
    dmp, _, _ = _pose_dmp(system="exponential")
    runs = []
    for accelerated in (True, False):
        if accelerated:
            ex = dmp.start(2.0)
        else:
            with compiled.python_step():
                ex = dmp.start(2.0)
        assert ex.compiled == accelerated
        ref = Reference.zeros(3)
        rows = []
        for k in range(120):
            ex.step(0.01, 2.0 - 0.004 * k, goal=dmp.goal_demo + 0.01 * np.sin(0.1 * k), out=ref)
            rows.append(np.concatenate([ref.block.ravel(), ex.orientation_reference.block, [ex.s, ex.tau]]))
        runs.append(np.array(rows))
    np.testing.assert_allclose(runs[0], runs[1], rtol=0, atol=1e-12 * float(np.max(np.abs(runs[1]))))
