"""The ``wbc-dmp`` command line as a user meets it, through the real entry point (``python -m wbc_dmp.cli``):
user mistakes end with status 2 and one line naming the argument, the value and the valid choices
(no traceback); ``--debug`` shows the traceback; Ctrl-C ends a live run cleanly; ``--help``
documents every option; REPORT.md keeps every study's section."""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wbc_dmp import cli

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
ENV.pop(cli.DEBUG_ENV, None)


def _popen(args, cwd, env=ENV, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "wbc_dmp.cli", *args],
        cwd=cwd,
        env=env,
        text=True,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        **kw,
    )


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    (d / "a_file").write_text("not a folder\n")
    (d / "a_dir").mkdir()
    (d / "two_cols.csv").write_text("t,x,y\n0,1,2\n1,2,3\n")
    from wbc_dmp.dmp.demo_file import write_demo
    from wbc_dmp.sim.demos import REACH_CSV, load_demo

    t, Y = load_demo(REACH_CSV)
    write_demo(d / "mm.csv", t, 1000.0 * Y)  # the shipped demonstration in millimetres
    (d / "target_back.csv").write_text("t,x,y,z\n0,0.3,0,0.2\n1,0.3,0,0.2\n0.5,0.3,0,0.2\n2,0.3,0,0.2\n3,0.3,0,0.2\n")
    return d


# (arguments, the subcommand named in the error line, substrings the error line must hold)
BAD = [
    (["run", "E-9"], "run", ["argument EXPERIMENT", "'E-9'", "'E-1'", "'stress'"]),
    (["run", "E-1", "--rate", "-500"], "run", ["argument --rate", "'-500'", "60, 125, 500 Hz"]),
    (["run", "E-1", "--rate", "0"], "run", ["argument --rate", "'0'", "60, 125, 500 Hz"]),
    (["run", "E-1", "--rate", "7"], "run", ["argument --rate", "'7'", "60, 125, 500 Hz"]),
    (["run", "E-1", "--rate", "100"], "run", ["argument --rate", "'100'", "60, 125, 500 Hz"]),
    (["run", "E-1", "--rate", "nan"], "run", ["argument --rate", "'nan'", "60, 125, 500 Hz"]),
    (["run", "E-1", "--seed", "-1"], "run", ["argument --seed", "'-1'", "an integer >= 0"]),
    (["run", "E-1", "--seed", "1.5"], "run", ["argument --seed", "'1.5'", "an integer >= 0"]),
    (["run"], "run", ["required", "EXPERIMENT"]),
    (["run", "stress", "--html", "{d}/a_file/replay.html"], "run", ["--html", "a_file/replay.html", "is a file"]),
    (["run", "stress", "--html", "{d}/replay.txt"], "run", ["--html", "replay.txt", "'.txt'", ".html"]),
    (["run", "E-3", "--html", "{d}/a_dir"], "run", ["--html", "a_dir", "is a folder"]),
    (["run", "E-3", "--demo", "{d}/missing.csv"], "run", ["--demo", "missing.csv", "no demonstration file"]),
    (["run", "E-3", "--demo", "{d}/two_cols.csv"], "run", ["--demo", "two_cols.csv", "missing column", "t,x,y,z"]),
    (["run", "E-3", "--fault", "dropout:2@1e9"], "run", ["--fault", "dropout:2@1e+09", "after the run's end at 43 s"]),
    (["run", "E-3", "--demo", "{d}/mm.csv"], "run", ["--demo", "mm.csv", "millimetres"]),
    (["run", "E-3", "--target", "1,2"], "run", ["--target 1,2", "X,Y,Z", "metres"]),
    (["run", "E-3", "--target", "0.3,nan,0.2"], "run", ["--target 0.3,nan,0.2", "finite"]),
    (["run", "E-3", "--target", "300,100,150"], "run", ["--target 300,100,150", "millimetres"]),
    (["run", "E-3", "--target-file", "{d}/missing.csv"], "run", ["--target-file", "missing.csv", "no target file"]),
    (["run", "E-3", "--target-file", "{d}/target_back.csv"], "run", ["--target-file", "times must increase"]),
    (["run", "E-3", "--target-file", "{d}/mm.csv"], "run", ["--target-file", "mm.csv", "millimetres"]),
    (["run", "E-3", "--target", "0.3,0,0.2", "--target-file", "{d}/mm.csv"], "run", ["--target", "not allowed"]),
    (["run", "E-3", "--log", "{d}/log.txt"], "run", ["--log", "log.txt", "'.txt'", ".csv, .npz"]),
    (["run", "E-3", "--log", "{d}/a_dir"], "run", ["--log", "a_dir", "is a folder"]),
    (["run", "E-3", "--plot", "{d}/run.xyz"], "run", ["--plot", "run.xyz", "'.xyz'", ".png"]),
    (["run", "E-3", "--deadline", "0:1e9"], "run", ["--deadline", "1e+09 s", "--t-end"]),
    (["run", "E-3", "--t-end", "-1"], "run", ["argument --t-end", "'-1'", "a number > 0"]),
    (["run", "E-3", "--t-end", "1e9"], "run", ["--t-end 1e+09", "at most"]),
    (["bench", "--reps", "-5"], "bench", ["argument --reps", "'-5'", "an integer >= 1"]),
    (["bench", "--reps", "0"], "bench", ["argument --reps", "'0'", "an integer >= 1"]),
    (["bench", "nope"], "bench", ["argument WHAT", "'nope'", "'dmp'", "'tick'"]),
    (["bench", "tick", "--plot", "{d}/hist.xyz"], "bench", ["--plot", "hist.xyz", "'.xyz'", ".png"]),
    (["bench", "tick", "--plot", "{d}/a_file/hist.png"], "bench", ["--plot", "a_file/hist.png", "is a file"]),
    (["bench", "--plot", "{d}/hist.png"], "bench", ["--plot", "hist.png", "bench tick"]),
    (["study", "nope"], "study", ["argument NAME", "'nope'", "'all'", "'experiments'"]),
    (["study", "canonical", "--out", "{d}/a_file"], "study", ["--out", "a_file", "not a folder"]),
    (["study", "canonical", "--out", "{d}/a_file/sub"], "study", ["--out", "a_file/sub", "is a file"]),
    (["study", "canonical", "--html", "{d}/x.html"], "study", ["--html", "x.html", "study experiments"]),
    (["study", "canonical", "--seeds", "0:2"], "study", ["--seeds", "0:2", "study experiments"]),
    (["study", "experiments", "--seeds", "3:1"], "study", ["--seeds", "'3:1'", "0 <= A < B"]),
    (["study", "experiments", "--html", "{d}/a_file/e1.html"], "study", ["--html", "a_file/e1.html", "is a file"]),
    (["frobnicate"], None, ["'frobnicate'", "'study'", "'run'"]),
]


def test_user_mistakes_are_one_line_usage_errors(files):
    """Every invocation of BAD exits 2 with a usage line and one error line naming the argument,
    the value and the valid choices, prints nothing on stdout, no traceback, and writes nothing."""
    assert len(BAD) >= 15
    before = sorted(p.name for p in files.iterdir())
    procs = []
    for args, sub, need in BAD:  # all at once: each is a fresh interpreter
        args = [a.format(d=files) for a in args]
        procs.append((args, sub, need, _popen(args, cwd=files)))
    for args, sub, need, proc in procs:
        out, err = proc.communicate(timeout=120)
        lines = err.strip().splitlines()
        shown = f"wbc-dmp {' '.join(args)}:\n{err}"
        assert proc.returncode == 2, shown
        assert "Traceback" not in err and out == "", shown
        assert len(lines) == 2 and lines[0].startswith("usage: wbc-dmp"), shown
        prog = "wbc-dmp" if sub is None else f"wbc-dmp {sub}"
        assert lines[1].startswith(f"{prog}: error: "), shown
        for s in need:
            assert s in lines[1], (s, shown)
    assert sorted(p.name for p in files.iterdir()) == before  # no output written, no results/ folder


@pytest.mark.parametrize("how", ["flag", "env"])
def test_debug_shows_the_traceback(files, how):
    args = ["study", "canonical", "--out", str(files / "a_file")]
    env = dict(ENV)
    if how == "flag":
        args = ["--debug", *args]
    else:
        env[cli.DEBUG_ENV] = "1"
    out, err = _popen(args, cwd=files, env=env).communicate(timeout=120)
    assert "Traceback" in err and "UsageError: --out" in err and "not a folder" in err


def test_choices_in_the_cli_are_the_package_s():
    from wbc_dmp.sim.experiments import RATES_HZ, controller_config, experiments

    assert cli.EXPERIMENTS == tuple(experiments())
    assert cli.RATES == RATES_HZ
    for r in cli.RATES:
        assert controller_config(r).dt == pytest.approx(1.0 / r)


def _option_help(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            yield from ((n, a) for n, p in action.choices.items() for _, a in _option_help(p))
        elif not isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
            yield parser.prog, action


def test_help_documents_every_option_with_its_default():
    p = cli.build_parser()
    seen = 0
    for prog, action in _option_help(p):
        name = action.option_strings[0] if action.option_strings else action.dest
        assert action.help, (prog, name)
        if action.option_strings and action.dest != "debug":
            assert "default" in action.help, (prog, name, action.help)
        if action.choices:
            assert all(str(c) in action.help for c in action.choices), (prog, name, action.help)
        seen += 1
    assert seen >= 15
    out = subprocess.run(
        [sys.executable, "-m", "wbc_dmp.cli", "run", "--help"],
        env={**ENV, "COLUMNS": "200"},
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "60, 125, 500" in out and "E-1, E-2, E-3, E-4, stress" in out and "default: 125)" in out


@pytest.mark.slow
def test_ctrl_c_ends_a_live_run_cleanly(tmp_path):
    # SIGINT at its default in the child even when this test runs where it is ignored (a background job)
    proc = _popen(
        ["run", "E-1", "--view"], cwd=tmp_path, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)
    )
    try:
        url = proc.stdout.readline()
        assert url.startswith("viewer: http://127.0.0.1:"), url
        progress = proc.stderr.readline()  # the first progress line comes with the first tick
        assert re.match(r"view: t = +0\.0 / 53\.0 s", progress), progress
        servers = [
            pid
            for pid in map(int, filter(str.isdigit, os.listdir("/proc")))
            if _cmdline(pid).count(str(proc.pid)) and "wbc_dmp.viz._launcher" in _cmdline(pid)
        ]
        assert len(servers) == 1, servers
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "wbc-dmp: interrupted (viewer server ended)", err
    deadline = time.monotonic() + 10
    while os.path.exists(f"/proc/{servers[0]}") and "wbc_dmp" in _cmdline(servers[0]) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert "wbc_dmp" not in _cmdline(servers[0]), "the meshcat server outlived the interrupted run"


def _cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def test_run_prints_a_rounded_one_row_table(capsys):
    from wbc_dmp.sim.experiments import SUMMARY_HEADER, format_summary

    row = {k: 0.1 + 1e-12 for k in SUMMARY_HEADER} | {
        "experiment": "E-3",
        "final_time": 40.32000000000331,
        "limit_violations": 0,
        "tracker_lost": float("nan"),
    }
    head, values = format_summary(row).splitlines()
    cells = dict(zip(head.split(), values.split(), strict=True))
    assert list(cells) == SUMMARY_HEADER
    assert cells["final_time"] == "40.32" and cells["limit_violations"] == "0" and cells["tracker_lost"] == "nan"
    assert cells["max_torque_ratio"] == "0.1"


# ------------------------------------------------------------------ REPORT.md from every study present
def test_report_keeps_every_study_section(tmp_path):
    assert cli.main(["study", "canonical", "--out", str(tmp_path), "--quick", "--no-progress"]) == 0
    assert cli.main(["study", "step-sweep", "--out", str(tmp_path), "--quick", "--no-progress"]) == 0
    report = (tmp_path / "REPORT.md").read_text()
    for name in ("canonical", "step-sweep"):
        assert (tmp_path / name / "SECTION.md").is_file() and (tmp_path / name / "claims.json").is_file()
        assert f"\n## {name}: " in report
    assert report.index("## canonical: ") < report.index("## step-sweep: ")  # the study order, not the run order
    assert "| holds if | holds |" in report and "RMSE to the demonstration < 10 mm" in report
    assert r"\|final - paper\| <= 0.02 s" in report  # cells escape |
    # re-running one study replaces only its own section
    assert cli.main(["study", "canonical", "--out", str(tmp_path), "--quick", "--no-progress"]) == 0
    again = (tmp_path / "REPORT.md").read_text()
    assert again.count("## canonical: ") == 1 and again.count("## step-sweep: ") == 1


def test_report_marks_timings_and_missing_peers(tmp_path):
    from wbc_dmp.studies import cost
    from wbc_dmp.studies._common import StudyResult
    from wbc_dmp.studies.report import machine, tolerance_of, write_report

    claims = [
        dict(claim="step median <= 15 µs", paper="-", measured="13 µs", holds=True, machine_dependent=True),
        dict(claim="a claim without a threshold", paper="-", measured="x", holds=False),
    ]
    path = write_report(tmp_path, [StudyResult("cost", "## cost: x\n", [], claims)])
    text = path.read_text()
    host = machine().split(" (", 1)[0]
    assert f"13 µs (machine-dependent: measured on {host}" in text and machine() in text
    assert tolerance_of(claims[0]) == "step median <= 15 µs" and tolerance_of(claims[1]) == "—"
    rows = [
        dict(
            method="movement_primitives (not installed)",
            t=0.0,
            remaining=2.0,
            median_us=float("nan"),
            p99_us=float("nan"),
            n=0,
        )
    ]
    table = cost.format_table(rows)
    assert "| movement_primitives | — | not installed | not installed | — |" in table and "nan" not in table


# ------------------------------------------------------------------ studies/: one short script per figure or table
def test_every_study_has_a_top_level_script(tmp_path):
    scripts = {
        p.name: re.search(r'main\(\["study", "([a-z-]+)"', p.read_text())
        for p in sorted((ROOT / "studies").glob("*.py"))
        if p.name != "make_demo.py"
    }
    named = {name: m.group(1) for name, m in scripts.items() if m}
    assert set(named) == set(scripts), "a script in studies/ that runs no study"
    assert sorted(set(named.values())) == sorted(cli.STUDIES)
    assert all(
        len(p.read_text().splitlines()) <= 15 for p in (ROOT / "studies").glob("*.py")
    )  # the package keeps the logic
    docs = "".join(p.read_text() for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))])
    assert all(f"studies/{name}" in docs for name in scripts)  # the README or a page of docs/ lists each
    out = subprocess.run(
        [
            sys.executable,
            str(ROOT / "studies" / "fig1_canonical.py"),
            "--out",
            str(tmp_path),
            "--quick",
            "--no-progress",
        ],
        env=ENV,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "canonical" / "fig1_canonical.png").is_file() and (tmp_path / "REPORT.md").is_file()
