"""The public closed-loop API (``from wbc_dmp.sim import ClosedLoop, StaticTarget, TrackerSensor``): light to
import, arguments of the wrong kind named at construction, a number as the deadline, faults that would never
fire refused, demonstrations implausible in metres refused, recorded targets, the per-tick log as a file and
its figure."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from wbc_dmp.sim import ClosedLoop, FaultPlan, RecordedTarget, StaticTarget, TrackerSensor


@pytest.fixture(scope="module")
def parts():
    from wbc_dmp.control import TsidController
    from wbc_dmp.robot import load_ur5
    from wbc_dmp.sim.experiments import controller_config, experiment_dmp

    robot = load_ur5()
    return robot, experiment_dmp(), TsidController(robot, controller_config(125.0))


@pytest.fixture(scope="module")
def short_log(parts):
    robot, dmp, ctrl = parts
    loop = ClosedLoop(robot, dmp, ctrl, TrackerSensor(StaticTarget([0.35, -0.10, 0.15])))
    return loop.run(12.0, 0.5)


def test_public_names_import_lightly():
    """``import wbc_dmp.sim`` loads neither Pinocchio nor the runner; the names come on first use."""
    code = (
        "import sys, wbc_dmp.sim as s; light = 'pinocchio' not in sys.modules and 'wbc_dmp.sim.runner' not in "
        "sys.modules; from wbc_dmp.sim import ClosedLoop, StaticTarget, TrackerSensor, faults; "
        "print(light, ClosedLoop.__module__, StaticTarget.__module__, TrackerSensor.__module__, faults.__name__)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["True", "wbc_dmp.sim.runner", "wbc_dmp.sim.target", "wbc_dmp.sim.target", "wbc_dmp.sim.faults"]
    import wbc_dmp.sim as sim

    assert set(sim.__all__) <= set(dir(sim))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        sim.nope  # noqa: B018


@pytest.mark.parametrize(
    ("arg", "bad", "exc", "words"),
    [
        ("sensor", np.zeros(3), TypeError, ["sensor", "TrackerSensor", "ndarray", "poll"]),
        ("sensor", object(), TypeError, ["sensor", "object"]),
        ("robot", None, TypeError, ["robot", "Robot", "NoneType"]),
        ("dmp", "demo.csv", TypeError, ["dmp", "Dmp", "str"]),
        ("controller", {}, TypeError, ["controller", "TsidController", "dict"]),
        ("plant", 3.0, TypeError, ["plant", "Plant", "float"]),
        ("frontend", "eq22", TypeError, ["frontend", "FrontEndConfig", "str"]),
        ("supervisor", 1, TypeError, ["supervisor", "DeadlineSupervisor", "int"]),
        ("use_goal_velocity", "yes", TypeError, ["use_goal_velocity", "'yes'"]),
    ],
)
def test_a_wrong_argument_is_named_at_construction(parts, arg, bad, exc, words):
    robot, dmp, ctrl = parts
    kw = dict(robot=robot, dmp=dmp, controller=ctrl, sensor=TrackerSensor(StaticTarget([0.35, -0.1, 0.15])))
    kw[arg] = bad
    with pytest.raises(exc) as info:
        ClosedLoop(**kw)
    for w in words:
        assert w in str(info.value), (w, str(info.value))


def test_a_sensor_with_a_bad_period_is_a_value_error(parts):
    robot, dmp, ctrl = parts
    sensor = TrackerSensor(StaticTarget([0.35, -0.1, 0.15]))
    sensor.period = 0.0
    with pytest.raises(ValueError, match="sensor: its period"):
        ClosedLoop(robot, dmp, ctrl, sensor)


def test_run_takes_a_number_as_deadline_as_rollout_does(parts, short_log):
    """``run(12.0, ...)`` is the run of the constant profile ``t -> 12.0``, bit for bit; a deadline that is no
    time > 0 or no callable is refused before the run, naming ``deadline``."""
    robot, dmp, ctrl = parts
    loop = ClosedLoop(robot, dmp, ctrl, TrackerSensor(StaticTarget([0.35, -0.10, 0.15])))
    same = loop.run(lambda t: 12.0, 0.5)
    for k in ("q", "tau", "ref_x", "deadline", "s"):
        assert np.array_equal(getattr(short_log, k), getattr(same, k)), k
    assert np.all(short_log.deadline == 12.0)
    assert loop.run(np.float64(12.0), 0.1).deadline[0] == 12.0 and loop.run(12, 0.1).deadline[0] == 12.0
    for bad, exc in (
        ("12", TypeError),
        (None, TypeError),
        (-1.0, ValueError),
        (math.nan, ValueError),
        (True, TypeError),
    ):
        with pytest.raises(exc, match="deadline"):
            loop.run(bad, 0.1)


def test_a_fault_after_the_run_s_end_is_refused(parts):
    """``--fault dropout:2@1e9``: a fault that would never fire is a ValueError naming it and the run's end,
    from the loop and from run_experiment (before any simulation)."""
    robot, dmp, ctrl = parts
    loop = ClosedLoop(robot, dmp, ctrl, TrackerSensor(StaticTarget([0.35, -0.10, 0.15])))
    with pytest.raises(ValueError, match=r"'qp-fail:5@2'.*starts at 2 s, after the run's end at 1 s"):
        loop.run(12.0, 1.0, faults=FaultPlan(["qp-fail:5@2"]))
    from wbc_dmp.sim.experiments import run_experiment

    with pytest.raises(ValueError, match=r"'dropout:2@1e\+09'.*after the run's end at 43 s"):
        run_experiment("E-3", faults=["dropout:2@1e9"])
    FaultPlan(["qp-fail:5@1"]).check_start_times(1.0)  # at the end: fires on the last tick


def test_a_demonstration_in_millimetres_is_refused(parts, tmp_path):
    """By the file reader (extent > 2 m, or a start > 3 m from the base) and by the loop (a start or end
    farther than twice the arm's reach), each naming millimetres."""
    from wbc_dmp.dmp import Dmp
    from wbc_dmp.dmp.demo_file import read_demo, read_target, write_demo
    from wbc_dmp.sim.demos import REACH_CSV, load_demo

    t, Y = load_demo(REACH_CSV)
    write_demo(tmp_path / "mm.csv", t, 1000.0 * Y)
    with pytest.raises(ValueError, match=r"mm\.csv: the movement spans .* m along .*millimetres"):
        read_demo(tmp_path / "mm.csv")
    small = 1000.0 * Y * 1e-3  # metres again, but offset 5 m away: a start far outside any reach
    write_demo(tmp_path / "far.csv", t, small + [5.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"its start .* m from the robot's base.*millimetres"):
        read_demo(tmp_path / "far.csv")
    write_demo(tmp_path / "still.csv", t, np.tile(Y[0], (len(t), 1)))
    with pytest.raises(ValueError, match="apart"):
        read_demo(tmp_path / "still.csv")
    assert read_target(tmp_path / "still.csv")[1].shape == (len(t), 3)  # a target may stand still
    robot, dmp, ctrl = parts
    far = Dmp.fit(t, Y + [2.5, 0.0, 0.0], config=dmp.config)  # within the reader's bound, not the arm's
    sensor = TrackerSensor(StaticTarget([0.35, -0.1, 0.15]))
    with pytest.raises(ValueError, match=r"dmp: its demonstration's start .*reach.*millimetres"):
        ClosedLoop(robot, far, ctrl, sensor)


def test_recorded_target_replays_a_path_from_the_run_s_start():
    tg = RecordedTarget([10.0, 11.0, 13.0], [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 2.0, 0.0]])
    np.testing.assert_allclose(tg.position(0.5), [0.5, 0.0, 0.0])
    np.testing.assert_allclose(tg.position(2.0), [1.0, 1.0, 0.0])
    np.testing.assert_allclose(tg.position(-1.0), [0.0, 0.0, 0.0])  # the ends hold
    np.testing.assert_allclose(tg.position(99.0), [1.0, 2.0, 0.0])
    np.testing.assert_allclose(tg.velocity(2.0), [0.0, 1.0, 0.0])
    np.testing.assert_allclose(tg.velocity(5.0), [0.0, 0.0, 0.0])
    np.testing.assert_allclose(tg.positions(np.array([0.5, 2.0])), [[0.5, 0.0, 0.0], [1.0, 1.0, 0.0]])
    with pytest.raises(ValueError, match="t must be"):
        RecordedTarget([0.0, 0.0], np.zeros((2, 3)))
    with pytest.raises(ValueError, match="X must be"):
        RecordedTarget([0.0, 1.0], [[0.0, 0.0, math.nan], [0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="position must be a finite 3-vector"):
        StaticTarget([0.3, 0.1])


def test_the_per_tick_log_round_trips_with_units(short_log, tmp_path):
    """``run --log``: CSV (units in the header) and .npz hold the same per-tick values as the RunLog."""
    from wbc_dmp.sim.logfile import csv_header, log_arrays, read_run_log, write_run_log

    head = csv_header()
    for need in ("t [s]", "q1 [rad]", "v6 [rad/s]", "tau3 [N·m]", "tool_x [m]", "reference_z [m]", "target_y [m]"):
        assert need in head
    assert "goal_x [m]" in head and all("[" in h and h.endswith("]") for h in head)
    want = log_arrays(short_log)
    for name in ("log.csv", "log.npz"):
        got = read_run_log(write_run_log(tmp_path / name, short_log))
        assert got["units"]["tau"] == "N·m" and got["units"]["goal"] == "m"
        for k, v in want.items():
            np.testing.assert_array_equal(got[k], v, err_msg=f"{name}: {k}")
    assert (tmp_path / "log.csv").read_text(encoding="utf-8").splitlines()[0] == ",".join(head)
    assert len((tmp_path / "log.csv").read_text().splitlines()) == len(short_log.t) + 1
    with pytest.raises(ValueError, match="path: unsupported log file type '.txt'"):
        write_run_log(tmp_path / "log.txt", short_log)


def test_the_run_figure_names_every_axis_with_its_unit(short_log, tmp_path):
    import matplotlib.pyplot as plt

    from wbc_dmp.viz.runlog import plot_run, run_figure

    fig = run_figure(short_log, title="a run")
    try:
        assert len(fig.axes) == 6
        for ax in fig.axes:
            for label in (ax.get_xlabel(), ax.get_ylabel()):
                assert "[" in label and "]" in label, label
            assert ax.get_title() and ax.get_legend() is not None
    finally:
        plt.close(fig)
    out = plot_run(tmp_path / "run.png", short_log)
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
