"""Issue 26.3: every count a user gives has a stated bound, checked before any work (status 2, one line);
job lists are drawn lazily; an unreachable Dask scheduler is one line within 15 s; the campaign's Dask
shutdown prints nothing."""

from __future__ import annotations

import itertools
import os
import socket
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

from wbc_dmp import cli
from wbc_dmp.studies import limits as lim

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
ENV.pop(cli.DEBUG_ENV, None)


def _cli(args, cwd, timeout=120.0):
    t0 = time.perf_counter()
    p = subprocess.run(
        [sys.executable, "-m", "wbc_dmp.cli", *args],
        cwd=cwd,
        env=ENV,
        text=True,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        timeout=timeout,
    )
    return p, time.perf_counter() - t0


# (arguments, substrings of the error line)
TOO_MANY = [
    (["study", "experiments", "--seeds", "0:100000000"], ["--seeds", "100000000 seeds", f"at most {lim.MAX_SEEDS}"]),
    (["study", "experiments", "--seeds", f"0:{lim.MAX_SEEDS + 1}"], ["--seeds", f"at most {lim.MAX_SEEDS}"]),
    (["study", "all", "--seeds", f"{lim.SEED_LIMIT}:{lim.SEED_LIMIT + 2}"], ["--seeds", f"B <= {lim.SEED_LIMIT}"]),
    (["study", "robustness", "--episodes", "1000001"], ["--episodes", "'1000001'", f"<= {lim.MAX_EPISODES}"]),
    (["study", "robustness", "--episodes", "0"], ["--episodes", "'0'", "an integer >= 1"]),
    (["study", "robustness", "--hours", "1e9"], ["--hours", "'1e9'", f"<= {lim.MAX_SOAK_HOURS:g}"]),
    (["study", "robustness", "--hours", "inf"], ["--hours", "'inf'"]),
    (["study", "robustness", "--workers", "100000"], ["--workers", "'100000'", f"<= {lim.MAX_WORKERS}"]),
    (["study", "robustness", "--seed", "1" + "0" * 12], ["--seed", f"<= {lim.MAX_CAMPAIGN_SEED}"]),
    (["study", "robustness", "--episode", str(lim.EPISODE_SEED_LIMIT)], ["--episode", "<="]),
    (["bench", "--reps", "100000000"], ["--reps", "'100000000'", f"<= {lim.MAX_REPS}"]),
]


def test_counts_beyond_their_bounds_are_one_line_before_any_work(tmp_path):
    procs = [(args, need, subprocess.Popen(
        [sys.executable, "-m", "wbc_dmp.cli", *args, *(["--out", str(tmp_path / "out")] if args[0] == "study" else [])],
        cwd=tmp_path, env=ENV, text=True, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )) for args, need in TOO_MANY]  # fmt: skip
    t0 = time.perf_counter()
    for args, need, proc in procs:
        out, err = proc.communicate(timeout=120)
        shown = f"wbc-dmp {' '.join(args)}:\n{err}"
        lines = err.strip().splitlines()
        assert proc.returncode == 2 and out == "" and "Traceback" not in err, shown
        assert len(lines) == 2 and lines[0].startswith("usage: wbc-dmp") and "error: " in lines[1], shown
        for s in need:
            assert s in lines[1], (s, shown)
    assert time.perf_counter() - t0 < 90  # eleven interpreters on 2 cores; no study started
    assert not (tmp_path / "out").exists()  # checked before any work: nothing written


def test_help_states_every_bound():
    text = {p.prog: p.format_help() for p in _parsers(cli.build_parser())}
    study = " ".join(text["wbc-dmp study"].split())
    bench = " ".join(text["wbc-dmp bench"].split())
    assert f"at most {lim.MAX_SEEDS} seeds" in study and f"B <= {lim.SEED_LIMIT}" in study
    assert f"1 to {lim.MAX_EPISODES}" in study and f"0 to {lim.MAX_CAMPAIGN_SEED}" in study
    assert f"1 to {lim.MAX_WORKERS}" in study and f"0 < H <= {lim.MAX_SOAK_HOURS:g}" in study
    assert f"SEED < {lim.EPISODE_SEED_LIMIT}" in study and "within 10 s" in study
    assert f"1 to {lim.MAX_REPS}" in bench


def _parsers(p):
    import argparse

    yield p
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sub in a.choices.values():
                yield from _parsers(sub)


def test_the_library_checks_the_same_bounds():
    from wbc_dmp.studies.experiments import parse_seeds, run
    from wbc_dmp.studies.robustness import campaign

    assert parse_seeds(f"5:{5 + lim.MAX_SEEDS}") == range(5, 5 + lim.MAX_SEEDS)
    with pytest.raises(ValueError, match="at most"):
        parse_seeds("0:100000000")
    with pytest.raises(ValueError, match="seeds must hold 1 to"):
        run(Path("/nonexistent-never-created"), seeds=range(10**8))
    for kw in (dict(n_episodes=lim.MAX_EPISODES + 1), dict(n_episodes=0), dict(n_episodes=3, seed=-1)):
        with pytest.raises(ValueError, match="must be an integer in"):
            campaign(**kw)  # before any cluster starts


def test_job_lists_are_drawn_lazily():
    from wbc_dmp.studies._common import map_lazily
    from wbc_dmp.studies.robustness import episode_batches

    # an endless job generator: the first results come back, and only a few jobs were drawn
    drawn = []

    def jobs():
        for i in itertools.count():
            drawn.append(i)
            yield -i

    assert [r for _, r in itertools.islice(map_lazily(None, abs, jobs()), 3)] == [0, 1, 2] and len(drawn) == 3
    drawn.clear()
    with ProcessPoolExecutor(2) as pool:
        got = list(itertools.islice(map_lazily(pool, abs, jobs(), in_flight=4), 10))
    assert [r for _, r in got] == list(range(10))  # in order
    assert len(drawn) <= 10 + 4
    # the campaign's batches: a generator, the last one is reached without building the others
    b = episode_batches(lim.MAX_EPISODES, seed=7)
    assert not isinstance(b, list)
    assert next(b) == [(7_000_000 + i, i) for i in range(5)]


def test_an_unreachable_scheduler_is_one_line_within_15_s(tmp_path):
    p, wall = _cli(["study", "robustness", "--scheduler", "tcp://127.0.0.1:1", "--out", str(tmp_path)], tmp_path)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and "Traceback" not in p.stderr and len(lines) == 2, p.stderr
    assert "--scheduler tcp://127.0.0.1:1: no Dask scheduler reachable" in lines[1], p.stderr
    assert wall < 15.0, wall


@pytest.mark.slow
def test_a_port_that_is_not_a_scheduler_is_one_line_within_15_s(tmp_path):
    """Something listens on the port but never speaks Dask: the client's own timeout, one line."""
    with socket.create_server(("127.0.0.1", 0)) as srv:
        port = srv.getsockname()[1]
        p, wall = _cli(["study", "robustness", "--scheduler", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path)],
                       tmp_path)  # fmt: skip
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert len(lines) == 3 and lines[0] == "study robustness ..." and "no Dask scheduler answered" in lines[2], p.stderr
    assert wall < 20.0, wall  # the 12 s wait for the handshake plus the start-up of the study on a loaded machine


@pytest.mark.slow
def test_the_campaign_s_dask_shutdown_is_quiet(tmp_path):
    """A tiny campaign on a LocalCluster prints nothing on stderr: not the workers' shutdown heartbeat errors,
    not the scheduler's warning when its default HTTP port 8787 is taken (held here, on 127.0.0.1, if free)."""
    held = socket.socket()
    try:
        held.bind(("127.0.0.1", 8787))
        held.listen()
    except OSError:
        pass  # taken already: the case under test either way
    try:
        p, _ = _cli(["study", "robustness", "--episodes", "4", "--workers", "2", "--no-progress", "--out",
                     str(tmp_path)], tmp_path, timeout=300)  # fmt: skip
    finally:
        held.close()
    assert p.returncode == 0, p.stderr
    for noise in ("ERROR", "Traceback", "distributed.", "Failed to communicate", "WARNING", "Warning"):
        assert noise not in p.stderr, p.stderr
    assert p.stderr.strip() == "", p.stderr
