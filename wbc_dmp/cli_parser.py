"""The ``wbc-dmp`` command line's parser: its subcommands, options, their types and bounds, and the checks of
paths made before any work starts (:func:`build_parser`); :mod:`wbc_dmp.cli` runs what it parses."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from . import __version__
from .sim.faults import fault_help
from .studies import limits as lim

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
    "feasibility": "feasibility",
    "robustness": "robustness",
}

#: ``wbc-dmp run`` experiments (the keys of :func:`wbc_dmp.sim.experiments.experiments`; a test keeps them equal)
EXPERIMENTS = ("E-1", "E-2", "E-3", "E-4", "stress")
#: control rates with a shipped controller file (:data:`wbc_dmp.sim.experiments.RATES_HZ`; a test keeps them equal)
RATES = (60.0, 125.0, 500.0)
#: what ``--debug`` sets; also on when this environment variable is set to anything but "" or "0"
DEBUG_ENV = "WBC_DMP_DEBUG"


class UsageError(Exception):
    """A user mistake: the message names the argument, the value and the valid choices."""


def _fmt_rate(r: float) -> str:
    return f"{r:g}"


def rate_hz(text: str) -> float:
    """``--rate``: a control rate with a shipped controller file."""
    valid = ", ".join(_fmt_rate(r) for r in RATES)
    try:
        r = float(text)
    except ValueError:
        r = math.nan
    for v in RATES:
        if r == v:
            return v
    raise argparse.ArgumentTypeError(
        f"invalid value {text!r} (valid: {valid} Hz, the rates with a shipped controller file)"
    )


# argparse types of counts and amounts (their bounds in wbc_dmp.studies.limits)
_int_at_least, _int_in, _positive_float = lim.int_at_least, lim.int_in, lim.positive_float


seed_int = _int_at_least(0, "an integer >= 0")
reps_int = _int_in(1, lim.MAX_REPS)


def _first_existing(p: Path) -> Path:
    p = p.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_out_dir(arg: str, path: Path, value: Path | None = None) -> Path:
    """A folder to write into: an existing folder, or one that can be created with its parents
    (``value``: what the user gave, when ``path`` is its parent folder)."""
    shown = path if value is None else value
    if path.exists() and not path.is_dir():
        what = "exists and is not a folder" if value is None else f"{path} is a file, not a folder"
        raise UsageError(f"{arg} {shown}: {what} (give a path under a folder; missing folders are created)")
    anc = _first_existing(path)
    if not anc.is_dir():
        raise UsageError(f"{arg} {shown}: {anc} is a file, not a folder (give a path under a folder)")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise UsageError(f"{arg} {shown}: the folder {anc} is not writable")
    return path


def check_out_file(arg: str, path: Path, suffixes: tuple[str, ...]) -> Path:
    """A file to write: not a folder, one of ``suffixes``, under a folder that exists or can be
    created (it is created now, so that the long work never ends on a missing folder)."""
    if path.is_dir():
        raise UsageError(f"{arg} {path}: is a folder (give a file name ending in {' or '.join(suffixes)})")
    if path.suffix.lower() not in suffixes:
        raise UsageError(
            f"{arg} {path}: unsupported file type {path.suffix or '(none)'!r} (valid: {', '.join(suffixes)})"
        )
    check_out_dir(arg, path.parent, path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def figure_suffixes() -> tuple[str, ...]:
    from matplotlib.backend_bases import FigureCanvasBase

    return tuple(sorted("." + k for k in FigureCanvasBase.get_supported_filetypes()))


# ------------------------------------------------------------------ the parser
class _Parser(argparse.ArgumentParser):
    """argparse with a one-line usage on errors: ``usage: ...`` then ``prog: error: ...``."""

    def error(self, message: str):
        usage = self.format_usage().split(":", 1)[1].strip().splitlines()[0].strip()
        self.exit(2, f"usage: {usage} (see {self.prog} --help)\n{self.prog}: error: {message}\n")


_FMT = argparse.RawDescriptionHelpFormatter


def build_parser() -> argparse.ArgumentParser:
    """The ``wbc-dmp`` parser (every option with its default and valid values in ``--help``)."""
    p = _Parser(
        prog="wbc-dmp",
        usage="%(prog)s [--version] [--debug] {study,bench,run} ...",
        description=__doc__,
        formatter_class=_FMT,
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    p.add_argument(
        "--debug",
        action="store_true",
        help=f"show the Python traceback of an error (for bug reports); also {DEBUG_ENV}=1",
    )
    common = _Parser(add_help=False)
    common.add_argument(
        "--debug",
        action="store_true",
        default=argparse.SUPPRESS,
        help=f"show the Python traceback of an error (for bug reports); also {DEBUG_ENV}=1",
    )
    sub = p.add_subparsers(dest="cmd", required=True, metavar="{study,bench,run}", parser_class=_Parser)

    names = ", ".join(["all", *STUDIES])
    ps = sub.add_parser(
        "study",
        prog="wbc-dmp study",
        parents=[common],
        formatter_class=_FMT,
        usage="%(prog)s NAME [--out DIR] [options]",
        help="reproduce the paper's figures and tables (results under --out, report in --out/REPORT.md)",
        description="Run one study (or all) and rebuild DIR/REPORT.md from every study section present in DIR "
        "(running one study keeps the others' results).",
        epilog="examples:\n  wbc-dmp study all --out results\n  wbc-dmp study experiments --seeds 0:5 "
        "--html e1.html\n\n'study all' takes about 1-1.5 min on 2 cores (more on a busy machine).",
    )
    ps.add_argument("name", choices=["all", *STUDIES], metavar="NAME", help=f"which study: {names}")
    ps.add_argument(
        "--out",
        type=Path,
        default=Path("results"),
        metavar="DIR",
        help="results folder; each study writes DIR/<study>/, REPORT.md is rebuilt from all of them; "
        "missing folders (parents too) are created (default: results)",
    )
    ps.add_argument("--quick", action="store_true", help="reduced grids, as in the tests (default: off)")
    ps.add_argument(
        "--no-progress", action="store_true", help="no progress bars or per-study lines on stderr (default: shown)"
    )
    ps.add_argument(
        "--html",
        type=Path,
        default=None,
        metavar="FILE",
        help="experiments (or all) only: also write an offline replay of E-1 to FILE (.html); "
        "missing folders are created (default: none)",
    )
    ps.add_argument(
        "--seeds",
        default=None,
        metavar="A:B",
        help="experiments (or all) only: run target seeds A..B-1, or A alone (default: seed 0 only); "
        f"0 <= A < B <= {lim.SEED_LIMIT}, at most {lim.MAX_SEEDS} seeds; 0:20 takes ~5 min on 2 cores",
    )

    ps.add_argument(
        "--episodes",
        type=_int_in(1, lim.MAX_EPISODES, "the episodes of one campaign"),
        default=None,
        metavar="N",
        help="robustness (or all) only: number of randomised closed-loop episodes, 1 to "
        f"{lim.MAX_EPISODES} (default: 100; --quick: 12); 10000 take ~1 h on 2 cores",
    )
    ps.add_argument(
        "--seed",
        type=_int_in(0, lim.MAX_CAMPAIGN_SEED),
        default=None,
        metavar="S",
        help=f"robustness (or all) only: campaign seed, 0 to {lim.MAX_CAMPAIGN_SEED}; episode i has seed "
        "S*1000000+i (default: 0)",
    )
    ps.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="robustness (or all) only: run the episodes on the Dask cluster whose scheduler is at ADDRESS, "
        "e.g. tcp://127.0.0.1:8786; one that does not answer within 10 s is an error (default: a LocalCluster "
        "on this machine)",
    )
    ps.add_argument(
        "--workers",
        type=_int_in(1, lim.MAX_WORKERS),
        default=None,
        metavar="K",
        help=f"robustness (or all) only: worker processes of the LocalCluster, 1 to {lim.MAX_WORKERS} "
        "(default: the CPU count, at most 8)",
    )
    ps.add_argument(
        "--hours",
        type=_positive_float("--hours", "simulated hours", lim.MAX_SOAK_HOURS),
        default=None,
        metavar="H",
        help="robustness (or all) only: also run the soak, H hours simulated at 500 Hz (1 h takes ~5 min), "
        f"0 < H <= {lim.MAX_SOAK_HOURS:g} (default: no soak)",
    )
    ps.add_argument(
        "--episode",
        type=_int_in(0, lim.EPISODE_SEED_LIMIT - 1),
        default=None,
        metavar="SEED",
        help="robustness only: re-run the one episode of SEED here (no Dask) and print its row, "
        f"0 <= SEED < {lim.EPISODE_SEED_LIMIT} (default: none)",
    )

    pb = sub.add_parser(
        "bench",
        prog="wbc-dmp bench",
        parents=[common],
        formatter_class=_FMT,
        usage="%(prog)s [dmp|tick|all] [--reps N] [--plot FILE]",
        help="per-step cost benchmarks (medians and p99 in µs)",
        description="Time the DMP step (dmp) or the whole closed-loop control tick (tick).",
    )
    pb.add_argument(
        "what",
        nargs="?",
        default="dmp",
        choices=["dmp", "tick", "worst", "all"],
        metavar="WHAT",
        help="dmp: one DMP step against the baseline (9) and movement_primitives; tick: the whole "
        "500 Hz control tick of E-3 by stage; worst: the longest a tick can take (adversarial inputs, "
        "every solver at its iteration cap); all: all three (default: dmp)",
    )
    pb.add_argument(
        "--reps",
        type=reps_int,
        default=10000,
        metavar="N",
        help=f"steps (dmp) or ticks (tick) to time, 1 to {lim.MAX_REPS} (default: 10000)",
    )
    pb.add_argument(
        "--plot",
        type=Path,
        default=None,
        metavar="FILE",
        help="tick (or all) only: histogram of the tick durations, a figure file such as .png (default: none)",
    )

    rates = ", ".join(_fmt_rate(r) for r in RATES)
    pr = sub.add_parser(
        "run",
        prog="wbc-dmp run",
        parents=[common],
        formatter_class=_FMT,
        usage="%(prog)s EXPERIMENT [--rate HZ] [options]",
        help="one closed-loop UR5 experiment; prints its summary row",
        description="Run one closed-loop experiment on the simulated UR5 and print its summary row (the columns "
        "of experiments/summary.csv, as name-value pairs within 100 columns; --csv writes the full row). "
        "Your own deadline profile, demonstration and target replace the experiment's; docs/cli.md has an "
        "example of each option.",
        epilog="experiments:\n  E-1  T_hat 35 -> 50 s over [5, 20] s      E-2  T_hat 50 -> 35 s over [5, 20] s\n"
        "  E-3  T_hat 25 -> 40 s at t = 15 s         E-4  T_hat 50 -> 40 s at t = 20 s\n"
        "  stress  T_hat 40 -> 3 s at t = 15 s (finish as fast as the limits allow)\n\n"
        "fault kinds (--fault KIND[:ARG][@T], default ARG in brackets):\n" + fault_help(),
    )
    pr.add_argument(
        "experiment", choices=EXPERIMENTS, metavar="EXPERIMENT", help=f"which experiment: {', '.join(EXPERIMENTS)}"
    )
    pr.add_argument(
        "--rate",
        type=rate_hz,
        default=125.0,
        metavar="HZ",
        help=f"control rate in Hz, one of {rates} (a shipped controller file each; default: 125)",
    )
    pr.add_argument(
        "--view",
        action="store_true",
        help="stream to a live meshcat viewer on 127.0.0.1, slowed to real time (~45-55 s); "
        "prints its URL and a progress line (default: off)",
    )
    pr.add_argument(
        "--html",
        type=Path,
        default=None,
        metavar="FILE",
        help="write a self-contained offline replay to FILE (.html); missing folders are created (default: none)",
    )
    pr.add_argument(
        "--seed",
        type=seed_int,
        default=0,
        metavar="N",
        help="seed of the hand-moved target and the sensor noise, an integer >= 0 (default: 0)",
    )
    pr.add_argument(
        "--demo",
        type=Path,
        default=None,
        metavar="FILE",
        help="your own demonstration instead of the shipped one: a CSV with header t,x,y,z (s, m) or "
        "t,x,y,z,qw,qx,qy,qz (full pose, unit quaternion w first), placed at the tool's start pose; positions in "
        "metres, robot base frame (one spanning more than 2 m or starting 3 m away is refused: millimetres?) "
        "(default: models/demo_reach_10s.csv)",
    )
    pr.add_argument(
        "--deadline",
        default=None,
        metavar="T:D,...",
        help="piecewise-constant deadline profile, time:deadline pairs (s since the start), "
        "e.g. 0:40,12:13; overrides the experiment's, and the summary's desired_time, ideal_final_time and "
        "arrival_error refer to it (default: the experiment's profile)",
    )
    pr.add_argument(
        "--deadline-policy",
        default="feasible",
        choices=["feasible", "strict"],
        help="feasible: adopt the earliest feasible deadline when the requested one is not; "
        "strict: try anyway (both check and record); choices: feasible, strict (default: feasible)",
    )
    pr.add_argument(
        "--fault",
        action="append",
        default=None,
        metavar="KIND[:ARG][@T]",
        help="inject a fault from T s (default T: half the first deadline); repeatable, e.g. --fault dropout:2@10 "
        "--fault qp-fail:50; the kinds are listed below (default: none)",
    )
    pr.add_argument(
        "--csv",
        type=Path,
        default=None,
        metavar="FILE",
        help="write the one-row summary (the columns of summary.csv) to FILE (.csv) (default: none)",
    )
    tg = pr.add_mutually_exclusive_group()
    tg.add_argument(
        "--target",
        default=None,
        metavar="X,Y,Z",
        help="a target standing still at X,Y,Z (m, robot base frame) instead of the simulated hand, "
        "e.g. 0.35,-0.1,0.15; sensed by the simulated 60 Hz tracker (default: the simulated hand)",
    )
    tg.add_argument(
        "--target-file",
        type=Path,
        default=None,
        metavar="FILE",
        help="a recorded target path instead of the simulated hand: a CSV with header t,x,y,z (s, m, robot "
        "base frame), replayed from the run's start (its first time is t = 0; interpolated linearly; the end "
        "positions hold outside it); checked like a demonstration (default: the simulated hand)",
    )
    pr.add_argument(
        "--t-end",
        type=_positive_float("--t-end", "simulated seconds"),
        default=None,
        metavar="S",
        help="simulated time of the run, s (default: the experiment's end; with --deadline, 3 s after its "
        "desired time when that is later)",
    )
    pr.add_argument(
        "--log",
        type=Path,
        default=None,
        metavar="FILE",
        help="write the per-tick log (t, q, v, tau, tool, reference, target, goal, deadline, phase, tracking "
        "error; units in the header) to FILE: .csv, or .npz for NumPy (default: none)",
    )
    pr.add_argument(
        "--plot",
        type=Path,
        default=None,
        metavar="FILE",
        help="draw the run (paths, deadline, phase, tracking error, distance to the target) to a figure "
        "FILE such as .png (default: none)",
    )
    return p
