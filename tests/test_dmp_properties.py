"""Property tests over random deadline profiles, and the comparison with a peer library."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from wbc_dmp.dmp import Dmp
from wbc_dmp.sim.scenarios import rotated_sinusoid

DT = 0.01
T_DEMO, Y_DEMO = rotated_sinusoid()
POLY = Dmp.fit(T_DEMO, Y_DEMO, system="polynomial")
EXPO = Dmp.fit(T_DEMO, Y_DEMO, system="exponential")


@st.composite
def deadline_profiles(draw):
    """Piecewise-constant T_hat with up to 3 changes, each made while s > delta.

    A change at t_c is kept only if the deadline in force then is still >= 0.1 s away (so the
    phase has not reached delta) and the new deadline leaves >= 0.2 s to go.
    """
    T = draw(st.floats(1.0, 4.0))
    changes, t_prev = [], 0.0
    for _ in range(draw(st.integers(0, 3))):
        t_c = round(draw(st.floats(t_prev + DT, t_prev + 2.0)), 2)
        if t_c > T - 0.1:
            break
        T_new = draw(st.floats(max(t_c + 0.2, 0.8), 4.5))
        changes.append((t_c, T_new))
        T, t_prev = T_new, t_c
    return changes, T


def profile_fn(T0, changes):
    def f(t):
        T = T0
        for t_c, T_new in changes:
            if t >= t_c - 1e-9:
                T = T_new
        return T

    return f


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(T0=st.floats(1.0, 4.0), prof=deadline_profiles())
def test_polynomial_meets_final_deadline_for_random_profiles(T0, prof):
    changes, _ = prof
    changes = [(t_c, T_new) for t_c, T_new in changes if t_c < T0 - 0.1] if changes else []
    # re-derive the final deadline with the profile as it is actually applied
    fn = profile_fn(T0, changes)
    T_final = fn(1e9)
    run = POLY.rollout(DT, deadline=fn, t_end=T_final + 1.0)
    # the phase: monotone, within [0, 1], tau > 0 always
    assert np.all(np.diff(run.s) <= 0.0)
    assert run.s.min() >= 0.0 and run.s.max() <= 1.0
    assert np.all(run.tau > 0.0)
    # the timing law's promise: s reaches delta within one control step of the final deadline
    k = int(np.argmax(run.s <= POLY.config.delta))
    assert run.s[k] <= POLY.config.delta
    assert abs(run.t[k] - T_final) <= DT + 1e-9, f"s <= delta at {run.t[k]:.3f}, deadline {T_final:.3f}"
    # the goal (mu = 1 % ball): in phase time the run is the nominal one, so the position enters
    # the ball where the nominal run does (within one step of its end) and that last step of
    # phase lasts DT * tau / tau_demo seconds once tau has been stretched (measured over 300
    # random profiles: 0.12 s early at worst, for a remaining time stretched 20x at s^2 = 0.07)
    assert run.converged
    lead = DT * run.tau[k] / POLY.tau_demo + DT
    assert -lead - 1e-9 <= run.final_time - T_final <= DT + 1e-9, f"{run.final_time:.3f} vs {T_final:.3f}"


@settings(max_examples=30, deadline=None)
@given(T0=st.floats(1.0, 4.0), prof=deadline_profiles())
def test_exponential_phase_monotone_and_tau_positive(T0, prof):
    changes, _ = prof
    fn = profile_fn(T0, [(t_c, T_new) for t_c, T_new in changes if t_c < T0 - 0.1])
    run = EXPO.rollout(DT, deadline=fn, t_end=fn(1e9) + 1.0)
    assert np.all(np.diff(run.s) <= 0.0)
    assert np.all(run.tau > 0.0) and np.all(np.isfinite(run.x))


def test_at_least_as_good_as_movement_primitives():
    """Formulation (7), exponential system, no temporal adaptation vs movement_primitives.dmp.DMP."""
    mp = pytest.importorskip("movement_primitives.dmp")
    peer = mp.DMP(n_dims=2, execution_time=2.0, dt=DT, n_weights_per_dim=100)
    peer.imitate(T_DEMO, Y_DEMO)
    peer.configure(start_y=Y_DEMO[0], goal_y=Y_DEMO[-1])
    _, Yp = peer.open_loop()
    n = len(T_DEMO)
    peer_rmse = float(np.sqrt(np.mean(np.sum((Yp[:n] - Y_DEMO) ** 2, axis=1))))
    ours = Dmp.fit(T_DEMO, Y_DEMO, system="exponential", law="constant", n_kernels=100)
    run = ours.rollout(DT, deadline=2.0, t_end=2.0)
    our_rmse = float(np.sqrt(np.mean(np.sum((run.x - Y_DEMO) ** 2, axis=1))))
    # measured: ours 5.5 mm, movement_primitives 21 mm
    assert our_rmse <= peer_rmse, f"ours {our_rmse:.4f} m, movement_primitives {peer_rmse:.4f} m"
