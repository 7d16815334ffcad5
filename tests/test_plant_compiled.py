"""The plant's compiled per-step arithmetic (wbc_dmp.robot._plant) against its numpy reference:
the same states, the same applied torques and the same record, step after step."""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import pytest

from wbc_dmp.robot import Plant, PlantConfig, load_ur5, plant as plant_mod

needs_plant = pytest.mark.skipif(
    plant_mod._plant is None or not plant_mod.ACCELERATED, reason="wbc_dmp.robot._plant not built or not selected"
)


@pytest.fixture(scope="module")
def robot():
    return load_ur5()


def _pair(robot, cfg=None):
    fast = Plant(robot, cfg)
    ref = Plant(robot, cfg)
    ref._kernel = None  # the numpy reference path
    assert fast._kernel is not None
    return fast, ref


def _same_record(a, b):
    for f in fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=f.name)


def _close(a, b):
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


@needs_plant
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # the numpy path's dot of 1e200
@pytest.mark.parametrize("friction", [False, True])
def test_compiled_plant_matches_numpy_through_saturation_braking_and_limit_crossings(robot, friction):
    cfg = PlantConfig(viscous=(0.5,) * 6, coulomb=(0.3,) * 6) if friction else PlantConfig()
    fast, ref = _pair(robot, cfg)
    seen = []
    for p in (fast, ref):
        p.observer = lambda t, zt, s=seen, p=p: s.append((id(p), t, zt.copy()))
    rng = np.random.default_rng(3)
    tau_max = np.asarray(robot.hard_limits.tau_max)
    t = 0.0
    for k in range(600):
        tau = rng.normal(0.0, 0.8, 6) * tau_max  # about a third of the joints clipped
        if k % 50 == 7:
            tau[rng.integers(6)] = math.nan  # a non-finite command: the braking one is held
        if k % 50 == 9:
            tau[:] = 1e200  # finite, but its square overflows: non-finite too
        if 300 <= k < 360:
            tau = np.sign(tau_max) * tau_max * 2.0  # drive every joint into its limits
        t += 0.002
        assert fast.step_to(t, tau) == ref.step_to(t, tau)
        _close(fast._zt, ref._zt)
        assert fast.braking == ref.braking
    _same_record(fast.record, ref.record)
    assert fast.record.any_violation and fast.record.nonfinite_commands > 0 and fast.record.saturated_commands.any()
    a = [(t, z) for i, t, z in seen if i == id(fast)]
    b = [(t, z) for i, t, z in seen if i == id(ref)]
    assert len(a) == len(b) == 1200
    for (ta, za), (tb, zb) in zip(a, b, strict=True):
        assert ta == tb
        _close(za, zb)


@needs_plant
def test_rk4_and_strided_commands_take_the_reference_path_or_the_same_numbers(robot):
    fast, ref = _pair(robot, PlantConfig(integrator="rk4"))
    tau = np.zeros(12)[::2]  # strided
    tau[:] = 5.0
    for p in (fast, ref):
        p.step_to(0.01, tau)
    _close(fast._zt, ref._zt)
    fast, ref = _pair(robot)
    big = np.full(6, 1e4)[::-1]  # reversed strides, all clipped
    for p in (fast, ref):
        p.step_to(0.01, big)
    _close(fast._zt, ref._zt)
    _same_record(fast.record, ref.record)


@needs_plant
def test_kernel_refuses_unbound_or_wrong_buffers(robot):
    from wbc_dmp.robot import _plant

    k = _plant.Kernel.__new__(_plant.Kernel)
    with pytest.raises(RuntimeError, match="not bound"):
        k.euler(np.zeros(6), 0.001)
    p = Plant(robot)
    with pytest.raises(ValueError, match="a:"):
        p._kernel.euler(np.zeros(5), 0.001)
    with pytest.raises(ValueError, match="tau"):
        p._kernel.command(np.zeros(6, dtype=np.float32))
    with pytest.raises(TypeError, match="already bound"):
        p._kernel.__init__()
    z = np.zeros(12)
    with pytest.raises(ValueError, match="halves"):
        _plant.Kernel(np.zeros(6), np.zeros(6), *([np.zeros(6)] + [z] * 4 + [np.zeros(6)] * 4))


def test_ci_builds_the_plant_module():
    """In CI the extension must have been built: a silent fallback would hide a missing compiler."""
    import os

    if not os.environ.get("CI") and plant_mod._plant is None:
        pytest.skip("wbc_dmp.robot._plant is not built here; outside CI it is optional")
    assert plant_mod._plant is not None, "wbc_dmp.robot._plant was not built (no C compiler or Python headers?)"
