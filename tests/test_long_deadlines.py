"""Long deadlines are safe: (22)'s prediction horizon is bounded, so a lenient deadline moves the arm
slowly instead of driving it to its limits (the printed horizon grows with the deadline)."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from wbc_dmp.dmp import Dmp, Reference
from wbc_dmp.dmp.goal import PREDICTION_HORIZON, goal_estimate_gain, prediction_gain
from wbc_dmp.robot import load_ur5
from wbc_dmp.sim.experiments import experiment_dmp, make_loop, parse_deadline_profile, run_experiment
from wbc_dmp.sim.runner import ClosedLoop
from wbc_dmp.sim.target import HandTarget, TrackerSensor
from wbc_dmp.tracking import FrontEndConfig, TrackerFrontEnd

H = PREDICTION_HORIZON
TB = FrontEndConfig().smooth_time
T_DEMO = experiment_dmp().duration
LONG = st.floats(math.log(T_DEMO), math.log(1e6)).map(math.exp)  # log-uniform, demonstration's length to 1e6 s


def printed(t, T, reading):
    """(22)'s gain and its partial derivatives as printed (no horizon bound)."""
    r = T - t
    if not r > 0.0 or reading == "none":
        return 0.0, 0.0, 0.0
    w = t / T
    if reading == "eq22":
        return r * w, 1.0 - 2.0 * w, w * w
    e = math.exp(-r / TB)
    h, dh = r * (1.0 - e), 1.0 - e + (r / TB) * e
    return h * w, h / T - dh * w, dh * w - h * w / T


@settings(max_examples=300, deadline=None)
@given(T=st.floats(1e-3, 4 * H), frac=st.floats(0.0, 1.2), reading=st.sampled_from(["eq22", "eq22_smooth", "none"]))
def test_the_bound_leaves_22_as_printed_for_deadlines_up_to_four_horizons(T, frac, reading):
    t = frac * T
    assert prediction_gain(t, T, reading, H, TB) == printed(t, T, reading)  # the same floats
    assert prediction_gain(t, T, reading, math.inf, TB) == printed(t, T, reading)


@settings(max_examples=300, deadline=None)
@given(T=LONG, frac=st.floats(0.0, 1.0), reading=st.sampled_from(["eq22", "eq22_smooth"]))
def test_the_horizon_is_bounded_at_every_deadline_and_its_derivatives_hold(T, frac, reading):
    t = frac * T
    k, k_t, k_T = prediction_gain(t, T, reading, H, TB)
    assert 0.0 <= k <= (H if reading == "eq22" else H + TB) * (1 + 1e-12)
    assert k <= printed(t, T, reading)[0] * (1 + 1e-12) + 1e-12  # never further ahead than printed
    # far from a long deadline it predicts little: k <= 4 H t / T (+ t_b bent)
    assert k <= (4 * H + TB) * t / T * (1 + 1e-9) + 1e-12
    if reading == "eq22_smooth" and 1e-3 < t < T - 1e-3:  # C1: the derivatives are the finite differences

        def k_at(t_, T_):
            return prediction_gain(t_, T_, reading, H, TB)[0]

        e, eT = 1e-6 * max(1.0, t), 1e-6 * T
        fd_t = (k_at(t + e, T) - k_at(t - e, T)) / (2 * e)
        fd_T = (k_at(t, T + eT) - k_at(t, T - eT)) / (2 * eT)
        assert fd_t == pytest.approx(k_t, abs=1e-5 + 1e-6 * max(1.0, t))
        assert fd_T == pytest.approx(k_T, abs=1e-5 + 1e-6 * max(1.0, t))


def test_the_printed_horizon_grows_with_the_deadline():
    """What went wrong: at T = 1000 s, 40 s into the run, (22) as printed looks ~39 s ahead."""
    assert goal_estimate_gain(40.0, 1000.0, math.inf) == pytest.approx(38.4)
    assert goal_estimate_gain(40.0, 1000.0) == pytest.approx(4 * H * 40.0 / 1000.0)  # 2 s
    assert goal_estimate_gain(500.0, 1000.0) == H
    assert goal_estimate_gain(20.0, 40.0) == goal_estimate_gain(20.0, 40.0, math.inf) == 10.0
    for bad in (0.0, -1.0, math.nan, True, "12"):
        with pytest.raises(ValueError, match="prediction_horizon"):
            FrontEndConfig(prediction_horizon=bad)
        with pytest.raises(ValueError, match="prediction_horizon"):
            experiment_dmp().with_config(prediction_horizon=bad)


def _open_loop(T, estimator, horizon, seed, t_end=43.0, dt=1 / 125.0):
    """The experiments' DMP driven by a hand-moved target through the 60 Hz sensor, no robot.
    ``estimator``: "frontend" (the default front-end), "paper" (its printed pairing) or "dmp" (the
    DMP's own (22), ``goal_estimate="eq22"``, fed the front-end's plain estimate). Returns
    (max |goal - target| (m), the largest of the target's speed and the speed the estimator reported (m/s): a
    lagging estimate, such as the printed pairing's 1 Hz low-pass, can report more than the target has))."""
    base = experiment_dmp()
    tgt = HandTarget(base.goal_demo, extent=(0.3, 1.0, 0.3), seed=seed, speed_max=0.02)
    sensor = TrackerSensor(tgt, 60.0, noise_std=0.00025, seed=seed)
    if estimator == "dmp":
        cfg = FrontEndConfig(feedback="measured", prediction="none", goal_accel_max=None)
        dmp = base.with_config(goal_estimate="eq22", prediction_horizon=horizon)
    else:
        cfg = (FrontEndConfig.paper if estimator == "paper" else FrontEndConfig)(prediction_horizon=horizon)
        dmp = base.with_config(goal_estimate="external")
    fe = TrackerFrontEnd(3, cfg, dmp.config.K, dmp.config.damping)
    ex = dmp.start(T, goal=fe.start(sensor.poll(0.0), T, dt, dmp.goal_demo))
    ref = Reference.zeros(3)
    n = int(t_end / dt)
    goal = np.empty((n, 3))
    v_est = 0.0  # the largest velocity the estimator reported (m/s): what (22) multiplies by its horizon
    for k in range(n):
        t = k * dt
        while (smp := sensor.poll(t)) is not None:
            fe.sample(*smp)
        if fe.tick(t, dt, T, ex.tau):
            ex.step(dt, T, fe.goal, fe.feed_velocity, ref)
        else:
            ex.step(dt, T, None, None, ref)
        goal[k] = ex.goal
        v_est = max(v_est, float(np.linalg.norm(fe.velocity)))
    ts = (np.arange(n) + 1) * dt
    x = tgt.positions(ts)
    speed = np.linalg.norm(np.gradient(x, ts, axis=0), axis=1).max()
    return float(np.linalg.norm(goal - x, axis=1).max()), max(float(speed), v_est)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(T=LONG, estimator=st.sampled_from(["frontend", "paper", "dmp"]), seed=st.integers(0, 9))
def test_the_goal_never_leads_the_target_by_more_than_the_horizon(T, estimator, seed):
    """Both estimators, deadlines from the demonstration's length to 1e6 s: the goal the DMP uses
    stays within (H + t_b) times the target's (or its estimate's) speed of the target (plus 2 cm for the estimate's
    lag and the governor)."""
    lead, speed = _open_loop(T, estimator, H, seed)
    assert lead <= (H + TB) * speed + 0.02, (lead, speed)


@pytest.mark.parametrize("estimator", ["frontend", "paper", "dmp"])
def test_the_printed_horizon_breaks_that_bound(estimator):
    """The same check fails with (22) as printed (so the property above could fail)."""
    lead, speed = _open_loop(1000.0, estimator, math.inf, 0)
    assert lead > 2 * ((H + TB) * speed + 0.02), (lead, speed)


def _fractions(log):
    """(max |tool - reference| (m), max |tau| / tau_max, max |v| / v_max) of a closed-loop run."""
    err = float(np.linalg.norm(log.tool - log.ref_x, axis=1).max())
    model = load_ur5().model
    return (
        err,
        float(np.max(np.abs(log.tau) / model.effortLimit)),
        float(np.max(np.abs(log.v) / model.velocityLimit)),
    )


@pytest.mark.slow
@pytest.mark.parametrize("deadline", ["0:1000", "0:1e4", "0:1e9"])
def test_run_e3_with_a_long_deadline_moves_slowly_and_safely(deadline):
    """``wbc-dmp run E-3 --deadline 0:1000`` (and 1e4, 1e9): the tool within 1 cm of its reference,
    torques and joint speeds below half the URDF's limits (they reached 0.90 with (22) as printed)."""
    log = run_experiment("E-3", 125.0, 0, deadline=parse_deadline_profile(deadline))
    err, torque, speed = _fractions(log)
    assert err < 0.01 and torque < 0.5 and speed < 0.5, (err, torque, speed)
    assert np.linalg.norm(log.ref_xd, axis=1).max() < 0.1  # slowly: the DMP hardly moves, the goal drifts


LAWS = {
    "polynomial": {},
    "polynomial_every_step": dict(tau_update="every_step"),
    "constant": dict(law="constant"),
    "adaptive": dict(system="exponential", alpha=4.0, law="adaptive"),
    "exponential_exact": dict(system="exponential", alpha=4.0, law="exponential_exact"),
}


@pytest.mark.slow
@pytest.mark.parametrize("law", sorted(LAWS))
@settings(max_examples=2, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(T=LONG, seed=st.integers(0, 9))
def test_closed_loop_is_safe_at_every_deadline_and_law(law, T, seed):
    """E-3's closed loop (43 s, 125 Hz) at a constant deadline from the demonstration's length to 1e6 s,
    each deadline law: within 1 cm of the reference, below half the limits."""
    base = experiment_dmp()
    dmp = Dmp.fit(base.t_demo, base.y_demo, config=replace(base.config, **LAWS[law]))
    parts = make_loop(125.0, seed)
    loop = ClosedLoop(parts.robot, dmp, parts.ctrl, parts.sensor, parts.plant, FrontEndConfig())
    err, torque, speed = _fractions(loop.run(lambda t: T, 43.0))
    assert err < 0.01 and torque < 0.5 and speed < 0.5, (T, law, err, torque, speed)
