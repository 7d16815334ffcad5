"""The DMP on the simulated UR5 in closed loop: limits, faults, and the experiments' timing."""

import math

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
    log = run_experiment("stress", rate, deadline_policy="strict")
    assert_within_limits(log, robot)
    row = summary_row("stress", log, robot)
    # the cut is violent enough that the limits bind: torque and velocity near their margins
    assert row["max_velocity_ratio"] > 0.8 and row["max_torque_ratio"] > 0.5
    assert log.deadline_missed
    # and the arm still gets to the target afterwards, its orientation held within 2 deg
    assert log.robot_final_time() is not None
    assert row["max_orientation_error_deg"] <= 2.0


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
    row = summary_row(name, log, robot, 0)
    desired = experiments()[name].desired
    # the phase ends at the deadline ...
    assert abs(row["phase_end_time"] - desired) <= 0.02
    # ... and the DMP enters the mu ball within 0.1 s of the ideal profile (the worst of 20 seeds
    # x 3 rates is 0.117 s, E-3; seed 0 is within 0.07 s), while the desired time itself is missed
    # by the demonstration's own lag (+0.10..+0.15 s for the ideal profile too)
    assert abs(row["arrival_error"]) <= 0.1
    assert 0.05 < row["ideal_final_time"] - desired < 0.2
    assert np.nanmax(log.tracking_error()) < 0.005
    assert row["max_orientation_error_deg"] <= 1.0
    assert math.isnan(row["tracker_lost"]) and math.isnan(row["target_unreachable"])


def test_printed_pairing_parks_ahead_of_its_goal(robot):
    """The printed (21)/(22) pairing, kept as an option: measurably worse on E-1 (seed 0)."""
    from wbc_dmp.tracking import FrontEndConfig

    old = summary_row("E-1", run_experiment("E-1", 125.0, frontend=FrontEndConfig.paper()), robot, 0)
    new = summary_row("E-1", run_experiment("E-1", 125.0), robot, 0)
    assert old["arrival_error"] > 0.3 and abs(new["arrival_error"]) < 0.1


def _fault_run(robot, case):
    from wbc_dmp.sim.experiments import fault_cases

    kw, deadline, t_end, _ = fault_cases()[case]
    log = make_loop(125.0, 0, robot=robot, **kw).run(deadline, t_end)
    assert_within_limits(log, robot)
    assert not np.any(log.status == int(TickStatus.BRAKE))
    return log


def test_jump_of_1m_is_reacquired_and_the_reference_stays_followable(robot):
    from wbc_dmp.robot.workspace import reach_shell
    from wbc_dmp.tracking import FrontEndConfig, goal_acceleration_gain

    log = _fault_run(robot, "jump-1m")
    ev = log.frontend
    assert ev.reacquisitions == 1 and ev.target_unreachable is not None and ev.target_unreachable >= 20.0
    # the jump itself is in the estimate (its velocity after a jump: tests/test_frontend.py) ...
    assert np.max(np.linalg.norm(np.diff(log.goal_meas, axis=0), axis=1)) > 0.5
    # ... but the goal handed to the DMP moves at the governor's speed at most
    assert np.max(np.linalg.norm(log.goal_vel, axis=1)) <= 0.25 + 1e-9
    k = log.t > 19.0
    shell = reach_shell(robot)
    assert all(math.dist(shell.project(list(g))[0], g) < 1e-9 for g in log.goal_used)
    # the bound: the goal's part of |xdd_ref| <= 1.27 goal_accel_max; before the jump the peak is at E-3's
    # deadline step (15 s), where the governed goal slews at up to goal_accel_max and, with its acceleration
    # fed to (21) (goal_accel_feedback), the reference carries it 1:1 (measured 1.02 m/s^2; 0.30 without)
    bound = goal_acceleration_gain(800.0) * FrontEndConfig().goal_accel_max
    own = np.max(np.linalg.norm(log.ref_xdd[~k], axis=1))
    assert own <= bound
    assert np.max(np.linalg.norm(log.ref_xdd[k], axis=1)) <= bound + own
    assert np.nanmax(log.tracking_error()) < 0.002  # and the arm follows it


def test_reappearing_target_is_reacquired_after_the_tracker_was_lost(robot):
    log = _fault_run(robot, "reappear")
    ev = log.frontend
    assert ev.tracker_lost == pytest.approx(19.0 + 0.15, abs=0.02)
    assert [kind for _, kind in ev.log][:2] == ["lost", "reacquired"]
    row = summary_row("E-3", log, robot, 0)
    assert row["tracker_lost"] == pytest.approx(ev.tracker_lost)
    # it reaches the object where it reappeared
    assert np.linalg.norm(log.tool[-1] - log.target[-1]) < 0.01


def test_lost_tracker_converges_to_the_last_position_seen(robot):
    log = _fault_run(robot, "lost")
    ev = log.frontend
    assert ev.tracker_lost == pytest.approx(20.15, abs=0.02) and ev.reacquisitions == 0
    k_lost = int(np.searchsorted(log.t, ev.tracker_lost))
    last_seen = log.goal_meas[k_lost]
    # the velocity of (22) decays in 0.2 s, the governed goal it moves (by k v, ~0.14 m) settles
    # within 3 s and the velocity fed to (21) with it; the DMP ends at the last position seen
    k1 = int(np.searchsorted(log.t, ev.tracker_lost + 3.0))
    assert np.max(np.abs(log.goal_vel[k1:])) < 1e-3
    assert np.linalg.norm(log.ref_x[-1] - last_seen) < 0.002
    assert log.dmp_final_time is not None
    assert summary_row("E-3", log, robot, 0)["tracker_lost"] == pytest.approx(ev.tracker_lost)


def test_unreachable_target_is_projected_and_the_arm_settles_without_chatter(robot):
    from wbc_dmp.sim.experiments import velocity_reversals_per_s

    log = _fault_run(robot, "unreachable")
    ev = log.frontend
    assert ev.target_unreachable == 0.0
    goal = log.goal_used[-1]
    assert np.linalg.norm(goal - [1.5, 0.0, 0.3]) > 0.5  # projected, well inside
    # arrives near the closest reachable point, then rests there: within ~1 s no chatter
    d = np.linalg.norm(log.tool - goal, axis=1)
    k_arr = int(np.argmax(d < 0.005))
    assert d[k_arr] < 0.005
    t_rest = log.t[k_arr] + 1.0
    assert velocity_reversals_per_s(log, t_rest, log.t[-1], robot) <= 1.0
    assert np.max(np.abs(log.v[log.t >= t_rest])) < 0.05
    assert d[-1] < 0.001
    assert summary_row("E-3", log, robot, 0)["target_unreachable"] == 0.0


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
