"""Defects found by fuzzing the closed loop (issue: robustness campaign), each at its root."""

from __future__ import annotations

import numpy as np
import pytest

from wbc_dmp.dmp import Dmp, DmpConfig
from wbc_dmp.dmp.primitive import MAX_KERNELS
from wbc_dmp.sim.demos import reach_demo


@pytest.mark.parametrize(("n_kernels", "alpha"), [(110, 4.0), (300, 4.0), (100, 2.0), (MAX_KERNELS, 4.0)])
def test_exponential_output_stays_finite_after_convergence(n_kernels, alpha):
    # the raw kernel sum becomes subnormal far from every centre; the output used to turn NaN for ever
    t, Y = reach_demo()
    dmp = Dmp.fit(t, Y, system="exponential", n_kernels=n_kernels, alpha=alpha)
    r = dmp.rollout(dt=0.002, deadline=4.0, t_end=30.0)
    assert np.isfinite(r.x).all() and np.isfinite(r.xdd).all()
    np.testing.assert_allclose(r.x[-1], Y[-1], atol=1e-3)


def test_kernel_count_has_an_upper_bound_named_in_the_error():
    with pytest.raises(ValueError, match=rf"n_kernels must be <= {MAX_KERNELS}.*1000000"):
        DmpConfig(n_kernels=10**6)


@pytest.mark.parametrize("accelerated", [False, True])
@pytest.mark.parametrize(("row", "value"), [(0, 1e3), (1, 1e4), (2, 1e9), (2, 1e300), (0, -1e200)])
def test_huge_reference_brakes_in_bounded_time(accelerated, row, value):
    """A finite but absurd reference (1e9 m/s^2 used to cost 8-23 ms a tick, 1e300 up to 2 s) is a fault:
    the controller brakes, within microseconds, on either path."""
    import time

    from wbc_dmp.control import TickStatus, TsidController
    from wbc_dmp.control.pid import REF_BOUND
    from wbc_dmp.robot import load_ur5
    from wbc_dmp.sim.experiments import controller_config

    if accelerated:
        pytest.importorskip("wbc_dmp.control._glue")
    assert value > REF_BOUND[row] or -value > REF_BOUND[row]
    robot = load_ur5()
    ctrl = TsidController(robot, controller_config(500.0), accelerated=accelerated)
    q, v = robot.q0.copy(), np.zeros(6)
    ref = np.zeros(9)
    ref[:3] = robot.tool_position(q)
    ctrl.compute_stacked(q, v, ref)  # the first tick (cold start) out of the timing
    ref[3 * row] += value
    t0 = time.perf_counter()
    tau = ctrl.compute_stacked(q, v, ref)
    wall = time.perf_counter() - t0
    assert ctrl.status == TickStatus.BRAKE
    assert np.isfinite(tau).all()
    assert wall < 5e-3  # loose: the unbounded reference took 8 ms to 2 s; a braking tick takes ~20 us


def test_reference_bound_is_the_same_on_both_paths():
    import re
    from pathlib import Path

    from wbc_dmp.control import pid

    src = (Path(pid.__file__).parent / "_glue.c").read_text()
    m = re.search(r"REF_BOUND\[3\] = \{([^}]*)\}", src)
    assert m is not None
    assert tuple(float(x) for x in m.group(1).split(",")) == pid.REF_BOUND
