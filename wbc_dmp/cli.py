"""``wbc-dmp`` command line: studies, benchmarks and closed-loop runs."""
from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

from . import __version__

#: study name -> module under wbc_dmp.studies (each has ``run(out, quick, progress)``)
STUDIES = {
    "canonical": "canonical",
    "scenarios": "scenarios",
    "step-sweep": "step_sweep",
    "cost": "cost",
    "experiments": "experiments",
    "stability": "stability",
    "loop": "loop",
    "peers": "peers",
}


def available_studies() -> list[str]:
    """Studies whose module is present in this install."""
    out = []
    for name, mod in STUDIES.items():
        try:
            importlib.import_module(f"wbc_dmp.studies.{mod}")
        except ModuleNotFoundError as exc:
            if exc.name != f"wbc_dmp.studies.{mod}":
                raise
            continue
        out.append(name)
    return out


def run_studies(names: list[str], out: Path, quick: bool = False, progress: bool = True, **kwargs):
    """Run studies in order, then write ``out/REPORT.md`` collecting their sections."""
    from .studies.report import write_report

    out.mkdir(parents=True, exist_ok=True)
    results = []
    for name in names:
        mod = importlib.import_module(f"wbc_dmp.studies.{STUDIES[name]}")
        t0 = time.perf_counter()
        if progress:
            print(f"study {name} ...", file=sys.stderr, flush=True)
        res = mod.run(out, quick=quick, progress=progress, **kwargs.get(name, {}))
        res.seconds = time.perf_counter() - t0
        results.append(res)
        if progress:
            print(f"study {name} done in {res.seconds:.1f} s", file=sys.stderr, flush=True)
    report = write_report(out, results)
    return results, report


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="wbc-dmp", description=__doc__)
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True)
    ps = sub.add_parser("study", help="reproduce the paper's figures and tables")
    ps.add_argument("name", choices=["all", *STUDIES])
    ps.add_argument("--out", type=Path, default=Path("results"))
    ps.add_argument("--quick", action="store_true", help="reduced grids (as in the tests)")
    ps.add_argument("--no-progress", action="store_true")
    ps.add_argument("--html", type=Path, default=None, help="experiments: offline replay of E-1 (HTML)")
    ps.add_argument("--seeds", default=None, metavar="A:B",
                    help="experiments: run target seeds A..B-1 (default: seed 0 only); 0:20 takes ~5 min on 2 cores")
    pb = sub.add_parser("bench", help="per-step cost benchmarks")
    pb.add_argument("what", nargs="?", default="dmp", choices=["dmp", "tick", "all"])
    pb.add_argument("--reps", type=int, default=10000)
    pb.add_argument("--plot", type=Path, default=None, help="tick: histogram of the tick durations (PNG)")
    pr = sub.add_parser("run", help="one closed-loop UR5 experiment")
    pr.add_argument("experiment", help="E-1 .. E-4 or stress")
    pr.add_argument("--rate", type=float, default=125.0, help="control rate (Hz)")
    pr.add_argument("--view", action="store_true", help="stream to a live meshcat viewer (127.0.0.1)")
    pr.add_argument("--html", type=Path, default=None, help="write a self-contained offline replay")
    pr.add_argument("--seed", type=int, default=0)
    pr.add_argument("--demo", type=Path, default=None, metavar="FILE",
                    help="your own demonstration instead of the shipped one: a CSV with header t,x,y,z (s, m) or "
                         "t,x,y,z,qw,qx,qy,qz (full pose, unit quaternion w first), placed at the tool's start pose")
    pr.add_argument("--csv", type=Path, default=None, metavar="FILE",
                    help="write the run's one-row summary (the columns of study experiments' summary.csv)")
    a = p.parse_args(argv)
    if a.cmd == "study":
        have = available_studies()
        names = have if a.name == "all" else [a.name]
        missing = [n for n in names if n not in have]
        if missing:
            p.error(f"study {missing[0]!r} is not available in this install")
        exp_kw = {}
        if a.html:
            exp_kw["html"] = a.html
        if a.seeds is not None:
            from .studies.experiments import parse_seeds

            try:
                exp_kw["seeds"] = parse_seeds(a.seeds)
            except ValueError as exc:
                p.error(f"--seeds: {exc}")
        extra = {"experiments": exp_kw} if exp_kw else {}
        t0 = time.perf_counter()
        results, report = run_studies(names, a.out, quick=a.quick, progress=not a.no_progress, **extra)
        print(f"wrote {report} ({len(results)} studies, {time.perf_counter() - t0:.1f} s)")
        return 0
    if a.cmd == "bench":
        from .studies import cost

        if a.what in ("dmp", "all"):
            rows = cost.measure(reps=a.reps, baseline_reps=max(a.reps // 50, 20))
            print(cost.format_table(rows))
        if a.what in ("tick", "all"):
            from .sim import bench_tick

            res = bench_tick.measure(n_ticks=a.reps)
            print(bench_tick.format_table(res))
            if a.plot:
                bench_tick.plot(res, a.plot)
                print(f"wrote {a.plot}")
        return 0
    if a.cmd == "run":
        from .sim import experiments

        if a.demo is not None:
            try:
                experiments.experiment_dmp(str(a.demo))
            except (ValueError, OSError) as exc:
                p.error(f"--demo: {exc}")
        return experiments.cli_run(a)
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
