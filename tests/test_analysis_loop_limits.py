"""The tracking loop under active limits and the paper's position-servo loop (wbc_dmp.analysis.loop_limits)."""

from __future__ import annotations

import numpy as np
import pytest

import control as ct
from wbc_dmp.analysis.loop import PIDGains, analyse_loop
from wbc_dmp.analysis.loop_limits import (
    compare_under_limits,
    design_servo_gain,
    servo_loop,
    simulate_linear_loop,
)


def test_linear_loop_simulation_matches_python_control_step():
    """simulate_linear_loop (set-point step, no delay) against control.step_response of analyse_loop's T_step."""
    g, dt = PIDGains(225.0, 30.0, 150.0), 1 / 125
    n = 400
    ref = np.zeros((n, 3))
    ref[:, 0] = 1.0
    x, _ = simulate_linear_loop(g, dt, ref, np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(3), np.zeros(3))
    a = analyse_loop(g, dt=dt, delay_steps=0)
    y = np.squeeze(ct.step_response(a.T_step, np.arange(n) * dt).outputs)
    np.testing.assert_allclose(x[:, 0], y, atol=1e-12)
    assert np.all(x[:, 1:] == 0.0)


def _independent_servo_L(rate, T, Kp, Ki, d=1):
    Ts = 1.0 / rate
    P = ct.sample_system(ct.tf([1.0], [T, 1.0]), Ts, "zoh")
    C = ct.tf([Kp + Ki * Ts, -Kp], [1.0, -1.0], Ts)
    return ct.tf([1.0], [1.0] + [0.0] * d, Ts) * C * P


@pytest.mark.parametrize("T", [0.01, 0.02, 0.05])
def test_servo_loop_margins_match_an_independent_model(T):
    r = servo_loop(60.0, T, Kp=0.4, Ki=20.0)
    gm, pm, _, wpc, wgc, _ = ct.stability_margins(_independent_servo_L(60.0, T, 0.4, 20.0), returnall=False)
    assert r.stable
    assert r.gain_margin == pytest.approx(gm, rel=1e-6)
    assert r.phase_margin_deg == pytest.approx(pm, rel=1e-6)
    assert r.w_gain_cross == pytest.approx(wgc, rel=1e-6)


def test_servo_designs_meet_their_criteria():
    pm45 = design_servo_gain(60.0, 0.02, pm_target=45.0)
    assert pm45.phase_margin_deg == pytest.approx(45.0, abs=0.01)
    assert pm45.Kp == pytest.approx(pm45.Ki * 0.02)  # PI zero on the servo pole
    wc = design_servo_gain(60.0, 0.02, w_crossover=20.0)
    assert wc.w_gain_cross == pytest.approx(20.0, rel=1e-3)
    # an instantaneous servo sampled with a hold is one sample late: with the tick of delay and the
    # rectangle integrator, L = Ki Ts / (z (z - 1)), PM = 90 deg - 1.5 w_c Ts
    pole_free = servo_loop(60.0, 1e-6, 0.0, wc.Ki)
    assert pole_free.phase_margin_deg == pytest.approx(90.0 - np.degrees(1.5 * pole_free.w_gain_cross / 60.0), abs=0.1)
    # Kp = Ki T_s puts the PI zero at T_s/(T_s + Ts), a little nearer z = 1 than the sampled pole exp(-Ts/T_s):
    # a little phase lead over the pole-free loop
    assert np.degrees(1.5 * 20.0 / 60.0) > 90.0 - wc.phase_margin_deg > 0.0
    # a proportional outer gain on a unit-DC-gain servo never crosses 0 dB below Kp = 1
    assert servo_loop(60.0, 0.02, Kp=0.9).phase_margin_deg == np.inf
    # the same gains on a slower servo lose phase margin
    assert servo_loop(60.0, 0.1, wc.Kp, wc.Ki).phase_margin_deg < wc.phase_margin_deg - 10
    for kw, word in (
        (dict(T_servo=0.0), "T_servo"),
        (dict(rate_hz=-1.0), "rate_hz"),
        (dict(Kp=-1.0), "Kp"),
        (dict(delay_steps=1.5), "delay_steps"),
    ):
        with pytest.raises(ValueError, match=word):
            servo_loop(**kw)
    with pytest.raises(ValueError, match="w_crossover"):
        design_servo_gain(60.0, 0.02, w_crossover=1e4)


@pytest.fixture(scope="module")
def stress():
    from wbc_dmp.robot import load_ur5
    from wbc_dmp.sim.experiments import controller_config, run_experiment

    log = run_experiment("stress", rate_hz=125.0, deadline_policy="strict")
    return compare_under_limits(log, load_ur5(), controller_config(125.0).pid), log


def test_stress_run_leaves_the_linear_model_while_limited(stress):
    lim, log = stress
    assert lim.n_active > 0 and lim.t_active[0] >= 15.0 - 1e-9  # the deadline cut at t = 15 s
    lo, hi = lim.k_eff_free
    # the method sees k ~ 1 where the model holds; with the orientation task on (weight 10, the
    # shipped controllers) the position loop's effective gain on free ticks is 1.00-1.09 measured
    assert 0.95 < lo <= hi < 1.15
    k = lim.k_eff[lim.active]
    assert np.nanmin(k) < lo  # ... and not while a limit is active
    assert lim.k_eff_active_min < 0.1 and lim.bandwidth_effective < lim.bandwidth_nominal
    # the robot leaves the path while limited; the linear loop, fed the same reference (and the tick's mean
    # acceleration as feedforward, wbc_dmp.sim.runner), stays far nearer it: measured 239 mm against 24 mm
    assert lim.err_sim_active > 0.05 and lim.err_model_active < 0.5 * lim.err_sim_active
    k_rel = int(np.searchsorted(log.t, lim.t_release - 1e-9))
    assert lim.err_restart_diff_max < 0.1 * lim.err_sim[k_rel]  # recovery: linear again
    assert lim.err_plateau == pytest.approx(lim.plateau_predicted, rel=0.2)
    assert lim.tail_rate_measured > 0 and lim.tail_rate_model > 0


def test_quiet_run_has_no_active_limit():
    from wbc_dmp.robot import load_ur5
    from wbc_dmp.sim.experiments import controller_config, experiments, make_loop

    e = experiments()["E-3"]
    log = make_loop(125.0).run(e.deadline, 2.0)
    lim = compare_under_limits(log, load_ur5(), controller_config(125.0).pid)
    assert lim.n_active == 0 and not lim.active.any() and np.isnan(lim.k_eff_active_median)
    with pytest.raises(ValueError, match="log"):
        compare_under_limits(type(log).empty(3), load_ur5(), controller_config(125.0).pid)


@pytest.mark.parametrize("delay_steps", [0, 1])
def test_servo_gain_margin_is_the_stability_boundary(delay_steps):
    """Scaling the outer gains by 0.99 / 1.01 x the reported gain margin leaves the loop stable / unstable
    (with no computational delay the phase crossover sits exactly at the Nyquist frequency)."""
    r = servo_loop(60.0, 0.02, 0.385, 19.26, delay_steps=delay_steps)
    assert np.isfinite(r.gain_margin) and r.gain_margin > 1
    for k, stable in ((0.99, True), (1.01, False)):
        q = servo_loop(60.0, 0.02, k * r.gain_margin * 0.385, k * r.gain_margin * 19.26, delay_steps=delay_steps)
        assert q.stable is stable
