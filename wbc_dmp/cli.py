"""``wbc-dmp`` command line: studies, benchmarks and closed-loop runs.

A user mistake (a bad name, number, path or file) ends with status 2 and one line naming the
argument, the value and the valid choices, after a one-line usage; ``--debug`` (or
``WBC_DMP_DEBUG=1``) shows the traceback instead. Every path is checked before any work starts.
Ctrl-C ends a run with one line (status 130), the viewer's server ended.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import sys
import time
from pathlib import Path

from .cli_parser import (  # noqa: F401  (the public names of the command line, re-exported)
    DEBUG_ENV,
    EXPERIMENTS,
    RATES,
    STUDIES,
    UsageError,
    build_parser,
    check_out_dir,
    check_out_file,
    figure_suffixes,
    rate_hz,
)
from .studies import limits as lim


def available_studies() -> list[str]:
    """Studies whose module is present in this install (found, not imported: a study's imports cost seconds)."""
    from importlib.util import find_spec

    return [name for name, mod in STUDIES.items() if find_spec(f"wbc_dmp.studies.{mod}") is not None]


def run_studies(names: list[str], out: Path, quick: bool = False, progress: bool = True, **kwargs):
    """Run studies in order, each writing its section to ``out/<study>/``, then rebuild
    ``out/REPORT.md`` from every study section present in ``out`` (so running one study keeps
    the others' results). Returns ``(results, report path)``."""
    from .studies.report import write_report, write_section

    out.mkdir(parents=True, exist_ok=True)
    results = []
    for name in names:
        mod = importlib.import_module(f"wbc_dmp.studies.{STUDIES[name]}")
        t0 = time.perf_counter()
        if progress:
            print(f"study {name} ...", file=sys.stderr, flush=True)
        res = mod.run(out, quick=quick, progress=progress, **kwargs.get(name, {}))
        res.seconds = time.perf_counter() - t0
        write_section(out, res, quick=quick)
        results.append(res)
        if progress:
            print(f"study {name} done in {res.seconds:.1f} s", file=sys.stderr, flush=True)
    report = write_report(out, order=list(STUDIES))
    return results, report


# ------------------------------------------------------------------ argument types and path checks
def _check_study(a) -> dict:
    """Validate ``study`` arguments before any work; return the experiments study's extra keywords."""
    check_out_dir("--out", a.out)
    takes_rob = a.name in ("all", "robustness")
    for opt in ("episodes", "seed", "scheduler", "workers", "hours", "episode"):
        val = getattr(a, opt)
        if val is not None and not takes_rob:
            raise UsageError(
                f"--{opt} {val}: only the robustness study takes it (valid with: study robustness, "
                f"study all), not study {a.name}"
            )
    if a.episode is not None and a.name != "robustness":
        raise UsageError(f"--episode {a.episode}: only with study robustness, not study {a.name}")
    if a.scheduler is not None and a.workers is not None:
        raise UsageError(
            f"--workers {a.workers}: sets the LocalCluster's size; with --scheduler {a.scheduler} the cluster is "
            "the scheduler's (give one of them)"
        )
    if a.scheduler is not None and takes_rob and a.episode is None:
        try:
            lim.check_scheduler(a.scheduler)
        except ValueError as exc:
            raise UsageError(f"--scheduler {a.scheduler}: {exc}") from None
    takes_exp = a.name in ("all", "experiments")
    for opt, val in (("--html", a.html), ("--seeds", a.seeds)):
        if val is not None and not takes_exp:
            raise UsageError(
                f"{opt} {val}: only the experiments study takes it (valid with: study experiments, "
                f"study all), not study {a.name}"
            )
    exp_kw: dict = {}
    if a.html is not None:
        exp_kw["html"] = check_out_file("--html", a.html, (".html", ".htm"))
    if a.seeds is not None:
        from .studies.experiments import parse_seeds

        try:
            exp_kw["seeds"] = parse_seeds(a.seeds)
        except ValueError as exc:
            raise UsageError(f"--seeds: {exc}") from exc
    return exp_kw


def _study(a) -> int:
    exp_kw = _check_study(a)
    have = available_studies()
    names = have if a.name == "all" else [a.name]
    missing = [n for n in names if n not in have]
    if missing:
        raise UsageError(f"NAME {missing[0]!r}: the study is not available in this install (have: {', '.join(have)})")
    extra = {"experiments": exp_kw} if exp_kw else {}
    if a.episode is not None:
        from .studies.robustness import replay

        row = replay(a.episode)
        print("\n".join(f"{k}: {v}" for k, v in row.items() if k != "traceback"))
        return 0
    rob = {k: getattr(a, k) for k in ("episodes", "seed", "scheduler", "workers", "hours") if getattr(a, k) is not None}
    if rob and "robustness" in names:
        extra["robustness"] = rob
    t0 = time.perf_counter()
    try:
        results, report = run_studies(names, a.out, quick=a.quick, progress=not a.no_progress, **extra)
    except Exception as exc:
        mod = sys.modules.get("wbc_dmp.studies.robustness")  # imported only when the study runs
        if mod is None or not isinstance(exc, mod.SchedulerUnreachable):
            raise
        raise UsageError(str(exc)) from exc
    print(f"wrote {report} ({len(results)} studies run, {time.perf_counter() - t0:.1f} s)")
    return 0


def _bench(a) -> int:
    if a.plot is not None:
        if a.what in ("dmp", "worst"):
            raise UsageError(
                f"--plot {a.plot}: only the tick benchmark draws a histogram (valid with: bench tick, bench all)"
            )
        check_out_file("--plot", a.plot, figure_suffixes())
    if a.what in ("dmp", "all"):
        from .bench import dmp_step

        rows = dmp_step.measure(reps=a.reps, baseline_reps=max(a.reps // 50, 20))
        print(dmp_step.format_table(rows))
    if a.what in ("tick", "all"):
        from .bench import tick

        res = tick.measure(n_ticks=a.reps)
        print(tick.format_table(res))
        if a.plot:
            tick.plot(res, a.plot)
            print(f"wrote {a.plot}")
    if a.what in ("worst", "all"):
        from .bench import worst

        print(worst.format_table(worst.measure(n=min(a.reps, 5000))))
    return 0


def parse_point(text: str):
    """``--target X,Y,Z``: three finite numbers (m)."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        xyz = [float(p) for p in parts]
    except ValueError:
        xyz = []
    if len(xyz) != 3 or not all(math.isfinite(v) for v in xyz):
        raise UsageError(f"--target {text}: expected three finite numbers X,Y,Z in metres, e.g. 0.35,-0.1,0.15")
    from .dmp.demo_file import metre_problems

    bad = metre_problems([xyz])
    if bad:
        msg = bad[0].replace("the file", "the point").replace("its start", "the point")
        raise UsageError(f"--target {text}: {msg}")
    from .sim.target import StaticTarget

    return StaticTarget(xyz)


def _run(a) -> int:
    if a.html is not None:
        check_out_file("--html", a.html, (".html", ".htm"))
    if a.fault:
        from .sim.faults import parse_fault

        try:
            a.fault = [parse_fault(f) for f in a.fault]
        except ValueError as exc:
            raise UsageError(f"--fault: {exc}") from exc
    from .sim import experiments

    if a.csv is not None:
        check_out_file("--csv", a.csv, (".csv",))
    if a.log is not None:
        from .sim.logfile import LOG_SUFFIXES

        check_out_file("--log", a.log, LOG_SUFFIXES)
    if a.plot is not None:
        check_out_file("--plot", a.plot, figure_suffixes())
    if a.demo is not None:
        try:
            experiments.experiment_dmp(str(a.demo))
        except (ValueError, OSError) as exc:
            raise UsageError(f"--demo: {exc}") from exc
    if a.deadline is not None:
        try:
            a.deadline = experiments.parse_deadline_profile(a.deadline)
        except ValueError as exc:
            raise UsageError(f"--deadline {a.deadline}: {exc}") from exc
    if a.target is not None:
        a.target = parse_point(a.target)
    elif a.target_file is not None:
        from .dmp.demo_file import read_target
        from .sim.target import RecordedTarget

        try:
            a.target = RecordedTarget(*read_target(a.target_file))
        except (ValueError, OSError) as exc:
            raise UsageError(f"--target-file: {str(exc).replace('no demonstration file', 'no target file')}") from exc
    from .sim import cli_run

    try:
        plan = cli_run.plan_cli_run(a)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    return cli_run.cli_run(a, plan)


def _debug(a) -> bool:
    return bool(getattr(a, "debug", False)) or os.environ.get(DEBUG_ENV, "") not in ("", "0")


def _interrupted() -> int:
    """Ctrl-C: end every meshcat server this process started, say so in one line."""
    servers = sys.modules.get("wbc_dmp.viz.server")
    if servers is not None:
        servers.stop_all_servers()
    lead = "\n" if sys.stderr.isatty() else ""
    print(
        f"{lead}wbc-dmp: interrupted" + (" (viewer server ended)" if servers is not None else ""),
        file=sys.stderr,
        flush=True,
    )
    return 130


def main(argv: list[str] | None = None) -> int:
    p = build_parser()
    a = p.parse_args(argv)
    cmd = {"study": _study, "bench": _bench, "run": _run}[a.cmd]
    sub = next(x for x in p._actions if isinstance(x, argparse._SubParsersAction)).choices[a.cmd]
    try:
        return cmd(a)
    except UsageError as exc:
        if _debug(a):
            raise
        sub.error(str(exc))
    except KeyboardInterrupt:
        if _debug(a):
            raise
        return _interrupted()
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
