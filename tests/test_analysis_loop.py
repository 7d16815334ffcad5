"""The per-axis Cartesian PID + feedforward loop after inverse dynamics (wbc_dmp.analysis.loop)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

import control as ct
from wbc_dmp.analysis.loop import (
    DEFAULT_GAINS,
    DEFAULT_RATES_HZ,
    PIDGains,
    analyse_loop,
    analyse_rates,
    bandwidth,
    loop_transfer,
    plot_bode_nyquist,
    plot_pole_map,
    plot_V,
)
from wbc_dmp.analysis.responses import compare_step, reference_bandwidth, step_metrics

RATES = DEFAULT_RATES_HZ  # 60, 125, 500 Hz


@pytest.fixture(scope="module")
def default_rates():
    return analyse_rates(DEFAULT_GAINS, RATES)


def simulate_sampled_loop(gains, dt, n, a_ref=None, x_ref_step=None, delay=1):
    """Independent time-stepping of the sampled loop: exact ZOH double integrator, PID on
    the sampled [x, xdot], command applied ``delay`` periods later.

    Either ``a_ref`` (n,) drives a ZOH double-integrator reference (x_r, xdot_r, feedforward
    a_r), or ``x_ref_step`` gives a set-point step (xdot_r = a_r = 0).  Returns x_r, x (n,).
    """
    x = xd = 0.0
    xr = xrd = 0.0
    I = 0.0
    queue = [0.0] * delay
    X, XR = np.zeros(n), np.zeros(n)
    for k in range(n):
        X[k], XR[k] = x, xr
        if a_ref is not None:
            ar, r, rd = a_ref[k], xr, xrd
        else:
            ar, r, rd = 0.0, x_ref_step, 0.0
        e = r - x
        I += dt * e
        u = ar + gains.Kp * e + gains.Kd * (rd - xd) + gains.Ki * I
        queue.append(u)
        ua = queue.pop(0)
        x, xd = x + dt * xd + 0.5 * dt**2 * ua, xd + dt * ua
        if a_ref is not None:
            xr, xrd = xr + dt * xrd + 0.5 * dt**2 * ar, xrd + dt * ar
    return XR, X


# ------------------------------------------------------------------ continuous loop
def test_continuous_defaults_analytic():
    a = analyse_loop(DEFAULT_GAINS, None)
    assert a.holds, a.reason
    np.testing.assert_allclose(np.sort(a.poles.real), [-20.0, -20.0], atol=1e-5)  # (s + 20)^2
    Kp, Kd = DEFAULT_GAINS.Kp, DEFAULT_GAINS.Kd
    # |L(jw)| = 1  <=>  w^4 = Kd^2 w^2 + Kp^2
    wgc = np.sqrt((Kd**2 + np.sqrt(Kd**4 + 4 * Kp**2)) / 2)
    assert a.w_gain_cross == pytest.approx(wgc, rel=1e-6)
    assert a.phase_margin_deg == pytest.approx(np.degrees(np.arctan2(Kd * wgc, Kp)), rel=1e-6)
    assert a.gain_margin == np.inf
    # with feedforward the continuous closed loop is exactly 1 (perfect tracking)
    w = np.logspace(-1, 3, 7)
    np.testing.assert_allclose(np.abs(np.squeeze(a.T_ff(1j * w))), 1.0)
    # set-point step: Kp/(s + 20)^2, rise time of 1 - (1 + w t) e^{-w t}, no overshoot
    f = lambda t, lev: 1 - (1 + 20 * t) * np.exp(-20 * t) - lev
    tr = brentq(f, 1e-6, 1, args=(0.9,)) - brentq(f, 1e-6, 1, args=(0.1,))
    assert a.rise_time == pytest.approx(tr, rel=2e-3)
    assert a.overshoot == pytest.approx(0.0, abs=1e-6)
    # -3 dB of T_fb = (Kd s + Kp)/(s^2 + Kd s + Kp)
    lev2 = 10 ** (-3 / 10)  # -3 dB exactly (control.bandwidth's definition), not 1/2
    mag2 = lambda w: (Kp**2 + (Kd * w) ** 2) / ((Kp - w**2) ** 2 + (Kd * w) ** 2) - lev2
    assert a.bandwidth_fb == pytest.approx(brentq(mag2, 1.0, 1e3), rel=1e-4)
    assert a.bandwidth_fb == pytest.approx(ct.bandwidth(a.T_fb), rel=1e-9)


def test_unstable_continuous_gains_reported():
    a = analyse_loop(PIDGains(Kp=400.0, Kd=-5.0), None)
    assert not a.stable and not a.holds and a.max_real > 0 and "unstable" in a.reason
    # an integrator too strong for PD (Routh: Ki < Kp Kd)
    b = analyse_loop(PIDGains(Kp=400.0, Kd=40.0, Ki=20000.0), None)
    assert not b.holds and b.max_real > 0
    c = analyse_loop(PIDGains(Kp=400.0, Kd=40.0, Ki=500.0), None)
    assert c.holds and 0 < c.gain_margin_lower < 1  # conditionally stable: gain reduction limit


# ------------------------------------------------------------------ discrete loops
@pytest.mark.parametrize("rate", RATES)
def test_default_gains_stable_at_all_rates(default_rates, rate):
    a = default_rates[f"{rate:g} Hz"]
    assert a.stable and a.holds, a.reason
    assert a.max_abs_z < 1.0
    assert a.gain_margin > 1.0 and a.phase_margin_deg > 0.0
    assert len(a.poles) == 3  # 2 plant + 1 delay


@pytest.mark.parametrize("rate", RATES)
def test_discrete_poles_match_hand_built_closed_loop(default_rates, rate):
    a = default_rates[f"{rate:g} Hz"]
    T = 1.0 / rate
    Kp, Kd = DEFAULT_GAINS.Kp, DEFAULT_GAINS.Kd
    # state [x, xdot, u_prev]; u_k = -(Kp x_k + Kd xdot_k) applied at k + 1
    Acl = np.array([[1.0, T, T**2 / 2], [0.0, 1.0, T], [-Kp, -Kd, 0.0]])
    np.testing.assert_allclose(np.sort_complex(a.poles), np.sort_complex(np.linalg.eigvals(Acl)), atol=1e-9)
    # exact polynomials of L equal the control.sample_system interconnection
    Lss = ct.ss2tf(loop_transfer(DEFAULT_GAINS, T, 1))
    z = np.exp(1j * np.array([1.0, 10.0, 50.0]) * T)
    np.testing.assert_allclose(np.squeeze(a.L(z)), np.squeeze(Lss(z)), rtol=1e-9)


@pytest.mark.parametrize("rate", RATES)
def test_margins_match_own_frequency_sweep(default_rates, rate):
    """python-control's discrete margins (history: issue #523) against a dense sweep."""
    a = default_rates[f"{rate:g} Hz"]
    T = 1.0 / rate
    w = np.linspace(0.5, np.pi / T * 0.999, 400001)
    H = np.squeeze(a.L(np.exp(1j * w * T)))
    mag, ph = np.abs(H), np.unwrap(np.angle(H))
    i = np.nonzero(np.diff(np.sign(mag - 1.0)))[0][0]
    pm = 180.0 + np.degrees(ph[i])
    assert a.phase_margin_deg == pytest.approx(pm, abs=0.01)
    j = np.nonzero(np.diff(np.sign(ph + np.pi)))[0]
    j = j[w[j] > 1.0][0]
    assert a.gain_margin == pytest.approx(1.0 / mag[j], rel=1e-3)
    # the gain margin is where the closed loop loses stability
    gm = a.gain_margin
    for k, stable in ((0.99, True), (1.01, False)):
        g = PIDGains(Kp=k * gm * DEFAULT_GAINS.Kp, Kd=k * gm * DEFAULT_GAINS.Kd)
        assert analyse_loop(g, T).stable is stable


def test_aggressive_gains_unstable_at_60hz_but_not_at_500hz():
    hot = PIDGains(Kp=2500.0, Kd=100.0)  # critically damped at 50 rad/s, fine in continuous time
    assert analyse_loop(hot, None).holds
    a60 = analyse_loop(hot, 1 / 60)
    assert not a60.stable and not a60.holds
    assert a60.max_abs_z > 1.0 and "unstable" in a60.reason and "max |z|" in a60.reason
    a500 = analyse_loop(hot, 1 / 500)
    assert a500.holds and a500.max_abs_z < 1.0
    # the same loop without the computational delay is stable at 60 Hz: the delay is the culprit
    assert analyse_loop(hot, 1 / 60, delay_steps=0).stable


def test_margins_shrink_with_rate(default_rates):
    pms = [default_rates[f"{r:g} Hz"].phase_margin_deg for r in RATES]
    gms = [default_rates[f"{r:g} Hz"].gain_margin for r in RATES]
    pmc = default_rates["continuous"].phase_margin_deg
    assert pms[0] < pms[1] < pms[2] < pmc
    assert gms[0] < gms[1] < gms[2]
    # phase lost at crossover ~ w_gc (T + T/2) (one period of delay + half a period of ZOH)
    a = default_rates["60 Hz"]
    T = 1 / 60
    assert pmc - a.phase_margin_deg == pytest.approx(np.degrees(1.5 * a.w_gain_cross * T), rel=0.05)


@pytest.mark.parametrize("rate", RATES)
def test_step_model_matches_independent_simulation(default_rates, rate):
    a = default_rates[f"{rate:g} Hz"]
    T = 1.0 / rate
    n = int(round(3.0 / T))  # settled (the 60 Hz loop rings), so normalising by y[-1] is exact
    _, x = simulate_sampled_loop(DEFAULT_GAINS, T, n, x_ref_step=1.0)
    y = np.squeeze(ct.step_response(a.T_step, np.arange(n) * T).outputs)
    np.testing.assert_allclose(x, y, atol=1e-10)
    cmp = compare_step(np.arange(n) * T, x, a, rel_tol=1e-6, overshoot_atol=1e-6)
    assert cmp.holds, cmp.reason


def test_feedforward_model_matches_independent_simulation():
    """T_ff,d = (z^-1 + L)/(1 + L) for a ZOH double-integrator reference (a DMP sampled at Ts)."""
    T = 1 / 60
    a = analyse_loop(DEFAULT_GAINS, T)
    n = 300
    rng = np.random.default_rng(0)
    a_ref = np.convolve(rng.normal(0, 5, n), np.ones(15) / 15, "same")
    xr, x = simulate_sampled_loop(DEFAULT_GAINS, T, n, a_ref=a_ref)
    y = np.squeeze(ct.forced_response(a.T_ff, np.arange(n) * T, xr).outputs)
    np.testing.assert_allclose(x, y, atol=1e-9 * max(1.0, np.abs(xr).max()))
    # with feedforward the error is ~ one period of lag, far below the feedback-only error
    y_fb = np.squeeze(ct.forced_response(a.T_fb, np.arange(n) * T, xr).outputs)
    assert np.abs(xr - x).max() < 0.5 * np.abs(xr - y_fb).max()
    # no delay -> exact tracking
    xr0, x0 = simulate_sampled_loop(DEFAULT_GAINS, T, n, a_ref=a_ref, delay=0)
    np.testing.assert_allclose(x0, xr0, atol=1e-12)
    assert np.allclose(
        np.squeeze(analyse_loop(DEFAULT_GAINS, T, delay_steps=0).T_ff(np.exp(1j * np.array([1.0, 30.0]) * T))), 1.0
    )


def test_discrete_bandwidth_against_grid(default_rates):
    for r in RATES:
        a = default_rates[f"{r:g} Hz"]
        T = 1 / r
        w = np.linspace(1e-3, np.pi / T, 200001)
        m = np.abs(np.squeeze(a.T_fb(np.exp(1j * w * T))))
        w3 = w[np.nonzero(m < 10 ** (-3 / 20))[0][0]]
        assert bandwidth(a.T_fb) == pytest.approx(w3, abs=2 * (w[1] - w[0]))
        assert a.bandwidth_fb == pytest.approx(w3, abs=2 * (w[1] - w[0]))
    cont = default_rates["continuous"].bandwidth_fb
    assert default_rates["500 Hz"].bandwidth_fb == pytest.approx(cont, rel=0.2)


# ------------------------------------------------------------------ reference bandwidth, steps
def test_reference_bandwidth():
    t = np.arange(0, 10, 1 / 500)
    assert reference_bandwidth(t, np.sin(2 * np.pi * 2.0 * t), detrend="none").freq_hz == pytest.approx(2.0)
    x = np.sin(2 * np.pi * 1.0 * t) + 0.05 * np.sin(2 * np.pi * 5.0 * t)  # 0.25 % energy at 5 Hz
    assert reference_bandwidth(t, x, 0.99, "none").freq_hz == pytest.approx(1.0)
    assert reference_bandwidth(t, x, 0.999, "none").freq_hz == pytest.approx(5.0)
    X2 = np.stack([x, np.sin(2 * np.pi * 3.0 * t)], axis=1)
    assert reference_bandwidth(t, X2, 0.99, "none").freq_hz == pytest.approx(3.0)
    # a 2 s minimum-jerk reach: 99 % of its (line-detrended) energy below 0.5 Hz, far inside the
    # 10 %-tracking bandwidth of the 60 Hz loop
    t2 = np.arange(0, 2.0 + 1e-9, 1 / 500)
    u = t2 / 2
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    rb = reference_bandwidth(t2, mj)
    assert rb.freq_hz <= 0.51
    a60 = analyse_loop(DEFAULT_GAINS, 1 / 60)
    assert rb.omega < a60.tracking_bandwidth / 4 and rb.omega < a60.bandwidth_fb / 20
    with pytest.raises(ValueError):
        reference_bandwidth(np.array([0, 1, 3, 4.0]), np.zeros(4))


def test_compare_step_detects_mismatch(default_rates):
    cont = default_rates["continuous"]
    T = 1 / 500
    n = 500
    t = np.arange(n) * T
    # measured: a 0.1 m step from 0.3 m, sampled 500 Hz loop -> matches the continuous model to 5 %
    _, x = simulate_sampled_loop(DEFAULT_GAINS, T, n, x_ref_step=1.0)
    ok = compare_step(t, 0.3 + 0.1 * x, cont, rel_tol=0.05)
    assert ok.holds, ok.reason
    assert step_metrics(t, 0.3 + 0.1 * x)["RiseTime"] == pytest.approx(cont.rise_time, rel=0.05)
    # a loop with a quarter of the stiffness is too slow
    _, xs = simulate_sampled_loop(PIDGains(100.0, 20.0), T, 1500, x_ref_step=1.0)
    bad = compare_step(np.arange(1500) * T, xs, cont, rel_tol=0.05)
    assert not bad.holds and "rise time" in bad.reason
    # the 60 Hz loop rings: compared with the continuous model at 5 % it fails
    a60 = default_rates["60 Hz"]
    _, x60 = simulate_sampled_loop(DEFAULT_GAINS, 1 / 60, 180, x_ref_step=1.0)
    assert not compare_step(np.arange(180) / 60, x60, cont, rel_tol=0.05).holds
    assert compare_step(np.arange(180) / 60, x60, a60.step_info, rel_tol=1e-6).holds


# ------------------------------------------------------------------ figures
def test_figures_written(tmp_path, default_rates):
    from matplotlib.figure import Figure

    from wbc_dmp.analysis.stability import check_lyapunov_decay, rollout_linear_dmp

    f1 = plot_bode_nyquist(default_rates, tmp_path / "bode.png")
    f2 = plot_pole_map(default_rates, tmp_path / "poles.png")
    K, D = 1000.0, 2 * np.sqrt(1000.0)
    r = rollout_linear_dmp(6.0, 0.01, K, D, [0.0], [1.0], tau=2.0)
    dc = check_lyapunov_decay(r.t, r.s, r.tau, r.x, r.v, r.goal, K, D)
    f3 = plot_V(r.t, dc, path=tmp_path / "V.png")
    for f, name in ((f1, "bode"), (f2, "poles"), (f3, "V")):
        assert isinstance(f, Figure)
        p = tmp_path / f"{name}.png"
        assert p.exists() and p.stat().st_size > 5000
