"""Claims of paper section III-C / eq (21), checked numerically (wbc_dmp.analysis.stability)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import control as ct
from wbc_dmp.analysis.stability import (
    check_contraction,
    check_lyapunov,
    check_lyapunov_decay,
    check_phase,
    check_tau,
    check_trajectory,
    goal_speed_limit,
    moving_goal_error_model,
    paper_P,
    phase_jacobian,
    rollout_linear_dmp,
    steady_state_tracking_error,
    system_matrix,
)

K_SIM, K_UR5 = 1000.0, 800.0


def D_of(K):
    return 2.0 * np.sqrt(K)


# ------------------------------------------------------------------ 1. the paper's P
@pytest.mark.parametrize("K", [K_SIM, K_UR5])
@pytest.mark.parametrize("tau_s", [0.05, 1.0, 2.0, 40.0])
def test_paper_P_solves_lyapunov_equation(K, tau_s):
    """Finding: the printed P is the exact solution of P A + A^T P = -I/tau_s (not only a bound)."""
    D = D_of(K)
    r = check_lyapunov(K, D, tau_s)
    assert r.holds, r.reason
    assert r.rel_residual < 1e-12
    A = system_matrix(K, D, tau_s)
    X = ct.lyap(A.T, np.eye(2) / tau_s)  # python-control: lyap(M, Q) solves M X + X M^T + Q = 0
    np.testing.assert_allclose(r.P_lyap, X)
    np.testing.assert_allclose(paper_P(K, D), X, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(X @ A + A.T @ X, -np.eye(2) / tau_s, atol=1e-12 / tau_s)
    np.testing.assert_allclose(r.Q_paper, np.eye(2) / tau_s, rtol=1e-10, atol=1e-12 / tau_s)
    assert r.P_paper_pos_def and r.Q_paper_pos_def
    # guaranteed decay rate of V: lambda_min(Q)/lambda_max(P) = 1/(tau lambda_max(P))
    assert r.decay_rate == pytest.approx(1.0 / (tau_s * np.linalg.eigvalsh(r.P_paper).max()))


def test_paper_P_numbers_K1000():
    P = paper_P(1000.0, D_of(1000.0))
    np.testing.assert_allclose(P, [[7.945222620, 5e-4], [5e-4, 7.913599840e-3]], rtol=1e-8)
    assert P[0, 1] == P[1, 0]


def test_lyap_sign_convention_matters():
    """lyap(A, Q) (without the transpose) solves A X + X A^T = -Q, a different equation."""
    K, D, tau = K_SIM, D_of(K_SIM), 2.0
    A = system_matrix(K, D, tau)
    Q = np.eye(2) / tau
    X_wrong = ct.lyap(A, Q)
    assert np.linalg.norm(X_wrong @ A + A.T @ X_wrong + Q) > 1e-2
    assert np.linalg.norm(X_wrong - paper_P(K, D)) / np.linalg.norm(paper_P(K, D)) > 0.1


@settings(max_examples=60, deadline=None)
@given(K=st.floats(1.0, 1e4), D=st.floats(0.1, 500.0), tau=st.floats(0.01, 100.0))
def test_paper_P_exact_for_all_positive_gains(K, D, tau):
    r = check_lyapunov(K, D, tau)
    assert r.holds, r.reason
    assert r.rel_residual < 1e-9


@pytest.mark.parametrize(
    "K, D, tau, word",
    [
        (-100.0, 20.0, 1.0, "not positive definite"),
        (100.0, -20.0, 1.0, "not Hurwitz"),
        (100.0, 20.0, -1.0, "no Lyapunov function"),
    ],
)
def test_lyapunov_check_fails_for_unstable_cases(K, D, tau, word):
    r = check_lyapunov(K, D, tau)
    assert not r.holds
    assert word in r.reason


# ------------------------------------------------------------------ 2. trajectory checks
@pytest.fixture(scope="module")
def nominal():
    K, D = K_SIM, D_of(K_SIM)
    r = rollout_linear_dmp(8.0, 0.01, K, D, [0.0, 0.0], [1.0, 1.0], tau=2.0, alpha=4.0)
    return K, D, r


def test_nominal_rollout_passes_all_checks(nominal):
    K, D, r = nominal
    rep = check_trajectory(r.t, r.s, r.tau, r.x, r.v, r.goal, K, D)
    assert rep.holds, rep.reason
    assert rep.tau.tau_min == rep.tau.tau_max == 2.0
    # s = exp(-alpha t / tau) reaches 1e-3 at t = tau ln(1000)/alpha
    assert rep.decay.t_start == pytest.approx(2.0 * np.log(1e3) / 4.0, abs=0.011)
    # largest eigenvalue of sym(Theta J Theta^-1) = -1 / (2 tau lambda_max(P))
    lam = -1.0 / (2 * 2.0 * np.linalg.eigvalsh(paper_P(K, D)).max())
    assert rep.contraction.max_eig == pytest.approx(lam, rel=1e-9)
    assert rep.decay.V_final_ratio < 1e-6
    np.testing.assert_allclose(r.x[-1], [1.0, 1.0], atol=1e-5)
    np.testing.assert_allclose(r.s, np.exp(-4.0 * r.t / 2.0), rtol=1e-6)


def test_slowly_varying_tau_passes():
    K, D = K_SIM, D_of(K_SIM)
    tau = lambda t: 2.0 + 0.5 * np.sin(0.5 * t)
    r = rollout_linear_dmp(10.0, 0.01, K, D, [0.0, 0.0, 0.0], [1.0, -0.5, 0.2], tau=tau)
    rep = check_trajectory(r.t, r.s, r.tau, r.x, r.v, r.goal, K, D)
    assert rep.holds, rep.reason
    assert rep.tau.tau_min == pytest.approx(1.5, abs=1e-3)
    assert rep.tau.tau_max == pytest.approx(2.5, abs=1e-3)


def test_non_monotone_phase_is_reported(nominal):
    K, D, r = nominal
    s = r.s.copy()
    s[300] = s[290]  # a bump upwards
    res = check_phase(r.t, s)
    assert not res.holds and res.first_violation == 300
    assert "increases" in res.reason
    s2 = r.s.copy()
    s2[0] = 1.2
    res2 = check_phase(r.t, s2)
    assert not res2.holds and "leaves [0, 1]" in res2.reason
    assert not check_trajectory(r.t, s, r.tau, r.x, r.v, r.goal, K, D).holds


def test_negative_tau_is_reported_by_every_checker():
    """tau turns negative at t = 5 s (after s <= 1e-3): s grows again and V grows.

    (19) divided by tau is autonomous in the phase time theta, dtheta = dt/tau, so a negative tau
    runs the rollout backwards: x retraces its path towards x0 (V grows like s^2, e^{2 alpha t/|tau|}).
    """
    K, D = K_SIM, D_of(K_SIM)
    tau = lambda t: 2.0 if t < 5.0 else -2.0
    r = rollout_linear_dmp(6.0, 0.01, K, D, [0.0], [1.0], tau=tau, substeps=4)
    tc = check_tau(r.tau)
    assert not tc.holds and tc.tau_min == -2.0 and tc.n_nonpositive > 0
    assert not check_phase(r.t, r.s).holds
    cc = check_contraction(r.t, r.s, r.tau, K, D)
    assert not cc.holds and cc.max_eig > 0
    assert cc.max_eig == pytest.approx(1.0 / (2 * 2.0 * np.linalg.eigvalsh(paper_P(K, D)).min()))
    dc = check_lyapunov_decay(r.t, r.s, r.tau, r.x, r.v, r.goal, K, D)
    assert not dc.holds and "tau <= 0" in dc.reason
    k5 = int(np.searchsorted(r.t, 5.0))
    assert dc.V[-1] > 0.5 * np.exp(2 * 4.0 * 1.0 / 2.0) * dc.V[k5]  # V grows ~ e^4 in 1 s
    assert not check_tau(np.array([1.0, 2.0, 50.0]), tau_upper=10.0).holds


@pytest.mark.parametrize("K, D", [(K_SIM, -D_of(K_SIM)), (-K_SIM, D_of(K_SIM))])
def test_unstable_gains_are_reported(K, D):
    r = rollout_linear_dmp(5.0, 0.01, K, D, [0.0], [1.0], tau=2.0)
    assert not np.isfinite(r.x[-1]).all() or np.abs(r.x[-1] - 1.0).max() > 1.0
    cc = check_contraction(r.t, r.s, r.tau, K, D)  # paper's P: indefinite -> no certificate
    assert not cc.holds and "not positive definite" in cc.reason
    cci = check_contraction(r.t, r.s, r.tau, K, D, metric=np.eye(2))  # any PD metric fails too
    assert not cci.holds and cci.max_eig > 0
    dc = check_lyapunov_decay(r.t, r.s, r.tau, r.x, r.v, r.goal, K, D)
    assert not dc.holds and "not positive definite" in dc.reason
    # with a PD metric V is seen to grow
    dcI = check_lyapunov_decay(r.t, r.s, r.tau, r.x, r.v, r.goal, K, D, P=np.eye(2))
    assert not dcI.holds


def test_phase_not_converged_is_reported():
    K, D = K_SIM, D_of(K_SIM)
    r = rollout_linear_dmp(2.0, 0.01, K, D, [0.0], [1.0], tau=2.0)  # s(2) = e^-4 = 0.018
    cc = check_contraction(r.t, r.s, r.tau, K, D)
    dc = check_lyapunov_decay(r.t, r.s, r.tau, r.x, r.v, r.goal, K, D)
    assert not cc.holds and not dc.holds
    assert "never reaches" in cc.reason and "never reaches" in dc.reason


def test_polynomial_phase_branch_is_not_contracting_in_s():
    """d(sdot)/ds of (15) is +1/(alpha tau s^2) > 0 above delta (exp. (2): -alpha/tau < 0)."""
    assert phase_jacobian(0.5, 2.0, 4.0, "exponential") == pytest.approx(-2.0)
    assert phase_jacobian(0.5, 2.0, 4.0, "polynomial") == pytest.approx(1.0 / (4 * 2 * 0.25))
    assert phase_jacobian(0.005, 2.0, 4.0, "polynomial") < 0


# ------------------------------------------------------------------ 3. moving goal (21)
@pytest.mark.parametrize("tau", [0.5, 2.0, 3.6])
@pytest.mark.parametrize("reading", ["consistent", "printed", "none"])
def test_steady_tracking_error_matches_rollout(tau, reading):
    K, D = K_SIM, D_of(K_SIM)
    c = np.array([0.05, -0.02])
    g = lambda t: np.array([1.0, 1.0]) + c * t
    r = rollout_linear_dmp(6 * tau, 0.02, K, D, [0.0, 0.0], g, tau=tau, reading=reading, goal_dot=lambda t: c)
    err = r.goal[-1] - r.x[-1]
    np.testing.assert_allclose(err, steady_state_tracking_error(K, D, tau, c, reading), atol=1e-6)
    if reading == "consistent":
        assert np.abs(err).max() < 1e-6  # zero lag for any tau
    if reading == "printed":
        np.testing.assert_allclose(err, D * (tau - 1.0) * c / K, atol=1e-6)


@pytest.mark.parametrize("K", [K_SIM, K_UR5])
@pytest.mark.parametrize("tau", [0.5, 2.0, 3.6])
def test_goal_speed_limit_analytic_equals_simulated(K, tau):
    D = D_of(K)
    mu = 0.01 * np.sqrt(2.0)
    pr = goal_speed_limit(K, D, tau, mu, "printed")
    assert pr.speed_limit_analytic == pytest.approx(mu * K / (D * abs(tau - 1.0)))
    assert pr.speed_limit_simulated == pytest.approx(pr.speed_limit_analytic, rel=1e-6)
    co = goal_speed_limit(K, D, tau, mu, "consistent")
    assert co.speed_limit_analytic == np.inf and co.speed_limit_simulated == np.inf
    # transient (goal starts moving from a converged rest state), critically damped: tau/(e sqrt K)
    assert co.transient_peak_per_speed == pytest.approx(tau / (np.e * np.sqrt(K)), rel=1e-4)


def test_paper_simulation_goal_speeds_exceed_printed_limit():
    """K = 1000, mu |g - x0| = 0.01 sqrt(2): printed (21) with tau = 2 s loses convergence above
    0.224 m/s, below the paper's maximum random goal speed of 0.5 m/s."""
    K, D = K_SIM, D_of(K_SIM)
    mu = 0.01 * np.sqrt(2.0)
    lim = goal_speed_limit(K, D, 2.0, mu, "printed")
    assert lim.speed_limit_analytic == pytest.approx(np.sqrt(0.05), rel=1e-12)  # 0.2236 m/s
    bad = goal_speed_limit(K, D, 2.0, mu, "printed", simulate=False, c_check=0.5)
    assert not bad.holds and "limit" in bad.reason
    assert goal_speed_limit(K, D, 2.0, mu, "consistent", simulate=False, c_check=0.5).holds
    # tau = 1 s: the printed and consistent readings coincide, no lag
    assert goal_speed_limit(K, D, 1.0, mu, "printed").speed_limit_analytic == np.inf


def test_goal_faster_than_limit_fails_the_checkers():
    K, D, tau = K_SIM, D_of(K_SIM), 2.0
    mu = 0.01 * np.sqrt(2.0)
    lim = goal_speed_limit(K, D, tau, mu, "printed", simulate=False).speed_limit_analytic
    out = {}
    for reading, factor in (("printed", 1.2), ("printed", 0.8), ("consistent", 1.2)):
        c = np.array([factor * lim, 0.0])
        r = rollout_linear_dmp(
            25.0,
            0.01,
            K,
            D,
            [0.0, 0.0],
            lambda t, c=c: np.array([1.0, 1.0]) + c * t,
            tau=tau,
            reading=reading,
            goal_dot=lambda t, c=c: c,
        )
        err = np.linalg.norm(r.goal[-1] - r.x[-1])
        dc = check_lyapunov_decay(r.t, r.s, r.tau, r.x, r.v, r.goal, K, D, goal_dot=r.goal_dot)
        out[(reading, factor)] = (err, dc)
    err, dc = out[("printed", 1.2)]
    assert err > mu and not dc.holds and "exponential bound" in dc.reason
    err, _ = out[("printed", 0.8)]
    assert err < mu
    err, dc = out[("consistent", 1.2)]
    assert err < 1e-6 and dc.holds, dc.reason


def test_simulated_error_is_linear_in_speed():
    from wbc_dmp.analysis.stability.moving_goal import _sim_constant_speed

    K, D, tau = K_SIM, D_of(K_SIM), 2.0
    _, e1 = _sim_constant_speed(K, D, tau, 1.0, "printed", 5.0, 1e-3)
    _, e3 = _sim_constant_speed(K, D, tau, 0.3, "printed", 5.0, 1e-3)
    np.testing.assert_allclose(e3, 0.3 * e1, rtol=1e-12, atol=1e-15)
    assert e1[-1] == pytest.approx(D * (tau - 1) / K, rel=1e-9)


def test_error_model_matrices():
    K, D, tau = K_UR5, D_of(K_UR5), 40.0
    for reading, b2 in (("consistent", 0.0), ("printed", D * (1 - tau) / tau), ("none", -D)):
        m = moving_goal_error_model(K, D, tau, reading)
        np.testing.assert_allclose(m.A, system_matrix(K, D, tau))
        assert m.b[1] == pytest.approx(b2)
        # steady state of z' = A z + b c is -A^-1 b c; e = x - g = -(g - x)
        z_ss = -np.linalg.solve(m.A, m.b)
        assert -z_ss[0] == pytest.approx(m.steady_error_per_speed, abs=1e-12)
    # UR5 experiment, tau = 40 s, mu = 0.01 m: printed reading keeps within 1 cm only below ~3.6 mm/s
    lim = goal_speed_limit(K, D, 40.0, 0.01, "printed", simulate=False)
    assert lim.speed_limit_analytic == pytest.approx(0.01 * 800 / (D * 39.0))
    assert lim.speed_limit_analytic < 0.004


# ------------------------------------------------------------------ 4. contraction measured on the step
from wbc_dmp.analysis.stability import (  # noqa: E402
    LinearStep,
    measure_contraction,
    measure_phase_contraction,
    perturb_execution,
    phase_model,
    run_ensemble,
)
from wbc_dmp.dmp import Dmp  # noqa: E402
from wbc_dmp.sim.scenarios import rotated_sinusoid  # noqa: E402

DT = 0.01


@pytest.fixture(scope="module")
def demo2():
    return rotated_sinusoid(2.0, DT)


def _dmp(demo2, **kw):
    return Dmp.fit(*demo2, system="polynomial", **kw)


def _running(m, t_at=1.0, T_hat=2.0, goal=None, gv=None):
    ex = m.start(T_hat)
    while ex.t < t_at - 1e-9:
        ex.step(DT, T_hat, None if goal is None else goal(ex.t), gv)
    return ex


def test_perturb_execution_displaces_a_copy_only(demo2):
    ex = _running(_dmp(demo2))
    x, v, s, tau = ex.x.copy(), ex.v.copy(), ex.s, ex.tau
    c = perturb_execution(ex, dx=[0.01, -0.02], dv=[0.1, 0.0], ds=-0.05)
    np.testing.assert_array_equal(ex.x, x)
    np.testing.assert_array_equal(ex.v, v)
    assert ex.s == s and ex.tau == tau
    np.testing.assert_allclose(c.x - x, [0.01, -0.02])
    np.testing.assert_allclose(c.v - v, [0.1, 0.0])
    assert c.s == pytest.approx(s - 0.05) and c.tau == tau and c.dmp is ex.dmp
    # the copy steps from its own, displaced state: e = x - goal moved with x
    c.step(DT, 2.0)
    ex.step(DT, 2.0)
    assert not np.allclose(c.x, ex.x)
    for kw, word in (
        (dict(dx=[0.1]), "dx"),
        (dict(dv=[np.nan, 0.0]), "dv"),
        (dict(ds=0.5), "ds"),
        (dict(ds=-1.0), "ds"),
    ):
        with pytest.raises(ValueError, match=word):
            perturb_execution(ex, **kw)


def test_phase_displacement_invalidates_the_cached_forcing(demo2):
    """A displaced phase must step exactly like an execution started at that phase's forcing."""
    ex = _running(_dmp(demo2))
    a = perturb_execution(ex, ds=-0.1)
    b = perturb_execution(ex, ds=-0.1)
    b.position._Fa_valid = True  # what a helper that forgot to reset the cache would leave
    b.position._y_phase = b.s  # ... with the cache claiming to be current
    a.step(DT, 2.0)
    b.step(DT, 2.0)
    assert not np.allclose(a.x, b.x, atol=1e-9)


def test_exact_step_double_contracts_at_the_model_rate():
    K, D = K_SIM, D_of(K_SIM)
    pair = [LinearStep(K, D, 1.0, [0.0, 0.0], [1.0, 1.0]), LinearStep(K, D, 1.0, [0.01, 0.01], [1.0, 1.0])]
    run = run_ensemble(pair, DT, 2.0, 1.0)
    mc = measure_contraction(run, K, D)
    assert mc.contracting and mc.agrees and mc.holds, mc.reason
    assert mc.measured_rate == pytest.approx(mc.predicted_rate, rel=1e-9)
    # critically damped: the distance ~ (a + b t) exp(-sqrt(K) t / tau), the fitted rate sits below sqrt(K)
    assert 0.7 * np.sqrt(K) < mc.measured_rate < np.sqrt(K)
    assert mc.certificate_rate == pytest.approx(1.0 / (2 * np.linalg.eigvalsh(paper_P(K, D)).max()))


def test_negative_damping_step_is_not_contracting():
    K, D = K_SIM, D_of(K_SIM)
    pair = [LinearStep(K, -D, 1.0, [0.0], [1.0]), LinearStep(K, -D, 1.0, [0.01], [1.0])]
    mc = measure_contraction(run_ensemble(pair, DT, 1.0, 1.0), K, D)  # the analysis assumes D > 0
    assert not mc.contracting and not mc.agrees and mc.measured_rate < 0
    assert "below the certificate" in mc.reason
    # told the step's own gains, the paper's P is indefinite: no certificate at all
    nd = measure_contraction(
        run_ensemble([LinearStep(K, -D, 1.0, [0.0], [1.0]), LinearStep(K, -D, 1.0, [0.01], [1.0])], DT, 1.0, 1.0), K, -D
    )
    assert not nd.holds and "not positive definite" in nd.reason


@pytest.mark.parametrize("tau, fails", [(1.0, "agrees"), (0.1, "contracting")])
def test_broken_euler_step_is_caught(tau, fails):
    """Explicit Euler of (20): off the model's rate at dt/tau = 0.01, divergent at dt/tau = 0.1."""
    K, D = K_SIM, D_of(K_SIM)
    pair = [LinearStep(K, D, tau, [0.0], [1.0], scheme="euler"), LinearStep(K, D, tau, [0.01], [1.0], scheme="euler")]
    mc = measure_contraction(run_ensemble(pair, DT, 4.0 * tau, 1.0), K, D)
    assert not mc.holds and not getattr(mc, fails), mc
    if fails == "agrees":
        assert mc.contracting and mc.measured_rate > 1.1 * mc.predicted_rate
    else:
        assert mc.measured_rate < 0


@pytest.mark.parametrize("tau_update", ["on_change", "every_step"])
@pytest.mark.parametrize("displacement", [dict(dx=[0.01, 0.01]), dict(dv=[0.01, -0.01]), dict(ds=-0.02)])
def test_real_step_contracts_like_the_model(demo2, tau_update, displacement):
    m = _dmp(demo2, tau_update=tau_update)
    ex = _running(m)
    run = run_ensemble([perturb_execution(ex), perturb_execution(ex, **displacement)], DT, 3.5, 2.0)
    mc = measure_contraction(run, m.config.K, m.config.damping, t_from=1.0)
    assert mc.holds, mc.reason
    assert abs(mc.measured_rate - mc.predicted_rate) < 0.05 * mc.predicted_rate
    if "ds" not in displacement:
        assert mc.t_start == pytest.approx(1.0)  # same phase: (20) governs the difference at once
        assert mc.measured_rate == pytest.approx(mc.predicted_rate, rel=1e-6)


def test_printed_21_fails_when_the_pair_tau_differ(demo2):
    """Moving goal, phase displaced, tau fed back: member b runs at another tau, so the printed (21)
    leaves it its own lag D (tau_b - 1) c / K: the pair stops contracting. The consistent (21) does not."""
    c = np.array([0.2, 0.1])
    g0 = demo2[1][-1]
    goal = lambda t: g0 + c * t  # noqa: E731
    out = {}
    for fb in ("printed", "scaled"):
        m = _dmp(demo2, tau_update="every_step", goal_feedback=fb)
        ex = _running(m, goal=goal, gv=c)
        run = run_ensemble([perturb_execution(ex), perturb_execution(ex, ds=-0.02)], DT, 3.5, 2.0, goal, c)
        assert run.tau[1, -1] != pytest.approx(run.tau[0, -1], rel=1e-3)
        out[fb] = measure_contraction(run, m.config.K, m.config.damping, t_from=1.0)
    assert not out["printed"].contracting and out["printed"].measured_rate < out["printed"].certificate_rate
    assert out["scaled"].holds, out["scaled"].reason


def test_phase_contraction_held_versus_feedback(demo2):
    T_hat, t0 = 2.0, 1.0
    rates = {}
    for tm, upd in (("held", "on_change"), ("feedback", "every_step")):
        m = _dmp(demo2, tau_update=upd)
        ex = _running(m, t0, T_hat)
        run = run_ensemble([perturb_execution(ex), perturb_execution(ex, ds=-0.02)], DT, 2.5, T_hat)
        pc = measure_phase_contraction(run, m.config.alpha, m.config.delta, tm, t0)
        assert pc.agrees, pc.reason
        other = "feedback" if tm == "held" else "held"
        assert not measure_phase_contraction(run, m.config.alpha, m.config.delta, other, t0).agrees
        rates[tm] = pc
    assert not rates["held"].contracting and rates["held"].measured_rate < 0
    assert rates["feedback"].contracting
    # feedback: |s_a - s_b| ~ sqrt(T_hat - t), whatever the phases
    fb = rates["feedback"]
    w = np.isfinite(fb.dist)
    tt = np.arange(w.sum()) * DT + fb.t_start
    slope = np.polyfit(tt - tt[0], np.log(np.sqrt(T_hat - tt)), 1)[0]
    assert fb.measured_rate == pytest.approx(-slope, rel=1e-6)
    np.testing.assert_allclose(
        phase_model(0.5, 0.0, [0.0, 1.0], 4.0, "feedback", deadline=2.0), [0.5, 0.5 / np.sqrt(2.0)]
    )
    np.testing.assert_allclose(phase_model(0.5, 0.0, [0.0, 0.375], 4.0, "held", tau0=1.0), [0.5, 0.25])
    with pytest.raises(ValueError, match="tau_model"):
        phase_model(0.5, 0.0, [0.0], 4.0, "sometimes")


def test_tau_update_option(demo2):
    with pytest.raises(ValueError, match="tau_update"):
        _dmp(demo2, tau_update="always")
    with pytest.raises(ValueError, match="tau_update"):
        Dmp.fit(*demo2, system="exponential", tau_update="every_step")
    prof = lambda t: 2.0 if t < 0.9 else 1.0  # noqa: E731
    a = _dmp(demo2).rollout(DT, deadline=prof)
    b = _dmp(demo2, tau_update="every_step").rollout(DT, deadline=prof)
    np.testing.assert_allclose(b.x, a.x, atol=1e-9)  # unperturbed: the same tau up to round-off
    np.testing.assert_allclose(b.tau, a.tau, rtol=1e-9)
    assert a.final_time == b.final_time


def test_ensemble_and_measurement_inputs(demo2):
    ex = _running(_dmp(demo2))
    with pytest.raises(ValueError, match="members"):
        run_ensemble([ex], DT, 2.0, 2.0)
    with pytest.raises(ValueError, match="dt"):
        run_ensemble([ex, perturb_execution(ex)], 0.0, 2.0, 2.0)
    late = perturb_execution(ex)
    late.step(DT, 2.0)
    with pytest.raises(ValueError, match="same time"):
        run_ensemble([ex, late], DT, 2.0, 2.0)
    run = run_ensemble([perturb_execution(ex), perturb_execution(ex)], DT, 1.5, 2.0)
    mc = measure_contraction(run, K_SIM, D_of(K_SIM))
    assert not mc.holds and "no displacement" in mc.reason
    with pytest.raises(ValueError, match="decay"):
        measure_contraction(run, K_SIM, D_of(K_SIM), decay=2.0)
