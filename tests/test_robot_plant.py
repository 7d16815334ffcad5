"""The simulated arm (wbc_dmp.robot.Plant)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from wbc_dmp.robot import Plant, PlantConfig, load_ur5

V0 = np.array([0.6, -0.5, 0.8, 1.0, -1.2, 1.5])


@pytest.fixture(scope="module")
def robot():
    return load_ur5()


def _energy_drift(robot, integrator):
    p = Plant(robot, PlantConfig(integrator=integrator), gravity=False, v=V0)
    E0 = p.energy()
    E = np.empty(2000)
    for k in range(2000):  # 2 s at 1 kHz, zero torque
        p.step()
        E[k] = p.energy()
    assert not p.record.any_violation
    return float(np.max(np.abs(E - E0)) / E0), p


def test_semi_implicit_euler_conserves_energy(robot):
    """Unactuated arm, no gravity, 2 s at 1 kHz, E0 = 1.03 J. Measured: max |E − E0| / E0 =
    6.1e-4 (a slow monotone drift: symplectic Euler is symplectic in (q, p = M v), not in the
    (q, v) it integrates). Tolerance 2e-3."""
    drift, _ = _energy_drift(robot, "semi_implicit_euler")
    assert drift < 2e-3, f"energy drift {drift:.2e}"


def test_rk4_conserves_energy(robot):
    """Same run with RK4. Measured: 2e-14. Tolerance 1e-9."""
    drift, _ = _energy_drift(robot, "rk4")
    assert drift < 1e-9, f"energy drift {drift:.2e}"


def test_integrators_agree(robot):
    _, p1 = _energy_drift(robot, "semi_implicit_euler")
    _, p2 = _energy_drift(robot, "rk4")
    assert np.max(np.abs(p1.q - p2.q)) < 5e-3


def test_gravity_compensation_holds_still(robot):
    p = Plant(robot)
    g = pin.computeGeneralizedGravity(robot.model, robot.create_data(), robot.q0)
    p.step_to(1.0, g)
    np.testing.assert_allclose(p.q, robot.q0, atol=1e-9)
    assert p.t == pytest.approx(1.0) and not p.record.any_violation


def test_zero_order_hold_and_clock(robot):
    p = Plant(robot)
    assert p.step_to(0.002, np.zeros(6)) == 2
    assert p.t == pytest.approx(0.002)
    assert p.step_to(0.001) == 0, "t_end in the past integrates nothing"
    tau = np.array([5.0, 0, 0, 0, 0, 0])
    p.set_torque(tau)
    p.step(3)
    np.testing.assert_array_equal(p.tau, tau)  # held, not reset
    # time is a step count: no accumulation drift
    p.reset(robot.q0)
    for k in range(1, 10001):
        p.step_to(k * 0.002)
    assert p.t == pytest.approx(20.0, abs=1e-12)
    with pytest.raises(ValueError, match="t_end"):
        p.step_to(math.nan)


def test_torque_saturates_like_a_drive(robot):
    p = Plant(robot)
    p.set_torque(np.array([1000.0, -1000.0, 10.0, 100.0, 0.0, -28.5]))
    np.testing.assert_allclose(p.tau, [150.0, -150.0, 10.0, 28.0, 0.0, -28.0])
    np.testing.assert_array_equal(p.record.saturated_commands, [1, 1, 0, 1, 0, 1])


def test_nonfinite_torque_is_replaced_by_braking_and_recorded(robot):
    p = Plant(robot, v=np.array([0.5, -0.5, 0.5, 1.0, 1.0, -1.0]))
    p.step_to(0.1, np.zeros(6))
    t_bad = p.t
    p.step_to(1.5, np.array([0.0, np.nan, 0.0, 0.0, 0.0, 0.0]))  # never raises
    assert p.record.nonfinite_commands == 1
    assert p.record.first_nonfinite_command == pytest.approx(t_bad)
    assert np.all(np.isfinite(p.q)) and np.all(np.isfinite(p.tau))
    assert np.max(np.abs(p.v)) < 0.05, "the safe command must stop the arm"
    assert np.all(np.abs(p.tau) <= robot.hard_limits.tau_max)
    p.step_to(1.6, np.full(6, np.inf))
    assert p.record.nonfinite_commands == 2
    p.set_torque(np.zeros(6))
    assert not p.braking


def test_limit_crossings_are_recorded_not_raised(robot):
    """The unactuated arm falls under gravity and spins through its limits."""
    p = Plant(robot)
    p.step_to(15.0, np.zeros(6))
    rec = p.record
    assert rec.any_violation
    j = int(np.argmax(rec.velocity_violations))
    assert rec.velocity_violations[j] > 0 and 0.0 < rec.first_velocity_violation[j] < 15.0
    assert np.all(np.isnan(rec.first_velocity_violation[rec.velocity_violations == 0]))
    assert rec.max_velocity_excess[j] > 0.0
    s = rec.summary()
    assert set(s) >= {"position_violations", "velocity_violations", "first_position_violation", "nonfinite_commands"}
    p.reset(robot.q0)
    assert not p.record.any_violation


def test_friction_dissipates(robot):
    cfg = PlantConfig(viscous=(1.0, 1.0, 1.0, 0.2, 0.2, 0.2), coulomb=(2.0, 2.0, 2.0, 0.5, 0.5, 0.5))
    p = Plant(robot, cfg, gravity=False, v=V0)
    E = [p.energy()]
    for _ in range(1000):
        p.step()
        E.append(p.energy())
    E = np.array(E)
    assert E[-1] < 1e-2 * E[0]
    assert np.all(np.diff(E) <= 1e-6 * E[0]), "friction must not inject energy"
    # off by default
    assert not Plant(robot)._friction


def test_bad_arguments_raise(robot):
    with pytest.raises(ValueError, match="config"):
        Plant(robot, {"dt": 0.001})
    p = Plant(robot)
    with pytest.raises(ValueError, match="q"):
        p.reset(np.zeros(5))
    with pytest.raises(ValueError, match="v"):
        p.reset(robot.q0, np.full(6, np.nan))
    with pytest.raises(ValueError, match="tau"):
        p.set_torque(np.zeros(7))
