"""The TSID QP: agreement with independent solvers, kinematics against finite differences,
problem data, fallbacks."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
import qpsolvers

from wbc_dmp.control import TaskWeights, TickStatus, TsidConfig, TsidController
from wbc_dmp.robot import load_ur5


@pytest.fixture(scope="module")
def robot():
    return load_ur5()


def _config(orientation=0.0):
    return replace(TsidConfig(), weights=replace(TaskWeights(), orientation=orientation))


def _sample_states(robot, n, seed):
    """(q, v, x_ref, xd_ref, xdd_ref) tuples; a third near a position limit moving towards it,
    a quarter near the velocity limits, all with large task accelerations (torques bind)."""
    L = robot.limits
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        q = rng.uniform(L.q_min, L.q_max)
        v = rng.uniform(-1.0, 1.0, 6) * L.v_max * rng.uniform(0.0, 1.0)
        if k % 3 == 0:
            j = rng.integers(6)
            side = rng.choice([-1.0, 1.0])
            lim = L.q_max[j] if side > 0 else L.q_min[j]
            q[j] = lim - side * rng.uniform(0.0, 0.1)
            v[j] = side * rng.uniform(0.5, 1.0) * L.v_max[j]
        if k % 4 == 1:
            v = np.sign(rng.standard_normal(6)) * L.v_max * rng.uniform(0.9, 1.0, 6)
        x = robot.tool_position(q)
        out.append((q, v, x + rng.normal(0.0, 0.05, 3), rng.normal(0.0, 0.5, 3), rng.normal(0.0, 40.0, 3)))
    return out


def _active(p, x, tol=1e-6):
    """Number of active box and torque constraints at x."""
    tau_rows = p.C @ x
    return int(
        np.sum(np.abs(x - p.l_box) < tol)
        + np.sum(np.abs(x - p.u_box) < tol)
        + np.sum(np.abs(tau_rows - p.l) < tol)
        + np.sum(np.abs(tau_rows - p.u) < tol)
    )


@pytest.mark.parametrize("orientation", [0.0, 0.1])
@pytest.mark.parametrize("solver", ["daqp", "quadprog"])
def test_warm_started_proxqp_agrees_with_independent_solver(robot, solver, orientation):
    """50 random states, solved in sequence by the controller's one warm-started ProxQP,
    against qpsolvers' daqp / quadprog on the same problem data."""
    if solver not in qpsolvers.available_solvers:
        pytest.skip(f"{solver} not installed")
    ctrl = TsidController(robot, _config(orientation))
    n_active = 0
    n_warm = 0
    worst = 0.0
    for q, v, x, xd, xdd in _sample_states(robot, 50, seed=7):
        p = ctrl.build_problem(q, v, x, xd, xdd).copy()
        st = ctrl.solve()
        # Unrelated consecutive states are the warm start's worst case: ProxQP 0.8 sometimes
        # reports PRIMAL_INFEASIBLE on these feasible problems (seen with proxsuite 0.8); the cold retry fixes it.
        assert st in (TickStatus.SOLVED, TickStatus.COLD_RETRY)
        n_warm += st == TickStatus.SOLVED
        ours = ctrl.qdd
        ref = qpsolvers.solve_qp(**p.qpsolvers_kwargs(), solver=solver)
        assert ref is not None, "independent solver found the problem infeasible"
        scale = max(1.0, float(np.max(np.abs(ref))))
        err = float(np.max(np.abs(ours - ref))) / scale
        worst = max(worst, err)
        assert err < 2e-5, f"q̈ differs by {err:.2e} (relative) from {solver}"
        n_active += _active(p, ref, tol=1e-6 * scale) > 0
    # the sample must exercise the constraints, or the test proves little
    assert n_active >= 15, f"only {n_active} of 50 problems had an active constraint"
    assert n_warm >= 40, f"only {n_warm} of 50 warm-started solves were accepted"


def test_agreement_along_a_trajectory_near_limits(robot):
    """Consecutive ticks (the warm start's real use) of a stiff reference near the limits."""
    from wbc_dmp.robot import Plant

    ctrl = TsidController(robot)
    plant = Plant(robot)
    ctrl.reset(plant.q)
    x0 = robot.tool_position(robot.q0)
    tau = np.zeros(6)
    n_active = 0
    for k in range(300):
        t = k * ctrl.dt
        xr = x0 + np.array([0.3 * np.sin(6.0 * t), 0.25 * np.sin(4.0 * t), 0.1])
        p = ctrl.build_problem(plant.q, plant.v, xr, np.zeros(3), np.zeros(3)).copy()
        st = ctrl.solve()
        assert st in (TickStatus.SOLVED, TickStatus.COLD_RETRY)
        ours = ctrl.qdd
        ctrl.decode(out=tau)
        if k % 6 == 0:
            ref = qpsolvers.solve_qp(**p.qpsolvers_kwargs(), solver="daqp")
            scale = max(1.0, float(np.max(np.abs(ref))))
            assert np.max(np.abs(ours - ref)) / scale < 2e-5
            n_active += _active(p, ref, tol=1e-6 * scale) > 0
        plant.step_to(t + ctrl.dt, tau)
    assert n_active >= 5


def test_problem_data_is_consistent(robot):
    ctrl = TsidController(robot, _config(0.1))
    q, v, x, xd, xdd = _sample_states(robot, 1, seed=3)[0]
    p = ctrl.build_problem(q, v, x, xd, xdd).copy()
    data = robot.create_data()
    M = pin.crba(robot.model, data, q)
    h = pin.nonLinearEffects(robot.model, data, q, v)
    np.testing.assert_allclose(p.M, M, atol=1e-12)
    np.testing.assert_allclose(p.C, M, atol=1e-12)
    np.testing.assert_allclose(p.h, h, atol=1e-10)
    np.testing.assert_allclose(p.l, -robot.limits.tau_max - h, atol=1e-10)
    np.testing.assert_allclose(p.u, robot.limits.tau_max - h, atol=1e-10)
    np.testing.assert_allclose(p.H, p.H.T, atol=1e-12)
    assert np.min(np.linalg.eigvalsh(p.H)) > 0.0
    # H, g reproduce the weighted least-squares cost (normalised by the position weight)
    w = ctrl.config.weights
    rng = np.random.default_rng(0)
    qdd_post = ctrl.config.posture.kp * (robot.q0 - q) - ctrl.config.posture.kd * v
    W = np.diag([1.0] * 3 + [w.orientation / w.position] * 3)

    def cost(a):
        e = p.J @ a + p.Jdot_v - p.a_task
        return e @ W @ e + (w.posture / w.position) * np.sum((a - qdd_post) ** 2)

    a1, a2 = rng.normal(size=6), rng.normal(size=6)
    quad = lambda a: 0.5 * a @ p.H @ a + p.g @ a  # noqa: E731
    # equal up to a constant, and the cost is twice the QP objective
    assert np.isclose(cost(a1) - cost(a2), 2.0 * (quad(a1) - quad(a2)), rtol=1e-9, atol=1e-9)
    # decoding
    qdd = rng.normal(size=6)
    np.testing.assert_allclose(p.torque(qdd), M @ qdd + h, atol=1e-10)


def test_decode_returns_M_qdd_plus_h(robot):
    ctrl = TsidController(robot)
    q, v = robot.q0 + 0.1, np.full(6, 0.2)
    x = robot.tool_position(q)
    p = ctrl.build_problem(q, v, x + 0.01, np.zeros(3), np.zeros(3)).copy()
    ctrl.solve()
    tau = ctrl.decode()
    np.testing.assert_allclose(tau, p.M @ ctrl.qdd + p.h, atol=1e-9)
    assert np.all(np.abs(tau) <= robot.limits.tau_max)


# ---------------------------------------------------------------- kinematics vs FD
def _trajectory(t, q0):
    w = np.array([1.1, 0.7, 1.3, 1.7, 0.9, 2.1])
    A = np.array([0.3, 0.25, 0.3, 0.4, 0.5, 0.6])
    q = q0 + A * np.sin(w * t)
    v = A * w * np.cos(w * t)
    a = -A * w**2 * np.sin(w * t)
    return q, v, a


def test_jdot_v_is_the_tool_acceleration_at_zero_qdd(robot):
    """q(t) = q + v t (q̈ = 0): second difference of the tool position = J̇q̇ (linear part)."""
    ctrl = TsidController(robot)
    rng = np.random.default_rng(5)
    h = 1e-4
    for _ in range(10):
        q = robot.q0 + rng.uniform(-0.5, 0.5, 6)
        v = rng.uniform(-2.0, 2.0, 6)
        p = ctrl.build_problem(q, v, np.zeros(3), np.zeros(3), np.zeros(3))
        xpp = (robot.tool_position(q + h * v) - 2 * robot.tool_position(q) + robot.tool_position(q - h * v)) / h**2
        np.testing.assert_allclose(p.Jdot_v[:3], xpp, atol=2e-5 * max(1.0, np.max(np.abs(xpp))))
        xp = (robot.tool_position(q + h * v) - robot.tool_position(q - h * v)) / (2 * h)
        np.testing.assert_allclose(p.J[:3] @ v, xp, atol=1e-7)


def test_task_acceleration_matches_finite_differences_along_a_trajectory(robot):
    """J q̈ + J̇ q̇ (what the QP's position task constrains) = d²x/dt² along q(t)."""
    ctrl = TsidController(robot)
    h = 1e-4
    for t in np.linspace(0.0, 3.0, 13):
        q, v, a = _trajectory(t, robot.q0)
        p = ctrl.build_problem(q, v, np.zeros(3), np.zeros(3), np.zeros(3))
        x = lambda s: robot.tool_position(_trajectory(s, robot.q0)[0])  # noqa: E731
        xpp = (x(t + h) - 2 * x(t) + x(t - h)) / h**2
        pred = p.J[:3] @ a + p.Jdot_v[:3]
        np.testing.assert_allclose(pred, xpp, atol=5e-5 * max(1.0, np.max(np.abs(xpp))))
        # and the angular part against the rotation's finite differences
        R = lambda s: robot.tool_placement(_trajectory(s, robot.q0)[0]).rotation  # noqa: E731
        w_fd = pin.log3(R(t + h) @ R(t - h).T) / (2 * h)
        np.testing.assert_allclose(p.J[3:] @ v, w_fd, atol=1e-6)


# ---------------------------------------------------------------- fallbacks
class _FakeInfo:
    def __init__(self, status):
        self.status = status


def _x(robot, q):
    return robot.tool_position(q)


@pytest.mark.filterwarnings("error")
def test_nonfinite_reference_brakes(robot):
    ctrl = TsidController(robot)
    q, v = robot.q0.copy(), np.array([0.5, -0.4, 0.3, 0.8, -0.6, 1.0])
    ctrl.compute(q, v, _x(robot, q), np.zeros(3), np.zeros(3))
    integral = ctrl.pid.integral
    tau = ctrl.compute(q, v, np.array([np.nan, 0.0, 0.0]), np.zeros(3), np.zeros(3))
    assert ctrl.status == TickStatus.BRAKE
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= robot.limits.tau_max)
    assert np.all(np.sign(ctrl.qdd) == -np.sign(v)), "braking must oppose the motion"
    np.testing.assert_array_equal(ctrl.pid.integral, integral)  # integral not polluted
    ctrl.compute(q, v, _x(robot, q), np.full(3, np.inf), np.zeros(3))
    assert ctrl.status == TickStatus.BRAKE
    # and it recovers
    ctrl.compute(q, v, _x(robot, q), np.zeros(3), np.zeros(3))
    assert ctrl.status == TickStatus.SOLVED


@pytest.mark.filterwarnings("error")
def test_nonfinite_state_holds_gravity_compensation(robot):
    ctrl = TsidController(robot)
    q = robot.q0.copy()
    ctrl.compute(q, np.zeros(6), _x(robot, q), np.zeros(3), np.zeros(3))
    g = pin.computeGeneralizedGravity(robot.model, robot.create_data(), q)
    for bad_q, bad_v in ((np.full(6, np.nan), np.zeros(6)), (q, np.array([0, 0, np.inf, 0, 0, 0]))):
        tau = ctrl.compute(bad_q, bad_v, _x(robot, q), np.zeros(3), np.zeros(3))
        assert ctrl.status == TickStatus.HOLD
        np.testing.assert_allclose(tau, g, atol=1e-9)


def test_solver_failure_chain(robot, monkeypatch):
    """Warm failure -> cold retry; cold failure -> relaxed; relaxed failure -> brake."""
    import proxsuite

    infeasible = proxsuite.proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE
    ctrl = TsidController(robot)
    q, v = robot.q0.copy(), np.full(6, 0.3)
    args = (q, v, _x(robot, q), np.zeros(3), np.zeros(3))
    ctrl.compute(*args)
    assert ctrl.status == TickStatus.SOLVED

    real_info = ctrl.ladder.info_main
    calls = {"n": 0}

    class FailOnce:
        @property
        def status(self):
            calls["n"] += 1
            return infeasible if calls["n"] == 1 else real_info.status

    ctrl.ladder.info_main = FailOnce()
    tau = ctrl.compute(*args)
    assert ctrl.status == TickStatus.COLD_RETRY and np.all(np.isfinite(tau))
    ctrl.ladder.info_main = _FakeInfo(infeasible)
    tau = ctrl.compute(*args)
    assert ctrl.status == TickStatus.RELAXED and np.all(np.isfinite(tau))
    ctrl.ladder.info_relaxed = _FakeInfo(infeasible)
    tau = ctrl.compute(*args)
    assert ctrl.status == TickStatus.BRAKE
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= robot.limits.tau_max)
    counts = ctrl.counts
    assert counts[TickStatus.COLD_RETRY] == 1 and counts[TickStatus.RELAXED] == 1 and counts[TickStatus.BRAKE] == 1


def test_really_infeasible_problem_takes_the_closest_feasible_path(robot):
    """A braking acceleration the drives cannot deliver makes the bounds and the torque limits
    inconsistent for a fast joint near its limit: ProxQP must report it, the controller must
    end up on the relaxed or braking path, and the torque must stay finite and within limits."""
    fast = load_ur5(brake_accel=500.0)  # deliberately not achievable
    ctrl = TsidController(fast)
    q = fast.q0.copy()
    v = np.zeros(6)
    q[1] = fast.limits.q_max[1] + 0.05  # past the margined limit: the bound asks for -500 rad/s²
    v[1] = 2.5
    args = (q, v, _x(fast, q), np.zeros(3), np.zeros(3))
    ctrl.compute(q, np.zeros(6), _x(fast, q), np.zeros(3), np.zeros(3))
    tau = ctrl.compute(*args)
    assert ctrl.status in (TickStatus.RELAXED, TickStatus.BRAKE)
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= fast.limits.tau_max)


@pytest.mark.filterwarnings("error")
def test_never_outputs_nan_on_garbage(robot):
    ctrl = TsidController(robot)
    rng = np.random.default_rng(11)
    for _ in range(200):
        q = rng.normal(0, 5, 6)
        v = rng.normal(0, 10, 6)
        ref = [rng.normal(0, 1e3, 3) for _ in range(3)]
        if rng.uniform() < 0.2:
            q[rng.integers(6)] = rng.choice([np.nan, np.inf, -np.inf])
        if rng.uniform() < 0.2:
            ref[rng.integers(3)][rng.integers(3)] = np.nan
        tau = ctrl.compute(q, v, *ref)
        assert np.all(np.isfinite(tau))
        assert np.all(np.abs(tau) <= robot.limits.tau_max)


def test_output_buffer_and_copies(robot):
    ctrl = TsidController(robot)
    q = robot.q0
    out = np.zeros(6)
    r = ctrl.compute(q, np.zeros(6), _x(robot, q), np.zeros(3), np.zeros(3), out=out)
    assert r is out
    t1 = ctrl.compute(q, np.zeros(6), _x(robot, q), np.zeros(3), np.zeros(3))
    t2 = ctrl.compute(q, np.zeros(6), _x(robot, q) + 0.05, np.zeros(3), np.zeros(3))
    assert not np.shares_memory(t1, t2) and not np.allclose(t1, t2)


def test_bad_arguments_raise(robot):
    with pytest.raises(ValueError, match="config"):
        TsidController(robot, config={"dt": 0.002})
    with pytest.raises(ValueError, match="robot"):
        TsidController("ur5")
    ctrl = TsidController(robot)
    with pytest.raises(ValueError, match="dt"):
        ctrl.compute(robot.q0, np.zeros(6), np.zeros(3), np.zeros(3), np.zeros(3), dt=-1.0)
    with pytest.raises(ValueError, match="q"):
        ctrl.reset(np.zeros(5))
    with pytest.raises(ValueError, match="R"):
        ctrl.set_orientation_reference(2 * np.eye(3))
    with pytest.raises(ValueError, match="finite"):
        ctrl.build_problem(np.full(6, np.nan), np.zeros(6), np.zeros(3), np.zeros(3), np.zeros(3))


def test_wrong_shapes_raise_naming_the_argument(robot):
    ctrl = TsidController(robot)
    z3 = np.zeros(3)
    with pytest.raises(ValueError, match="q must have shape"):
        ctrl.compute(np.zeros(5), np.zeros(6), z3, z3, z3)
    with pytest.raises(ValueError, match="x_ref must have shape"):
        ctrl.compute(robot.q0, np.zeros(6), np.zeros(2), z3, z3)


@pytest.mark.parametrize("orientation", [0.0, 0.1])
def test_stacked_reference_gives_the_same_torque(robot, orientation):
    """compute_stacked (the loop's path, reference rows in one block) == compute, tick by tick,
    including the PID integral they carry from tick to tick."""
    a = TsidController(robot, _config(orientation))
    b = TsidController(robot, _config(orientation))
    for q, v, x, xd, xdd in _sample_states(robot, 20, seed=5):
        ta = a.compute(q, v, x, xd, xdd)
        tb = b.compute_stacked(q, v, np.stack([x, xd, xdd]))
        np.testing.assert_allclose(tb, ta, rtol=1e-9, atol=1e-9)  # rounding apart (SIMD alignment)
        assert a.status == b.status
    np.testing.assert_allclose(b.pid.integral, a.pid.integral, rtol=1e-12, atol=1e-15)
    with pytest.raises(ValueError, match="ref must have shape"):
        b.compute_stacked(robot.q0, np.zeros(6), np.zeros((2, 3)))
