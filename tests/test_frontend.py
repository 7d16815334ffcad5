"""The tracker front-end: estimator, (22) and its derivative, faults, governor, workspace."""

import math

import numpy as np
import pytest

from wbc_dmp.dmp import Dmp, DmpConfig, Reference
from wbc_dmp.dmp.goal import goal_estimate_gain
from wbc_dmp.tracking import FrontEndConfig, TrackerFrontEnd, goal_acceleration_gain

DT = 1 / 60


def feed(fe, xs, t0=0.0, dt=DT, deadline=40.0, tick_dt=None):
    """Feed samples xs[k] at t0 + k dt, ticking once per sample; returns the goals pushed."""
    out = []
    for k, x in enumerate(xs):
        t = t0 + k * dt
        fe.sample(t, x)
        if fe.tick(t, tick_dt or dt, deadline):
            out.append((t, fe.goal.copy(), fe.goal_velocity.copy()))
    return out


def ramp(n, v=(0.02, -0.01, 0.0), x0=(0.4, 0.0, 0.2), noise=0.00025, seed=0, dt=DT):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    return np.asarray(x0) + t[:, None] * np.asarray(v) + rng.normal(0, noise, (n, 3))


@pytest.mark.parametrize("estimator", ["kalman_ca", "kalman_cv"])
def test_kalman_velocity_converges_and_its_stated_noise_gain_holds(estimator):
    cfg = FrontEndConfig(estimator=estimator, goal_accel_max=None)
    errs = []
    for seed in range(8):
        fe = TrackerFrontEnd(3, cfg)
        xs = ramp(600, seed=seed)
        for k, x in enumerate(xs):
            fe.sample(k * DT, x)
            fe.tick(k * DT, DT, 40.0)
            if k > 400:
                errs.append(fe.velocity - [0.02, -0.01, 0.0])
    errs = np.array(errs)
    assert np.max(np.abs(errs.mean(axis=0))) < 1e-3  # no lag on a ramp
    std = errs.std(axis=0).mean()
    stated = TrackerFrontEnd(3, cfg).velocity_noise_std()
    assert 0.6 * stated < std < 1.5 * stated, (std, stated)


@pytest.mark.parametrize("estimator", ["kalman_ca", "kalman_cv"])
def test_kalman_matches_filterpy_on_the_same_samples(estimator):
    filterpy = pytest.importorskip("filterpy.kalman")

    cfg = FrontEndConfig(goal_accel_max=None, estimator=estimator, velocity_trust=10.0)
    fe = TrackerFrontEnd(3, cfg)
    xs = ramp(300, seed=3)
    kfs = []
    for i in range(3):
        if estimator == "kalman_ca":  # white jerk of spectral density q
            kf = filterpy.KalmanFilter(dim_x=3, dim_z=1)
            kf.F = np.array([[1, DT, DT * DT / 2], [0, 1, DT], [0, 0, 1]])
            kf.H = np.array([[1.0, 0, 0]])
            kf.Q = cfg.jerk_psd * np.array(
                [[DT**5 / 20, DT**4 / 8, DT**3 / 6], [DT**4 / 8, DT**3 / 3, DT**2 / 2], [DT**3 / 6, DT**2 / 2, DT]]
            )
            kf.x = np.array([[xs[0, i]], [0.0], [0.0]])
            kf.P = np.diag([cfg.noise_std**2, cfg.speed_prior**2, cfg.accel_prior**2])
        else:  # white acceleration of spectral density q
            kf = filterpy.KalmanFilter(dim_x=2, dim_z=1)
            kf.F = np.array([[1, DT], [0, 1]])
            kf.H = np.array([[1.0, 0]])
            kf.Q = cfg.accel_psd * np.array([[DT**3 / 3, DT**2 / 2], [DT**2 / 2, DT]])
            kf.x = np.array([[xs[0, i]], [0.0]])
            kf.P = np.diag([cfg.noise_std**2, cfg.speed_prior**2])
        kf.R = np.array([[cfg.noise_std**2]])
        kfs.append(kf)
    fe.sample(0.0, xs[0])
    for k in range(1, len(xs)):
        fe.sample(k * DT, xs[k])
        fe.tick(k * DT, DT, 40.0)
        for i, kf in enumerate(kfs):
            kf.predict()
            kf.update(np.array([[xs[k, i]]]))
    for i, kf in enumerate(kfs):
        assert fe.position[i] == pytest.approx(kf.x[0, 0], abs=1e-10)
        assert fe.velocity[i] == pytest.approx(kf.x[1, 0], abs=1e-9)


@pytest.mark.parametrize("prediction", ["eq22", "eq22_smooth"])
def test_the_velocity_fed_to_21_is_the_derivative_of_the_goal_used(prediction):
    """Noise-free ramp, no governor: the goal pushed moves at the velocity fed back."""
    fe = TrackerFrontEnd(3, FrontEndConfig(prediction=prediction, goal_accel_max=None, noise_std=1e-7))
    out = feed(fe, ramp(2400, noise=0.0))
    t = np.array([o[0] for o in out])
    g = np.array([o[1] for o in out])
    gd = np.array([o[2] for o in out])
    fd = np.gradient(g, t, axis=0)
    m = (t > 5.0) & (t < 39.0)
    np.testing.assert_allclose(fd[m], gd[m], atol=2e-4)
    if prediction == "eq22":
        k = goal_estimate_gain(20.0, 40.0)
        j = np.argmin(np.abs(t - 20.0))
        np.testing.assert_allclose(
            g[j],
            np.asarray([0.4, 0.0, 0.2]) + t[j] * np.array([0.02, -0.01, 0.0]) + k * np.array([0.02, -0.01, 0.0]),
            atol=2e-4,
        )
    else:  # reaches the target at the deadline already moving with it
        j = np.argmin(np.abs(t - 40.0))
        np.testing.assert_allclose(gd[j - 1], [0.02, -0.01, 0.0], atol=1e-3)


def test_a_1m_jump_is_reacquired_without_a_velocity_from_the_jump():
    fe = TrackerFrontEnd(3, FrontEndConfig(goal_accel_max=None))
    xs = ramp(300)
    xs[150:] += [0.0, 1.0, 0.0]
    accepted = []
    vmax = 0.0
    for k, x in enumerate(xs):
        accepted.append(fe.sample(k * DT, x))
        fe.tick(k * DT, DT, 40.0)
        vmax = max(vmax, float(np.linalg.norm(fe.velocity)))
    ev = fe.events
    assert ev.reacquisitions == 1 and ev.faults.jumps == FrontEndConfig().reacquire_samples
    assert not any(accepted[150 : 150 + FrontEndConfig().reacquire_samples - 1])
    assert vmax < 0.05  # the target moves at 0.022 m/s
    assert fe.position[1] == pytest.approx(xs[-1, 1], abs=0.002)


def test_isolated_outliers_are_rejected_and_do_not_reacquire():
    fe = TrackerFrontEnd(3, FrontEndConfig(goal_accel_max=None))
    xs = ramp(600, seed=1)
    rng = np.random.default_rng(5)
    bad = rng.choice(np.arange(10, 600), 30, replace=False)
    for k in bad:
        xs[k] += rng.normal(0, 0.2, 3)
    feed(fe, xs)
    assert fe.events.reacquisitions == 0 and fe.events.faults.jumps >= 25
    assert np.linalg.norm(fe.velocity - [0.02, -0.01, 0.0]) < 2e-3


def test_bad_samples_never_raise_and_are_counted():
    fe = TrackerFrontEnd(3)
    for k, x in enumerate([[0.4, 0, 0.2], None, [np.nan, 0, 0], "junk", [1e308, 1e308, 0], [0.4, 0, 0.2, 1]]):
        fe.sample(k * DT, x)
        fe.tick(k * DT, DT, 40.0)
    fe.sample(math.nan, [0.4, 0, 0.2])
    f = fe.events.faults
    assert f.missing == 1 and f.nonfinite == 3 and f.bad_time == 1 and f.jumps == 1  # 1e308: finite, a jump
    assert np.all(np.isfinite(fe.goal))


def test_lost_tracker_decays_the_velocity_and_rests_at_the_last_position():
    cfg = FrontEndConfig(goal_accel_max=None)
    fe = TrackerFrontEnd(3, cfg)
    xs = ramp(600)
    feed(fe, xs)
    last_t = 599 * DT
    t = last_t
    while t < last_t + 3.0:
        t += 0.002
        fe.tick(t, 0.002, 40.0)
    assert fe.lost and fe.events.tracker_lost == pytest.approx(last_t + cfg.lost_timeout, abs=0.003)
    assert np.all(fe.goal_velocity == 0.0)
    np.testing.assert_allclose(fe.goal, xs[-1], atol=1e-12)
    # the next sample re-acquires, velocity again from fresh samples only
    fe.sample(t, xs[-1] + 0.3)
    fe.tick(t, 0.002, 40.0)
    assert not fe.lost and fe.events.reacquisitions == 1 and np.all(fe.velocity == 0.0)


def test_governor_bounds_the_goals_acceleration_and_speed_after_a_jump():
    cfg = FrontEndConfig()
    fe = TrackerFrontEnd(3, cfg)
    xs = np.tile([0.4, 0.0, 0.2], (1200, 1))
    xs[300:] += [0.0, 0.8, 0.0]
    dt = 0.002
    ts, gs, vs = [], [], []
    for k in range(int(1200 * DT / dt)):
        t = k * dt
        j = int(t / DT)
        if abs(t - j * DT) < dt / 2:
            fe.sample(j * DT, xs[j])
        fe.tick(t, dt, 40.0)
        if not gs or fe._gcd != vs[-1] or fe._gc != gs[-1]:  # an integration step of the filter
            ts.append(t)
            gs.append(list(fe._gc))
            vs.append(list(fe._gcd))
    t, g, v = np.array(ts), np.array(gs), np.array(vs)
    a = np.diff(v, axis=0) / np.diff(t)[:, None]
    assert np.max(np.linalg.norm(v, axis=1)) <= cfg.goal_speed_max + 1e-9
    assert np.max(np.linalg.norm(a, axis=1)) <= cfg.goal_accel_max * (1 + 1e-6)
    np.testing.assert_allclose(g[-1], xs[-1], atol=1e-4)  # and it gets there


def test_goal_acceleration_gain_closed_form_and_numeric():
    K = 800.0
    assert goal_acceleration_gain(K) == pytest.approx(1 + 2 * math.exp(-2))
    near = goal_acceleration_gain(K, 2 * math.sqrt(K) * (1 + 1e-4))
    assert near == pytest.approx(1 + 2 * math.exp(-2), rel=1e-3)
    assert goal_acceleration_gain(K, 0.5 * math.sqrt(K)) > 1.5  # under-damped: larger gain


def test_dmp_follows_a_governed_goal_within_the_stated_acceleration_bound():
    """The bound of the governor on the DMP itself: a still DMP whose goal jumps 1 m."""
    t = np.linspace(0, 10, 601)
    Y = np.stack([0.5 - 0.02 * t, 0.1 - 0.02 * t, 0.3 - 0.015 * t], 1)
    dmp = Dmp.fit(t, Y, config=DmpConfig(K=800.0, alpha=20.0, goal_estimate="external"))
    fe = TrackerFrontEnd(3, FrontEndConfig(), dmp.config.K, dmp.config.damping)
    dt = 0.002
    fe.sample(0.0, Y[-1])
    fe.tick(0.0, dt, 10.0)
    ex = dmp.start(10.0, goal=fe.goal.copy())
    ref = Reference.zeros(3)
    n = int(20 / dt)
    acc = np.empty(n)
    ex2 = dmp.start(10.0, goal=fe.goal.copy())
    ref2 = Reference.zeros(3)
    for k in range(n):
        tk = k * dt
        j = int(round(tk / DT))
        if abs(tk - j * DT) < dt / 2:
            fe.sample(j * DT, Y[-1] + ([0.0, 1.0, 0.0] if tk >= 12.0 else 0.0))
        if fe.tick(tk, dt, 10.0, ex.tau):
            ex.step(dt, 10.0, fe.goal, fe.goal_velocity, out=ref)
        else:
            ex.step(dt, 10.0, out=ref)
        ex2.step(dt, 10.0, out=ref2)
        acc[k] = np.linalg.norm(ref.xdd - ref2.xdd)
    cfg = FrontEndConfig()
    bound = fe.acceleration_bound
    assert bound == pytest.approx(goal_acceleration_gain(dmp.config.K) * cfg.goal_accel_max + cfg.push_accel)
    assert 0.3 * bound < acc.max() <= bound


def test_config_errors_name_the_argument():
    for kw, name in [
        (dict(estimator="ekf"), "estimator"),
        (dict(feedback="x"), "feedback"),
        (dict(lost_timeout=0.0), "lost_timeout"),
        (dict(reacquire_samples=0), "reacquire_samples"),
        (dict(goal_accel_max=-1.0), "goal_accel_max"),
        (dict(prediction="none2"), "prediction"),
    ]:
        with pytest.raises(ValueError, match=name):
            FrontEndConfig(**kw)
    with pytest.raises(ValueError, match="d must"):
        TrackerFrontEnd(0)


def test_external_goal_estimate_uses_the_goal_as_given():
    t = np.linspace(0, 2, 201)
    Y = np.stack([t / 2, t / 2 + 0.2 * np.sin(np.pi * t)], 1)
    a = Dmp.fit(t, Y)
    b = a.with_config(goal_estimate="external")
    ea, eb = a.start(2.0), b.start(2.0)
    gd = np.array([0.1, 0.0])
    for k in range(50):  # a measurement that moves: (22) is re-evaluated on each new one
        g = np.array([1.1 + 1e-3 * k, 0.9])
        ea.step(0.01, 2.0, g, gd)
        eb.step(0.01, 2.0, g, gd)
    np.testing.assert_array_equal(eb.goal, g)  # used as it is
    assert not np.allclose(ea.goal, g)  # (22) moved it
    with pytest.raises(ValueError, match="K"):
        a.with_config(K=10.0)


def test_clock_faults_neither_freeze_nor_raise():
    fe = TrackerFrontEnd(3, FrontEndConfig(goal_accel_max=None))
    xs = ramp(600)
    for k, x in enumerate(xs):
        t = k * DT
        if k == 60:
            assert not fe.sample(1000.0, x)  # stamped far in the future: rejected
            assert not fe.sample(1e70, x)  # ... without an overflow
        fe.sample(t, x)
        fe.tick(t, DT, 40.0)
    assert fe.events.faults.bad_time == 2 and not fe.lost
    np.testing.assert_allclose(fe.position, xs[-1], atol=1e-3)  # still tracking
    assert np.linalg.norm(fe.velocity - [0.02, -0.01, 0.0]) < 2e-3


def test_a_constant_sensor_latency_is_not_silence():
    fe = TrackerFrontEnd(3, FrontEndConfig(goal_accel_max=None))
    xs = ramp(600)
    for k, x in enumerate(xs):
        t = k * DT
        fe.sample(t - 0.2, x)  # every sample 0.2 s old (> lost_timeout)
        fe.tick(t, DT, 40.0)
    assert fe.events.lost_count == 0 and fe.events.reacquisitions == 0
    assert np.linalg.norm(fe.velocity - [0.02, -0.01, 0.0]) < 2e-3


def test_repeated_outlier_frames_do_not_start_a_track():
    fe = TrackerFrontEnd(3, FrontEndConfig(goal_accel_max=None))
    xs = ramp(300)
    for k, x in enumerate(xs):
        t = k * DT
        if k == 100:
            for _ in range(5):
                fe.sample(t, x + [0.5, 0.0, 0.0])  # the same outlier frame, five times
        fe.sample(t, x)
        fe.tick(t, DT, 40.0)
    assert fe.events.reacquisitions == 0
    np.testing.assert_allclose(fe.position, xs[-1], atol=1e-3)


@pytest.mark.parametrize(
    "deadline, dt", [(math.nan, DT), (math.inf, DT), (0.0, DT), (-1.0, DT), (40.0, math.nan), (40.0, 0.0)]
)
def test_bad_deadline_or_tick_length_holds_the_goal(deadline, dt):
    fe = TrackerFrontEnd(3)
    xs = ramp(120)
    for k, x in enumerate(xs[:60]):
        fe.sample(k * DT, x)
        fe.tick(k * DT, DT, 40.0)
    g = fe.goal.copy()
    for k, x in enumerate(xs[60:], start=60):
        fe.sample(k * DT, x)
        assert fe.tick(k * DT, dt, deadline) is False
    assert np.all(np.isfinite(fe.goal)) and np.array_equal(fe.goal, g)


def test_the_derivative_includes_a_moving_deadline():
    """(22) under a deadline ramp: the velocity fed back is the derivative of the goal used."""
    fe = TrackerFrontEnd(3, FrontEndConfig(prediction="eq22", goal_accel_max=None, noise_std=1e-7))
    dt = 0.002
    xs = ramp(3000, noise=0.0)
    ts, gs, gds = [], [], []
    last = -1
    for k in range(int(40.0 / dt)):
        t = k * dt
        j = int(t / DT + 1e-9)  # samples due by the tick, as the runner polls them
        if j > last:
            fe.sample(j * DT, xs[j])
            last = j
        fe.tick(t, dt, 30.0 + 0.5 * t)  # the deadline moves at 0.5 s/s
        ts.append(t)
        gs.append(fe.goal.copy())
        gds.append(fe.goal_velocity.copy())
    t, g, gd = np.array(ts), np.array(gs), np.array(gds)
    m = (t > 5.0) & (t < 35.0)
    # the goal is held between samples: its rate over one sample period against the velocity fed back
    j = np.nonzero(np.diff(g[:, 0]) != 0.0)[0] + 1
    jm = j[m[j]]
    rate = np.diff(g[jm, 0]) / np.diff(t[jm])
    mid = 0.5 * (gd[jm[1:], 0] + gd[jm[:-1], 0])
    assert np.median(np.abs(rate - mid)) < 2e-5
    # without the dT/dt term the mismatch would be t^2/T^2 dT/dt v, 1-3 mm/s here


def test_a_late_first_sample_is_slewed_to_from_the_seeded_goal():
    """The DMP starts on its demonstration's goal before any valid sample; the governor starts
    there too (seed), so the first estimate 0.3 m away moves the goal within the bound."""
    t = np.linspace(0, 10, 601)
    Y = np.stack([0.5 - 0.02 * t, 0.1 - 0.02 * t, 0.3 - 0.015 * t], 1)
    dmp = Dmp.fit(t, Y, config=DmpConfig(K=800.0, alpha=20.0, goal_estimate="external"))
    fe = TrackerFrontEnd(3, FrontEndConfig(), dmp.config.K, dmp.config.damping)
    dt = 0.002
    goal0 = fe.start((0.0, None), 10.0, dt, dmp.goal_demo)  # a missing first sample
    assert not fe.valid and np.array_equal(goal0, dmp.goal_demo)
    ex, ex2 = dmp.start(10.0, goal=dmp.goal_demo), dmp.start(10.0, goal=dmp.goal_demo)
    ref, ref2 = Reference.zeros(3), Reference.zeros(3)
    acc = []
    for k in range(int(12 / dt)):
        tk = k * dt
        j = int(round(tk / DT))
        if abs(tk - j * DT) < dt / 2:
            fe.sample(j * DT, None if tk < 0.5 else dmp.goal_demo + [0.3, 0.0, 0.0])
        if fe.tick(tk, dt, 10.0, ex.tau):
            ex.step(dt, 10.0, fe.goal, fe.goal_velocity, out=ref)
        else:
            ex.step(dt, 10.0, out=ref)
        ex2.step(dt, 10.0, out=ref2)
        acc.append(np.linalg.norm(ref.xdd - ref2.xdd))
    assert max(acc) <= fe.acceleration_bound
    np.testing.assert_allclose(ex.goal, dmp.goal_demo + [0.3, 0.0, 0.0], atol=1e-3)
    with pytest.raises(ValueError, match="goal"):
        fe.seed([np.nan, 0.0, 0.0])


def test_read_sample_never_raises_on_odd_times_or_dtypes():
    """The gate's reader (what the removed GoalEstimator's tests held): one outcome per input, no exception."""
    from wbc_dmp.tracking import read_sample

    assert read_sample(0.0, [0.0, 0.0, 0.0], 3) == (0.0, [0.0, 0.0, 0.0], None)
    assert read_sample(float("nan"), [0.1, 0.0, 0.0], 3)[2] == "bad_time"
    assert read_sample("x", [0.1, 0.0, 0.0], 3)[2] == "bad_time"
    assert read_sample(0.1, None, 3)[2] == "missing"
    for bad in ("garbage", [1.0, 2.0], np.array([1.0, None, 2.0], dtype=object), [1.5e308] * 3, [np.inf, 0, 0]):
        assert read_sample(0.1, bad, 3)[1:] == (None, "nonfinite"), bad
    assert read_sample(0.2, np.array(["1", "2", "3"]), 3) == (0.2, [1.0, 2.0, 3.0], None)  # numeric strings convert
    assert read_sample(np.float32(0.5), np.array([1, 2, 3], dtype=np.int64), 3) == (0.5, [1.0, 2.0, 3.0], None)


def test_the_dmp_never_imports_the_tracker():
    """(22)'s gain lives in wbc_dmp.dmp.goal so that the DMP's own goal_estimate="eq22" needs no tracker."""
    import re
    from pathlib import Path

    import wbc_dmp.dmp

    up = re.compile(
        r"^\s*(from\s+(wbc_dmp\.tracking|\.\.tracking|\.\.\s+import\s+tracking)|import\s+wbc_dmp\.tracking)", re.M
    )
    bad = [p.name for p in Path(wbc_dmp.dmp.__file__).parent.glob("*.py") if up.search(p.read_text(encoding="utf-8"))]
    assert bad == []
