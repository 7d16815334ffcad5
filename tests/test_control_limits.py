"""Joint position/velocity limits -> acceleration bounds (wbc_dmp.control.limits)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings, strategies as st

from wbc_dmp.control import JointAccelerationBounds, acceleration_bounds, is_viable
from wbc_dmp.robot import braking_torque_bounds, load_ur5

DT = 0.002


@pytest.fixture(scope="module")
def robot():
    return load_ur5()


@pytest.fixture(scope="module")
def lim(robot):
    L = robot.limits
    return dict(
        q_min=np.array(L.q_min),
        q_max=np.array(L.q_max),
        v_max=np.array(L.v_max),
        brake_accel=np.array(robot.brake_accel),
    )


def _bounds(q, v, lim, dt=DT):
    return acceleration_bounds(q, v, dt, lim["q_min"], lim["q_max"], lim["v_max"], lim["brake_accel"])


def test_fast_implementation_matches_reference(lim):
    fast = JointAccelerationBounds(lim["q_min"], lim["q_max"], lim["v_max"], lim["brake_accel"], DT)
    rng = np.random.default_rng(0)
    span = lim["q_max"] - lim["q_min"]
    for _ in range(3000):
        q = rng.uniform(lim["q_min"] - 0.05 * span, lim["q_max"] + 0.05 * span)
        v = rng.uniform(-1.3, 1.3, 6) * lim["v_max"]
        lo, hi = _bounds(q, v, lim)
        lo2, hi2 = fast.compute(q, v)
        np.testing.assert_allclose(lo2, lo, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(hi2, hi, rtol=1e-12, atol=1e-9)
    assert fast.crossings > 0, "the sample should include crossing bounds"


def test_at_the_limit_moving_towards_it_gives_a_braking_bound(lim):
    b = lim["brake_accel"]
    for j in range(6):
        for v_j in (0.01, 0.5, 2.0):
            q = 0.5 * (lim["q_min"] + lim["q_max"])
            v = np.zeros(6)
            q[j], v[j] = lim["q_max"][j], v_j
            lo, hi = _bounds(q, v, lim)
            assert hi[j] < 0.0, f"joint {j} at q_max moving up must be told to brake, got hi={hi[j]}"
            assert hi[j] >= -b[j] - 1e-9, "never more braking than the drives deliver"
            assert lo[j] <= hi[j]
            # mirror image
            q[j], v[j] = lim["q_min"][j], -v_j
            lo, hi = _bounds(q, v, lim)
            assert lo[j] > 0.0 and lo[j] <= b[j] + 1e-9


def test_braking_curve_is_respected_before_the_limit(lim):
    """Just inside the braking curve v = sqrt(2 b d), a = hi keeps v+ under the curve."""
    b = lim["brake_accel"][0]
    for d in (0.01, 0.1, 0.5):
        q = 0.5 * (lim["q_min"] + lim["q_max"])
        q[0] = lim["q_max"][0] - d
        v = np.zeros(6)
        v[0] = min(np.sqrt(2 * b * d), lim["v_max"][0])
        lo, hi = _bounds(q, v, lim)
        a = hi[0]
        v1 = v[0] + DT * a
        q1 = q[0] + DT * v[0] + 0.5 * DT**2 * a
        assert v1 <= np.sqrt(2 * b * max(lim["q_max"][0] - q1, 0.0)) + 1e-9
        assert q1 <= lim["q_max"][0] + 1e-12


_ROBOT = load_ur5()


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 5), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.integers(0, 2**31 - 1))
def test_recursive_feasibility_of_the_double_integrator(j, x0, v0, seed):
    """From any viable state, any acceleration in [lo, hi] keeps the next state viable; so a
    joint pushed by a random admissible acceleration for 1000 ticks never leaves its limits."""
    robot = _ROBOT
    L = robot.limits
    q_min, q_max, v_max, b = L.q_min[j], L.q_max[j], L.v_max[j], robot.brake_accel[j]
    lim1 = dict(q_min=np.array([q_min]), q_max=np.array([q_max]), v_max=np.array([v_max]), brake_accel=np.array([b]))
    q = np.array([q_min + (x0 + 1.0) / 2.0 * (q_max - q_min)])
    v = np.array([v0 * v_max])
    if not is_viable(q, v, **lim1)[0]:
        return
    rng = np.random.default_rng(seed)
    for _ in range(1000):
        lo, hi = _bounds(q, v, lim1)
        assert lo[0] <= hi[0]
        # push hard: mostly the extremes of the admissible interval
        u = rng.choice([0.0, 1.0, rng.uniform()], p=[0.4, 0.4, 0.2])
        a = lo + u * (hi - lo)
        q = q + DT * v + 0.5 * DT**2 * a
        v = v + DT * a
        assert is_viable(q, v, **lim1, tol=1e-9)[0], f"left the viable set at q={q}, v={v}"


def test_crossing_bounds_resolve_towards_braking(lim):
    """A non-viable state past the upper limit and too fast downwards: the position side asks
    for a < 0, the velocity side for a > 0. The resolution brakes the current motion."""
    b = lim["brake_accel"]
    q = 0.5 * (lim["q_min"] + lim["q_max"])
    v = np.zeros(6)
    q[2] = lim["q_max"][2] + 0.3  # past the upper limit
    v[2] = -1.5 * lim["v_max"][2]  # and over-speed downwards
    q[3] = lim["q_min"][3] - 0.3  # mirror image on another joint
    v[3] = 1.5 * lim["v_max"][3]
    lo, hi = _bounds(q, v, lim)
    for j, sign in ((2, +1.0), (3, -1.0)):
        assert lo[j] == hi[j], "crossing bounds must collapse to one value"
        assert np.sign(hi[j]) == sign, "the value must decelerate the current motion"
        assert abs(hi[j]) <= b[j] + 1e-9, "and be achievable"
    # the other joints are untouched
    assert np.all(lo[[0, 1, 4, 5]] < hi[[0, 1, 4, 5]])


def test_bounds_never_demand_more_than_braking(lim):
    rng = np.random.default_rng(3)
    b = lim["brake_accel"]
    for _ in range(2000):
        q = rng.uniform(lim["q_min"] - 1.0, lim["q_max"] + 1.0)
        v = rng.uniform(-3.0, 3.0, 6) * lim["v_max"]
        lo, hi = _bounds(q, v, lim)
        assert np.all(lo <= hi)
        assert np.all(hi >= -b - 1e-9) and np.all(lo <= b + 1e-9)


def test_braking_acceleration_is_achievable_within_the_torque_limits(robot):
    """|M(q)| b + |h(q, v)| <= tau_max (margined) on fresh states (not the estimator's sample),
    including the velocity-box vertices where the Coriolis terms peak: every joint acceleration
    with |q̈_j| <= b_j is then reachable, so the QP with these bounds is always feasible."""
    b = np.array(robot.brake_accel)
    tau = np.array(robot.limits.tau_max)
    H = robot.hard_limits
    rng = np.random.default_rng(12345)
    worst = 0.0
    for k in range(3000):
        q = rng.uniform(-np.pi, np.pi, 6)
        v = (rng.choice([-1.0, 1.0], 6) if k % 2 else rng.uniform(-1.0, 1.0, 6)) * H.v_max
        need = braking_torque_bounds(robot.model, q, v, b)
        worst = max(worst, float(np.max(need / tau)))
    assert worst <= 1.0, f"braking needs {worst:.3f} of the torque limit"
    assert worst > 0.5, "the estimate should not be absurdly conservative"
    # and a QP forcing the hardest braking on every joint at once stays feasible
    import proxsuite

    data = robot.create_data()
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 6)
        v = rng.choice([-1.0, 1.0], 6) * H.v_max
        M = pin.crba(robot.model, data, q)
        h = pin.nonLinearEffects(robot.model, data, q, v)
        qp = proxsuite.proxqp.dense.QP(6, 0, 6, box_constraints=True)
        brake = -np.sign(v) * b
        qp.init(H=np.eye(6), g=np.zeros(6), C=M, l=-tau - h, u=tau - h, l_box=brake, u_box=brake)
        qp.solve()
        assert qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED


def test_bad_arguments_raise(lim):
    with pytest.raises(ValueError, match="dt"):
        JointAccelerationBounds(lim["q_min"], lim["q_max"], lim["v_max"], lim["brake_accel"], 0.0)
    with pytest.raises(ValueError, match="brake_accel"):
        JointAccelerationBounds(lim["q_min"], lim["q_max"], lim["v_max"], -lim["brake_accel"], DT)
    with pytest.raises(ValueError, match="q_max"):
        JointAccelerationBounds(lim["q_max"], lim["q_min"], lim["v_max"], lim["brake_accel"], DT)
    with pytest.raises(ValueError, match="v_max"):
        JointAccelerationBounds(lim["q_min"], lim["q_max"], 0 * lim["v_max"], lim["brake_accel"], DT)
    with pytest.raises(ValueError, match="v_max"):
        JointAccelerationBounds(lim["q_min"], lim["q_max"], lim["v_max"][:3], lim["brake_accel"], DT)
