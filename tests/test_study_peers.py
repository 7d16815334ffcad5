"""The peers study on a reduced grid: every method/task row present, finite where supported."""

import math
import sys

import numpy as np
import pytest

from test_studies import read_csv  # the CSV reader the study tests share
from wbc_dmp.cli import available_studies
from wbc_dmp.studies import peers
from wbc_dmp.studies.peers.methods import METHODS, Unsupported, make_methods

NUMERIC = [
    "shape_error_mm",
    "max_speed",
    "max_acceleration",
    "max_jerk",
    "step_median_us",
    "step_p99_us",
    "error_at_deadline_mm",
]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("peers")
    return out, peers.run(out, quick=True, progress=False)


def test_table_has_every_method_and_task(quick_run):
    out, res = quick_run
    rows = read_csv(out / "peers" / "peers.csv")
    assert list(rows[0]) == peers.HEADER
    tasks = [t.name for t in peers.sim_tasks(quick=True)] + ["E-3"]
    assert {(r["method"], r["task"]) for r in rows} == {(m, t) for m in METHODS for t in tasks}
    assert len(rows) == len(METHODS) * len(tasks)
    for r in rows:
        if r["converged"] == "unsupported":
            assert r["note"], r  # the reason is given
            continue
        assert r["converged"] in ("True", "False"), r
        for k in NUMERIC:
            assert math.isfinite(float(r[k])), (k, r)
        # an arrival error exactly when the method arrived
        assert (r["arrival_error_s"] != "") == (r["converged"] == "True"), r


def test_files_report_and_closed_loop(quick_run):
    out, res = quick_run
    d = out / "peers"
    assert res.name == "peers" and res.report_md.startswith("## peers")
    assert (d / "paths.png").stat().st_size > 10_000
    cl = read_csv(d / "closed_loop.csv")
    assert [r["method"] for r in cl] == list(METHODS)
    for r in cl:
        if r["note"].startswith("unsupported"):
            continue
        assert float(r["max_tracking_error_mm"]) < 5.0 and int(r["limit_violations"]) == 0, r
    assert all(p.is_relative_to(d) for p in res.files)


def test_wbc_dmp_polynomial_meets_stationary_deadline_steps(quick_run):
    out, _ = quick_run
    for r in read_csv(out / "peers" / "peers.csv"):
        if r["method"] == "wbc-dmp-polynomial" and (r["task"].endswith("-stationary") or r["task"].startswith("fig5")):
            assert abs(float(r["arrival_error_s"])) <= 0.03 + 1e-9, r


def test_missing_peer_gives_unsupported_rows(monkeypatch):
    monkeypatch.setitem(sys.modules, "ruckig", None)  # import ruckig -> ModuleNotFoundError
    demos = peers.demos_and_dmps()
    t, Y, dmps = demos["sim"]
    methods = make_methods(t, Y, dmps)
    assert isinstance(methods["ruckig"], Unsupported)
    task = peers.sim_tasks(quick=True)[-1]
    rows = peers.task_rows(task, methods, peers.run_task(task, methods, Y[0]), Y)
    by = {r["method"]: r for r in rows}
    assert set(by) == set(METHODS)
    assert by["ruckig"]["converged"] == "unsupported" and "ruckig" in by["ruckig"]["note"]
    assert by["wbc-dmp-polynomial"]["converged"] is True
    assert "peers" in available_studies()


def test_path_distance_and_rotodilated_demo():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    pts = np.array([[0.5, 0.2], [2.0, 0.5], [-1.0, 0.0]])
    assert np.allclose(peers.path_distance(pts, path), [0.2, 1.0, 1.0])
    Y = np.array([[0.0, 0.0], [0.5, 0.1], [1.0, 0.0]])
    p = peers.demo_path_to(Y, np.array([1.0, 1.0]), np.array([1.0, 3.0]))
    assert np.allclose(p[0], [1, 1]) and np.allclose(p[-1], [1, 3])
    assert np.allclose(np.linalg.norm(p[1] - p[0]), 2 * np.linalg.norm(Y[1] - Y[0]))


@pytest.mark.parametrize("feedforward", ["tick", "sampled"])
def test_closed_loop_matches_the_runner_for_wbc_dmp(feedforward):
    """The study's loop for a peer's reference is runner.py's loop: for wbc-dmp both give one run
    (the study feeds every method the paper's goal pipeline: the runner's printed pairing), with either
    feedforward."""
    from wbc_dmp.sim.experiments import experiments, make_loop
    from wbc_dmp.tracking import FrontEndConfig

    t_end = 0.6
    task = peers.e3_task(t_end=t_end)
    t, Y, dmps = peers.demos_and_dmps()["e3"]
    methods = make_methods(t, Y, dmps, only=("wbc-dmp-polynomial",))
    ours = peers.closed_loop(task, methods, feedforward=feedforward)["wbc-dmp-polynomial"]
    loop = make_loop(peers.CL_RATE, seed=0, frontend=FrontEndConfig.paper(), feedforward=feedforward)
    log = loop.run(experiments()["E-3"].deadline, t_end)
    assert ours["tool"].shape == log.tool.shape
    assert np.allclose(ours["tool"], log.tool, atol=1e-9)
    assert np.allclose(ours["ref"], log.ref_x, atol=1e-9)


def test_study_without_any_peer_package(tmp_path, monkeypatch):
    """No peer installed: the study still runs and says so in every peer row."""
    for mod in ("ruckig", "movement_primitives", "movement_primitives.dmp", "pydmps", "pydmps.dmp_discrete"):
        monkeypatch.setitem(sys.modules, mod, None)
    monkeypatch.setattr(peers, "sim_tasks", lambda quick=False, _f=peers.sim_tasks: _f(quick)[:2])
    monkeypatch.setattr(peers, "QUICK_E3_S", 1.0)
    res = peers.run(tmp_path, quick=True, progress=False)
    rows = read_csv(tmp_path / "peers" / "peers.csv")
    for r in rows:
        if r["method"].startswith("wbc-dmp"):
            assert r["converged"] in ("True", "False"), r
        else:
            assert r["converged"] == "unsupported" and "not installed" in r["note"], r
    cl = {r["method"]: r for r in read_csv(tmp_path / "peers" / "closed_loop.csv")}
    assert all(cl[m]["note"].startswith("unsupported") for m in ("ruckig", "movement_primitives", "pydmps"))
    assert "unsupported" in res.report_md and all(c["holds"] is not None for c in res.claims)


def test_missing_peers_are_named_in_one_line(tmp_path, monkeypatch, capsys):
    """Peers switched off by the study's own switch (WBC_DMP_SKIP_PEERS, as on a machine without them): one
    line names exactly the missing ones and how to add them, on the console and in the REPORT section; the rest run."""
    from wbc_dmp.studies.peers import methods as pm

    monkeypatch.delenv(pm.SKIP_ENV, raising=False)
    absent = set(peers.missing_peers())  # not installed here for real (none with the test extra)
    monkeypatch.setenv(pm.SKIP_ENV, "ruckig, pydmps")
    missing = [m for m in pm.PEERS if m in absent | {"ruckig", "pydmps"}]
    assert peers.missing_peers() == missing
    monkeypatch.setattr(peers, "sim_tasks", lambda quick=False, _f=peers.sim_tasks: _f(quick)[:1])
    monkeypatch.setattr(peers, "QUICK_E3_S", 1.0)
    res = peers.run(tmp_path, quick=True, progress=False)
    line = (
        f"peers not installed: {', '.join(missing)} (their rows are marked unsupported); "
        'add them with: pip install "wbc-dmp[bench]"'
    )
    err = capsys.readouterr().err.splitlines()
    assert err.count(line) == 1 and sum("not installed" in e for e in err) == 1, err
    assert res.report_md.count(line) == 1 and res.report_md.count("not installed: ") == 1
    for r in read_csv(tmp_path / "peers" / "peers.csv"):
        if r["method"] in missing:
            assert r["converged"] == "unsupported" and "not installed" in r["note"], r
        else:
            assert r["converged"] in ("True", "False"), r


def test_no_line_when_every_peer_is_there_and_a_bad_switch_is_named(monkeypatch):
    from wbc_dmp.studies.peers import methods as pm

    monkeypatch.delenv(pm.SKIP_ENV, raising=False)
    installed = []
    for name, (module, _) in pm.PEERS.items():
        try:
            __import__(module)
            installed.append(name)
        except ImportError:
            pass
    assert peers.missing_peers() == [m for m in pm.PEERS if m not in installed]
    monkeypatch.setenv(pm.SKIP_ENV, "ruckig,rukig")
    with pytest.raises(ValueError, match=f"{pm.SKIP_ENV}.*'ruckig,rukig'"):
        peers.missing_peers()


@pytest.mark.parametrize(
    "cls, kw",
    [
        ("RuckigMethod", dict(limits="robot")),
        ("MovementPrimitivesMethod", dict(mode="pause")),
        ("PydmpsMethod", dict(goal_mode="guess")),
    ],
)
def test_adapters_reject_unknown_options(cls, kw):
    from wbc_dmp.studies.peers import methods as pm

    t, Y, _ = peers.demos_and_dmps()["sim"]
    with pytest.raises(ValueError, match=next(iter(kw))):
        getattr(pm, cls)(t, Y, **kw)
