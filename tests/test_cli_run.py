"""``wbc-dmp run`` with one's own data, end to end through :func:`wbc_dmp.cli.main`: a deadline profile the
summary is measured against, a fixed or recorded target, the per-tick log and the figure, a console summary
within 100 columns, the early arrival of a demonstration ending at rest said in one line; and the closed
loop's use of the demonstration's raw coordinates (only its end point)."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from wbc_dmp import cli
from wbc_dmp.sim.cli_run import CONSOLE_WIDTH, early_arrival_note, format_console_summary
from wbc_dmp.sim.experiments import DEPRECATED_COLUMNS, SUMMARY_HEADER, experiments, rest_demo

RATE = 125.0


def _csv_row(path) -> dict:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == SUMMARY_HEADER and len(rows) == 2
    return dict(zip(rows[0], rows[1], strict=True))


def _main(args, capsys) -> list[str]:
    assert cli.main(args) == 0
    return capsys.readouterr().out.splitlines()


def test_desired_time_of_each_experiment_is_its_profile_s():
    """The desired time read off a profile (:func:`desired_time`) is each experiment's stated one, so a user
    profile is measured the same way the built-in ones are."""
    from wbc_dmp.sim.cli_run import profile_desired_time
    from wbc_dmp.sim.experiments import desired_time

    for name, e in experiments().items():
        assert desired_time(e.deadline, e.t_end, 1.0 / RATE) == pytest.approx(e.desired, abs=1e-9), name
        assert profile_desired_time(name, e.deadline, RATE) == pytest.approx(e.desired, abs=1e-9), name
    prof = cli.build_parser()  # the parser's profile is experiments.parse_deadline_profile
    assert prof is not None
    from wbc_dmp.sim.cli_run import run_end
    from wbc_dmp.sim.experiments import parse_deadline_profile

    p = parse_deadline_profile("0:40,12:13")
    assert profile_desired_time("E-3", p, RATE) == 13.0 and run_end("E-3", p, RATE) == 43.0
    assert profile_desired_time("E-3", parse_deadline_profile("0:40,30:5"), RATE) == 30.0  # already past: asked at 30
    assert run_end("E-3", parse_deadline_profile("0:100"), RATE) == 103.0  # the run goes on until it can arrive


def test_the_console_summary_fits_100_columns():
    row = {k: 123456.789 for k in SUMMARY_HEADER} | {"experiment": "stress", "deadline_profile": "0:40,12:13,20:5"}
    text = format_console_summary(row)
    assert max(len(line) for line in text.splitlines()) <= CONSOLE_WIDTH
    words = text.split()
    for k in SUMMARY_HEADER:
        assert (k in words) == (k not in DEPRECATED_COLUMNS), k
    assert DEPRECATED_COLUMNS == {"max_orientation_error_deg": "max_tool_turn_deg"}
    assert "goal_turn_deg" in SUMMARY_HEADER and "t_end_s" in SUMMARY_HEADER


def test_early_arrival_note_says_why_in_one_line():
    from wbc_dmp.sim.demos import REACH_CSV, load_demo

    t, Y = rest_demo()
    row = dict(final_time=34.4, desired_time=40.0, phase_end_time=40.0)
    note = early_arrival_note(row, t, Y)
    assert note is not None and "\n" not in note
    assert note.startswith("note: arrived 5.6 s before the desired time 40 s") and "ends at rest" in note
    assert early_arrival_note(row, *load_demo(REACH_CSV)) is None  # the shipped one still moves at its end
    assert early_arrival_note(dict(final_time=39.95, desired_time=40.0), t, Y) is None  # within ±0.1 s


@pytest.mark.slow
def test_run_with_a_deadline_profile_is_measured_against_it(tmp_path, capsys):
    """``run E-3 --deadline 0:40,12:13``: desired_time, ideal_final_time and arrival_error refer to the profile
    that ran (before: desired 40, ideal 40.12, arrival error -26.6 s for a run ending at 13.5 s); the console
    fits 100 columns, the CSV holds the full row, the log every tick with units, the plot a PNG."""
    out = _main(
        [
            "run",
            "E-3",
            "--deadline",
            "0:40,12:13",
            "--csv",
            str(tmp_path / "s.csv"),
            "--log",
            str(tmp_path / "log.csv"),
            "--plot",
            str(tmp_path / "run.png"),
        ],
        capsys,
    )
    assert max(len(line) for line in out) <= CONSOLE_WIDTH, out
    row = _csv_row(tmp_path / "s.csv")
    assert float(row["desired_time"]) == 13.0 and row["deadline_profile"] == "0:40,12:13"
    final, ideal = float(row["final_time"]), float(row["ideal_final_time"])
    assert 12.9 < final < 14.5 and 12.9 < ideal < 14.0
    assert abs(float(row["arrival_error"])) < 1.0 and float(row["arrival_error"]) == pytest.approx(final - ideal)
    assert float(row["t_end_s"]) == 43.0
    assert float(row["max_tool_turn_deg"]) == float(row["max_orientation_error_deg"]) < 0.1
    assert float(row["goal_turn_deg"]) == 0.0
    lines = (tmp_path / "log.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0].startswith("t [s],q1 [rad]") and "tau1 [N·m]" in lines[0] and "goal_z [m]" in lines[0]
    assert len(lines) == 1 + int(43.0 * RATE) + 1
    assert (tmp_path / "run.png").read_bytes()[:4] == b"\x89PNG"
    assert any(line.startswith("desired_time") and line.split()[1] == "13" for line in out)


@pytest.mark.slow
def test_run_with_a_fixed_target_or_a_recorded_path(tmp_path, capsys):
    """``--target X,Y,Z`` and ``--target-file`` replace the simulated hand: the logged target is the point or
    the recorded path, and the tool ends on it."""
    from wbc_dmp.dmp.demo_file import write_demo
    from wbc_dmp.sim.logfile import read_run_log
    from wbc_dmp.sim.target import RecordedTarget

    p = [0.35, -0.10, 0.15]
    _main(["run", "E-3", "--target", ",".join(map(str, p)), "--deadline", "0:8", "--t-end", "9", "--log",
           str(tmp_path / "fixed.npz")], capsys)  # fmt: skip
    log = read_run_log(tmp_path / "fixed.npz")
    assert np.all(log["target"] == p) and log["t"][-1] == pytest.approx(9.0)
    assert np.linalg.norm(log["tool"][-1] - p) < 0.002
    t = np.linspace(0.0, 6.0, 61)
    X = np.array(p) + np.outer(np.minimum(t, 5.0) / 5.0, [0.10, 0.05, 0.02])  # 2.3 cm/s for 5 s, then still
    write_demo(tmp_path / "path.csv", t + 100.0, X)  # any start time: replayed from the run's start
    _main(["run", "E-3", "--target-file", str(tmp_path / "path.csv"), "--deadline", "0:8", "--t-end", "9",
           "--log", str(tmp_path / "path.csv.npz")], capsys)  # fmt: skip
    log = read_run_log(tmp_path / "path.csv.npz")
    np.testing.assert_allclose(log["target"], RecordedTarget(t, X).positions(log["t"]), atol=1e-12)
    assert np.linalg.norm(log["tool"][-1] - X[-1]) < 0.003


@pytest.mark.slow
def test_a_demonstration_ending_at_rest_that_arrives_early_is_said(tmp_path, capsys):
    from wbc_dmp.dmp.demo_file import write_demo

    write_demo(tmp_path / "rest.csv", *rest_demo())
    args = ["run", "E-3", "--deadline", "0:20", "--t-end", "23", "--csv", str(tmp_path / "s.csv")]
    out = _main([*args, "--demo", str(tmp_path / "rest.csv")], capsys)
    notes = [line for line in out if line.startswith("note:")]
    row = _csv_row(tmp_path / "s.csv")
    assert float(row["final_time"]) < 20.0 - 1.0  # early, as a demonstration at rest makes it
    assert len(notes) == 1 and "ends at rest" in notes[0] and "desired time 20 s" in notes[0], out
    out = _main(args, capsys)  # the shipped demonstration, still moving at its end: on time, nothing said
    assert not [line for line in out if line.startswith("note:")]
    assert abs(float(_csv_row(tmp_path / "s.csv")["final_time"]) - 20.0) < 0.5


@pytest.mark.slow
def test_the_closed_loop_uses_only_the_demonstration_s_shape(tmp_path):
    """With a given target, a demonstration moved elsewhere or scaled gives the same run (the DMP places it
    by (8)); the raw coordinates matter only as the simulated hand's centre (and the goal before the
    tracker's first sample), which is why a demonstration in millimetres is refused rather than run."""
    from wbc_dmp.dmp.demo_file import write_demo
    from wbc_dmp.sim.demos import REACH_CSV, load_demo
    from wbc_dmp.sim.experiments import make_loop
    from wbc_dmp.sim.target import StaticTarget

    t, Y = load_demo(REACH_CSV)
    write_demo(tmp_path / "moved.csv", t, Y + [0.10, -0.05, 0.02])
    write_demo(tmp_path / "scaled.csv", t, Y[0] + 1.5 * (Y - Y[0]))
    logs = {}
    for name, demo in (("shipped", None), ("moved", tmp_path / "moved.csv"), ("scaled", tmp_path / "scaled.csv")):
        loop = make_loop(RATE, 0, target=StaticTarget([0.35, -0.10, 0.15]), demo=demo, deadline_policy=None)
        logs[name] = loop.run(6.0, 7.0)
    a = logs["shipped"]
    for name in ("moved", "scaled"):
        b = logs[name]
        assert np.max(np.abs(a.tool - b.tool)) < 1e-6, name
        assert np.max(np.abs(a.tau - b.tau)) < 1e-3, name
        assert a.dmp_final_time == pytest.approx(b.dmp_final_time, abs=1.0 / RATE), name
    moved_end = (Y + [0.10, -0.05, 0.02])[-1]
    hand = make_loop(RATE, 0, demo=tmp_path / "moved.csv", deadline_policy=None).sensor.target
    np.testing.assert_allclose(hand.centre, moved_end)  # the simulated hand moves about the demonstration's end
