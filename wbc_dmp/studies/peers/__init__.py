r"""Side by side with what a practitioner would use instead: Ruckig, movement_primitives, pydmps.

Every method runs on the same tasks with the same demonstration, the same goal measurements and
the same deadline profiles, stepped in lockstep (one step of each in turn, the order rotated every
window of 20 steps) so that the per-step cost of all methods is measured interleaved in one run.

Tasks
-----
``S-<k>-stationary`` / ``S-<k>-moving``
    Section IV-A's S-1..S-4 (2-D rotated sinusoid, (0, 0) -> (1, 1) in 2 s, dt = 10 ms); the moving
    target is :func:`~wbc_dmp.sim.scenarios.random_velocity_target` with seed 0 (its position and
    velocity are the measurement at each step).
``fig5-2to1-t<ts>`` / ``fig5-2to3-t<ts>``
    Fig. 5's deadline steps, stationary goal (1, 1).
``E-3``
    Section IV-B's E-3 (T_hat 25 -> 40 s at 15 s) with the stored 3-D demonstration, the hand-moved
    target of :func:`~wbc_dmp.sim.experiments.make_loop` (seed 0), sensed at 60 Hz with 0.25 mm
    noise and estimated by the tracker front-end in its printed pairing (``FrontEndConfig.paper()``: 1 Hz
    low-pass velocity, no governor; the front-end a closed loop runs with ``frontend=FrontEndConfig.paper()``):
    every method is handed its position and velocity estimate (before (22), which each method applies in
    its own way), held between samples; steps at 125 Hz.

Metrics (``DIR/peers/peers.csv``, one row per method and task)
--------------------------------------------------------------
arrival_error_s
    First time ``|target(t) - x(t)| < mu |target(t) - x0|`` (mu = 0.01, the paper's criterion)
    minus the final deadline; empty when it never happens within the horizon.
settle_error_s
    The same for the time after which the criterion holds to the end of the horizon (a method
    that passes through the ball early and comes back is "arrived" by the paper's criterion but
    settles later).
error_at_deadline_mm
    ``|target(T) - x(T)|`` at the final deadline T.
shape_error_mm
    Mean distance from each executed point to the demonstration's path carried by the
    roto-dilation (8) onto ``x0 -> target(T)``: timing removed, and a method is not penalised
    for going to a moved goal. Points from t = 0 to the later of the deadline and the arrival (to
    the horizon's end without arrival).
max_speed, max_acceleration, max_jerk
    Peaks of ``|xd|``, ``|xdd|`` and ``|d xdd / dt|`` (backward difference) over the same window;
    row 0 of every trace is the start at rest, so a reference whose first acceleration is not zero
    (every DMP's) shows the step from rest as its first jerk.
step_median_us, step_p99_us
    Per-step cost of the method's step, interleaved.

Closed loop (``DIR/peers/closed_loop.csv``): each method's reference ``(x, xd, xdd)`` on E-3 fed
to the same TSID controller (125 Hz) and UR5 plant (1 kHz), as :mod:`wbc_dmp.sim.runner` does.

The package keeps computation, files, figures and report text apart: :mod:`.methods` (one adapter per
method), :mod:`.tasks`, :mod:`.lockstep` and :mod:`.metrics` (the runs and their figures of merit) and
:mod:`.closed_loop` compute; :mod:`.csv_files` and :mod:`.figures` write; :mod:`.report` gives the text.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .._common import StudyResult, study_dir
from .closed_loop import CL_HEADER, closed_loop
from .csv_files import HEADER, VARIANT_HEADER, write_csvs
from .figures import COLORS, paths_figure
from .lockstep import TRACED, VARIANTS, VARIANTS_QUICK, WINDOW, choose_variants, run_task, run_tasks
from .methods import METHODS, PEERS, SKIP_ENV, Unsupported, make_methods, missing_line, missing_peers
from .metrics import arrival_score, arrival_times, demo_path_to, metrics, path_distance, task_rows
from .report import CHOICES, claims, family_of, report, summarise, summary_table, winners_table
from .tasks import CL_RATE, QUICK_CL_S, QUICK_E3_S, Task, demos_and_dmps, e3_task, fig5_steps, sim_tasks

__all__ = [
    "CHOICES",
    "CL_HEADER",
    "CL_RATE",
    "COLORS",
    "HEADER",
    "METHODS",
    "PEERS",
    "QUICK_CL_S",
    "QUICK_E3_S",
    "SKIP_ENV",
    "TRACED",
    "Task",
    "Unsupported",
    "VARIANTS",
    "VARIANTS_QUICK",
    "VARIANT_HEADER",
    "WINDOW",
    "arrival_score",
    "arrival_times",
    "choose_variants",
    "claims",
    "closed_loop",
    "demo_path_to",
    "demos_and_dmps",
    "e3_task",
    "family_of",
    "fig5_steps",
    "make_methods",
    "metrics",
    "missing_line",
    "missing_peers",
    "path_distance",
    "paths_figure",
    "report",
    "run_task",
    "run_tasks",
    "sim_tasks",
    "summarise",
    "summary_table",
    "task_rows",
    "winners_table",
    "write_csvs",
    "run",
]


def run(out: Path, quick: bool = False, progress: bool = True) -> StudyResult:
    """The peers study: ``DIR/peers/peers.csv``, ``variants.csv``, ``closed_loop.csv``, a figure."""
    d = study_dir(out, "peers")
    missing = missing_peers()
    if missing:
        print(missing_line(missing), file=sys.stderr)
    demos = demos_and_dmps()
    tasks = sim_tasks(quick)
    e3 = e3_task(t_end=QUICK_E3_S if quick else None)
    tasks.append(e3)
    variants = VARIANTS_QUICK if quick else VARIANTS
    best, variant_rows = choose_variants(tasks, demos, variants)
    rows, traces = run_tasks(tasks, demos, best, progress)
    t_e, Y_e, dmps_e = demos["e3"]
    cl = closed_loop(e3, make_methods(t_e, Y_e, dmps_e, best), t_end=QUICK_CL_S if quick else None)
    files = write_csvs(d, rows, variant_rows, cl) + [paths_figure(d / "paths.png", traces, cl)]
    md = report(rows, variant_rows, best, variants, cl, quick, missing, QUICK_E3_S, QUICK_CL_S)
    return StudyResult("peers", md, files, claims(rows))
