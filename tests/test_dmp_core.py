"""DMP core: learning, phase systems, temporal laws, moving goals, integration accuracy."""

import math

import numpy as np
import pytest

from wbc_dmp.dmp import (
    Discretisation,
    Dmp,
    DmpConfig,
    ExponentialPhase,
    PolynomialPhase,
    Reference,
    goal_estimate,
    rotodilation,
)
from wbc_dmp.sim.scenarios import rotated_sinusoid, step

DT = 0.01


@pytest.fixture(scope="module")
def demo():
    return rotated_sinusoid()


@pytest.fixture(scope="module", params=["exponential", "polynomial"])
def dmp(request, demo):
    t, Y = demo
    return Dmp.fit(t, Y, system=request.param)


def rmse(a, b):
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def test_reproduces_demonstration_under_constant_deadline(dmp, demo):
    t, Y = demo
    run = dmp.rollout(DT, deadline=2.0, t_end=2.0)
    err = rmse(run.x, Y)
    # measured: exponential 5.5 mm, polynomial 2.0 mm (path length ~1.6 m)
    assert err < 0.01, f"{dmp.config.system}: RMSE {err:.4f} m"
    assert run.final_time == pytest.approx(2.0, abs=DT + 1e-9)


def test_reproduces_3d_demonstration(demo):
    t = np.linspace(0, 3.0, 301)
    p = t / 3.0
    Y = np.stack([0.4 * p, 0.2 * np.sin(np.pi * p), 0.3 * p**2], axis=1)
    for system in ("exponential", "polynomial"):
        run = Dmp.fit(t, Y, system=system).rollout(DT, deadline=3.0, t_end=3.0)
        assert rmse(run.x, Y) < 0.005


@pytest.mark.parametrize("system", ["exponential", "polynomial"])
def test_phase_analytic_matches_integration(system):
    ph = ExponentialPhase(4.0, 0.01) if system == "exponential" else PolynomialPhase(4.0, 0.01)
    tau = 1.3
    t = np.linspace(0, 2.5, 2501)
    # exact steps
    s = [1.0]
    for _ in t[1:]:
        s.append(ph.integrate_step(s[-1], (t[1] - t[0]) / tau))
    np.testing.assert_allclose(s, ph.analytical_solution(t, tau), rtol=1e-9, atol=1e-12)
    # the differential equation, integrated with RK4 at a fine step
    h = 1e-5
    x, out = 1.0, []
    ts = np.arange(0, 0.6, h)
    for _ in ts:
        out.append(x)
        k1 = ph.differential_equation(x, tau)
        k2 = ph.differential_equation(x + h / 2 * k1, tau)
        k3 = ph.differential_equation(x + h / 2 * k2, tau)
        k4 = ph.differential_equation(x + h * k3, tau)
        x = float(x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    np.testing.assert_allclose(out, ph.analytical_solution(ts, tau), rtol=2e-4, atol=1e-6)


def test_polynomial_phase_reaches_delta_at_deadline_and_is_smooth():
    ph = PolynomialPhase(4.0, 0.01)
    T = 2.0
    tau = ph.tau_for_duration(T)
    assert tau == pytest.approx(2 * T / 4.0)
    t_sw = ph.theta_to(1.0, ph.delta) * tau
    assert T - 1e-3 < t_sw <= T
    # alpha' = 1/(delta^2 alpha) makes ds/dt continuous at the switch
    a = ph.differential_equation(ph.delta * (1 + 1e-9), tau)
    b = ph.differential_equation(ph.delta, tau)
    assert float(a) == pytest.approx(float(b), rel=1e-6)


def test_literal_polynomial_reading_stalls_at_one():
    ph = PolynomialPhase(4.0, 0.01, tau_reading="literal")
    # the printed (17): s stays near 1 until the last instant
    assert ph.paper_solution(1.9, 2.0) > 0.9
    # and (15) with the printed (16) held constant does not reach delta by the deadline
    tau = ph.tau_for_duration(2.0)
    assert float(ph.analytical_solution(2.0, tau)) > 0.9


def test_discretisation_matches_matrix_exponential():
    from scipy.integrate import quad_vec
    from scipy.linalg import expm

    K, D = 1000.0, 2 * math.sqrt(1000.0)
    for h in (1e-4, 0.01, 0.3, 5.0):
        for KD in ((K, D), (K, 10.0), (K, 100.0)):
            dsc = Discretisation(*KD)
            dsc.update(h)
            A = np.array([[0, 1], [-KD[0], -KD[1]]])
            np.testing.assert_allclose(dsc.P, expm(A * h), rtol=1e-7, atol=1e-10)
            # first-order-hold input against a fine quadrature
            g0 = quad_vec(lambda si, A=A, h=h: expm(A * (h - si))[:, 1], 0, h, epsrel=1e-10)[0]
            g1 = quad_vec(lambda si, A=A, h=h: expm(A * (h - si))[:, 1] * si / h, 0, h, epsrel=1e-10)[0]
            np.testing.assert_allclose(dsc.G[:, 0] + dsc.G[:, 1], g0, rtol=1e-5, atol=1e-9)
            np.testing.assert_allclose(dsc.G[:, 1], g1, rtol=1e-5, atol=1e-9)


def test_integration_converges_to_fine_step(demo):
    """The control-rate rollout agrees with one at 1/20 of the step (deadline step included)."""
    t, Y = demo
    for system in ("exponential", "polynomial"):
        dmp = Dmp.fit(t, Y, system=system)
        prof = step(2.0, 1.0, 0.9)
        coarse = dmp.rollout(DT, deadline=prof, t_end=2.0)
        fine = dmp.rollout(DT / 20, deadline=prof, t_end=2.0)
        err = np.max(np.linalg.norm(coarse.x - fine.x[::20], axis=1))
        assert err < 0.02, f"{system}: {err:.4f} m"


def test_late_deadline_cut_does_not_diverge(demo):
    """K = 1000, 2 s -> 1 s at t = 0.9 s: tau falls to ~0.05 s; the exact discretisation holds."""
    t, Y = demo
    dmp = Dmp.fit(t, Y, system="polynomial")
    run = dmp.rollout(DT, deadline=step(2.0, 1.0, 0.9), t_end=2.0)
    assert np.all(np.isfinite(run.x))
    assert run.tau.min() < 0.1
    assert np.max(np.abs(run.x)) < 1.5
    assert run.final_time == pytest.approx(1.0, abs=DT + 1e-9)
    # explicit Euler on the same problem diverges: the reason for the exact discretisation
    K, D, tau, h = 1000.0, 2 * math.sqrt(1000.0), run.tau.min(), DT
    A = np.eye(2) + h / tau * np.array([[0, 1], [-K, -D]])
    assert max(abs(np.linalg.eigvals(A))) > 1.0


def test_deadline_in_the_past_finishes_fast_and_is_flagged(demo):
    t, Y = demo
    for system in ("exponential", "polynomial"):
        dmp = Dmp.fit(t, Y, system=system)
        ex = dmp.start(2.0)
        for _ in range(100):
            ex.step(DT, 2.0)
        ref = Reference.zeros(2)
        for _ in range(300):
            ex.step(DT, 0.5, out=ref)  # the deadline is already 0.5 s behind
            assert np.all(np.isfinite(ref.x)) and np.all(np.isfinite(ref.xdd))
        assert ex.deadline_missed
        assert ex.converged
    poly = Dmp.fit(t, Y, system="polynomial").start(2.0)
    for _ in range(100):
        poly.step(DT, 2.0)
    k = 0
    while not poly.converged:
        poly.step(DT, 0.5)
        k += 1
    assert k <= 5, f"polynomial took {k} steps to finish once the deadline had passed"


def test_step_returns_copies_and_fills_out(demo):
    t, Y = demo
    ex = Dmp.fit(t, Y).start()
    r = ex.step(DT, 2.0)
    x_state = ex.x.copy()
    r.x[:] = 99.0
    r.xd[:] = 99.0
    np.testing.assert_array_equal(ex.x, x_state)
    out = Reference.zeros(2)
    ids = (id(out.x), id(out.xd), id(out.xdd))
    r2 = ex.step(DT, 2.0, out=out)
    assert r2 is out and (id(out.x), id(out.xd), id(out.xdd)) == ids


@pytest.mark.parametrize("system,law", [("exponential", "adaptive"), ("polynomial", "polynomial")])
def test_acceleration_matches_velocity_finite_difference(demo, system, law):
    t, Y = demo
    dmp = Dmp.fit(t, Y, system=system, law=law)
    # a gradual deadline change keeps tau changing smoothly during the run
    run = dmp.rollout(DT, deadline=lambda tt: 2.0 + 0.8 * min(max(tt - 0.3, 0.0), 1.0), t_end=2.5)
    assert np.ptp(run.tau[30:130]) > 0.05 * run.tau[0], "tau must change in this test"
    fd = (run.xd[2:] - run.xd[:-2]) / (2 * DT)
    k = slice(35, 125)
    scale = np.max(np.abs(run.xdd[k]))
    err = np.max(np.abs(run.xdd[1:-1][k] - fd[k]))
    assert err < 0.05 * scale, f"max |xdd - FD| = {err:.3f}, scale {scale:.3f}"
    # and forgetting the taudot term would be visibly wrong
    taudot = np.gradient(run.tau, DT)
    wrong = run.xdd + (run.v * taudot[:, None]) / run.tau[:, None] ** 2
    assert np.max(np.abs(wrong[1:-1][k] - fd[k])) > err


def test_moving_goal_is_reached(demo):
    t, Y = demo
    n = 400
    gv = np.tile([0.2, 0.1], (n, 1))
    goal = np.array([1.0, 1.0]) + np.cumsum(np.vstack([[0, 0], gv[:-1] * DT]), axis=0)
    for system in ("exponential", "polynomial"):
        run = Dmp.fit(t, Y, system=system).rollout(DT, deadline=2.0, goal=goal, goal_velocity=gv, t_end=(n - 1) * DT)
        assert run.converged, system
        err = np.linalg.norm(run.x - goal, axis=1)
        # it keeps following the goal after convergence (measured: 1 mm poly, 4 mm exp at 3.99 s)
        assert err[-1] < 0.01, system
        if system == "polynomial":
            # measured: converges at 1.99 s
            assert run.final_time == pytest.approx(2.0, abs=0.05)
            assert np.max(err[int(2.1 / DT) :]) < 0.01


def test_rotated_and_scaled_goal_keeps_shape(demo):
    t, Y = demo
    new_goal = np.array([-1.5, 0.5])
    S = rotodilation(Y[-1] - Y[0], new_goal - Y[0])
    expected = Y[0] + (Y - Y[0]) @ S.T
    for system in ("exponential", "polynomial"):
        dmp = Dmp.fit(t, Y, system=system)
        run = dmp.rollout(DT, deadline=2.0, goal=new_goal, t_end=2.0)
        same = dmp.rollout(DT, deadline=2.0, t_end=2.0)
        scale = np.linalg.norm(new_goal - Y[0]) / np.linalg.norm(Y[-1] - Y[0])
        assert rmse(run.x, expected) == pytest.approx(scale * rmse(same.x, Y), rel=0.05)
        # without roto-dilation the shape is not kept
        plain = Dmp.fit(t, Y, system=system, spatial="none").rollout(DT, deadline=2.0, goal=new_goal, t_end=2.0)
        assert rmse(plain.x, expected) > 5 * rmse(run.x, expected)


def test_rotodilation_properties():
    rng = np.random.default_rng(0)
    for d in (1, 2, 3, 5):
        for _ in range(20):
            a, b = rng.normal(size=d), rng.normal(size=d)
            S = rotodilation(a, b)
            np.testing.assert_allclose(S @ a, b, atol=1e-12)
            R = S * np.linalg.norm(a) / np.linalg.norm(b)
            np.testing.assert_allclose(R @ R.T, np.eye(d), atol=1e-12)
            assert np.linalg.det(R) == pytest.approx(1.0) or d == 1
    a = np.array([1.0, 0.0, 0.0])
    np.testing.assert_allclose(rotodilation(a, -2 * a) @ a, -2 * a, atol=1e-12)


def test_goal_estimate_eq22_clamps_after_deadline():
    xg, xd = np.array([1.0, 1.0]), np.array([0.5, 0.0])
    np.testing.assert_allclose(goal_estimate(xg, xd, 0.0, 2.0), xg)
    np.testing.assert_allclose(goal_estimate(xg, xd, 1.0, 2.0), xg + xd * (1.0 * 1.0 / 2.0))
    np.testing.assert_allclose(goal_estimate(xg, xd, 3.0, 2.0), xg)  # no backward extrapolation


def test_goal_faults_are_survived(demo):
    t, Y = demo
    ex = Dmp.fit(t, Y).start()
    ref = Reference.zeros(2)
    for k in range(250):
        g = np.array([np.nan, 1.0]) if k % 7 == 0 else np.array([1.0, 1.0])
        gv = np.array([np.inf, 0.0]) if k % 11 == 0 else np.zeros(2)
        ex.step(DT, 2.0, goal=g, goal_velocity=gv, out=ref)
        assert np.all(np.isfinite(ref.xdd))
    assert ex.goal_faults > 0 and ex.converged


def test_forward_simulation_baseline_meets_deadline_and_literal_sign_does_not(demo):
    t, Y = demo
    dmp = Dmp.fit(t, Y, system="exponential", law="forward_simulation")
    run = dmp.rollout(DT, deadline=step(2.0, 1.5, 0.5), t_end=4.0)
    assert run.final_time == pytest.approx(1.5, abs=0.05)
    lit = Dmp.fit(t, Y, system="exponential", law="forward_simulation", baseline_sign="literal")
    run_l = lit.rollout(DT, deadline=step(2.0, 1.5, 0.5), t_end=4.0)
    assert run_l.final_time is None or abs(run_l.final_time - 1.5) > 0.2


BAD = [
    (dict(t=[0, 1, np.nan, 3, 4], Y=np.ones((5, 1))), "t"),
    (dict(t=np.arange(5.0), Y=[[0.0], [np.inf], [1], [2], [3]]), "Y"),
    (dict(t=np.arange(3.0), Y=np.arange(3.0)), "at least 5"),
    (dict(t=[0, 1, 1, 2, 3], Y=np.arange(5.0)), "strictly increasing"),
    (dict(t=np.arange(5.0), Y=np.zeros((6, 2))), "disagree"),
    (dict(t=np.arange(5.0), Y=np.array([[0, 0], [1, 2], [2, 1], [1, 1], [0, 0]], float)), "start equals its goal"),
]


@pytest.mark.parametrize("kwargs,msg", BAD)
def test_bad_demonstration_raises(kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        Dmp.fit(kwargs["t"], kwargs["Y"])


@pytest.mark.parametrize(
    "field,value",
    [
        ("n_kernels", 1),
        ("K", 0.0),
        ("K", -1.0),
        ("D", -2.0),
        ("alpha", 0.0),
        ("delta", -0.1),
        ("delta", 1.5),
        ("k_tau", 0.0),
        ("mu", float("nan")),
        ("system", "cubic"),
        ("law", "magic"),
    ],
)
def test_bad_config_raises_naming_the_argument(field, value):
    with pytest.raises(ValueError, match=field):
        DmpConfig(**{field: value})


def test_incompatible_law_raises():
    with pytest.raises(ValueError, match="law"):
        DmpConfig(system="exponential", law="polynomial")


@pytest.mark.parametrize(
    "dt,deadline,name",
    [
        (0.0, 2.0, "dt"),
        (-0.01, 2.0, "dt"),
        (0.01, float("nan"), "deadline"),
        (0.01, 0.0, "deadline"),
        (0.01, -1.0, "deadline"),
    ],
)
def test_bad_step_arguments_raise(demo, dt, deadline, name):
    ex = Dmp.fit(*demo).start()
    with pytest.raises(ValueError, match=name):
        ex.step(dt, deadline)


def test_bad_start_raises(demo):
    dmp = Dmp.fit(*demo)
    with pytest.raises(ValueError, match="deadline"):
        dmp.start(deadline=float("nan"))
    with pytest.raises(ValueError, match="goal"):
        dmp.start(goal=[1.0, 2.0, 3.0])


def test_every_reading_gives_a_bounded_path(demo):
    """The printed readings may miss the deadline, but none may blow up."""
    from wbc_dmp.studies.paper_setup import READINGS, dmp

    for key in READINGS:
        run = dmp(*key).rollout(DT, deadline=step(2.0, 1.0, 0.75), t_end=4.0)
        assert np.all(np.isfinite(run.x)) and np.max(np.abs(run.x)) < 2.0, key
        assert np.all(run.tau > 0.0), key


def test_printed_16_stalls_short_of_the_goal(demo):
    from wbc_dmp.studies.paper_setup import dmp

    run = dmp("polynomial", "literal").rollout(DT, deadline=2.0, t_end=4.0)
    assert run.s[int(1.9 / DT)] > 0.9  # eq. (17) with alpha = 4: s ~ 1 until the deadline
    assert not run.converged
    assert run.tau[-1] > 10 * run.tau[0] / 16  # past the deadline tau ~ 1/s^2 freezes the DMP


def test_literal_and_direct_readings_acceleration_matches_finite_difference(demo):
    t, Y = demo
    for kw in (dict(system="polynomial", tau_reading="literal"), dict(system="exponential", tau_response="direct")):
        run = Dmp.fit(t, Y, **kw).rollout(DT, deadline=lambda tt: 2.0 + 0.8 * min(max(tt - 0.3, 0.0), 1.0), t_end=1.8)
        fd = (run.xd[2:] - run.xd[:-2]) / (2 * DT)
        k = slice(35, 125)  # inside the ramp: away from its kinks at 0.3 s and 1.3 s
        scale = np.max(np.abs(run.xdd[k]))
        err = np.max(np.abs(run.xdd[1:-1][k] - fd[k]))
        assert err < 0.05 * scale, (kw, err, scale)


def test_goal_switching_between_position_only_and_velocity_inputs(demo):
    """A goal measured without velocity, then with: the DMP follows the latest measurement."""
    t, Y = demo
    ex = Dmp.fit(t, Y).start(2.0)
    A, B = np.array([1.0, 1.0]), np.array([1.5, 0.5])
    for _ in range(20):
        ex.step(DT, 2.0, goal=A)
    for _ in range(20):
        ex.step(DT, 2.0, goal=B)
    for _ in range(200):
        ex.step(DT, 2.0, goal=A, goal_velocity=[0.0, 0.0])
    np.testing.assert_allclose(ex.goal, A)
    assert np.linalg.norm(ex.x - A) < 0.02


def test_wrong_shaped_goal_is_a_programming_error(demo):
    ex = Dmp.fit(*demo).start()
    with pytest.raises(ValueError, match="goal"):
        ex.step(DT, 2.0, goal=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="goal_velocity"):
        ex.step(DT, 2.0, goal=[1.0, 1.0], goal_velocity=[0.1])


def test_learned_model_is_read_only(demo):
    dmp = Dmp.fit(*demo)
    for a in (dmp.goal_demo, dmp.x0_demo, dmp.y_demo, dmp.forcing.weights):
        with pytest.raises(ValueError):
            a[0] = 0.0


def test_fit_leaves_the_callers_arrays_alone(demo):
    t, Y = (a.copy() for a in demo)
    dmp = Dmp.fit(t, Y)
    Y[0, 0] = 5.0  # still writable, and not shared with the model
    assert dmp.y_demo[0, 0] == 0.0


@pytest.mark.parametrize("system", ["exponential", "polynomial"])
def test_copies_of_a_running_execution_are_independent_and_exact(system):
    """copy.deepcopy / pickle of a running Execution (and its Reference) step exactly like the
    original: the internal views are rebound to the copy's own buffers, not detached."""
    import copy
    import pickle

    t = np.linspace(0.0, 2.0, 201)
    Y = np.stack([t, np.sin(t), 0.5 * t**2], axis=1)
    ex = Dmp.fit(t, Y, system=system).start(2.0)
    ref = Reference.zeros(3)
    for _ in range(30):
        ex.step(0.01, 1.5, goal=Y[-1] + 0.01, goal_velocity=np.array([0.05, 0.0, 0.0]), out=ref)
    copies = [copy.deepcopy(ex), pickle.loads(pickle.dumps(ex))]
    refs = [copy.deepcopy(ref) for _ in copies]
    for k in range(60):
        g = Y[-1] + 0.01 * (k % 7 == 0)
        ex.step(0.01, 1.5, goal=g, out=ref)
        for c, r in zip(copies, refs, strict=True):
            c.step(0.01, 1.5, goal=g, out=r)
            np.testing.assert_array_equal(r.block, ref.block)
            np.testing.assert_array_equal(c.x, ex.x)
            np.testing.assert_array_equal(c.v, ex.v)
    assert copies[0].position._zf is not ex.position._zf and np.shares_memory(copies[0].v, copies[0].position._zf)


def test_reference_rows_stay_views_of_their_block_or_the_block_is_dropped():
    import copy
    import dataclasses
    import pickle

    ref = Reference.zeros(3)
    for c in (copy.deepcopy(ref), pickle.loads(pickle.dumps(ref))):
        assert c.block is not None and c.block is not ref.block
        assert all(r.base is c.block for r in (c.x, c.xd, c.xdd))
    assert dataclasses.replace(ref, x=np.ones(3)).block is None
    # a row reassigned after construction never corrupts the execution's own state
    t = np.linspace(0.0, 1.0, 101)
    Y = np.stack([t, t**2, np.sin(t)], axis=1)
    ex_a, ex_b = (Dmp.fit(t, Y).start(1.0) for _ in range(2))
    ra, rb = Reference.zeros(3), Reference.zeros(3)
    rb.x = np.full(3, 7.0)
    for _ in range(20):
        ex_a.step(0.01, 1.0, out=ra)
        ex_b.step(0.01, 1.0, out=rb)
    np.testing.assert_array_equal(ex_b.x, ex_a.x)


def test_goal_whose_squared_norm_overflows_is_a_fault():
    """A goal is usable when |g|^2 is finite: 1e200 m is refused (held) like NaN, 1e100 m is not."""
    t = np.linspace(0.0, 1.0, 101)
    Y = np.stack([t, t**2, np.sin(t)], axis=1)
    ex = Dmp.fit(t, Y).start(1.0)
    for g in (np.array([1e200, 0.0, 0.0]), np.array([np.nan, 0.0, 0.0])):
        ex.step(0.01, 1.0, goal=g)
    assert ex.goal_faults == 2 and np.all(np.isfinite(ex.x))
    ex.step(0.01, 1.0, goal=np.array([1e100, 0.0, 0.0]))
    assert ex.goal_faults == 2 and np.all(np.isfinite(ex.x))


def test_exponential_exact_law_meets_a_cut_at_every_step_time(demo):
    """Beyond the paper: tau = alpha (T - t) / ln(s / s_end) brings the exponential phase to exp(-alpha) at T."""
    import math

    t, Y = demo
    d = Dmp.fit(t, Y, system="exponential", law="exponential_exact")
    for t_step in (0.0, 0.25, 0.5, 0.75, 0.9):
        run = d.rollout(DT, deadline=step(2.0, 1.0, t_step), t_end=3.0)
        k = int(round(1.0 / DT))
        assert run.s[k] == pytest.approx(math.exp(-d.config.alpha), rel=1e-6), t_step
        assert abs(run.final_time - 1.0) <= DT + 1e-9, t_step
    # a smoothly moving deadline: the returned acceleration matches the finite difference of the velocity
    run = d.rollout(DT, deadline=lambda tt: 2.0 + 0.8 * min(max(tt - 0.3, 0.0), 1.0), t_end=1.8)
    fd = np.gradient(run.xd, run.t, axis=0)
    k = slice(int(0.5 / DT), int(1.2 / DT))
    assert np.max(np.abs(run.xdd[k] - fd[k])) < 0.05 * np.max(np.abs(run.xdd[k])) + 1e-3
    with pytest.raises(ValueError, match="exponential"):
        Dmp.fit(t, Y, system="polynomial", law="exponential_exact")
