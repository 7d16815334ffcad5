"""The robustness campaign: fault vocabulary, the independent checker, pure episodes, Dask (local and remote)."""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from wbc_dmp.sim.campaign import EPISODE_COLUMNS, draw_episode, episode_seed, run_episode
from wbc_dmp.sim.checker import StepChecker
from wbc_dmp.sim.faults import FAULT_KINDS, Fault, FaultPlan, parse_fault


@pytest.fixture(scope="module")
def robot():
    from wbc_dmp.robot import load_ur5

    return load_ur5()


# ------------------------------------------------------------------------------------ fault vocabulary
def test_fault_parsing_and_errors_name_the_part():
    assert parse_fault("dropout:2@10") == Fault("dropout", 2.0, 10.0)
    assert parse_fault("qp-fail") == Fault("qp-fail", 50, None)
    assert str(parse_fault("qp-nan:2000@1.5")) == "qp-nan:2000@1.5"
    assert str(Fault("lost", None, 3.0)) == "lost@3"
    for text, msg in [
        ("bogus", "fault kind must be one of"),
        ("dropout:x", "ARG must be a number"),
        ("dropout:0.5", r"ARG \(seconds\) must be in \[1, "),
        ("qp-fail:1.5", r"ARG \(ticks\) must be an integer"),
        ("lost:3", "takes no argument"),
        ("nan:2", r"ARG \(probability\) must be in \[0, 1\]"),
        ("jump:1@-2", r"T \(start time, s\) must be >= 0"),
        ("jump:1@soon", "T after '@' must be a time"),
    ]:
        with pytest.raises(ValueError, match=msg):
            parse_fault(text)


def test_sensor_and_target_faults_reach_the_sensor():
    from wbc_dmp.sim.target import JumpTarget, StaticTarget

    plan = FaultPlan(["dropout:2@1", "lost@5", "noise:10", "sample-loss:0.2", "nan:0.1", "outliers:0.05", "jump:1@3"])
    kw = plan.sensor_kwargs(dict(noise_std=0.001))
    assert kw["blackouts"] == ((1.0, 3.0), (5.0, math.inf))
    assert kw["noise_std"] == pytest.approx(0.01) and kw["dropout"] == 0.2
    assert kw["nan_rate"] == 0.1 and kw["jump_rate"] == 0.05
    tg = plan.target(StaticTarget([0.5, 0.0, 0.3]))
    assert isinstance(tg, JumpTarget)
    np.testing.assert_allclose(tg.position(2.9), [0.5, 0.0, 0.3])
    np.testing.assert_allclose(tg.position(3.0), [0.5, 1.0, 0.3])
    assert FaultPlan(["dropout"]).resolve(8.0).faults[0].t_start == 4.0  # half the first deadline


@pytest.mark.parametrize(
    ("fault", "status"),
    [("qp-fail:20@0.2", {1, 2}), ("qp-fail-relaxed:20@0.2", {3}), ("qp-nan:20@0.2", {3}), ("dmp-nan:20@0.2", {3})],
)
def test_controller_faults_take_the_fallbacks_and_nothing_crosses_a_limit(robot, fault, status):
    """Each injected controller/DMP fault shows up where it should (the QP statuses, the held reference)
    on exactly its ticks, and the independent checker sees no violation and no non-finite value."""
    from wbc_dmp.sim.experiments import make_loop
    from wbc_dmp.sim.scenarios import step

    plan = FaultPlan([fault])
    loop = make_loop(125.0, 0, robot=robot, deadline_policy=None)
    checker = StepChecker(robot.model)
    log = loop.run(step(1.0, 1.0, 0.0), 0.6, faults=plan, checker=checker)
    k0 = math.ceil(0.2 * 125.0 - 1e-9)
    window = slice(k0, k0 + 20)
    if fault.startswith("dmp-nan"):
        assert log.reference_faults == 20
        assert np.all(np.isfinite(log.ref_x)) and np.all(np.diff(log.ref_x[window], axis=0) == 0.0)
        assert np.all(log.ref_xd[window.start + 1 : window.stop] == 0.0)
    else:
        assert set(np.unique(log.status[window]).tolist()) <= status
        assert np.all(log.status[: window.start] == 0)
    assert plan.injected_ticks == 20
    s = checker.summary()
    assert s["limit_violations"] == 0 and s["nonfinite"] == 0
    assert s["steps"] == round(0.6 / loop.plant.dt) + round(1 / (125.0 * loop.plant.dt))  # every physics step
    assert np.all(np.isfinite(log.tau))


def test_bad_deadlines_at_run_time_are_survived_and_counted(robot):
    from wbc_dmp.sim.experiments import make_loop

    def deadline(t):
        if t < 0.1:
            return 2.0
        if t < 0.2:
            return math.nan
        if t < 0.3:
            return -1.0  # before the start: already past
        if t < 0.35:
            return np.array([1.0, 2.0])  # not a scalar
        return math.inf

    loop = make_loop(125.0, 0, robot=robot, deadline_policy=None)
    log = loop.run(deadline, 0.5)
    assert log.deadline_faults == int(np.sum(log.t >= 0.1 - 1e-9))
    assert np.all(log.deadline[(log.t >= 0.1) & (log.t < 0.2)] == 2.0)  # NaN: the last valid one held
    assert np.all(log.deadline[(log.t >= 0.2 + 1e-9) & (log.t < 0.3 - 1e-9)] == pytest.approx(1e-6))
    assert np.all(np.isfinite(log.tau))


# ------------------------------------------------------------------------------------ the checker
def test_checker_reads_the_urdf_limits_and_counts_what_crosses_them(robot):
    m = robot.model
    c = StepChecker(m)
    np.testing.assert_array_equal(c.v_max, m.velocityLimit)
    np.testing.assert_array_equal(c.tau_max, m.effortLimit)
    n = m.nv
    zt = np.concatenate([np.asarray(robot.q0, float), np.zeros(n), np.zeros(n)])
    c.physics(0.0, zt)
    assert (c.limit_violations, c.nonfinite) == (0, 0)
    zt[n + 2] = 1.01 * m.velocityLimit[2]  # 1 % too fast
    c.physics(0.001, zt)
    assert c.limit_violations == 1 and c.first_violation == 0.001
    assert c.max_velocity_ratio == pytest.approx(1.01)
    zt[n + 2] = 0.0
    zt[0] = m.upperPositionLimit[0] + 1e-3
    c.physics(0.002, zt)
    zt[0] = 0.0
    zt[2 * n + 1] = -1.2 * m.effortLimit[1]
    c.physics(0.003, zt)
    assert c.limit_violations == 3
    zt[2 * n + 1] = math.nan
    c.physics(0.004, zt)
    assert c.nonfinite == 1
    c.tick(0.004, np.full(n, 0.5) * m.effortLimit, np.zeros(9))
    assert c.max_torque_ratio == pytest.approx(0.5) and c.limit_violations == 3
    c.tick(0.005, np.zeros(n), np.array([0.0] * 8 + [math.inf]))
    assert c.nonfinite == 2


def test_checker_sees_a_plant_driven_past_its_speed_limit(robot):
    """Full torque on one joint with no controller: the plant speeds past the URDF limit, and the
    checker (fed by the plant's observer) counts it on its own."""
    from wbc_dmp.robot import Plant

    plant = Plant(robot, gravity=False)
    c = StepChecker(robot.model)
    plant.observer = c.physics
    tau = np.zeros(6)
    tau[5] = robot.model.effortLimit[5]
    plant.step_to(1.0, tau)
    assert c.steps == 1000
    assert c.limit_violations > 0 and c.max_velocity_ratio > 1.0
    assert c.nonfinite == 0


# ------------------------------------------------------------------------------------ episodes
def test_an_episode_is_a_pure_function_of_its_seed():
    s = episode_seed(3, 17)
    assert draw_episode(s) == draw_episode(s)
    a, b = run_episode(s, 17), run_episode(s, 17)
    volatile = {"wall_s", "tick_us_p50", "tick_us_max"}
    assert set(a) >= set(EPISODE_COLUMNS)
    for k in EPISODE_COLUMNS:
        if k not in volatile:
            assert a[k] == b[k] or (isinstance(a[k], float) and math.isnan(a[k]) and math.isnan(b[k])), k
    assert a["exception"] == 0, a["error"]
    assert draw_episode(episode_seed(3, 18)) != draw_episode(s)


def _all_kinds_seed(n: int) -> int:
    """A campaign seed whose first n episodes draw every fault kind (deterministic: the draws are)."""
    for seed in range(50):
        kinds = {f.kind for i in range(n) for f in draw_episode(episode_seed(seed, i)).faults}
        if kinds == set(FAULT_KINDS):
            return seed
    raise AssertionError("no campaign seed < 50 draws every fault kind")


@pytest.mark.slow
def test_campaign_on_a_local_cluster_every_fault_kind(tmp_path):
    """>= 50 episodes, every fault kind, on a LocalCluster on 127.0.0.1: nothing crosses a limit, nothing
    is non-finite, nothing raises; the study writes its files and its report section."""
    from wbc_dmp.cli import main

    n = 50
    seed = _all_kinds_seed(n)
    rc = main(
        ["study", "robustness", "--episodes", str(n), "--seed", str(seed), "--workers", "2", "--out", str(tmp_path),
         "--no-progress"]
    )  # fmt: skip
    assert rc == 0
    d = tmp_path / "robustness"
    import csv
    import json

    rows = list(csv.DictReader((d / "episodes.csv").open()))
    assert len(rows) == n and list(rows[0]) == EPISODE_COLUMNS
    assert [int(r["episode"]) for r in rows] == list(range(n))
    assert all(int(r["seed"]) == episode_seed(seed, i) for i, r in enumerate(rows))
    s = json.loads((d / "summary.json").read_text())
    assert s["engine"] == "dask.distributed" and s["n_workers"] == 2 and s["episodes_per_s"] > 0
    assert all(s["faults"][k]["drawn"] > 0 for k in FAULT_KINDS)
    assert (s["limit_violations"], s["nonfinite"], s["exceptions"]) == (0, 0, 0), s["episodes_violating"]
    assert sum(s["outcomes"].values()) == n
    assert (d / "robustness.png").stat().st_size > 10_000
    assert "## Robustness campaign" in (tmp_path / "REPORT.md").read_text()


def _wait_for_file(path: Path, timeout: float, proc) -> None:
    t0 = time.time()
    while not path.exists():
        if proc.poll() is not None or time.time() - t0 > timeout:
            raise AssertionError(f"{path} did not appear (process ended: {proc.poll()})")
        time.sleep(0.2)


@pytest.mark.slow
def test_campaign_on_a_scheduler_and_worker_started_as_processes(tmp_path):
    """The same code on an existing cluster: `dask scheduler` and `dask worker` started here as separate
    processes on 127.0.0.1, given to the study by address, ended by PID."""
    from wbc_dmp.studies.robustness import campaign

    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    sched = subprocess.Popen(
        [*dask, "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(sched_file)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    worker = None
    try:
        _wait_for_file(sched_file, 60.0, sched)
        import json

        address = json.loads(sched_file.read_text())["address"]
        assert re.match(r"tcp://127\.0\.0\.1:\d+$", address), address
        worker = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--host", "127.0.0.1", "--nthreads", "1",
             "--no-dashboard", "--no-nanny"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
        )  # fmt: skip
        rows, info = campaign(6, seed=1, scheduler=address, progress=False)
        assert info["n_workers"] == 1 and info["scheduler"] == address
        assert [r["seed"] for r in rows] == [episode_seed(1, i) for i in range(6)]
        assert all(r["exception"] == 0 and r["limit_violations"] == 0 and r["nonfinite"] == 0 for r in rows)
        # the same episodes, run here, give the same rows
        here = run_episode(episode_seed(1, 2), 2)
        assert here["outcome"] == rows[2]["outcome"] and here["physics_steps"] == rows[2]["physics_steps"]
    finally:
        for p in (worker, sched):
            if p is not None and p.poll() is None:
                os.kill(p.pid, signal.SIGTERM)
        for p in (worker, sched):
            if p is not None:
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    os.kill(p.pid, signal.SIGKILL)
                    p.wait(timeout=10)
    assert sched.poll() is not None and (worker is None or worker.poll() is not None)


def test_replay_command_runs_one_episode(capsys):
    from wbc_dmp.cli import main

    assert main(["study", "robustness", "--episode", str(episode_seed(0, 3))]) == 0
    out = capsys.readouterr().out
    assert f"seed: {episode_seed(0, 3)}" in out and "outcome:" in out and "limit_violations: 0" in out


def test_study_options_are_checked_before_any_work(capsys):
    from wbc_dmp.cli import main

    with pytest.raises(SystemExit) as e:
        main(["study", "canonical", "--episodes", "5"])
    assert e.value.code == 2
    assert "--episodes 5: only the robustness study takes it" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["study", "robustness", "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"])
    assert "--workers 2: sets the LocalCluster's size" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["study", "robustness", "--hours", "-1"])
    assert "--hours" in capsys.readouterr().err


@pytest.mark.slow
def test_soak_keeps_memory_flat_and_limits_held():
    """A short soak (6 simulated minutes): no violation, the log does not grow with time."""
    from wbc_dmp.studies.robustness import soak

    rows, s = soak(0.1, seed=0, progress=False)
    assert len(rows) == 6
    assert s["limit_violations"] == 0 and s["nonfinite"] == 0
    assert s["ticks"] == round(0.1 * 3600 * 500) + 1
    assert abs(s["rss_growth_mb"]) < 20.0


def test_a_feasibility_check_rollout_is_bounded(monkeypatch):
    """Episode 1043 (a deadline ramp, hand-like target, 500 Hz) asked the check's rollout for ~40,000 steps (its
    finest step, a quarter of tau / sqrt(K), with tau small): one tick took 3.2 s in the campaign. The rollout is
    capped at MAX_ROLL_STEPS (the step coarsened to fit); the episode still crosses no limit."""
    from wbc_dmp._compiled import PURE_PYTHON
    from wbc_dmp.sim.campaign import run_spec
    from wbc_dmp.sim.feasibility import earliest, path

    lengths = []
    real = path.remaining_path

    def recording(*a, **k):
        out = real(*a, **k)
        lengths.append(len(out[0]))
        return out

    monkeypatch.setattr(earliest, "remaining_path", recording)  # where the check looks it up
    cap = path.MAX_ROLL_STEPS
    if not PURE_PYTHON:  # uncapped, the checks roll out ~40,000 DMP steps each: minutes when run as Python
        monkeypatch.setattr(path, "MAX_ROLL_STEPS", 10**9)
        run_spec(draw_episode(1043))
        assert max(lengths) > cap  # uncapped, the rollout ran past it
        lengths.clear()
        monkeypatch.setattr(path, "MAX_ROLL_STEPS", cap)
    row = run_spec(draw_episode(1043))
    assert max(lengths) <= cap + 1
    assert row["exception"] == 0 and row["limit_violations"] == 0 and row["nonfinite"] == 0
