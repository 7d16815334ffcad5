"""The DMP on the simulated UR5 in closed loop: limits, faults, and the experiments' timing."""
import numpy as np
import pytest

from wbc_dmp.control import TickStatus
from wbc_dmp.robot import load_ur5
from wbc_dmp.sim.experiments import experiment_dmp, experiments, make_loop, run_experiment, summary_row
from wbc_dmp.sim.scenarios import step
from wbc_dmp.sim.target import StaticTarget

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def robot():
    return load_ur5()


def assert_within_limits(log, robot):
    rec = log.plant_record
    assert sum(rec["position_violations"]) == 0, rec
    assert sum(rec["velocity_violations"]) == 0, rec
    assert rec["nonfinite_commands"] == 0
    assert np.all(np.isfinite(log.tau))
    hard = robot.hard_limits
    assert np.max(np.abs(log.tau) / np.asarray(hard.tau_max)) <= 1.0 + 1e-9
    assert np.max(np.abs(log.v) / np.asarray(hard.v_max)) <= 1.0
    assert np.all(log.q >= np.asarray(hard.q_min)) and np.all(log.q <= np.asarray(hard.q_max))


@pytest.mark.parametrize("rate", [60.0, 500.0])
def test_stress_run_binds_limits_but_never_exceeds_them(robot, rate):
    log = run_experiment("stress", rate)
    assert_within_limits(log, robot)
    row = summary_row("stress", log, robot)
    # the cut is violent enough that the limits bind: torque and velocity near their margins
    assert row["max_velocity_ratio"] > 0.8 and row["max_torque_ratio"] > 0.5
    assert log.deadline_missed
    # and the arm still gets to the target afterwards
    assert log.robot_final_time() is not None


def test_unreachable_target_keeps_limits_and_qp_solved(robot):
    loop = make_loop(125.0, target=StaticTarget([2.0, 0.0, 0.3]))
    log = loop.run(step(6.0, 6.0, 0.0), 8.0)
    assert_within_limits(log, robot)
    bad = np.isin(log.status, [int(TickStatus.BRAKE), int(TickStatus.HOLD)])
    assert not bad.any(), f"{bad.sum()} ticks fell back to braking"
    # the tool ends stretched towards the target
    d0 = np.linalg.norm(log.tool[0] - [2.0, 0.0, 0.3])
    assert np.linalg.norm(log.tool[-1] - [2.0, 0.0, 0.3]) < d0 - 0.1


def test_sensor_faults_are_survived_and_recorded(robot):
    loop = make_loop(125.0, sensor_kwargs=dict(dropout=0.05, nan_rate=0.05, jump_rate=0.02))
    e = experiments()["E-3"]
    log = loop.run(e.deadline, 20.0)
    assert_within_limits(log, robot)
    f = log.sensor_faults
    assert f["nonfinite"] > 0 and f["jumps"] > 0 and f["missing"] > 0
    assert np.all(np.isfinite(log.goal_used))


@pytest.mark.parametrize("name", ["E-1", "E-2", "E-3", "E-4"])
def test_experiments_meet_the_deadline(robot, name):
    log = run_experiment(name, 125.0)
    assert_within_limits(log, robot)
    desired = experiments()[name].desired
    # the phase ends at the deadline (measured within 0.02 s at every rate) ...
    t_phase = log.t[np.argmax(log.s <= 0.01)]
    assert abs(t_phase - desired) <= 0.03
    # ... and the DMP position enters the mu ball within the tolerance measured here (worst
    # 0.50 s late, E-1, moving target; 0.1-0.2 s of it is the spring's lag behind the phase at
    # tau ~ 5 s, the rest the moving goal). The paper reports +-0.1 s.
    assert abs(log.dmp_final_time - desired) <= 0.6
    assert np.nanmax(log.tracking_error()) < 0.005


def test_dmp_alone_lag_explains_part_of_the_final_time(robot):
    dmp = experiment_dmp()
    e = experiments()["E-3"]
    run = dmp.rollout(1 / 125, deadline=e.deadline, t_end=e.t_end, x0=robot.tool_position(robot.q0))
    assert 0.0 < run.final_time - e.desired < 0.3


def test_run_streams_to_a_live_view_and_writes_a_replay(robot, tmp_path):
    """What `wbc-dmp run --view --html` does, on a short run."""
    from wbc_dmp.viz import live_run_callback, replay_from_log, running_servers

    view, on_tick = live_run_callback(robot, rate_hz=30.0, realtime_factor=None)
    try:
        assert view.url.startswith("http://127.0.0.1:")
        log = make_loop(125.0).run(experiments()["E-3"].deadline, 2.0, on_tick=on_tick)
        assert view.n_drawn >= 30  # ~30 frames per simulated second
    finally:
        view.close()
    assert running_servers() == []
    html = replay_from_log(tmp_path / "run.html", robot, log)
    text = html.read_text()
    assert html.stat().st_size > 100_000 and "animation" in text.lower()


def test_a_loop_runs_twice_the_same(robot):
    loop = make_loop(125.0)
    e = experiments()["E-3"]
    a = loop.run(e.deadline, 3.0)
    b = loop.run(e.deadline, 3.0)
    np.testing.assert_allclose(a.q, b.q, atol=1e-12)
    np.testing.assert_allclose(a.goal_meas, b.goal_meas, atol=1e-12)
