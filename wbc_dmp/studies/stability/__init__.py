r"""Section III-C: the stability guarantee, checked on the paper's matrices and on real DMP rollouts.

Six parts (``wbc-dmp study stability``):

1. **The printed Lyapunov matrix.** ``P = 1/2 [[K/D + 1/D + D/K, 1/K], [1/K, 1/D + 1/(K D)]]``
   against ``control.lyap`` for (20), ``A = (1/tau_s) [[0, 1], [-K, -D]]``, K = 1000 and 800,
   D = 2 sqrt(K), several tau_s: entries, residual of ``P A + A^T P + I/tau_s``, eigenvalues and the
   decay rate the certificate guarantees for ``V = z^T P z`` (``lambda_min(Q)/lambda_max(P)``).
2. **Every claim of III-C on real rollouts.** The DMPs of the section IV-A setup
   (:func:`wbc_dmp.studies.paper_setup.dmp`, exponential and polynomial systems with their default readings), scenarios
   S-1..S-4, three targets: stationary; ``moving`` = the paper's target whose velocity is redrawn in
   [0, 0.5] m/s per DOF at every 10 ms step (seeded, :func:`~wbc_dmp.sim.scenarios.random_velocity_target`);
   ``moving-const`` = a target moving at one seeded constant velocity in [0, 0.5]^2 m/s (zero
   acceleration; it isolates why V fails for the paper's target). Each claim separately:
   (a) s monotone in [0, 1]; (b) tau > 0 and bounded; (b') the phase system contracting in s
   (``d sdot / ds < 0``, not claimed in the text but needed by the hierarchical contraction argument:
   the polynomial branch above delta is **not** contracting); (c) the symmetric part of the
   P-weighted Jacobian of (19) negative definite once ``s <= 1e-3``; (d) ``V = z^T P z``,
   ``z = [x - x_g, v - tau xdot_g]`` (the consistent reading of (21); ``x_g`` the goal the
   transformation system uses, i.e. the estimate (22)), decays once ``s <= 1e-3``; (e) incremental
   contraction on the real system: two rollouts from starts 7 cm apart under the same deadline and
   target, ``dV = dz^T P dz`` of their difference decays once ``s <= 1e-3``.
3. **The moving-goal system (21) and the goal-speed assumption.** Steady tracking error for a goal
   at constant speed c once s = 0: zero for the consistent feedback ``D (v - tau xdot_g)``
   (``goal_feedback="scaled"``), ``D (tau - 1) c / K`` for the printed ``D (v - xdot_g)``; the speed
   at which convergence within ``mu |g0 - x0|`` is lost, for tau in a range, checked against real
   rollouts (``Dmp.fit(..., goal_feedback="printed")``, goal at constant speed slightly below and
   above the limit). The DMP holds the measured goal over each control period, which delays the goal
   by dt/2 on average: the real steady error against the current goal is
   ``|D (tau - 1)/K + dt/2| c`` (consistent reading: ``c dt / 2``); the table gives both limits.

4. **Contraction measured on the real step.** Pairs of ``Execution.step`` runs under S-3, one copy displaced
   at t = 1.5 s (position, velocity, phase; goal at rest or at constant speed; consistent and printed (21)),
   through :func:`~wbc_dmp.analysis.stability.perturb_execution`; the decay of their distance in P against
   the rate (20) predicts from the same states and against the certificate's; test doubles of the step
   (:class:`~wbc_dmp.analysis.stability.LinearStep`: exact, D < 0, explicit Euler) show the check failing.
   Written to ``contraction.csv`` (``case, tau_model, predicted_rate, measured_rate, contracting``, ...).
5. **Both tau models of the polynomial law**: tau held between deadline changes (``tau_update="on_change"``,
   the default) and (16) fed back at every step (``"every_step"``): the phase's own contraction above delta,
   a phase error injected mid-run (``phase_rejection.csv``), and the cost per step (``step_cost.csv``).
6. **The loop under active limits** (the stress run against the linear loop model, ``loop_limits.csv``) and
   **the paper's 60 Hz position-servo loop on paper** (``servo_loop.csv``).

Tolerances: ``mu = 0.01`` of the distance from the start to the goal *at t = 0* (the goal moves; a
tolerance relative to the moving goal's distance would grow with time).

The package keeps computation, files, figures and report text apart: :mod:`.parameters` (what is checked),
:mod:`.rollouts` (parts 1-3) and :mod:`.measured` (parts 4-6) compute, :mod:`.csv_files` and :mod:`.figures`
write, :mod:`.report_checks` and :mod:`.report_measured` give the report's text and claims.
"""

from __future__ import annotations

from pathlib import Path

from .._common import StudyResult, study_dir
from .csv_files import write_check_csvs, write_measured_csvs
from .figures import draw_check_figures, draw_measured_figure
from .measured import (
    Measured,
    compute_measured,
    contraction_rows,
    loop_under_limits,
    rejection_rows,
    run_pair,
    servo_rows,
    servo_table,
    step_cost,
    tau_model_dmp,
)
from .parameters import (
    CONTRACTION_HEADER,
    DOUBLE_CASES,
    DS,
    DS_REJECT,
    DV,
    DX,
    FACTORS,
    GOAL_SPEED,
    HEADER,
    K_SIM,
    K_UR5,
    LIMIT_CASES_FULL,
    LIMIT_CASES_QUICK,
    LIMIT_TAUS,
    LIMIT_TAUS_QUICK,
    LYAP_TAUS,
    NAME,
    PERTURB_AT,
    PERTURB_SCENARIO,
    REAL_CASES,
    S_EPS,
    SERVO_RATE_HZ,
    SERVO_T,
    SERVO_T_RANGE,
    STRESS_RATE_HZ,
    SYSTEMS,
    TARGETS,
    TAU_UPDATE,
    TRAJ_CLAIMS,
    X0_SHIFT,
    damping,
)
from .report_checks import report_checks
from .report_measured import report_measured
from .rollouts import (
    Checks,
    check_rollout,
    compute_checks,
    fitted,
    lyapunov_table,
    n_speed_rollouts,
    sampled_steady_error,
    speed_limit_rollouts,
    speed_limit_table,
    speed_rollout,
    t_end_for,
    target_path,
    tau_of_case,
    used_goal_velocity,
)

__all__ = [
    "NAME",
    "HEADER",
    "K_SIM",
    "K_UR5",
    "S_EPS",
    "X0_SHIFT",
    "SYSTEMS",
    "TARGETS",
    "LYAP_TAUS",
    "LIMIT_TAUS",
    "LIMIT_TAUS_QUICK",
    "TRAJ_CLAIMS",
    "damping",
    "lyapunov_table",
    "t_end_for",
    "target_path",
    "used_goal_velocity",
    "check_rollout",
    "sampled_steady_error",
    "speed_limit_table",
    "LIMIT_CASES_FULL",
    "LIMIT_CASES_QUICK",
    "FACTORS",
    "fitted",
    "speed_rollout",
    "tau_of_case",
    "speed_limit_rollouts",
    "n_speed_rollouts",
    "TAU_UPDATE",
    "PERTURB_SCENARIO",
    "PERTURB_AT",
    "DX",
    "DV",
    "DS",
    "DS_REJECT",
    "GOAL_SPEED",
    "CONTRACTION_HEADER",
    "REAL_CASES",
    "tau_model_dmp",
    "run_pair",
    "contraction_rows",
    "DOUBLE_CASES",
    "rejection_rows",
    "step_cost",
    "STRESS_RATE_HZ",
    "SERVO_RATE_HZ",
    "SERVO_T",
    "SERVO_T_RANGE",
    "loop_under_limits",
    "servo_rows",
    "Checks",
    "compute_checks",
    "Measured",
    "compute_measured",
    "servo_table",
    "run",
]


def run(out: Path, quick: bool = False, progress: bool = True) -> StudyResult:
    """The stability study: parts 1-3 and 4-6 computed, their CSVs and figures written, the report section."""
    d = study_dir(out, NAME)
    checks = compute_checks(quick, progress)
    measured = compute_measured(quick)
    files = write_check_csvs(d, checks) + draw_check_figures(d, checks)
    files += write_measured_csvs(d, measured) + draw_measured_figure(d, measured)
    md, claims = report_checks(checks)
    md_measured, claims_measured = report_measured(measured)
    return StudyResult(NAME, "\n".join(md + md_measured), files, claims + claims_measured)
