"""The unit-quaternion DMP on the shared clock: properties, the tau-dot term, goal changes, and the
cross-check against movement_primitives' CartesianDMP."""

import copy
import math
import pickle

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from test_dmp_properties import deadline_profiles, profile_fn
from wbc_dmp.dmp import Dmp, OrientationReference, Reference
from wbc_dmp.dmp.orientation import angle_between, angular_velocity, quat_exp, quat_mul
from wbc_dmp.sim.demos import HOME_ORIENTATION, reach_pose_demo

DT = 0.01


def pose_demo(turn_deg=120.0, axis=(0.3, -0.5, 1.0), wobble=0.3, duration=2.0, q_start=(1.0, 0.0, 0.0, 0.0)):
    """A 3-D rotated sinusoid with the orientation turning by ``turn_deg`` about ``axis`` plus a
    sideways wobble of ``wobble`` rad (``sin^2``: the axis is not fixed, and the wobble ends at
    rest), from ``q_start``."""
    t = np.linspace(0.0, duration, int(round(duration / DT)) + 1)
    p = t / duration
    Y = np.stack(
        [p - 0.15 * np.sin(2 * np.pi * p), p + 0.15 * np.sin(2 * np.pi * p), 0.5 * p + 0.1 * np.sin(np.pi * p)], axis=1
    )
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    side = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    side /= np.linalg.norm(side)
    half = 0.5 * math.radians(turn_deg)
    Q = np.array(
        [
            quat_mul(quat_exp(tuple(half * pk * a + 0.5 * wobble * math.sin(math.pi * pk) ** 2 * side)), q_start)
            for pk in p
        ]
    )
    return t, Y, Q


T_D, Y_D, Q_D = pose_demo()
POSE = Dmp.fit(T_D, Y_D, orientation=Q_D)


def _angle_deg(a, b):
    return math.degrees(angle_between(a, b))


@st.composite
def demos(draw):
    ax = [draw(st.floats(-1.0, 1.0)) for _ in range(3)]
    if np.linalg.norm(ax) < 0.2:
        ax = [0.0, 0.0, 1.0]
    turn = draw(st.floats(20.0, 170.0))
    return dict(turn_deg=turn, axis=ax, wobble=draw(st.floats(0.0, 0.3)) * math.radians(turn))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(demo=demos(), T0=st.floats(1.0, 4.0), prof=deadline_profiles())
def test_unit_norm_and_arrival_by_the_deadline_for_random_demos_and_profiles(demo, T0, prof):
    t, Y, Q = pose_demo(**demo)
    dmp = Dmp.fit(t, Y, orientation=Q)
    changes = [(t_c, T_new) for t_c, T_new in prof[0] if t_c < T0 - 0.1]
    fn = profile_fn(T0, changes)
    T_final = fn(1e9)
    run = dmp.rollout(DT, deadline=fn, t_end=T_final + 0.5)
    # |q| = 1 at every step, to round-off
    assert np.max(np.abs(np.linalg.norm(run.q, axis=1) - 1.0)) <= 1e-12
    # q never jumps between hemispheres (consecutive samples within 90 deg of each other in R^4)
    assert np.all(np.einsum("ij,ij->i", run.q[1:], run.q[:-1]) > 0.0)
    # position and orientation finish together: converged (both criteria at one step) by the
    # deadline, within the position test's window (test_dmp_properties)
    assert run.converged
    k = int(np.argmax(run.s <= dmp.config.delta))
    lead = DT * run.tau[k] / dmp.tau_demo + DT
    assert -lead - 1e-9 <= run.final_time - T_final <= DT + 1e-9
    # at the deadline the tool frame is within mu of the turn of its goal orientation
    kT = int(round(T_final / DT)) + 1
    assert _angle_deg(run.q[kT], Q[-1]) <= dmp.config.mu * demo["turn_deg"] + 1e-6


def test_omega_is_the_derivative_of_q_and_omega_dot_carries_the_tau_dot_term():
    """A deadline moving smoothly (tau' != 0): omega' matches the finite difference of omega;
    without the - eta tau'/tau^2 term it would not."""
    dt = 0.002
    run = POSE.rollout(dt, deadline=lambda t: 2.0 + 0.8 * min(t, 1.0))
    W = angular_velocity(run.t, run.q)
    assert np.max(np.abs(W[3:-3] - run.w[3:-3])) <= 2e-3 * np.max(np.abs(run.w))
    fd = np.gradient(run.w, run.t, axis=0)
    m = (run.t > 0.05) & (run.t < 0.95)  # inside the ramp, away from its kinks
    err = np.max(np.abs(fd[m] - run.wd[m]))
    taudot = np.gradient(run.tau, run.t)
    without = run.wd + (run.w * run.tau[:, None]) * taudot[:, None] / run.tau[:, None] ** 2
    err_without = np.max(np.abs(fd[m] - without[m]))
    assert err <= 0.01 * np.max(np.abs(run.wd[m])) and err_without > 10 * err, (err, err_without)


def test_goal_orientation_change_mid_run_has_no_jump_in_omega_and_is_reached():
    ex = POSE.start(2.0)
    ref, ori = Reference.zeros(3), OrientationReference()
    g2 = quat_mul(quat_exp((0.0, 0.0, 0.5 * math.radians(40.0))), tuple(Q_D[-1]))
    W = []
    for k in range(300):
        ex.step(DT, 2.0, out=ref, goal_orientation=g2 if k == 80 else None, orientation_out=ori)
        W.append(ori.w.copy())
    W = np.array(W)
    dW = np.linalg.norm(np.diff(W, axis=0), axis=1)
    # the step across the change moves omega no more than its neighbours do (no jump)
    assert dW[80] <= 2.0 * max(dW[78], dW[79], dW[81]) + 1e-9
    assert _angle_deg(ex.orientation.q, g2) < 0.5
    assert ex.converged and ex.final_time <= 2.0 + DT


def test_q_and_minus_q_are_the_same_goal_and_the_home_orientation_has_no_flip():
    """The UR5's home orientation sits at w = 0, on the boundary between the hemispheres."""
    t, Y, Q = reach_pose_demo(turn_deg=100.0, duration=2.0, rate_hz=100.0)
    assert abs(Q[0][0]) < 1e-9
    dmp = Dmp.fit(t, Y, orientation=Q)
    a = dmp.rollout(DT, goal_orientation=Q[-1], q0=HOME_ORIENTATION)
    b = dmp.rollout(DT, goal_orientation=-Q[-1], q0=-np.asarray(HOME_ORIENTATION))
    ang = [angle_between(p, q) for p, q in zip(a.q, b.q, strict=False)]
    assert max(ang) < 1e-7
    for run in (a, b):
        assert np.all(np.einsum("ij,ij->i", run.q[1:], run.q[:-1]) > 0.0)


def test_cross_check_against_movement_primitives_cartesian_dmp():
    """Same demonstration, no temporal adaptation (constant deadline = the demonstration's).

    Measured (reach with a 60/120/170 deg turn, 2 s, 100 kernels each): ours (polynomial) vs
    CartesianDMP max 0.24/0.47/0.67 deg, mean 0.03/0.06/0.09 deg; the largest gap is at the end,
    where the demonstration arrives at full speed and neither forcing term (gated by the phase)
    can hold that speed: the two phase systems (polynomial (15) here, exponential with
    z(T) = 0.01 there), kernel placements and stiffnesses (K = 1000 vs 156.25) differ, and so
    does the way each lags there. Tolerance: max 0.5 % of the turn, mean 0.1 deg."""
    mp = pytest.importorskip("movement_primitives.dmp")
    for turn in (60.0, 120.0, 170.0):
        t, Y, Q = reach_pose_demo(turn_deg=turn, duration=2.0, rate_hz=100.0)
        peer = mp.CartesianDMP(execution_time=2.0, dt=DT, n_weights_per_dim=100)
        peer.imitate(t, np.hstack([Y, Q]))
        peer.configure(start_y=np.hstack([Y[0], Q[0]]), goal_y=np.hstack([Y[-1], Q[-1]]))
        _, P = peer.open_loop()
        for system in ("polynomial", "exponential"):
            run = Dmp.fit(t, Y, orientation=Q, system=system).rollout(DT, t_end=2.0)
            n = min(len(P), len(run.q))
            gap = np.array([_angle_deg(run.q[k], P[k, 3:]) for k in range(n)])
            assert gap.max() <= 0.005 * turn and gap.mean() <= 0.1, (turn, system, gap.max(), gap.mean())


def test_copies_of_a_full_pose_execution_step_the_same():
    ex = POSE.start(1.5)
    for _ in range(40):
        ex.step(DT, 1.5)
    copies = [copy.deepcopy(ex), pickle.loads(pickle.dumps(ex))]
    for _ in range(40):
        ex.step(DT, 1.2)
        for c in copies:
            c.step(DT, 1.2)
            np.testing.assert_array_equal(c.orientation_reference.block, ex.orientation_reference.block)
    assert copies[0].orientation.clock is copies[0].clock and copies[0].clock is not ex.clock


def test_bad_orientation_inputs_raise_naming_the_argument():
    with pytest.raises(ValueError, match="q0 must be a unit quaternion"):
        POSE.start(2.0, q0=[2.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="goal must be a finite quaternion"):
        POSE.start(2.0).set_goal_orientation([1.0, 0.0, 0.0])
    plain = Dmp.fit(T_D, Y_D)
    with pytest.raises(ValueError, match="goal_orientation: this DMP has no orientation"):
        plain.start(2.0, goal_orientation=[1.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"orientation\[3\] is not a unit quaternion"):
        Q = Q_D.copy()
        Q[3] *= 1.5
        Dmp.fit(T_D, Y_D, orientation=Q)
    with pytest.raises(ValueError, match="orientation must have shape"):
        Dmp.fit(T_D, Y_D, orientation=Q_D[:, :3])


def test_chart_form_and_udes_form_differ_little_on_a_curved_rotation():
    """Where the two formulations differ (the rotation axis moves: here a 120 deg turn with a
    sideways wobble of up to 0.6 rad), the gap to CartesianDMP is the fixed-axis gap plus what
    the formulation adds. Measured: max gap 3.424 / 3.424 / 3.425 deg for wobble 0 / 0.3 / 0.6
    rad, dominated by the peer's own reproduction error on this demonstration (which arrives at
    full speed: CartesianDMP 3.5 deg from the demonstration at worst, ours 0.7 deg)."""
    mp = pytest.importorskip("movement_primitives.dmp")
    gaps = []
    for wobble in (0.0, 0.6):
        t, Y, Q = pose_demo(turn_deg=120.0, wobble=wobble)
        peer = mp.CartesianDMP(execution_time=2.0, dt=DT, n_weights_per_dim=100)
        peer.imitate(t, np.hstack([Y, Q]))
        peer.configure(start_y=np.hstack([Y[0], Q[0]]), goal_y=np.hstack([Y[-1], Q[-1]]))
        _, P = peer.open_loop()
        run = Dmp.fit(t, Y, orientation=Q).rollout(DT, t_end=2.0)
        n = min(len(P), len(run.q))
        gap = np.array([_angle_deg(run.q[k], P[k, 3:]) for k in range(n)])
        ours = max(_angle_deg(run.q[k], Q[k]) for k in range(n))
        theirs = max(_angle_deg(P[k, 3:], Q[k]) for k in range(n))
        assert ours <= theirs
        gaps.append(gap)
    assert abs(gaps[1].max() - gaps[0].max()) < 0.05 and abs(gaps[1].mean() - gaps[0].mean()) < 0.1
