"""The plant's per-step arithmetic (wbc_dmp.robot.plant_step, one implementation) against an oracle:
the numpy statement of the drive saturation, the semi-implicit Euler step and the limit check that the
plant used before, kept here. Step after step: the same states, applied torques and record; and the
compiled module and its ``.py`` run as Python give the same numbers bit for bit."""

from __future__ import annotations

import math
import os
from dataclasses import fields

import numpy as np
import pinocchio as pin
import pytest

from wbc_dmp._compiled import PURE_PYTHON
from wbc_dmp.robot import Plant, PlantConfig, load_ur5, plant as plant_mod


@pytest.fixture(scope="module")
def robot():
    return load_ur5()


class OraclePlant:
    """The numpy plant step (frictionless, semi-implicit Euler), as written before the single source."""

    def __init__(self, robot):
        lim = robot.hard_limits
        self.model, self.data = robot.model, robot.model.createData()
        self.q_min, self.q_max = np.array(lim.q_min), np.array(lim.q_max)
        self.v_max, self.tau_max = np.array(lim.v_max), np.array(lim.tau_max)
        self.brake_D = np.array(PlantConfig().brake_damping)
        n = 6
        self.q, self.v = np.array(robot.q0, dtype=float), np.zeros(n)
        self.tau_applied = np.zeros(n)
        self.braking = False
        self.saturated = np.zeros(n, dtype=np.int64)
        self.nonfinite = 0
        self.violations = 0

    def set_torque(self, tau):
        s = float(np.dot(tau, tau))
        if not math.isfinite(s):
            self.braking = True
            self.nonfinite += 1
            return
        self.braking = False
        cmd = np.maximum(np.minimum(tau, self.tau_max), -self.tau_max)
        if float(np.dot(cmd, cmd)) != s:
            self.saturated += np.abs(tau) > self.tau_max
        self.tau_applied = cmd

    def step(self, dt):
        if self.braking:
            g = pin.computeGeneralizedGravity(self.model, self.data, self.q)
            self.tau_applied = np.maximum(np.minimum(g - self.brake_D * self.v, self.tau_max), -self.tau_max)
        a = pin.aba(self.model, self.data, self.q, self.v, self.tau_applied).copy()
        a *= dt
        self.v += a
        self.q += self.v * dt
        z = np.concatenate([self.q, self.v])
        mid = np.concatenate([0.5 * (self.q_max + self.q_min), np.zeros(6)])
        half = np.concatenate([0.5 * (self.q_max - self.q_min), self.v_max])
        if not (np.abs(z - mid) - half).max() <= 0.0:
            self.violations += 1


def _commands(robot, n, seed=3):
    """Random commands, about a third of the joints clipped, with non-finite ones (NaN, a square
    that overflows) and a stretch driving every joint into its limits."""
    rng = np.random.default_rng(seed)
    tau_max = np.asarray(robot.hard_limits.tau_max)
    out = []
    for k in range(n):
        tau = rng.normal(0.0, 0.8, 6) * tau_max
        if k % 50 == 7:
            tau[rng.integers(6)] = math.nan
        if k % 50 == 9:
            tau[:] = 1e200
        if 300 <= k < 360:
            tau = tau_max * 2.0
        out.append(tau)
    return out


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # the oracle's dot of 1e200
def test_plant_matches_the_numpy_oracle_through_saturation_braking_and_limit_crossings(robot):
    plant, oracle = Plant(robot), OraclePlant(robot)
    crossed = 0
    for k, tau in enumerate(_commands(robot, 600)):
        plant.set_torque(tau)
        oracle.set_torque(tau)
        for _ in range(2):
            before = plant.record.position_violations.sum() + plant.record.velocity_violations.sum()
            plant.step()
            oracle.step(plant.dt)
            crossed += plant.record.position_violations.sum() + plant.record.velocity_violations.sum() > before
            np.testing.assert_array_equal(plant.q, oracle.q, err_msg=str(k))
            np.testing.assert_array_equal(plant.v, oracle.v, err_msg=str(k))
            np.testing.assert_array_equal(plant.tau, oracle.tau_applied, err_msg=str(k))
        assert plant.braking == oracle.braking
    assert crossed == oracle.violations > 0
    np.testing.assert_array_equal(plant.record.saturated_commands, oracle.saturated)
    assert plant.record.nonfinite_commands == oracle.nonfinite > 0 and plant.record.saturated_commands.any()


def _same_record(a, b):
    for f in fields(a):
        np.testing.assert_array_equal(np.asarray(getattr(a, f.name)), np.asarray(getattr(b, f.name)), err_msg=f.name)


@pytest.mark.skipif(not plant_mod.ACCELERATED, reason="wbc_dmp.robot.plant_step not compiled (or pure Python asked)")
@pytest.mark.parametrize(
    "cfg", [PlantConfig(), PlantConfig(viscous=(0.5,) * 6, coulomb=(0.3,) * 6), PlantConfig(integrator="rk4")]
)
def test_compiled_and_python_runs_of_the_one_source_agree_bit_for_bit(robot, cfg):
    fast, slow = Plant(robot, cfg, accelerated=True), Plant(robot, cfg, accelerated=False)
    seen: list = []
    for p in (fast, slow):
        p.observer = lambda t, zt, p=p: seen.append((id(p), t, zt.copy()))
    t = 0.0
    for tau in _commands(robot, 200):
        t += 0.002
        assert fast.step_to(t, tau) == slow.step_to(t, tau)
        np.testing.assert_array_equal(fast.q, slow.q)
        np.testing.assert_array_equal(fast.v, slow.v)
        assert fast.braking == slow.braking
    _same_record(fast.record, slow.record)
    a = [(t, z) for i, t, z in seen if i == id(fast)]
    b = [(t, z) for i, t, z in seen if i == id(slow)]
    assert len(a) == len(b) == 400
    for (ta, za), (tb, zb) in zip(a, b, strict=True):
        assert ta == tb
        np.testing.assert_array_equal(za, zb)


def test_strided_swapped_and_float32_commands_are_read_as_their_values(robot):
    ref = Plant(robot)
    ref.step_to(0.01, np.full(6, 5.0))
    for tau in (np.full(12, 5.0)[::2], np.full(6, 5.0).astype(">f8"), np.full(6, 5.0, dtype=np.float32), [5.0] * 6):
        p = Plant(robot)
        p.step_to(0.01, tau)  # type: ignore[arg-type]
        np.testing.assert_array_equal(p.q, ref.q)
    big = np.full(6, 1e4)[::-1]  # reversed strides, all clipped
    p = Plant(robot)
    p.step_to(0.01, big)
    np.testing.assert_array_equal(p.tau, np.asarray(robot.hard_limits.tau_max))
    assert np.all(p.record.saturated_commands == 1)


def test_a_reused_command_buffer_is_read_afresh(robot):
    """The step keeps the buffer of the last command array it was given: writing into that array
    and handing it over again must give the new values."""
    p, ref = Plant(robot), Plant(robot)
    tau = np.zeros(6)
    for k in range(20):
        tau[:] = 3.0 * math.sin(k)
        p.step_to((k + 1) * 0.002, tau)
        ref.step_to((k + 1) * 0.002, tau.copy())
        np.testing.assert_array_equal(p.q, ref.q)


def test_accelerated_needs_the_compiled_module(robot):
    if plant_mod.ACCELERATED:
        assert Plant(robot).accelerated
    else:
        with pytest.raises(ValueError, match="accelerated"):
            Plant(robot, accelerated=True)
    assert not Plant(robot, accelerated=False).accelerated


def test_ci_builds_the_plant_module():
    """In CI the module must have been compiled: a silent fallback would hide a missing compiler."""
    if PURE_PYTHON:
        assert not plant_mod.ACCELERATED
        return
    if not os.environ.get("CI") and not plant_mod.ACCELERATED:
        pytest.skip("wbc_dmp.robot.plant_step is not compiled here; outside CI it is optional")
    assert plant_mod.ACCELERATED, "wbc_dmp.robot.plant_step was not compiled (no Cython or C compiler?)"
