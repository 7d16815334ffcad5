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
        from wbc_dmp.control import tsid

        if not tsid.ACCELERATED:
            pytest.skip("wbc_dmp.control.tick_step is not compiled")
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
    # loose: the unbounded reference took 8 ms to 2 s; a braking tick takes ~20 us compiled, ~0.3 ms as Python
    assert wall < (5e-3 if accelerated else 50e-3)


@pytest.mark.parametrize("accelerated", [False, True])
def test_reference_bound_is_where_the_controller_brakes(accelerated):
    """A reference just inside pid.REF_BOUND is tracked, one just beyond it brakes (each of x, xd, xdd),
    with the compiled arithmetic and with its Python."""
    import numpy as np

    from wbc_dmp.control import TickStatus, TsidController, pid, tsid
    from wbc_dmp.robot import load_ur5

    if accelerated and not tsid.ACCELERATED:
        pytest.skip("wbc_dmp.control.tick_step is not compiled")
    robot = load_ur5()
    ctrl = TsidController(robot, accelerated=accelerated)
    x = robot.tool_position(robot.q0)
    q, v = robot.q0, np.zeros(6)
    for row, bound in enumerate(pid.REF_BOUND):
        for scale, want in ((0.999, TickStatus.SOLVED), (1.001, TickStatus.BRAKE)):
            ref = np.stack([x, np.zeros(3), np.zeros(3)])
            ref[row, 1] += scale * bound
            ctrl.reset(robot.q0)
            ctrl.compute_stacked(q, v, ref)
            assert ctrl.status in ((want, TickStatus.COLD_RETRY) if want == TickStatus.SOLVED else (want,)), (
                row,
                scale,
            )


# ------------------------------------------------------------------------------------ demonstrations
def test_demonstration_returning_to_its_start_is_rejected_by_name():
    t, Y = reach_demo()
    Y = Y.copy()
    Y[-1] = Y[0] + 2e-16  # back at the start within round-off: (8) would scale its shape by 1e15
    with pytest.raises(ValueError, match=r"^Y: the demonstration ends .* from its start"):
        Dmp.fit(t, Y)
    Dmp.fit(t, Y, spatial="none")  # without roto-dilation nothing divides by the displacement


@pytest.mark.parametrize(("arg", "scale"), [("Y", 1e200), ("Y", 1e7), ("t", 1e200)])
def test_demonstration_values_that_overflow_the_fit_are_rejected_by_name(arg, scale):
    t, Y = reach_demo()
    kw = dict(t=t * scale if arg == "t" else t, Y=Y * scale if arg == "Y" else Y)
    with pytest.raises(ValueError, match=rf"^{arg}: values up to .* exceed"):
        Dmp.fit(kw["t"], kw["Y"])


def test_complex_input_is_rejected_not_truncated():
    import warnings

    from wbc_dmp.control import TsidController
    from wbc_dmp.robot import Plant, load_ur5
    from wbc_dmp.sim.experiments import controller_config

    t, Y = reach_demo()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not even a ComplexWarning: an error
        with pytest.raises(ValueError, match="^Y must be a real numeric array, got complex"):
            Dmp.fit(t, Y + 1j)
        ex = Dmp.fit(t, Y).start(10.0)
        with pytest.raises(ValueError, match="^goal must be a real numeric array of shape \\(3,\\), got complex"):
            ex.step(0.01, 10.0, goal=np.array([0.3 + 1j, 0.0, 0.2]))
        robot = load_ur5()
        ctrl = TsidController(robot, controller_config(500.0))
        q = np.asarray(robot.q0, float)
        with pytest.raises(ValueError, match="^q must be a real numeric array of shape \\(6,\\), got complex"):
            ctrl.compute_stacked(q + 0j, np.zeros(6), np.zeros(9))
        plant = Plant(robot)
        with pytest.raises(ValueError, match="^q must be a real"):
            plant.reset(q + 1j)
        with pytest.raises(ValueError, match="^tau must be a real"):
            plant.set_torque(np.zeros(6) + 1j)


# ------------------------------------------------------------------------------------ step arguments
@pytest.fixture(scope="module")
def execution():
    t, Y = reach_demo()
    return Dmp.fit(t, Y).start(10.0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (
            dict(deadline=np.array([10.0, 11.0])),
            r"^deadline must be a finite real number > 0 \(a scalar, s\), got array",
        ),
        (dict(deadline=10.0 + 1j), r"^deadline must be a finite real number > 0"),
        (dict(deadline="10"), r"^deadline must be a finite real number > 0"),
        (dict(dt=np.array([0.01, 0.02])), r"^dt must be a finite real number > 0"),
        (dict(out=np.zeros(9)), r"^out must be a Reference \(e.g. Reference.zeros\(3\)\), got ndarray"),
        (dict(goal=np.array(["a", None, 3], dtype=object)), r"^goal must be a real numeric array of shape \(3,\)"),
        (dict(goal_velocity=[1j, 0, 0]), r"^goal_velocity must be a real numeric array of shape \(3,\), got complex"),
    ],
)
def test_bad_step_arguments_are_named(execution, kwargs, message):
    args = dict(dt=0.01, deadline=10.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        execution.step(args.pop("dt"), args.pop("deadline"), **args)


def test_reference_row_assignment_stays_in_the_block(execution):
    from wbc_dmp.dmp import Reference

    ref = Reference.zeros(3)
    ref.x = np.ones(3)  # used to rebind the attribute: the step then wrote a block nobody read
    assert ref.block is not None and np.all(ref.block[0] == 1.0)
    execution.step(0.01, 10.0, out=ref)
    assert np.array_equal(ref.x, ref.block[0]) and not np.all(ref.x == 1.0)
    with pytest.raises(ValueError, match=r"^xd must have shape \(3,\), got \(2,\)"):
        ref.xd = np.ones(2)


def test_list_reference_is_accepted_by_the_controller():
    from wbc_dmp.control import TsidController
    from wbc_dmp.robot import load_ur5
    from wbc_dmp.sim.experiments import controller_config

    robot = load_ur5()
    ctrl = TsidController(robot, controller_config(500.0))
    q = np.asarray(robot.q0, float)
    ref = [*robot.tool_position(q).tolist(), *[0.0] * 6]
    tau = ctrl.compute_stacked(q, np.zeros(6), ref)
    np.testing.assert_allclose(tau, ctrl.compute_stacked(q, np.zeros(6), np.array(ref)), atol=1e-6)
    with pytest.raises(ValueError, match=r"^ref must be a real numeric array of shape \(3, 3\) or \(9,\)"):
        ctrl.compute_stacked(q, np.zeros(6), [[0.0, 1.0], [2.0]])


# ------------------------------------------------------------------------------------ size limits
def test_rollout_and_plant_horizons_are_bounded_with_clear_errors():
    from wbc_dmp.robot import Plant, load_ur5

    t, Y = reach_demo()
    with pytest.raises(ValueError, match=r"^dt: t_end / dt = .* steps; a rollout records at most"):
        Dmp.fit(t, Y).rollout(dt=1e-9)  # was a MemoryError (115 GiB)
    with pytest.raises(ValueError, match=r"^t_end: 1000000000.0 s is .* physics steps"):
        Plant(load_ur5()).step_to(1e9)  # never returned
