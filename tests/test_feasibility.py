"""Deadline feasibility: the two bounds on hand-computable paths, their order, the supervisor in the loop."""

import math

import numpy as np
import pytest

from wbc_dmp.robot import load_ur5
from wbc_dmp.sim import feasibility as F
from wbc_dmp.sim.experiments import (
    SUMMARY_HEADER,
    parse_deadline_profile,
    run_experiment,
    summary_row,
    write_summary_csv,
)

pytest.importorskip("toppra")


@pytest.fixture(scope="module")
def robot():
    return load_ur5()


def _one_joint_path(f, n=201):
    """Joint 0 follows q0 = f(σ), σ in [0, 1] s; the others hold still."""
    import toppra

    s = np.linspace(0.0, 1.0, n)
    Q = np.zeros((n, 6))
    Q[:, 0] = f(s)
    return toppra.SplineInterpolator(s, Q), s


def _velocity_only(vmax=1.0):
    big = np.full(6, 100.0)
    return F.JointLimitSet(q_min=-big, q_max=big, v_max=np.full(6, vmax))


def test_one_joint_velocity_limit_by_hand():
    # q0 = σ + σ²: speed 1 + 2σ in [1, 3] rad per s of σ, Δq = 2 rad, v_max = 1 rad/s.
    # uniform: λ = max|q'| / v_max = 3 -> 3 s; time-optimal: at v_max all the way -> Δq / v_max = 2 s
    path, grid = _one_joint_path(lambda s: s + s * s)
    lam, binding = F.uniform_scale(path, grid, _velocity_only())
    assert binding == "velocity"
    assert lam == pytest.approx(3.0, rel=1e-6)
    T = F.topp_time(path, grid, _velocity_only(), sd_end=1.0 / lam)
    assert T == pytest.approx(2.0, rel=1e-3)
    # a constant speed makes the two equal: q0 = 0.5 σ, v_max = 2 -> 0.25 s
    path, grid = _one_joint_path(lambda s: 0.5 * s)
    lam, _ = F.uniform_scale(path, grid, _velocity_only(2.0))
    assert lam == pytest.approx(0.25, rel=1e-9)
    assert F.topp_time(path, grid, _velocity_only(2.0), sd_end=1.0 / lam) == pytest.approx(0.25, rel=1e-6)


def test_acceleration_limit_by_hand():
    # q0 = σ² over [0, 1]: q'' = 2; with a_max = 8 only, λ² = 2 / 8 -> λ = 0.5
    path, grid = _one_joint_path(lambda s: s * s)
    big = np.full(6, 100.0)
    lim = F.JointLimitSet(q_min=-big, q_max=big, v_max=np.full(6, 1e6), a_max=np.full(6, 8.0))
    lam, binding = F.uniform_scale(path, grid, lim)
    assert binding == "acceleration" and lam == pytest.approx(0.5, rel=1e-6)


def test_gravity_beyond_the_torque_limit_is_never_feasible(robot):
    path, grid = _one_joint_path(lambda s: 0.1 * s + robot.q0[0])
    lim = F.JointLimitSet.of_robot(robot)
    weak = F.JointLimitSet(lim.q_min, lim.q_max, lim.v_max, np.full(6, 1e-3), lim.brake_accel)
    import toppra

    Q = np.tile(np.array(robot.q0), (len(grid), 1))
    Q[:, 0] += 0.1 * grid
    lam, binding = F.uniform_scale(toppra.SplineInterpolator(grid, Q), grid, weak, robot.model)
    assert lam == math.inf and binding == "torque"


@pytest.mark.parametrize("seed", range(6))
def test_topp_never_exceeds_uniform_on_random_paths(robot, seed):
    import toppra

    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 2.0, 40)
    Q = np.array(robot.q0) + sum(
        rng.normal(0, 0.4, 6)[None, :] * np.sin((k + 1) * np.pi * s / 2.0 + rng.uniform(0, 6))[:, None] / (k + 1)
        for k in range(3)
    )
    path = toppra.SplineInterpolator(s, Q)
    grid = np.linspace(0.0, 2.0, 80)
    lim = F.JointLimitSet.of_robot(robot, a_max=20.0)
    lam, _ = F.uniform_scale(path, grid, lim, robot.model)
    T_u = lam * 2.0
    T_t = F.topp_time(path, grid, lim, robot.model, sd_end=1.0 / lam)
    assert math.isfinite(T_t)
    assert T_t <= T_u * (1.0 + 1e-6)


def test_remaining_path_leaves_the_execution_untouched():
    from wbc_dmp.sim.experiments import experiment_dmp

    ex = experiment_dmp().start(10.0)
    for _ in range(50):
        ex.step(0.01, 10.0)
    before = (ex.t, ex.s, ex.tau, ex.x.copy())
    sig, X, T_r, final = F.remaining_path(ex, 10.0)
    assert (ex.t, ex.s, ex.tau) == before[:3] and np.array_equal(ex.x, before[3])
    assert sig[0] == 0.0 and np.all(np.diff(sig) > 0) and T_r == 10.0 and X.shape == (len(sig), 3)
    assert np.allclose(X[0], ex.x)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="policy"):
        F.SupervisorConfig(policy="lenient")
    with pytest.raises(ValueError, match="n_points"):
        F.SupervisorConfig(n_points=2)
    with pytest.raises(ValueError, match="tol"):
        F.SupervisorConfig(tol=0.0)


def test_deadline_profile_parsing():
    f = parse_deadline_profile("0:40,12:13")
    assert f(0.0) == 40.0 and f(11.99) == 40.0 and f(12.0) == 13.0 and f(100.0) == 13.0
    with pytest.raises(ValueError) as exc:
        parse_deadline_profile("0:40,12:13,5:20,7:-1,x:3,8")
    msg = str(exc.value)
    assert "strictly increasing" in msg and "must be > 0" in msg and "must be numbers" in msg
    assert "expected 'time:deadline'" in msg
    with pytest.raises(ValueError, match="pairs"):
        parse_deadline_profile("")


# ------------------------------------------------------------------ in the loop (125 Hz stress run: ~1 s each)
@pytest.fixture(scope="module")
def stress_runs():
    return {p: run_experiment("stress", 125.0, deadline_policy=p) for p in (None, "strict", "feasible")}


@pytest.mark.slow
def test_strict_policy_is_todays_behaviour(stress_runs):
    a, b = stress_runs[None], stress_runs["strict"]
    for f in ("q", "v", "tau", "ref_x", "s", "tau_dmp", "deadline"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert b.deadline_missed and b.deadline_feasible is False


@pytest.mark.slow
def test_infeasible_cut_is_flagged_at_the_change(stress_runs):
    for p in ("strict", "feasible"):
        log = stress_runs[p]
        assert log.flag_time == pytest.approx(15.0, abs=0.05)
        bad = [c for c in log.feasibility if not c.feasible]
        assert bad and bad[0].t == pytest.approx(15.0, abs=0.05)
        assert 15.0 < bad[0].earliest_uniform < 20.0 and bad[0].binding
    adopted = stress_runs["feasible"].deadline[int(round(15.5 * 125))]
    assert adopted == pytest.approx(stress_runs["feasible"].earliest_feasible_time)


@pytest.mark.slow
def test_feasible_policy_keeps_the_tool_on_the_dmp_path(robot, stress_runs):
    strict, feas = stress_runs["strict"], stress_runs["feasible"]
    # 125 Hz: measured 0.46 mm (8.3 mm with feedforward="sampled"; strict: 239 mm, cutting corners at the
    # torque and speed limits)
    assert np.nanmax(feas.tracking_error()) < 0.01
    assert np.nanmax(feas.tracking_error()) < 0.1 * np.nanmax(strict.tracking_error())
    assert abs(feas.robot_final_time() - feas.earliest_feasible_time) < 0.1
    # the DMP finishes at the adopted deadline (within its own lag of one or two ticks)
    assert abs(feas.dmp_final_time - feas.earliest_feasible_time) < 0.1
    row = summary_row("stress", feas, robot)
    assert row["limit_violations"] == 0 and row["deadline_feasible"] is False


@pytest.mark.slow
def test_summary_csv_has_the_new_columns(tmp_path, robot, stress_runs):
    row = summary_row("stress", stress_runs["feasible"], robot)
    p = write_summary_csv(tmp_path / "s.csv", row)
    head, vals = p.read_text().splitlines()
    assert head.split(",") == SUMMARY_HEADER
    for col in ("deadline_feasible", "earliest_feasible_time", "flag_time"):
        assert col in SUMMARY_HEADER


@pytest.mark.slow
def test_feasible_policy_at_500_hz_arrives_when_predicted(robot):
    log = run_experiment("stress", 500.0, deadline_policy="feasible")
    # measured: 2.0 mm max tracking error, arrival within one tick of the prediction
    assert np.nanmax(log.tracking_error()) < 0.01
    assert abs(log.robot_final_time() - log.earliest_feasible_time) < 0.1


@pytest.mark.slow
def test_feasible_policy_at_60_hz_stays_on_the_path_and_arrives_when_predicted(robot):
    """The issue's acceptance point at the paper's rate: within 10 mm of the DMP's path, at the goal within
    0.1 s of the predicted earliest arrival (measured: 6.6 mm, 16.733 s against 16.715 s; 2.3 mm, 16.667 against
    16.652 s with goal_accel_feedback=False)."""
    log = run_experiment("stress", 60.0, deadline_policy="feasible")
    assert log.feedforward == "tick"
    assert np.nanmax(log.tracking_error()) < 0.01
    assert abs(log.robot_final_time() - log.earliest_feasible_time) < 0.1
    assert summary_row("stress", log, robot)["limit_violations"] == 0


@pytest.mark.slow
def test_the_60_hz_miss_was_the_sampled_feedforward_not_the_arm(robot):
    """The diagnosis, kept as a test: with the DMP's instantaneous acceleration held for the tick
    (feedforward="sampled", the loop before) the 60 Hz run leaves the path by > 20 mm with no torque or
    speed limit active, and the linear loop model (exact inverse dynamics) on the logged reference gives
    the same error: the loop, not the arm; fed the reference's mean acceleration over each tick, the same
    linear loop stays within a tenth of it."""
    from wbc_dmp.analysis.loop import PIDGains
    from wbc_dmp.analysis.loop_limits import compare_under_limits, simulate_linear_loop
    from wbc_dmp.sim.experiments import controller_config
    from wbc_dmp.tracking import FrontEndConfig

    # the loop of the diagnosis: the sampled feedforward, (21) fed the goal's velocity only
    log = run_experiment(
        "stress",
        60.0,
        deadline_policy="feasible",
        feedforward="sampled",
        frontend=FrontEndConfig(goal_accel_feedback=False),
    )
    np.testing.assert_array_equal(log.ff_xdd, log.ref_xdd)
    pid = controller_config(60.0).pid
    cmp = compare_under_limits(log, robot, pid)
    assert cmp.n_active == 0 and not cmp.clamped.any()
    worst = float(np.nanmax(log.tracking_error()))
    assert worst > 0.02
    assert float(np.max(cmp.err_model)) == pytest.approx(worst, rel=0.02)
    dt = 1.0 / 60.0
    mean = np.vstack([np.diff(log.ref_xd, axis=0) / dt, log.ref_xdd[-1:]])
    x, _ = simulate_linear_loop(
        PIDGains(pid.kp[0], pid.kd[0], pid.ki[0]), dt, log.ref_x, log.ref_xd, mean, log.tool[0], np.zeros(3)
    )
    assert float(np.max(np.linalg.norm(log.ref_x - x, axis=1))) < 0.1 * worst


def test_tick_feedforward_is_the_reference_velocity_difference(robot):
    """feedforward="tick": what the controller was handed is (xd_r(t + dt) - xd_r(t)) / dt, and the DMP's
    own acceleration is still what ref_xdd logs; an unknown feedforward is refused."""
    from wbc_dmp.sim.experiments import make_loop

    dt = 1.0 / 125.0
    log = make_loop(125.0, robot=robot, deadline_policy=None).run(lambda t: 2.0, 1.0)
    np.testing.assert_allclose(log.ff_xdd[:-1], np.diff(log.ref_xd, axis=0) / dt, rtol=1e-9, atol=1e-9)
    assert not np.allclose(log.ff_xdd, log.ref_xdd)
    with pytest.raises(ValueError, match="feedforward must be one of"):
        make_loop(125.0, robot=robot, deadline_policy=None, feedforward="exact")


@pytest.mark.slow
def test_feasibility_study_writes_its_table(tmp_path):
    import csv

    from wbc_dmp.studies import feasibility as study

    res = study.run(tmp_path, quick=True, progress=False, cases=["stress"])
    assert res.report_md.startswith("## feasibility")
    rows = list(csv.DictReader((tmp_path / "feasibility" / "feasibility.csv").open()))
    assert list(rows[0]) == study.HEADER
    assert {r["policy"] for r in rows} == {"strict", "feasible"}
    assert (tmp_path / "feasibility" / "feasibility.png").exists()
    # the stress run by rate (quick: 60 Hz only), the acceptance point as a claim that holds
    rates = list(csv.DictReader((tmp_path / "feasibility" / "feasibility_rates.csv").open()))
    assert list(rates[0]) == study.RATE_HEADER
    assert {(r["policy"], r["feedforward"]) for r in rates} == set(study.RATE_RUNS)
    at60 = [c for c in res.claims if "60 Hz" in c["claim"]]
    assert at60 and all(c["holds"] for c in at60)
    assert all(p.is_relative_to(tmp_path / "feasibility") for p in res.files)
    assert all(c["holds"] for c in res.claims), res.claims


def test_cli_run_deadline_option(tmp_path, capsys):
    from wbc_dmp.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["run", "stress", "--deadline", "0:40,12:-3"])
    assert exc.value.code == 2
    assert "--deadline" in capsys.readouterr().err


@pytest.mark.slow
def test_cli_run_writes_the_summary_csv(tmp_path, capsys):
    from wbc_dmp.cli import main

    out = tmp_path / "run.csv"
    assert main(["run", "stress", "--deadline", "0:40,15:3", "--csv", str(out)]) == 0
    head, vals = out.read_text().splitlines()
    row = dict(zip(head.split(","), vals.split(","), strict=False))
    assert row["deadline_feasible"] == "False" and float(row["flag_time"]) == pytest.approx(15.0, abs=0.05)
    assert 15.0 < float(row["earliest_feasible_time"]) < 20.0


def test_a_failed_check_leaves_the_deadline_as_requested(robot):
    # a goal 3 m from the base: the IK of the remaining path cannot converge; the check says so, never raises
    from wbc_dmp.sim.experiments import experiment_dmp

    ex = experiment_dmp().start(10.0, x0=robot.tool_position(robot.q0), goal=[3.0, 0.0, 0.3])
    R = robot.tool_placement(robot.q0).rotation
    res = F.check(ex, robot, np.array(robot.q0), R, 2.0)
    assert res.failed and res.adopted == 2.0
    sup = F.DeadlineSupervisor(robot)
    assert sup.deadline(0.0, 2.0, ex, np.array(robot.q0)) == 2.0
    assert sup.checks[-1].failed and math.isnan(sup.flag_time)


@pytest.mark.slow
def test_a_slow_ramp_costs_one_check_and_changes_nothing():
    # E-2: the deadline moves 50 -> 35 s over [5, 20] s, every tick; far from the bound, so only t = 0 is checked
    a = run_experiment("E-2", 125.0, deadline_policy=None)
    b = run_experiment("E-2", 125.0, deadline_policy="feasible")
    assert len(b.feasibility) == 1 and b.feasibility[0].t == 0.0 and b.deadline_feasible
    for f in ("q", "tau", "ref_x", "deadline"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    assert np.array_equal(b.deadline, b.deadline_requested)


@pytest.mark.slow
def test_a_check_beside_the_loop_flags_after_its_latency():
    log = run_experiment(
        "stress", 125.0, deadline_policy="feasible", supervisor_config=F.SupervisorConfig(latency=0.04)
    )
    assert log.flag_time == pytest.approx(15.04, abs=0.01)
    k = int(round(15.0 * 125))
    assert log.deadline[k] == 40.0 and log.deadline[k + 5] == pytest.approx(log.earliest_feasible_time)
    # measured 8.7 mm (synchronous: 8.3 mm)
    assert np.nanmax(log.tracking_error()) < 0.015
    with pytest.raises(ValueError, match="latency"):
        F.SupervisorConfig(latency=-1.0)
