r"""Section III-C: the stability guarantee, checked on the paper's matrices and on real DMP rollouts.

Six parts (``wbc-dmp study stability``):

1. **The printed Lyapunov matrix.** ``P = 1/2 [[K/D + 1/D + D/K, 1/K], [1/K, 1/D + 1/(K D)]]``
   against ``control.lyap`` for (20), ``A = (1/tau_s) [[0, 1], [-K, -D]]``, K = 1000 and 800,
   D = 2 sqrt(K), several tau_s: entries, residual of ``P A + A^T P + I/tau_s``, eigenvalues and the
   decay rate the certificate guarantees for ``V = z^T P z`` (``lambda_min(Q)/lambda_max(P)``).
2. **Every claim of III-C on real rollouts.** The DMPs of the section IV-A setup
   (:func:`.paper_setup.dmp`, exponential and polynomial systems with their default readings), scenarios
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
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np

from ..analysis.stability import (
    TAU_MODELS,
    LinearStep,
    check_contraction,
    check_lyapunov,
    check_lyapunov_decay,
    check_phase,
    check_tau,
    goal_speed_limit,
    measure_contraction,
    measure_phase_contraction,
    paper_P,
    perturb_execution,
    phase_jacobian,
    run_ensemble,
    steady_state_tracking_error,
)
from ..dmp import Dmp
from ..sim.scenarios import paper_scenarios, random_velocity_target
from ._common import Progress, StudyResult, study_dir, write_csv
from .paper_setup import BASE, DEFAULT_READING, DT, MU, READINGS, demo, dmp

if TYPE_CHECKING:
    from ..analysis.loop import LoopAnalysis

NAME = "stability"
HEADER = ["part", "scenario", "target", "seed", "system", "claim", "holds", "value", "detail"]
K_SIM = float(BASE.K)
K_UR5 = 800.0
S_EPS = 1e-3  #: phase below which the fixed-point argument of (20) is applied
X0_SHIFT = np.array([0.05, -0.05])  #: second start of the incremental check [m]
SYSTEMS = ("exponential", "polynomial")
TARGETS = ("stationary", "moving", "moving-const")
LYAP_TAUS = (0.05, 0.5, 1.0, 2.0, 3.6, 40.0)
LIMIT_TAUS = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 3.6, 4.0)
LIMIT_TAUS_QUICK = (0.5, 1.0, 2.0, 3.0, 4.0)
TRAJ_CLAIMS = (
    "s_monotone",
    "tau_positive_bounded",
    "phase_contracting_in_s",
    "contraction_once_s0",
    "V_decay_once_s0",
    "incremental_V_decay",
)


def damping(K: float) -> float:
    """D = 2 sqrt(K) (section IV-A)."""
    return 2.0 * math.sqrt(K)


# ------------------------------------------------------------------------------------ part 1
def lyapunov_table(Ks=(K_SIM, K_UR5), taus=LYAP_TAUS) -> list[dict]:
    """The paper's P against ``control.lyap`` for (20), one dict per (K, tau_s)."""
    rows = []
    for K in Ks:
        D = damping(K)
        for tau in taus:
            r = check_lyapunov(K, D, tau)
            eigA = np.sort_complex(r.A_eigs)
            rows.append(
                dict(
                    K=K,
                    D=D,
                    tau_s=tau,
                    P11=r.P_paper[0, 0],
                    P12=r.P_paper[0, 1],
                    P22=r.P_paper[1, 1],
                    rel_residual=r.rel_residual,
                    rel_diff_lyap=r.rel_diff_P,
                    P_eig_min=float(r.P_paper_eigs.min()),
                    P_eig_max=float(r.P_paper_eigs.max()),
                    A_eig_re=float(eigA.real.max()),
                    A_eig_im=float(np.abs(eigA.imag).max()),
                    decay_rate_bound=r.decay_rate,
                    # V = z^T P z of (20) really decays like exp(2 Re(lambda) t) (critically damped: t^2 factor)
                    decay_rate_true=float(-2.0 * eigA.real.max()),
                    holds=r.holds,
                    reason=r.reason,
                )
            )
    return rows


# ------------------------------------------------------------------------------------ part 2
def t_end_for(system: str, final: float) -> float:
    """Simulated duration: long enough for s to reach S_EPS and about 2 s beyond.

    Polynomial: s = 0 at the deadline. Exponential: once tau ~ T_hat, s = exp(-alpha t / T_hat)
    reaches S_EPS at ``ln(1/S_EPS) T_hat / alpha``.
    """
    if system == "polynomial":
        return final + 2.0
    return math.log(1.0 / S_EPS) * final / BASE.alpha + 2.5


def target_path(target: str, n: int, seed: int):
    """(goal, velocity) arrays, shape (n, 2), for the target kinds of :data:`TARGETS`."""
    g0 = demo()[1][-1]
    if target == "stationary":
        return np.tile(g0, (n, 1)), None
    if target == "moving":
        return random_velocity_target(g0, DT, n, seed)
    if target == "moving-const":
        c = np.random.default_rng(1000 + seed).uniform(0.0, 0.5, size=g0.shape[0])
        return g0 + (np.arange(n) * DT)[:, None] * c, np.tile(c, (n, 1))
    raise ValueError(f"target must be one of {TARGETS}")


def used_goal_velocity(vel, n_rows: int):
    """Goal velocity the transformation system used up to each recorded row.

    ``Dmp.rollout`` feeds sample k during the step that ends at row k + 1, so row j pairs with
    ``vel[j - 1]`` (row 0 with ``vel[0]``). None for a stationary target.
    """
    if vel is None:
        return None
    vel = np.asarray(vel, float)
    return np.vstack([vel[:1], vel[: n_rows - 1]])


def check_rollout(
    system: str, scen, target: str, seed: int = 0, incremental: bool = True, rollout_override=None
) -> dict:
    """All III-C claims on one real rollout; returns a dict of claim -> (holds, value, detail) and arrays.

    Parameters
    ----------
    system : {"exponential", "polynomial"}
        With its default reading (:data:`.paper_setup.DEFAULT_READING`).
    scen : DeadlineProfile
        S-1..S-4.
    target : {"stationary", "moving", "moving-const"}
    seed : int
    incremental : bool
        Also run the second start and check the incremental claim (e).
    rollout_override : callable, optional
        ``f(rollout) -> rollout``, applied before checking (used by the tests to plant violations).
    """
    m = dmp(system)
    K, D = m.config.K, m.config.damping
    x0 = demo()[1][0]
    T_end = t_end_for(system, scen.final)
    n = int(round(T_end / DT)) + 1
    goal, vel = target_path(target, n, seed)
    kw = dict(deadline=scen, t_end=T_end)
    if vel is not None:
        kw.update(goal=goal, goal_velocity=vel)
    r = m.rollout(DT, **kw)
    if rollout_override is not None:
        r = rollout_override(r)
    N = len(r.t)
    gd = used_goal_velocity(vel, N)
    res = dict(
        system=system,
        scenario=scen.name,
        target=target,
        seed=seed if vel is not None else "",
        deadline=scen.final,
        rollout=r,
        K=K,
        D=D,
    )
    out = {}
    ph = check_phase(r.t, r.s)
    out["s_monotone"] = (ph.holds, ph.max_increase, ph.reason or f"s in [{ph.s_min:.3g}, {ph.s_max:.3g}]")
    tau_upper = m.config.tau_max_ratio * m.tau_demo
    tc = check_tau(r.tau, tau_upper=tau_upper)
    out["tau_positive_bounded"] = (
        tc.holds,
        tc.tau_min,
        tc.reason or f"tau in [{tc.tau_min:.3f}, {tc.tau_max:.3f}] s (bound {tau_upper:g} s)",
    )
    res["tau_range"] = (tc.tau_min, tc.tau_max)
    above = r.s > m.config.delta
    if above.any():
        pj = phase_jacobian(r.s[above], r.tau[above], m.config.alpha, system, m.config.delta)
        pj_max = float(np.max(pj))
    else:
        pj_max = float("nan")
    out["phase_contracting_in_s"] = (bool(pj_max < 0), pj_max, f"max d(sdot)/ds over s > delta = {pj_max:.4g} 1/s")
    cc = check_contraction(r.t, r.s, r.tau, K, D, s_eps=S_EPS)
    out["contraction_once_s0"] = (
        cc.holds,
        cc.max_eig,
        cc.reason or f"max eig sym(Theta J Theta^-1) = {cc.max_eig:.4g} 1/s over {cc.n_checked} samples",
    )
    dc = check_lyapunov_decay(r.t, r.s, r.tau, r.x, r.v, r.goal, K, D, s_eps=S_EPS, goal_dot=gd)
    res["decay"] = dc
    k0 = dc.start_index
    if k0 is not None:
        Vs = dc.V[k0:]
        res["V_t0"], res["V_max_after"], res["V_end"] = float(Vs[0]), float(Vs.max()), float(Vs[-1])
        res["t0"] = dc.t_start
        err = np.linalg.norm(goal[:N] - r.x, axis=1)[k0:]
        res["err_max_after"] = float(err.max())
        res["err_tail"] = float(np.linalg.norm(goal[:N] - r.x, axis=1)[r.t >= r.t[-1] - 1.0].max())
    else:
        res.update(V_t0=np.nan, V_max_after=np.nan, V_end=np.nan, t0=np.nan, err_max_after=np.nan, err_tail=np.nan)
    out["V_decay_once_s0"] = (
        dc.holds,
        dc.V_final_ratio,
        dc.reason or f"V(end)/V(t0) = {dc.V_final_ratio:.3g}, t0 = {dc.t_start:.2f} s",
    )
    if incremental:
        kw2 = dict(kw, x0=x0 + X0_SHIFT)
        r2 = m.rollout(DT, **kw2)
        n2 = min(N, len(r2.t))
        dx = r.x[:n2] - r2.x[:n2]
        dv = r.v[:n2] - r2.v[:n2]
        s_both = np.maximum(r.s[:n2], r2.s[:n2])
        ic = check_lyapunov_decay(r.t[:n2], s_both, r.tau[:n2], dx, dv, np.zeros_like(dx), K, D, s_eps=S_EPS)
        res["incremental"] = ic
        res["dtau_after"] = (
            float(np.max(np.abs(r.tau[:n2] - r2.tau[:n2])[ic.start_index :])) if ic.start_index is not None else np.nan
        )
        out["incremental_V_decay"] = (
            ic.holds,
            ic.V_final_ratio,
            ic.reason
            or f"dV(end)/dV(t0) = {ic.V_final_ratio:.3g} (max |tau1 - tau2| after t0 {res['dtau_after']:.2g} s)",
        )
    res["claims"] = out
    return res


# ------------------------------------------------------------------------------------ part 3
def sampled_steady_error(K: float, D: float, tau: float, c, reading: str, dt: float = DT):
    r"""Steady ``g - x`` [m] of the *sampled* DMP for a goal at constant velocity c [m/s].

    The rollout holds the measured goal ``g(t_k)`` over ``[t_k, t_k + dt)``: on average the goal
    seen is ``g(t - dt/2)``, so ``g - x = (lag_per_speed + dt/2) c`` with ``lag_per_speed`` = 0
    (consistent), ``D (tau - 1)/K`` (printed) or ``D tau / K`` (none). Checked against rollouts below.
    """
    per = {"consistent": 0.0, "printed": D * (tau - 1.0) / K, "none": D * tau / K}[reading]
    return (per + 0.5 * dt) * np.asarray(c, float)


def speed_limit_table(taus=LIMIT_TAUS, K: float = K_SIM) -> list[dict]:
    """Goal speed [m/s] at which convergence within ``mu |g0 - x0|`` is lost, per tau and reading."""
    x0, g0 = demo()[1][0], demo()[1][-1]
    mu_d = MU * float(np.linalg.norm(g0 - x0))
    D = damping(K)
    rows = []
    for tau in taus:
        pr = goal_speed_limit(K, D, tau, mu_d, "printed")  # analytic and exact time-stepped
        co = goal_speed_limit(K, D, tau, mu_d, "consistent", simulate=False)  # steady lag 0: no limit
        per_no = abs(float(steady_state_tracking_error(K, D, tau, 1.0, "none")))
        per_pr = abs(float(sampled_steady_error(K, D, tau, 1.0, "printed")))
        per_co = abs(float(sampled_steady_error(K, D, tau, 1.0, "consistent")))
        rows.append(
            dict(
                tau=tau,
                K=K,
                D=D,
                mu_distance=mu_d,
                printed_analytic=pr.speed_limit_analytic,
                printed_simulated=pr.speed_limit_simulated,
                printed_sampled=mu_d / per_pr if per_pr > 0 else math.inf,
                consistent_analytic=co.speed_limit_analytic,
                consistent_sampled=mu_d / per_co,
                consistent_transient=co.transient_speed_limit,
                none_analytic=mu_d / per_no,
            )
        )
    return rows


#: real-rollout checks of the limit: (system, T_hat) -> tau = T_hat / 2 (polynomial), ~T_hat (exponential)
LIMIT_CASES_FULL = (("polynomial", 1.0), ("polynomial", 4.0), ("polynomial", 6.0), ("exponential", 2.0))
LIMIT_CASES_QUICK = (("polynomial", 1.0), ("polynomial", 4.0))
FACTORS = (0.9, 1.1)


_FITTED: dict = {}


def fitted(system: str, goal_feedback: str) -> Dmp:
    """The section IV-A DMP of ``system`` (default reading) with the given (21) feedback."""
    key = (system, goal_feedback)
    if key not in _FITTED:
        t, Y = demo()
        over = dict(READINGS[(system, DEFAULT_READING[system])], goal_feedback=goal_feedback)
        _FITTED[key] = Dmp.fit(t, Y, config=BASE, **over)
    return _FITTED[key]


def speed_rollout(
    system: str, T_hat: float, speed: float, goal_feedback: str = "printed", direction=(1.0, 1.0)
) -> dict:
    """One real rollout with the goal moving at constant ``speed`` [m/s] along ``direction``.

    Returns the steady error (max over the last second, against the current goal), the worst error
    from the deadline on, the tau seen, the predictions, and whether the run stays within
    ``mu |g0 - x0|``.
    """
    m = fitted(system, goal_feedback)
    t_demo, Y = demo()
    x0, g0 = Y[0], Y[-1]
    mu_d = MU * float(np.linalg.norm(g0 - x0))
    u = np.asarray(direction, float)
    u = u / np.linalg.norm(u)
    c = speed * u
    T_end = T_hat + 3.0 if system == "polynomial" else t_end_for(system, T_hat) + 1.5
    n = int(round(T_end / DT)) + 1
    goal = g0 + (np.arange(n) * DT)[:, None] * c
    r = m.rollout(DT, deadline=T_hat, goal=goal, goal_velocity=np.tile(c, (n, 1)), t_end=T_end)
    N = len(r.t)
    err = np.linalg.norm(goal[:N] - r.x, axis=1)
    tail = r.t >= r.t[-1] - 1.0 + 1e-9
    after = r.t >= T_hat - 1e-9
    tau_s = float(r.tau[-1])
    K, D = m.config.K, m.config.damping
    reading: Literal["consistent", "printed"] = "consistent" if goal_feedback == "scaled" else "printed"
    per_a = abs(float(steady_state_tracking_error(K, D, tau_s, 1.0, reading)))
    lim = mu_d / per_a if per_a > 0 else math.inf
    per_s = abs(float(sampled_steady_error(K, D, tau_s, 1.0, reading)))
    return dict(
        system=system,
        T_hat=T_hat,
        goal_feedback=goal_feedback,
        reading=reading,
        speed=speed,
        tau=tau_s,
        tau_tail=(float(r.tau[tail].min()), float(r.tau[tail].max())),
        mu_distance=mu_d,
        limit_analytic=lim,
        limit_sampled=mu_d / per_s if per_s > 0 else math.inf,
        steady_error=float(err[tail].max()),
        error_after_deadline=float(err[after].max()),
        predicted_analytic=per_a * speed,
        predicted_sampled=per_s * speed,
        within=bool(err[tail].max() < mu_d),
        within_from_deadline=bool(err[after].max() < mu_d),
        rollout=r,
        goal=goal,
    )


def tau_of_case(system: str, T_hat: float) -> float:
    """tau the DMP settles at for a constant deadline: T_hat/2 (polynomial (16), alpha = 4), T_hat (exp. (14))."""
    return 2.0 * T_hat / BASE.alpha if system == "polynomial" else T_hat


def speed_limit_rollouts(quick: bool = False, bar=None) -> list[dict]:
    """Rollouts at ``FACTORS`` x the analytic printed limit (+ extra checks when not ``quick``)."""
    cases = LIMIT_CASES_QUICK if quick else LIMIT_CASES_FULL
    K, D = K_SIM, damping(K_SIM)
    x0, g0 = demo()[1][0], demo()[1][-1]
    mu_d = MU * float(np.linalg.norm(g0 - x0))
    rows = []

    def add(system, T_hat, speed, kind, factor, limit, fb="printed"):
        row = speed_rollout(system, T_hat, speed, goal_feedback=fb)
        row.update(factor=factor, limit_used=limit, kind=kind)
        rows.append(row)
        if bar:
            bar.update()

    for system, T_hat in cases:
        lim = mu_d / abs(float(steady_state_tracking_error(K, D, tau_of_case(system, T_hat), 1.0, "printed")))
        for f in FACTORS:
            add(system, T_hat, f * lim, "analytic", f, lim)
    if not quick:
        # tau < 1: the sample-and-hold offset moves the limit up by 16 %; check around the sampled limit
        lim_s = mu_d / abs(float(sampled_steady_error(K, D, 0.5, 1.0, "printed")))
        for f in (0.95, 1.05):
            add("polynomial", 1.0, f * lim_s, "sampled", f, lim_s)
        # the paper's largest goal speed, 0.5 m/s on each DOF, tau = 2 s: both readings
        for fb in ("printed", "scaled"):
            add("polynomial", 4.0, 0.5 * math.sqrt(2.0), "paper-speed", float("nan"), float("nan"), fb)
    return rows


def n_speed_rollouts(quick: bool) -> int:
    return (len(LIMIT_CASES_QUICK) if quick else len(LIMIT_CASES_FULL)) * len(FACTORS) + (0 if quick else 4)


# ------------------------------------------------------------------------------------ report
def _f(x, nd=3):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if isinstance(x, float) and math.isinf(x):
        return "∞"
    return f"{x:.{nd}g}"


def _yes(h):
    return "yes" if h else "**no**"


def run(out: Path, quick: bool = False, progress: bool = True) -> StudyResult:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    d = study_dir(out, NAME)
    scen = paper_scenarios()
    seeds = [0] if quick else [0, 1]
    jobs = [
        (sy, sc, tg, sd)
        for sy in SYSTEMS
        for sc in scen.values()
        for tg in TARGETS
        for sd in ([0] if tg == "stationary" else seeds)
    ]
    bar = Progress(len(jobs) + n_speed_rollouts(quick), "stability", progress)

    # part 1
    lyap = lyapunov_table()
    # part 2
    checks = []
    for sy, sc, tg, sd in jobs:
        checks.append(check_rollout(sy, sc, tg, sd, incremental=not (quick and tg == "moving-const")))
        bar.update()
    # part 3
    limits = speed_limit_table(LIMIT_TAUS_QUICK if quick else LIMIT_TAUS)
    speed_runs = speed_limit_rollouts(quick=quick, bar=bar)

    # ---------------------------------------------------------------- results.csv
    rows = []
    for c in checks:
        for name in TRAJ_CLAIMS:
            if name in c["claims"]:
                h, v, det = c["claims"][name]
                rows.append(
                    ["trajectory", c["scenario"], c["target"], c["seed"], c["system"], name, bool(h), float(v), det]
                )
    for r in speed_runs:
        if r["kind"] == "paper-speed":
            expect = r["speed"] < r["limit_sampled"]
            name = (
                f"{r['reading']} reading at the paper's top speed: {'within' if expect else 'not within'} mu (steady)"
            )
        else:
            below = r["factor"] < 1.0
            name = f"{r['factor']:.2f} x {r['kind']} printed limit: {'within' if below else 'not within'} mu (steady)"
            expect = below
        holds = r["within"] == expect
        rows.append(
            [
                "speed-limit",
                f"T_hat={r['T_hat']:g}s",
                f"constant {r['speed']:.4g} m/s",
                "",
                r["system"],
                name,
                bool(holds),
                r["steady_error"] / r["mu_distance"],
                f"tau = {r['tau']:.3f} s; steady |g - x| / (mu |g0 - x0|) = "
                f"{r['steady_error'] / r['mu_distance']:.3f} (predicted {r['predicted_analytic'] / r['mu_distance']:.3f} "
                f"continuous, {r['predicted_sampled'] / r['mu_distance']:.3f} sampled); "
                f"from the deadline on {r['error_after_deadline'] / r['mu_distance']:.3f}",
            ]
        )
    files = [write_csv(d / "results.csv", HEADER, rows)]
    files.append(write_csv(d / "lyapunov.csv", list(lyap[0])[:-1], [[r[k] for k in list(lyap[0])[:-1]] for r in lyap]))
    files.append(write_csv(d / "speed_limits.csv", list(limits[0]), [[r[k] for k in limits[0]] for r in limits]))

    # ---------------------------------------------------------------- figure: V(t)
    fig = Figure(figsize=(15, 6.5))
    FigureCanvasAgg(fig)
    axs = fig.subplots(2, 4, sharey="row")
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.08, top=0.95, wspace=0.08, hspace=0.25)
    styles = {"stationary": "-", "moving": ":", "moving-const": "--"}
    colors = {"exponential": "tab:red", "polynomial": "tab:blue"}
    for j, name in enumerate(scen):
        a, b = axs[0, j], axs[1, j]
        for c in checks:
            if c["scenario"] != name or c["seed"] not in ("", 0):
                continue
            dc = c["decay"]
            t = c["rollout"].t
            a.semilogy(
                t,
                np.where(dc.V > 1e-20, dc.V, np.nan),
                styles[c["target"]],
                color=colors[c["system"]],
                lw=1.0,
                label=f"{c['system'][:4]}, {c['target']}",
            )
            if c["target"] == "stationary" and dc.start_index is not None:
                a.axvline(dc.t_start, color=colors[c["system"]], lw=0.6, alpha=0.5)
            if c["target"] == "moving" and "incremental" in c:
                ic = c["incremental"]
                b.semilogy(
                    t[: ic.V.size],
                    np.where(ic.V > 1e-20, ic.V, np.nan),
                    "-",
                    color=colors[c["system"]],
                    lw=1.0,
                    label=f"{c['system']}: dV",
                )
                b.semilogy(
                    t[: ic.V.size],
                    np.where(ic.V_bound > 1e-20, ic.V_bound, np.nan),
                    "--",
                    color=colors[c["system"]],
                    lw=0.7,
                    alpha=0.7,
                    label=f"{c['system']}: bound",
                )
                if ic.start_index is not None:
                    b.axvline(ic.t_start, color=colors[c["system"]], lw=0.6, alpha=0.5)
        a.set_title(f"{name}: V = z^T P z, z = [x - x_g, v - tau xdot_g]", fontsize=8)
        b.set_title(f"{name}, moving target: dV between two starts 7 cm apart", fontsize=8)
        b.set_xlabel("t (s)")
        for ax in (a, b):
            ax.grid(True, which="both", alpha=0.3)
            ax.set_ylim(1e-16, 1.0)
    axs[0, 0].set_ylabel("V (m^2)")
    axs[1, 0].set_ylabel("dV (m^2)")
    axs[0, 0].legend(fontsize=6, loc="lower left")
    axs[1, 0].legend(fontsize=6, loc="lower left")
    fig.savefig(d / "fig_V.png", dpi=110)
    files.append(d / "fig_V.png")

    # ---------------------------------------------------------------- figure: speed limits
    fig = Figure(figsize=(12, 4.2))
    FigureCanvasAgg(fig)
    a, b = fig.subplots(1, 2)
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.12, top=0.92, wspace=0.2)
    tt = np.array([r["tau"] for r in limits])
    tau_fine = np.linspace(0.2, 4.2, 400)
    tau_fine = tau_fine[np.abs(tau_fine - 1.0) > 1e-3]
    mu_d = limits[0]["mu_distance"]
    D = damping(K_SIM)
    a.semilogy(tau_fine, mu_d * K_SIM / (D * np.abs(tau_fine - 1.0)), "k", label="printed (21), continuous")
    a.semilogy(
        tau_fine, mu_d / np.abs(D * (tau_fine - 1.0) / K_SIM + DT / 2), "k--", label="printed, goal held over dt"
    )
    a.axhline(mu_d / (DT / 2), color="g", ls="--", label="consistent, goal held over dt")
    a.semilogy(tau_fine, mu_d * math.e * math.sqrt(K_SIM) / tau_fine, "g:", label="consistent, transient peak")
    a.axhline(0.5 * math.sqrt(2.0), color="orange", lw=1.0, label="paper: up to 0.5 m/s per DOF")
    a.semilogy(tt, [r["printed_simulated"] for r in limits], "ko", ms=3, mfc="none", label="printed, simulated (exact)")
    for r in speed_runs:
        mk = ("D" if r["reading"] == "consistent" else "o") if r["within"] else "x"
        col = "tab:green" if r["within"] else "tab:red"
        a.plot([r["tau"]], [r["speed"]], mk, color=col, ms=6, mfc="none" if mk == "D" else col)
    a.plot([], [], "o", color="tab:green", label="real rollout (printed): within mu")
    a.plot([], [], "x", color="tab:red", label="real rollout (printed): not within")
    a.plot([], [], "D", color="tab:green", mfc="none", label="real rollout (consistent): within mu")
    a.set_xlabel("tau (s)")
    a.set_ylabel("goal speed |c| (m/s)")
    a.set_ylim(0.03, 200)
    a.set_title("Goal speed above which |g - x| > mu |g0 - x0| (K = 1000)", fontsize=9)
    a.legend(fontsize=6)
    a.grid(True, which="both", alpha=0.3)
    for r in speed_runs:
        if r["kind"] == "paper-speed":
            continue
        col = {0.5: "tab:purple", 2.0: "tab:blue", 3.0: "tab:cyan"}.get(round(r["tau"], 1), "tab:red")
        mk = "s" if r["system"] == "exponential" else ("^" if r["kind"] == "sampled" else "o")
        b.plot(
            [r["speed"] / r["limit_analytic"]],
            [r["steady_error"] / r["mu_distance"]],
            mk,
            color=col,
            label=f"{r['system'][:4]} tau={r['tau']:.2f} ({r['kind']})",
        )
    xs = np.array([0.85, 1.3])
    b.plot(xs, xs, "k", lw=0.8, label="continuous prediction")
    for tau_c, col in ((0.5, "tab:purple"), (2.0, "tab:blue"), (3.0, "tab:cyan")):
        gain = abs(1.0 + DT * K_SIM / (2.0 * D * (tau_c - 1.0)))
        b.plot(xs, gain * xs, color=col, lw=0.8, ls="--", label=f"sampled prediction, tau = {tau_c:g}")
    b.axhline(1.0, color="0.4", ls="--", lw=0.8)
    b.axvline(1.0, color="0.4", ls="--", lw=0.8)
    b.set_xlabel("c / c*  (analytic printed limit)")
    b.set_ylabel("steady |g - x| / (mu |g0 - x0|)")
    b.set_title("Real DMP rollouts, goal_feedback='printed'", fontsize=9)
    handles, labels = b.get_legend_handles_labels()
    uniq = dict(zip(labels, handles, strict=True))
    b.legend(uniq.values(), uniq.keys(), fontsize=6)
    b.grid(alpha=0.3)
    fig.savefig(d / "fig_speed_limit.png", dpi=110)
    files.append(d / "fig_speed_limit.png")

    # ---------------------------------------------------------------- claims and Markdown
    claims, md = [], [f"## {NAME}: section III-C, eqs (19)-(22)", ""]
    # part 1
    worst_res = max(r["rel_residual"] for r in lyap)
    worst_diff = max(r["rel_diff_lyap"] for r in lyap)
    claims.append(
        dict(
            claim="printed P solves P A + A^T P = -I/tau_s for (20), K = 1000 and 800",
            paper="Q = I/tau_s",
            measured=f"max rel. residual {worst_res:.1e}, |P - lyap|/|lyap| <= {worst_diff:.1e}",
            holds=all(r["holds"] for r in lyap) and worst_res < 1e-12,
            tolerance="relative residual < 1e-12 and P equal to control.lyap for every K, tau_s",
        )
    )
    md += [
        "### 1. The printed P against `control.lyap` (D = 2 sqrt(K))",
        "",
        "`control.lyap(A.T, I/tau_s)` solves `P A + A^T P + I/tau_s = 0`. P does not depend on tau_s "
        "(so dP/dt = 0 when tau varies). The certificate guarantees V(t) <= V(t0) exp(-rate t), "
        "rate = lambda_min(Q)/lambda_max(P) = 1/(tau_s lambda_max(P)); the true decay rate of V along (20) "
        "is 2 sqrt(K)/tau_s (double eigenvalue -sqrt(K)/tau_s, critically damped).",
        "",
        "| K | tau_s (s) | P11 | P12 | P22 | rel. residual | vs lyap | eig P | eig A (1/s) | rate bound (1/s) | true rate (1/s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in lyap:
        md.append(
            f"| {r['K']:g} | {r['tau_s']:g} | {r['P11']:.6g} | {r['P12']:.3g} | {r['P22']:.6g} | "
            f"{r['rel_residual']:.1e} | {r['rel_diff_lyap']:.1e} | {r['P_eig_min']:.4g}, {r['P_eig_max']:.4g} | "
            f"{r['A_eig_re']:.4g} ± {r['A_eig_im']:.2g}j | {r['decay_rate_bound']:.4g} | {r['decay_rate_true']:.4g} |"
        )
    ratio = lyap[0]["decay_rate_true"] / lyap[0]["decay_rate_bound"]
    md += [
        "",
        f"The certificate is valid but conservative: for K = 1000 the guaranteed rate is {ratio:.0f} times "
        f"slower than the actual one (lambda_max(P) = {lyap[0]['P_eig_max']:.3f} ~ K/(2D)).",
        "",
    ]

    # part 2
    md += [
        "### 2. The claims of III-C on real DMP rollouts",
        "",
        "Section IV-A DMPs (exponential: adaptive law (10)-(14), literal; polynomial: (16) consistent). "
        f"Checks from s <= {S_EPS:g} on (t0). `moving` = the paper's target (velocity redrawn in [0, 0.5] m/s per DOF "
        "every step), `moving-const` = a seeded constant velocity in [0, 0.5]^2 m/s. V uses the goal the DMP uses "
        "(estimate (22), clamped at T_hat, so after t0 it is the measured goal) and w = v - tau xdot_g with the "
        f"velocity fed in that step. Seeds per moving target: {len(seeds)}; a cell gives the share that holds and the "
        "worst value.",
        "",
        "| scenario | target | system | s monotone | tau range (s) | max d(sdot)/ds, s > delta (1/s) | "
        "contraction once s ~ 0: max eig (1/s) | V decays once s ~ 0: V(end)/V(t0) | max V after t0 / V(t0) | "
        "two starts: dV(end)/dV(t0) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]

    def agg(group, name, worst=max):
        vals = [c["claims"][name] for c in group if name in c["claims"]]
        if not vals:
            return "—", True
        ok = sum(1 for h, _, _ in vals if h)
        w = worst(v for _, v, _ in vals)
        return f"{ok}/{len(vals)} ({_f(float(w))})", ok == len(vals)

    groups: dict = {}
    for c in checks:
        groups.setdefault((c["scenario"], c["target"], c["system"]), []).append(c)
    for (sc, tg, sy), g in groups.items():
        s_cell, _ = agg(g, "s_monotone")
        tmin = min(c["tau_range"][0] for c in g)
        tmax = max(c["tau_range"][1] for c in g)
        t_ok = all(c["claims"]["tau_positive_bounded"][0] for c in g)
        pj = max(c["claims"]["phase_contracting_in_s"][1] for c in g)
        c_cell, _ = agg(g, "contraction_once_s0")
        v_cell, _ = agg(g, "V_decay_once_s0")
        vmax = max(c["V_max_after"] / c["V_t0"] for c in g)
        i_cell, _ = agg(g, "incremental_V_decay")
        md.append(
            f"| {sc} | {tg} | {sy} | {s_cell} | {'' if t_ok else '**no** '}{tmin:.3f} .. {tmax:.3f} | "
            f"{pj:+.4g} | {c_cell} | {v_cell} | {vmax:.3g} | {i_cell} |"
        )

    def all_hold(name, pred):
        sel = [c["claims"][name] for c in checks if pred(c) and name in c["claims"]]
        return sum(1 for h, _, _ in sel if h), len(sel), sel

    ok, n, _ = all_hold("s_monotone", lambda c: True)
    claims.append(
        dict(
            claim="s monotone decreasing in [0, 1] (real rollouts)",
            paper="monotone, -> 0",
            measured=f"{ok}/{n} rollouts",
            holds=ok == n,
            tolerance="every rollout",
        )
    )
    ok, n, _ = all_hold("tau_positive_bounded", lambda c: True)
    tmin = min(c["tau_range"][0] for c in checks)
    tmax = max(c["tau_range"][1] for c in checks)
    claims.append(
        dict(
            claim="tau > 0 and bounded (real rollouts)",
            paper="tau > 0, bounded for all t",
            measured=f"{ok}/{n}; tau in [{tmin:.3f}, {tmax:.3f}] s",
            holds=ok == n,
            tolerance="every rollout: 0 < tau < infinity",
        )
    )
    pj_poly = max(c["claims"]["phase_contracting_in_s"][1] for c in checks if c["system"] == "polynomial")
    pj_exp = max(c["claims"]["phase_contracting_in_s"][1] for c in checks if c["system"] == "exponential")
    tau_sw = min(c["tau_range"][0] for c in checks if c["system"] == "polynomial")
    sup_poly = 1.0 / (BASE.alpha * tau_sw * BASE.delta**2)
    claims.append(
        dict(
            claim="polynomial phase (15) contracting in s above delta",
            paper="entire DMP globally contracting",
            measured=f"d(sdot)/ds up to {pj_poly:+.4g} 1/s on the samples, sup 1/(alpha tau delta^2) = "
            f"{sup_poly:.4g} 1/s (exponential: {pj_exp:+.3g} 1/s)",
            holds=pj_poly < 0,
            tolerance="d(sdot)/ds < 0 on every sample above delta",
        )
    )
    ok, n, sel = all_hold("contraction_once_s0", lambda c: True)
    worst = max(v for _, v, _ in sel)
    claims.append(
        dict(
            claim="sym(Theta J Theta^-1) negative definite once s ~ 0 (real rollouts)",
            paper="contracting in metric P",
            measured=f"{ok}/{n}; max eigenvalue {worst:.4g} 1/s",
            holds=ok == n,
            tolerance="largest eigenvalue < 0 on every rollout",
        )
    )
    for tg, paper in (
        ("stationary", "V decays (e, v -> 0)"),
        ("moving-const", "converges to the moving goal"),
        ("moving", "converges to the moving goal"),
    ):
        ok, n, sel = all_hold("V_decay_once_s0", lambda c, tg=tg: c["target"] == tg)
        worst = max(v for _, v, _ in sel)
        claims.append(
            dict(
                claim=f"V = z^T P z decays once s ~ 0, {tg} target (real rollouts)",
                paper=paper,
                measured=f"{ok}/{n}; worst V(end)/V(t0) {worst:.3g}",
                holds=ok == n,
                tolerance="V(end) < V(t0) and no increase after t0, every rollout",
            )
        )
    ok, n, sel = all_hold("incremental_V_decay", lambda c: True)
    claims.append(
        dict(
            claim="incremental contraction: two starts converge once s ~ 0 (real rollouts)",
            paper="globally contracting",
            measured=f"{ok}/{n}; worst dV(end)/dV(t0) {max(v for _, v, _ in sel):.3g}",
            holds=ok == n,
            tolerance="dV(end) < dV(t0), every rollout",
        )
    )

    mov = [c for c in checks if c["target"] == "moving"]
    n_inc = sum(1 for c in mov if "V increases" in c["claims"]["V_decay_once_s0"][2])
    const = [c for c in checks if c["target"] == "moving-const"]
    const_p = [c for c in const if c["system"] == "polynomial"]
    floor = [c["V_end"] for c in const_p]
    gd_const = [np.linalg.norm(target_path("moving-const", 2, c["seed"])[1][0]) for c in const_p]
    P00 = paper_P(K_SIM, damping(K_SIM))[0, 0]
    pred_floor = [P00 * (v * DT / 2) ** 2 for v in gd_const]
    mu_d = MU * float(np.linalg.norm(demo()[1][-1] - demo()[1][0]))
    md += [
        "",
        "Findings:",
        "",
        "* (a), (b), (c) hold on every rollout. (c) is the same inequality as part 1: the Jacobian of (19) in "
        "[e, v] is A(tau) whatever s, f and the goal; it only needs tau > 0.",
        f"* (b') The polynomial phase is **not** contracting in s above delta: d(sdot)/ds = +1/(alpha tau s^2) "
        f"> 0: up to {pj_poly:+.4g} 1/s on the 10 ms samples, {sup_poly:.4g} 1/s as s -> delta+ "
        "(two phases drift apart: s1^2 - s2^2 is constant in phase time). "
        "Convergence still follows because (16) drives s to delta in finite time (the deadline), after which the "
        'exponential tail (2) is contracting; "globally contracting" holds for the exponential system and for '
        "the polynomial system only from s <= delta on.",
        "* (d) stationary target: V decays on every rollout, within the certificate's bound "
        "V(t0) exp(-int dt/(tau lambda_max P)).",
        f"* (d) `moving` (the paper's target): V does **not** decay on any rollout ({n_inc}/{len(mov)} increase "
        f"at some step after t0; max V after t0 up to {max(c['V_max_after'] / c['V_t0'] for c in mov):.2g} V(t0)). Cause: with w = v - tau xdot_g the consistent "
        "(21) gives tau w' = -K e - D w - tau^2 xddot_g - tau taudot xdot_g; the proof of (20) assumes a goal "
        "without acceleration, while this target's velocity is redrawn every 10 ms (|delta xdot_g| up to 0.5 m/s "
        "per step), so every step kicks w by tau delta xdot_g. V stays bounded (input-to-state stable): worst "
        f"|x_g - x| after t0 = {max(c['err_max_after'] for c in mov) * 1000:.1f} mm, over the last second "
        f"{max(c['err_tail'] for c in mov) * 1000:.1f} mm (mu |g0 - x0| = {mu_d * 1000:.1f} mm).",
        f"* (d) `moving-const` (zero goal acceleration): V decays on every rollout. Polynomial system: to a floor "
        f"of {min(floor):.3g}..{max(floor):.3g} m^2 = P11 (|c| dt/2)^2 ({min(pred_floor):.3g}..{max(pred_floor):.3g} "
        "predicted): the DMP holds the measured goal over each step, half a sample of goal motion. Over a longer "
        "horizon this floor would cross the exponential bound. Exponential system: the floor is higher while tau "
        "still relaxes to T_hat (k_tau = 1 1/s), through the -tau taudot xdot_g term.",
        "* (e) The two-start difference contracts on every rollout, moving targets included (the goal input "
        "cancels): the contraction claim itself holds on the real system; only V measured against an "
        "accelerating goal does not decay.",
        "",
        "![V along trajectories](stability/fig_V.png)",
        "",
    ]

    # part 3
    r2 = next(r for r in limits if r["tau"] == 2.0)
    md += [
        "### 3. Moving goal (21): where convergence needs the goal-speed assumption",
        "",
        f"Goal at constant speed c once s = 0, tolerance mu |g0 - x0| = {mu_d * 1000:.2f} mm, K = 1000. "
        'Steady g - x: consistent `D (v - tau xdot_g)` (`goal_feedback="scaled"`, default) 0 for every c; printed '
        "`D (v - xdot_g)` D (tau - 1) c / K, zero only at tau = 1 s. 'sampled' adds the dt/2 delay of holding the "
        f"measured goal over a control period (dt = {DT} s). 'transient': peak error when a goal at rest starts "
        "moving (consistent reading, tau/(e sqrt K) per m/s). The polynomial system with a constant T_hat runs "
        "at tau = T_hat/2 (T_hat = 2 s: tau = 1 s, where the readings coincide); the exponential one at tau ~ T_hat.",
        "",
        "| tau (s) | printed: analytic | printed: simulated | printed: sampled | consistent: analytic | "
        "consistent: sampled | consistent: transient | (7), no feedback |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in limits:
        md.append(
            f"| {r['tau']:g} | {_f(r['printed_analytic'], 4)} | {_f(r['printed_simulated'], 4)} | "
            f"{_f(r['printed_sampled'], 4)} | {_f(r['consistent_analytic'])} | {_f(r['consistent_sampled'], 3)} | "
            f"{_f(r['consistent_transient'], 3)} | {_f(r['none_analytic'], 3)} |"
        )
    md += [
        "",
        '(m/s.) Real rollouts (`Dmp.fit(..., goal_feedback="printed")` unless stated), goal moving along '
        "(1, 1)/sqrt(2) from t = 0; steady error = max over the last second against the current goal:",
        "",
        "| system | T_hat (s) | tau (s) | feedback | c (m/s) | c / limit | steady error / tol | predicted: continuous, sampled | "
        "from T_hat on / tol | within tol (steady) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in speed_runs:
        fac = "—" if r["kind"] == "paper-speed" else f"{r['factor']:.2f} x {r['kind']}"
        md.append(
            f"| {r['system']} | {r['T_hat']:g} | {r['tau']:.3f} | {r['reading']} | {r['speed']:.4f} | {fac} | "
            f"{r['steady_error'] / mu_d:.3f} | {r['predicted_analytic'] / mu_d:.3f}, {r['predicted_sampled'] / mu_d:.3f} | "
            f"{r['error_after_deadline'] / mu_d:.3f} | {_yes(r['within'])} |"
        )
    an = [r for r in speed_runs if r["kind"] == "analytic"]
    bad = [r for r in an if r["within"] != (r["factor"] < 1.0)]
    claims.append(
        dict(
            claim="printed (21): real rollouts within mu below and not above the analytic limit (+-10 %)",
            paper="converges if the goal is slow enough (v >= xdot_g)",
            measured=(
                f"{len(an) - len(bad)}/{len(an)} on the predicted side"
                + (
                    "; wrong side: "
                    + ", ".join(
                        f"tau={r['tau']:.2f} at {r['factor']:.1f}x (error {r['steady_error'] / mu_d:.3f} tol)"
                        for r in bad
                    )
                    if bad
                    else ""
                )
            ),
            holds=not bad,
            tolerance="every rollout on the side the analytic limit predicts (outside +-10 % of it)",
        )
    )
    err_rel = max(
        abs(r["steady_error"] - r["predicted_sampled"]) / r["predicted_sampled"]
        for r in speed_runs
        if r["system"] == "polynomial" and r["predicted_sampled"] > 0
    )
    side = [r for r in speed_runs if r["kind"] != "paper-speed"]
    bad_s = [r for r in side if r["within"] != (r["speed"] < r["limit_sampled"])]
    claims.append(
        dict(
            claim="printed (21): real rollouts on the side of the sampled limit mu |g0 - x0| / |D (tau - 1)/K + dt/2|",
            paper="(not given)",
            measured=f"{len(side) - len(bad_s)}/{len(side)} rollouts",
            holds=not bad_s,
            tolerance="every rollout on the side the sampled limit predicts",
        )
    )
    claims.append(
        dict(
            claim="steady lag of real rollouts = |D (tau - 1)/K + dt/2| c (polynomial)",
            paper="(not given)",
            measured=f"max rel. deviation {err_rel:.2%}",
            holds=err_rel < 0.01,
            tolerance="relative deviation < 1 % on every rollout",
        )
    )
    claims.append(
        dict(
            claim="printed (21), tau = 2 s: convergence within mu at the paper's goal speeds",
            paper="up to 0.5 m/s per DOF",
            measured=f"lost above {r2['printed_analytic']:.4f} m/s ({r2['printed_sampled']:.4f} m/s sampled)",
            holds=r2["printed_analytic"] >= 0.5 * math.sqrt(2.0),
            tolerance="limit speed >= 0.5 sqrt(2) m/s (0.5 m/s per DOF in 2-D)",
        )
    )
    claims.append(
        dict(
            claim="consistent (21): no steady lag at any goal speed",
            paper="converges",
            measured=f"only the dt/2 sample-and-hold: lost above {limits[0]['consistent_sampled']:.3g} m/s",
            holds=limits[0]["consistent_sampled"] > 0.5 * math.sqrt(2.0),
            tolerance="limit speed > 0.5 sqrt(2) m/s (0.5 m/s per DOF in 2-D)",
        )
    )
    ps = [r for r in speed_runs if r["kind"] == "paper-speed"]
    samp = [r for r in speed_runs if r["kind"] == "sampled"]
    md += [
        "",
        "Findings:",
        "",
        f"* Printed (21): the goal-speed assumption is needed whenever tau != 1 s: at tau = 2 s (the exponential "
        f"system with T_hat = 2 s, the polynomial one with T_hat = 4 s) convergence within mu is lost above "
        f"{r2['printed_analytic']:.4f} m/s, below the paper's 0.5 m/s per DOF. The paper's condition v >= xdot_g "
        "compares a tau-scaled velocity (m) with a speed (m/s): in steady tracking v = tau xdot_g, so it reduces to "
        "tau >= 1 s and does not bound the speed; the condition that matters is c < mu |g0 - x0| K / (D |tau - 1|).",
        "* Consistent (21): no goal-speed assumption for the steady state (only the sample-and-hold term and "
        "the transient when the goal accelerates).",
        "* Real rollouts follow |D (tau - 1)/K + dt/2| c to within "
        f"{err_rel:.2%}; "
        f"{len(side) - len(bad_s)}/{len(side)} are on the side of the sampled limit the table predicts. "
        + (
            "The continuous limit puts the +-10 % runs on the wrong side for tau < 1 s: there the printed lag is a lead "
            "(x ahead of the goal) that the dt/2 delay partly cancels, which moves the limit up by "
            f"{(an[0]['limit_sampled'] / an[0]['limit_analytic'] - 1) * 100:.0f} % at tau = 0.5 s. "
            if bad
            else ""
        )
        + (
            "On the sampled limit the runs at 0.95 / 1.05 x are on the predicted side ("
            + ", ".join(f"{r['steady_error'] / mu_d:.3f}" for r in samp)
            + " tol). "
            if samp
            else ""
        )
        + (
            f"At the paper's top speed (0.5 m/s per DOF, tau = 2 s) the printed reading settles at "
            f"{ps[0]['steady_error'] / mu_d:.2f} tol, the consistent one at {ps[1]['steady_error'] / mu_d:.2f} tol."
            if ps
            else ""
        ),
        "* 'From T_hat on' is larger than the steady error right after the deadline"
        + (
            f" (consistent reading, 0.71 m/s: {ps[1]['error_after_deadline'] / mu_d:.1f} tol at T_hat, x ahead of the goal)"
            if ps
            else ""
        )
        + ": before T_hat the goal used is the estimate (22), which moves at 2 xdot_g (T_hat - t)/T_hat (slowing to 0 "
        "at T_hat) while the feedback of (21) assumes xdot_g; after T_hat (clamped) it moves at xdot_g. The DMP "
        "runs ahead of the estimate while it slows down and settles within a few 0.1 s after T_hat. The exponential "
        "system's large values are its own lateness: with the goal moving it is still far from it at T_hat"
        + (
            " ("
            + ", ".join(f"{r['error_after_deadline'] / mu_d:.1f}" for r in speed_runs if r["system"] == "exponential")
            + " tol)."
            if any(r["system"] == "exponential" for r in speed_runs)
            else "."
        ),
        "",
        "![Speed limits](stability/fig_speed_limit.png)",
        "",
    ]
    # parts 4-6
    md4, files4, claims4 = measured_parts(d, quick)
    return StudyResult(NAME, "\n".join(md + md4), files + files4, claims + claims4)


# ------------------------------------------------------------------------------------ part 4/5
# Contraction measured on the real step, under both tau models of the polynomial law
#: tau model (the analysis' name) -> DmpConfig.tau_update
TAU_UPDATE = {"held": "on_change", "feedback": "every_step"}
PERTURB_SCENARIO = "S-3"  #: deadline profile of every pair: T_hat 2 -> 3 s at t = 1 s
PERTURB_AT = 1.5  #: time of the displacement [s] (after the deadline change: T_hat constant)
DX = (0.01, 0.01)  #: position displacement [m]
DV = (0.01, -0.01)  #: displacement of v = tau xdot [m]
DS = -0.02  #: phase displacement of the contraction pairs [-] (the phase runs ahead)
DS_REJECT = (-0.05, 0.05)  #: phase errors injected for the disturbance-rejection runs [-]
GOAL_SPEED = (0.2, 0.1)  #: constant goal velocity of the moving-goal pairs [m/s]
CONTRACTION_HEADER = [
    "case",
    "tau_model",
    "predicted_rate",
    "measured_rate",
    "contracting",
    "certificate_rate",
    "agrees",
    "quantity",
    "t_start",
    "t_stop",
    "detail",
]
#: case -> (displacement, target, goal_feedback of (21))
REAL_CASES: dict[str, tuple[dict, str, str]] = {
    "position": (dict(dx=DX), "stationary", "scaled"),
    "velocity": (dict(dv=DV), "stationary", "scaled"),
    "phase": (dict(ds=DS), "stationary", "scaled"),
    "moving goal: position": (dict(dx=DX), "moving-const", "scaled"),
    "moving goal: phase": (dict(ds=DS), "moving-const", "scaled"),
    "printed (21): position": (dict(dx=DX), "moving-const", "printed"),
    "printed (21): phase": (dict(ds=DS), "moving-const", "printed"),
}


def tau_model_dmp(tau_model: str, goal_feedback: str = "scaled") -> Dmp:
    """The section IV-A polynomial DMP with the tau model ``"held"`` or ``"feedback"``."""
    key = ("polynomial", goal_feedback, tau_model)
    if key not in _FITTED:
        t, Y = demo()
        _FITTED[key] = Dmp.fit(
            t, Y, config=BASE, system="polynomial", goal_feedback=goal_feedback, tau_update=TAU_UPDATE[tau_model]
        )
    return _FITTED[key]


def _goal_inputs(target: str):
    """(goal, goal_velocity) inputs of :func:`run_ensemble` for ``"stationary"`` or ``"moving-const"``."""
    if target == "stationary":
        return None, None
    g0, c = demo()[1][-1], np.asarray(GOAL_SPEED, float)
    return (lambda t: g0 + c * t), c


def run_pair(
    tau_model: str,
    perturbation: dict,
    target: str = "stationary",
    goal_feedback: str = "scaled",
    t_at: float = PERTURB_AT,
    scenario: str = PERTURB_SCENARIO,
):
    """Run the nominal execution to ``t_at``, then it and a displaced copy side by side.

    Returns ``(EnsembleRun, Dmp)``; member 0 is the undisplaced copy.
    """
    m = tau_model_dmp(tau_model, goal_feedback)
    sc = paper_scenarios()[scenario]
    goal, gv = _goal_inputs(target)
    ex = m.start(sc(0.0))
    while ex.t < t_at - 1e-9:
        t = ex.t
        ex.step(DT, sc(t), None if goal is None else goal(t), gv)
    pair = [perturb_execution(ex), perturb_execution(ex, **perturbation)]
    return run_ensemble(pair, DT, sc.final + 1.5, sc, goal, gv), m


def _pair_row(case: str, tau_model: str, mc, run, **extra) -> dict:
    """One row of contraction.csv (plus the result and the run, for the figure) from a measured pair."""
    return dict(
        case=case,
        tau_model=tau_model,
        predicted_rate=mc.predicted_rate,
        measured_rate=mc.measured_rate,
        contracting=mc.contracting,
        certificate_rate=mc.certificate_rate,
        agrees=mc.agrees,
        quantity="e, w in P",
        t_start=mc.t_start,
        t_stop=mc.t_stop,
        detail=_detail(mc),
        result=mc,
        run=run,
        **extra,
    )


def _detail(mc) -> str:
    return mc.reason or (f"window [{mc.t_start:.2f}, {mc.t_stop:.2f}] s, {mc.n_samples} samples")


def contraction_rows(quick: bool = False) -> list[dict]:
    """Measured against predicted contraction: every real case under both tau models, the phase
    above delta under both, and the test doubles (exact, negative damping, explicit Euler)."""
    rows = []
    K, D = BASE.K, BASE.damping
    for case, (pert, target, fb) in REAL_CASES.items():
        if quick and case.startswith("velocity"):
            continue
        for tm in TAU_MODELS:
            run, m = run_pair(tm, pert, target, fb)
            mc = measure_contraction(run, K, D, t_from=PERTURB_AT)
            rows.append(_pair_row(case, tm, mc, run, tau_pair=(float(run.tau[0, -1]), float(run.tau[1, -1]))))
            if case == "phase":
                pc = measure_phase_contraction(run, m.config.alpha, m.config.delta, tm, PERTURB_AT)
                rows.append(
                    dict(
                        case="phase above delta",
                        tau_model=tm,
                        predicted_rate=pc.predicted_rate,
                        measured_rate=pc.measured_rate,
                        contracting=pc.contracting,
                        certificate_rate=float("nan"),
                        agrees=pc.agrees,
                        quantity="|s_a - s_b|",
                        t_start=pc.t_start,
                        t_stop=pc.t_stop,
                        detail=pc.reason or f"window [{pc.t_start:.2f}, {pc.t_stop:.2f}] s (s > delta)",
                        result=pc,
                        run=run,
                    )
                )
    for case, (D_step, tau, scheme) in DOUBLE_CASES.items():
        x0, g = np.zeros(2), np.ones(2)
        pair = [
            LinearStep(K, D_step * D, tau, x0, g, scheme=scheme),
            LinearStep(K, D_step * D, tau, x0 + np.asarray(DX), g, scheme=scheme),
        ]
        run = run_ensemble(pair, DT, 4.0 * tau, 1.0)
        mc = measure_contraction(run, K, D)  # the analysis assumes the shipped gains
        rows.append(_pair_row(case, "held", mc, run))
    return rows


#: test doubles of the step: case -> (sign of D in the step, tau [s], scheme)
DOUBLE_CASES = {
    "test double: exact step": (1.0, 1.0, "exact"),
    "test double: negative damping": (-1.0, 1.0, "exact"),
    "test double: explicit Euler, dt/tau = 0.01": (1.0, 1.0, "euler"),
    "test double: explicit Euler, dt/tau = 0.1": (1.0, 0.1, "euler"),
}


def rejection_rows() -> list[dict]:
    """Phase-disturbance rejection: a phase error injected at PERTURB_AT under each tau model."""
    rows = []
    sc = paper_scenarios()[PERTURB_SCENARIO]
    for tm in TAU_MODELS:
        for ds in (0.0, *DS_REJECT):
            run, m = run_pair(tm, dict(ds=ds))
            s = run.s[1]
            k = np.nonzero(s <= m.config.delta)[0]
            rows.append(
                dict(
                    tau_model=tm,
                    ds=ds,
                    deadline=sc.final,
                    final_time=run.final_time[1],
                    phase_end=float(run.t[k[0]]) if k.size else float("nan"),
                    deadline_missed=run.deadline_missed[1],
                    tau_after=float(run.tau[1, -1]),
                    run=run,
                )
            )
    return rows


def step_cost(quick: bool = False) -> dict:
    """Per-step cost [µs] of the polynomial law under each tau model, 3-D demo, 100 kernels.

    Timed interleaved (windows of each in turn, :func:`wbc_dmp.bench.dmp_step._time_interleaved`) at t = 0.5 s of a
    2 s run with a constant deadline, so both see the same host noise.
    """
    from ..bench.dmp_step import _time_interleaved, demo_3d

    t, Y = demo_3d()
    reps = 2000 if quick else 20000
    jobs, names = [], []
    for tm in TAU_MODELS:
        m = Dmp.fit(t, Y, config=BASE, system="polynomial", tau_update=TAU_UPDATE[tm])
        ex = m.start(2.0)
        while ex.t < 0.5 - 1e-9:
            ex.step(DT, 2.0)
        jobs.append(dict(ex=ex, reps=reps, window=500, dt=DT))
        names.append(tm)
    times = _time_interleaved(jobs, 2.0)
    return {
        n: dict(median_us=float(np.median(ts) * 1e6), p99_us=float(np.percentile(ts, 99) * 1e6), reps=reps)
        for n, ts in zip(names, times, strict=True)
    }


# ------------------------------------------------------------------------------------ part 6
STRESS_RATE_HZ = 125.0  #: control rate of the stress run compared with the linear loop
SERVO_RATE_HZ = 60.0  #: the paper's outer-loop rate
SERVO_T = 0.02  #: stated time constant of the UR5 joint position servo [s] (assumption)
SERVO_T_RANGE = (0.005, 0.01, 0.02, 0.05, 0.1)


def loop_under_limits():
    """The stress run at STRESS_RATE_HZ against the linear loop model (:func:`compare_under_limits`)."""
    from ..analysis.loop_limits import compare_under_limits
    from ..robot import load_ur5
    from ..sim.experiments import controller_config, run_experiment

    robot = load_ur5()
    log = run_experiment("stress", rate_hz=STRESS_RATE_HZ, deadline_policy="strict")
    return compare_under_limits(log, robot, controller_config(STRESS_RATE_HZ).pid), log


def servo_rows() -> tuple[LoopAnalysis, list[dict]]:
    """The torque-level loop at 60 Hz and the paper's position-servo loop on paper.

    Returns ``(torque_loop, rows)``: the 60 Hz torque-level LoopAnalysis (gains of
    ``controllers/tsid_60hz.toml``, one period of delay) and one dict per servo-loop variant.
    """
    from ..analysis.loop import PIDGains, analyse_loop
    from ..analysis.loop_limits import design_servo_gain, servo_loop
    from ..sim.experiments import controller_config

    pid = controller_config(SERVO_RATE_HZ).pid
    tq = analyse_loop(PIDGains(pid.kp[0], pid.kd[0], pid.ki[0]), dt=1.0 / SERVO_RATE_HZ, delay_steps=1)
    same_wc = design_servo_gain(SERVO_RATE_HZ, SERVO_T, w_crossover=tq.w_gain_cross)
    pm45 = design_servo_gain(SERVO_RATE_HZ, SERVO_T, pm_target=45.0)
    rows: list[dict] = [
        dict(
            variant=f"PI for the torque loop's crossover ({tq.w_gain_cross:.1f} rad/s)", T_servo=SERVO_T, loop=same_wc
        ),
        dict(variant="PI for 45 deg phase margin", T_servo=SERVO_T, loop=pm45),
        dict(
            variant="first design, the hold's sample as the only tick (no computational delay)",
            T_servo=SERVO_T,
            loop=servo_loop(SERVO_RATE_HZ, SERVO_T, same_wc.Kp, same_wc.Ki, delay_steps=0),
        ),
    ]
    for T in SERVO_T_RANGE:
        if T != SERVO_T:
            rows.append(
                dict(
                    variant=f"first design, servo actually T = {1000 * T:g} ms",
                    T_servo=T,
                    loop=servo_loop(SERVO_RATE_HZ, T, same_wc.Kp, same_wc.Ki),
                )
            )
    return tq, rows


def measured_parts(d: Path, quick: bool) -> tuple[list[str], list[Path], list[dict]]:
    """Parts 4-6 (contraction on the real step, both tau models, the loop under limits and the servo loop):
    CSVs, figures, Markdown lines and claims."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = contraction_rows(quick)
    rej = rejection_rows()
    cost = step_cost(quick)
    lim, log = loop_under_limits()
    tq, srv = servo_rows()
    files = [write_csv(d / "contraction.csv", CONTRACTION_HEADER, [[r[k] for k in CONTRACTION_HEADER] for r in rows])]
    files.append(
        write_csv(
            d / "phase_rejection.csv",
            ["tau_model", "ds", "deadline", "phase_end", "final_time", "deadline_missed", "tau_after"],
            [
                [
                    r["tau_model"],
                    r["ds"],
                    r["deadline"],
                    r["phase_end"],
                    r["final_time"] if r["final_time"] is not None else float("nan"),
                    r["deadline_missed"],
                    r["tau_after"],
                ]
                for r in rej
            ],
        )
    )
    files.append(
        write_csv(
            d / "step_cost.csv",
            ["tau_model", "median_us", "p99_us", "steps"],
            [[k, v["median_us"], v["p99_us"], v["reps"]] for k, v in cost.items()],
        )
    )
    lim_fields = [
        "n_active",
        "k_eff_active_median",
        "k_eff_active_min",
        "err_sim_active",
        "err_model_active",
        "gain_margin_lower",
        "bandwidth_nominal",
        "bandwidth_effective",
        "bandwidth_effective_min",
        "t_release",
        "plateau_predicted",
        "err_plateau",
        "err_restart_diff_max",
        "tail_rate_measured",
        "tail_rate_model",
        "tail_rate_pole",
    ]
    files.append(
        write_csv(
            d / "loop_limits.csv",
            ["quantity", "value"],
            [
                ["t_active_start", lim.t_active[0]],
                ["t_active_end", lim.t_active[1]],
                ["k_eff_free_p5", lim.k_eff_free[0]],
                ["k_eff_free_p95", lim.k_eff_free[1]],
            ]
            + [[k, float(getattr(lim, k))] for k in lim_fields],
        )
    )
    srv_all: list[dict] = [
        dict(
            variant="torque-level PID (tsid_60hz.toml), double integrator",
            T_servo=float("nan"),
            Kp=tq.gains.Kp,
            Ki=tq.gains.Ki,
            Kd=tq.gains.Kd,
            gm=tq.gain_margin,
            pm=tq.phase_margin_deg,
            wc=tq.w_gain_cross,
            bw=tq.bandwidth_fb,
            stable=tq.stable,
        )
    ]
    srv_all += [
        dict(
            variant=r["variant"],
            T_servo=r["T_servo"],
            Kp=r["loop"].Kp,
            Ki=r["loop"].Ki,
            Kd=r["loop"].Kd,
            gm=r["loop"].gain_margin,
            pm=r["loop"].phase_margin_deg,
            wc=r["loop"].w_gain_cross,
            bw=r["loop"].bandwidth_fb,
            stable=r["loop"].stable,
        )
        for r in srv
    ]
    files.append(
        write_csv(
            d / "servo_loop.csv",
            [
                "variant",
                "T_servo_s",
                "kp",
                "ki",
                "kd",
                "gain_margin",
                "phase_margin_deg",
                "w_crossover_rad_s",
                "bandwidth_rad_s",
                "stable",
            ],
            [
                [r["variant"], r["T_servo"], r["Kp"], r["Ki"], r["Kd"], r["gm"], r["pm"], r["wc"], r["bw"], r["stable"]]
                for r in srv_all
            ],
        )
    )

    # ---------------------------------------------------------------- figure: contraction
    fig = Figure(figsize=(15, 8))
    FigureCanvasAgg(fig)
    axs = fig.subplots(2, 3)
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.07, top=0.95, wspace=0.22, hspace=0.3)
    by = {(r["case"], r["tau_model"]): r for r in rows}
    for ax, case in zip(axs[0], ("position", "moving goal: phase", "printed (21): phase"), strict=True):
        for tm, col in (("held", "tab:red"), ("feedback", "tab:blue")):
            r = by.get((case, tm))
            if r is None:
                continue
            res, run = r["result"], r["run"]
            ax.semilogy(
                run.t,
                np.where(res.dist > 1e-16, res.dist, np.nan),
                color=col,
                lw=1.0,
                label=f"{tm}: measured ({res.measured_rate:.3g} 1/s)",
            )
            ax.semilogy(
                run.t,
                res.dist_pred,
                "--",
                color=col,
                lw=0.8,
                label=f"{tm}: (20) predicts ({res.predicted_rate:.3g} 1/s)",
            )
        ax.set_title(f"{case}: |z_a - z_b|_P, displaced at t = {PERTURB_AT} s ({PERTURB_SCENARIO})", fontsize=8)
        ax.set_xlabel("t (s)")
        ax.legend(fontsize=6)
        ax.grid(True, which="both", alpha=0.3)
    axs[0, 0].set_ylabel("distance in P (m)")
    a = axs[1, 0]
    for tm, col in (("held", "tab:red"), ("feedback", "tab:blue")):
        r = by[("phase above delta", tm)]
        res, run = r["result"], r["run"]
        a.semilogy(run.t, res.dist, color=col, label=f"{tm}: measured ({res.measured_rate:+.3g} 1/s)")
        a.semilogy(run.t, res.dist_pred, "--", color=col, lw=0.8, label=f"{tm}: model ({res.predicted_rate:+.3g} 1/s)")
    a.set_title(f"phase distance |s_a - s_b| above delta (ds = {DS} at t = {PERTURB_AT} s)", fontsize=8)
    a.set_xlabel("t (s)")
    a.legend(fontsize=6)
    a.grid(True, which="both", alpha=0.3)
    b = axs[1, 1]
    for r in rej:
        if r["ds"] == 0.0 and r["tau_model"] == "feedback":
            continue
        col = "tab:red" if r["tau_model"] == "held" else "tab:blue"
        ls = {0.0: "-", DS_REJECT[0]: ":", DS_REJECT[1]: "--"}[r["ds"]]
        b.plot(
            r["run"].t,
            r["run"].s[1],
            ls,
            color=col,
            lw=1.0,
            label=f"{r['tau_model']}, ds = {r['ds']:+g}: phase ends {r['phase_end']:.2f} s",
        )
    b.axvline(paper_scenarios()[PERTURB_SCENARIO].final, color="k", lw=0.7)
    b.set_title(
        f"phase error injected at t = {PERTURB_AT} s, deadline {paper_scenarios()[PERTURB_SCENARIO].final:g} s",
        fontsize=8,
    )
    b.set_xlabel("t (s)")
    b.set_ylabel("s")
    b.set_xlim(PERTURB_AT - 0.2, paper_scenarios()[PERTURB_SCENARIO].final + 0.2)
    b.legend(fontsize=6)
    b.grid(alpha=0.3)
    c = axs[1, 2]
    w = (log.t >= lim.t_active[0] - 0.05) & (log.t <= lim.t_active[0] + 1.5)
    c.semilogy(log.t[w], 1000 * lim.err_sim[w], "k", lw=1.0, label="UR5 (limits, clamp)")
    c.semilogy(log.t[w], 1000 * lim.err_model[w], "tab:orange", lw=1.0, label="linear loop model, same reference")
    c.axvspan(*lim.t_active, color="tab:red", alpha=0.15, label="torque / velocity limit active")
    c.axhline(1000 * lim.plateau_predicted, color="tab:green", ls="--", lw=0.8, label="Ki |I(release)| / Kp")
    c.set_title(f"stress run at {STRESS_RATE_HZ:g} Hz: tracking error", fontsize=8)
    c.set_xlabel("t (s)")
    c.set_ylabel("|x_r - x| (mm)")
    c.legend(fontsize=6)
    c.grid(True, which="both", alpha=0.3)
    fig.savefig(d / "fig_contraction.png", dpi=110)
    files.append(d / "fig_contraction.png")

    # ---------------------------------------------------------------- claims and Markdown
    claims = []
    real = [r for r in rows if r["quantity"] != "|s_a - s_b|" and not r["case"].startswith(("test double", "printed"))]
    ok_real = [r for r in real if r["contracting"] and r["agrees"]]
    claims.append(
        dict(
            claim="contraction measured on the real step (displaced pairs, both tau models) = (20)'s rate",
            paper="globally contracting",
            holds=len(ok_real) == len(real),
            tolerance="every pair contracting, its rate within 5 % of (20)",
            measured=f"{len(ok_real)}/{len(real)} pairs contracting and within 5 % of (20); rates "
            f"{min(r['measured_rate'] for r in real):.3g}..{max(r['measured_rate'] for r in real):.3g} 1/s "
            f"vs certificate {max(r['certificate_rate'] for r in real):.3g} 1/s",
        )
    )
    pr = by[("printed (21): phase", "feedback")]
    claims.append(
        dict(
            claim="printed (21), tau != 1, members with different tau (phase displaced, tau fed back): contracting",
            paper="converges for slow goals",
            holds=bool(pr["contracting"]),
            tolerance="distance decays (measured rate > 0)",
            measured=f"measured {pr['measured_rate']:.3g} 1/s vs predicted {pr['predicted_rate']:.3g} 1/s "
            f"(tau {pr['tau_pair'][0]:.3f} / {pr['tau_pair'][1]:.3f} s: each keeps its own lag D (tau - 1) c / K)",
        )
    )
    dbl = {r["case"]: r for r in rows if r["case"].startswith("test double")}
    eu = dbl["test double: explicit Euler, dt/tau = 0.01"]
    caught = (
        dbl["test double: exact step"]["contracting"]
        and dbl["test double: exact step"]["agrees"]
        and not dbl["test double: negative damping"]["contracting"]
        and not dbl["test double: explicit Euler, dt/tau = 0.01"]["agrees"]
        and not dbl["test double: explicit Euler, dt/tau = 0.1"]["contracting"]
    )
    claims.append(
        dict(
            claim="the measurement rejects broken steps (test doubles: D < 0, explicit Euler)",
            paper="-",
            holds=bool(caught),
            tolerance="exact step accepted; negative damping and explicit Euler rejected",
            measured="; ".join(
                f"{k[13:]}: {v['measured_rate']:.3g} vs {v['predicted_rate']:.3g} 1/s" for k, v in dbl.items()
            ),
        )
    )
    ph = {tm: by[("phase above delta", tm)] for tm in TAU_MODELS}
    for tm in TAU_MODELS:
        claims.append(
            dict(
                claim=f"polynomial phase contracting above delta, tau {tm}",
                paper="globally contracting",
                holds=bool(ph[tm]["contracting"]),
                tolerance="|s_a - s_b| decays (measured rate > 0)",
                measured=f"|s_a - s_b| rate {ph[tm]['measured_rate']:+.3g} 1/s (model "
                f"{ph[tm]['predicted_rate']:+.3g} 1/s)",
            )
        )
    rj = {(r["tau_model"], r["ds"]): r for r in rej}
    T_fin = paper_scenarios()[PERTURB_SCENARIO].final
    for tm in TAU_MODELS:
        on_time = all(
            abs(rj[(tm, ds)]["phase_end"] - T_fin) <= DT + 1e-9 and not rj[(tm, ds)]["deadline_missed"]
            for ds in DS_REJECT
        )
        claims.append(
            dict(
                claim=f"phase error of {DS_REJECT[1]:g} injected mid-run: deadline still met, tau {tm}",
                paper="(not claimed)",
                holds=bool(on_time),
                tolerance="phase ends within one step (0.01 s) of the deadline for both signs, no missed deadline",
                measured=", ".join(
                    f"ds {ds:+g}: phase ends {rj[(tm, ds)]['phase_end']:.2f} s"
                    f"{' (missed)' if rj[(tm, ds)]['deadline_missed'] else ''}"
                    for ds in DS_REJECT
                )
                + f" (deadline {T_fin:g} s)",
            )
        )
    k_act = lim.k_eff[lim.active]
    claims.append(
        dict(
            claim="loop model describes the UR5 while torque / velocity limits are active "
            "(effective gain within the free ticks' 5-95 % band)",
            paper="-",
            holds=bool(np.all((k_act >= lim.k_eff_free[0]) & (k_act <= lim.k_eff_free[1]))),
            tolerance="every active tick's gain in the free ticks' 5-95 % band",
            measured=f"effective gain {lim.k_eff_active_median:.2f} (median), {lim.k_eff_active_min:.3f} (min) "
            f"over {lim.n_active} ticks; free ticks {lim.k_eff_free[0]:.2f}..{lim.k_eff_free[1]:.2f}",
        )
    )
    k_rel = int(np.searchsorted(log.t, lim.t_release - 1e-9))
    err_rel = float(lim.err_sim[k_rel])
    claims.append(
        dict(
            claim="loop model describes the recovery once every limit has released (within 10 % of the "
            "error at release)",
            paper="-",
            holds=bool(lim.err_restart_diff_max < 0.1 * err_rel),
            tolerance="max difference < 10 % of the error at release",
            measured=f"restarted model within {1000 * lim.err_restart_diff_max:.2f} mm of the robot's error "
            f"({1000 * err_rel:.0f} mm at release, peak {1000 * lim.err_sim_active:.0f} mm)",
        )
    )
    s0 = srv[0]["loop"]
    claims.append(
        dict(
            claim="paper's 60 Hz outer PI on a position servo (T_s = 20 ms) at the torque loop's crossover: "
            ">= 45 deg phase margin (the gain files' criterion)",
            paper="(not analysed)",
            holds=bool(s0.stable and s0.phase_margin_deg >= 45.0),
            tolerance="stable and phase margin >= 45 deg",
            measured=f"GM {s0.gain_margin:.2f}, PM {s0.phase_margin_deg:.1f} deg vs torque-level "
            f"GM {tq.gain_margin:.2f}, PM {tq.phase_margin_deg:.1f} deg",
        )
    )

    md = [
        "### 4. Contraction measured on the real step",
        "",
        f"Pairs of `Execution.step` runs: the section IV-A polynomial DMP under {PERTURB_SCENARIO} (T_hat 2 -> 3 s at 1 s) "
        f"run to t = {PERTURB_AT} s, then copied, one copy displaced through `analysis.stability.perturb_execution` "
        f"(position {DX} m, velocity v = tau xdot {DV} m, or phase {DS:+g}), both stepped with the same deadline and goal "
        f"(at rest, or moving at {GOAL_SPEED} m/s). Distance |z_a - z_b| in the paper's P, z = [x - x_g, "
        "tau (xdot - xdot_g)]; the **predicted** rate is the same least-squares estimator applied to the distance (20) "
        "predicts from the same states (each member with its own recorded tau, the same held goal), over the window "
        "where the forcing inputs cancel (same phase, or s <= 1e-3) until the prediction has fallen 1e6-fold; the "
        "**certificate** is 1/(2 tau lambda_max(P)), what P A + A^T P = -I/tau guarantees. `contracting`: measured >= "
        'certificate; `agrees`: within 5 % of predicted. tau model `held` = `tau_update="on_change"` (default), '
        '`feedback` = `"every_step"`.',
        "",
        "| case | tau model | predicted (1/s) | measured (1/s) | certificate (1/s) | contracting | agrees | window (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        md.append(
            f"| {r['case']} | {r['tau_model']} | {_f(r['predicted_rate'], 4)} | {_f(r['measured_rate'], 4)} | "
            f"{_f(r['certificate_rate'], 3)} | {_yes(r['contracting'])} | {_yes(r['agrees'])} | "
            f"{r['t_start']:.2f}-{r['t_stop']:.2f} |"
        )
    md += [
        "",
        "Findings:",
        "",
        "* Displaced in position or velocity, the pair shares its phase and the real step contracts at exactly (20)'s "
        "rate under both tau models, from the moment of the displacement on (the forcing term cancels: (20) holds "
        "for the *difference* at any s, not only at s = 0), for a goal at rest or moving at constant speed.",
        "* Displaced in phase, the pair contracts once both phases are ~0; with tau fed back the two members keep "
        "different tau (tau_b = tau_a s_a^2/s_b^2) and the prediction with each member's tau still matches.",
        f"* Printed (21) (tau = 2 s after the change): when the members share tau the goal input cancels and the pair "
        f"contracts like the consistent one; when their tau differ (phase displaced, tau fed back) each settles at its "
        f"own lag D (tau - 1) c / K and the distance stops shrinking ({pr['measured_rate']:+.3g} 1/s): the check fails. "
        "A pair test sees the printed reading's defect only through different tau; the V test of part 2 sees it directly.",
        "* Test doubles of the step (`analysis.stability.LinearStep`): the exact step passes; a step with the damping "
        "sign flipped grows (measured < 0); explicit Euler at dt/tau = 0.01 contracts, but "
        f"{100 * (eu['measured_rate'] / eu['predicted_rate'] - 1):+.0f} % off (20)'s rate (fails `agrees`), at "
        "dt/tau = 0.1 it diverges. The rows come from the same function the real cases use.",
        "",
        "### 5. Both tau models of the polynomial law",
        "",
        "Held (default, as section III-B states: tau from (16) only when T_hat changes): between changes "
        "tau ds/dt = -1/(alpha s) with tau constant, d(sdot)/ds = +1/(alpha tau s^2) > 0: two phases keep s_a^2 - s_b^2 "
        'and drift apart. Fed back (`tau_update="every_step"`): tau = 2 (T_hat - t)/(alpha s^2) at every step gives '
        "ds/dt = -s/(2 (T_hat - t)): contracting at 1/(2 (T_hat - t)), two phases keep their ratio and both end at T_hat. "
        "Unperturbed, the two give the same tau to round-off (every existing figure is unchanged).",
        "",
        "| tau model | phase distance rate, measured (1/s) | model (1/s) | window (s) |",
        "|---|---|---|---|",
    ]
    for tm in TAU_MODELS:
        r = ph[tm]
        md.append(
            f"| {tm} | {r['measured_rate']:+.4f} | {r['predicted_rate']:+.4f} | {r['t_start']:.2f}-{r['t_stop']:.2f} |"
        )
    md += [
        "",
        f"Phase-disturbance rejection: phase error ds injected at t = {PERTURB_AT} s ({PERTURB_SCENARIO}, deadline "
        f"{T_fin:g} s, goal at rest); 'phase ends' = first sample with s <= delta:",
        "",
        "| tau model | ds | phase ends (s) | position converged (s) | deadline missed | tau after (s) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rej:
        md.append(
            f"| {r['tau_model']} | {r['ds']:+g} | {r['phase_end']:.2f} | "
            f"{_f(r['final_time'] if r['final_time'] is not None else float('nan'), 4)} | "
            f"{'yes' if r['deadline_missed'] else 'no'} | {r['tau_after']:.3f} |"
        )
    md += [
        "",
        f"Cost per `Execution.step` (3-D demonstration, 100 kernels, constant deadline, {cost['held']['reps']} "
        "steps each, timed interleaved): "
        + ", ".join(f"{k} median {v['median_us']:.2f} µs (p99 {v['p99_us']:.1f} µs)" for k, v in cost.items())
        + ". Feeding (16) back recomputes tau at every step; tau then changes by round-off, which also re-evaluates "
        "the exact discretisation of the transformation system, the main part of the extra cost.",
        "",
        "Findings: with tau held, a phase error is never corrected: a phase ahead ends early, a phase behind reaches "
        "T_hat above delta, where the law's missed-deadline branch collapses tau (to finish within one step, flagged "
        "`deadline_missed`, a jump in the reference). With tau fed back the phase ends at T_hat for either sign, and the "
        "whole system (phase, then e, w) is contracting.",
        "",
        "### 6. The tracking loop under active limits, and the paper's position-servo loop",
        "",
        f"Stress run (T_hat 40 -> 3 s at 15 s) at {STRESS_RATE_HZ:g} Hz against the linear loop model (per axis, ZOH "
        "double integrator, no delay as the simulator applies each torque within its tick), "
        "`analysis.loop_limits.compare_under_limits`. a* rebuilt with the shipped PID from the log; achieved task "
        "acceleration from J(q) v; effective gain k = a . a* / |a*|^2 per tick.",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| ticks at a torque / velocity limit | {lim.n_active} ({lim.t_active[0]:.3f}-{lim.t_active[1]:.3f} s) |",
        f"| effective gain k while limited: median / min | {lim.k_eff_active_median:.3f} / {lim.k_eff_active_min:.4f} |",
        f"| k on free ticks with |a*| >= 1 m/s^2 (5-95 %) | {lim.k_eff_free[0]:.3f}-{lim.k_eff_free[1]:.3f} |",
        f"| lower gain margin of the linear loop | {lim.gain_margin_lower:.4f} |",
        f"| bandwidth of T_fb: nominal / with k = median / with k = min | {lim.bandwidth_nominal:.1f} / "
        f"{lim.bandwidth_effective:.1f} / {_f(lim.bandwidth_effective_min)} rad/s |",
        f"| peak tracking error while limited: UR5 / linear model | {1000 * lim.err_sim_active:.1f} / "
        f"{1000 * lim.err_model_active:.1f} mm |",
        f"| peak error of the linear model afterwards (its integral winds up without clamp) | "
        f"{1000 * np.nanmax(lim.err_model[log.t > lim.t_active[1]]):.1f} mm |",
        f"| limits and integral clamp released at | {lim.t_release:.3f} s |",
        f"| error 0.4-0.6 s later: UR5 / Ki I(release) / Kp | {1000 * lim.err_plateau:.2f} / "
        f"{1000 * lim.plateau_predicted:.2f} mm |",
        f"| model restarted at release from the measured state: max deviation | {1000 * lim.err_restart_diff_max:.2f} mm |",
        f"| tail decay rate: UR5 / restarted model / slowest pole | {lim.tail_rate_measured:.3f} / "
        f"{lim.tail_rate_model:.3f} / {lim.tail_rate_pole:.3f} 1/s |",
        "",
        "Where the linear margins stop describing the robot: while any torque or velocity limit is active (here "
        f"{lim.n_active} ticks), the loop gain drops to k = {lim.k_eff_active_min:.3f}..1, down to the linear loop's lower gain "
        f"margin ({lim.gain_margin_lower:.4f}, the integrator makes it conditionally stable); the model, which cannot "
        f"saturate, follows the reference's {np.max(np.linalg.norm(log.ref_xd, axis=1)):.1f} m/s burst and overshoots far "
        "more than the UR5 does, and its integral winds "
        "up without bound where the controller's stops at its clamp. Once every limit and the clamp have released, the "
        "linear model restarted from the measured state (integral included) describes the recovery to within "
        f"{1000 * lim.err_restart_diff_max:.1f} mm: the wound-up integral (clamped at I_lim per axis) leaves ~Ki |I| / Kp of error that decays with "
        "the integrator's slow pole. Margins, bandwidths and step metrics of part `loop` hold for the robot only between "
        "limit episodes.",
        "",
        f"The paper's UR5 loop on paper: {SERVO_RATE_HZ:g} Hz outer PI on the joint position servo, servo = first-order "
        f"lag (T_s = {1000 * SERVO_T:g} ms stated, not measured), one tick of delay, ZOH "
        "(`analysis.loop_limits.servo_loop`); PI zero on the servo pole (Kp = Ki T_s), Ki by bisection. The torque-level "
        "loop of this project at the same rate (gains of `controllers/tsid_60hz.toml`, one period of delay) beside it:",
        "",
        "| loop | T_s (ms) | Kp | Ki | gain margin | phase margin (deg) | crossover (rad/s) | bandwidth (rad/s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in srv_all:
        md.append(
            f"| {r['variant']} | {_f(1000 * r['T_servo'], 3)} | {r['Kp']:.4g} | {r['Ki']:.4g} | {_f(r['gm'])} | "
            f"{r['pm']:.1f} | {r['wc']:.1f} | {r['bw']:.1f} |"
        )
    md += [
        "",
        "Findings: the position servo turns the plant into a lag with unit DC gain, so the outer loop needs "
        "integral action (a proportional outer gain alone has no crossover below 1); with the PI zero on the servo "
        f"pole the loop is an integrator plus delay. At the torque loop's crossover it keeps {s0.phase_margin_deg:.0f} deg "
        f"(torque level: {tq.phase_margin_deg:.0f} deg, the double integrator costs 90 deg more) and a similar gain margin "
        f"({s0.gain_margin:.2f} vs {tq.gain_margin:.2f}): both are limited by the one tick of delay. Designed for 45 deg it "
        f"crosses at {srv[1]['loop'].w_gain_cross:.0f} rad/s with a gain margin of only {srv[1]['loop'].gain_margin:.2f}. "
        "A servo slower than assumed costs phase margin, a faster one gain margin (the PI zero no longer cancels "
        "the servo pole). Read with the hold's own sample as the paper's only tick of delay (no computation "
        f"delay on top), the first design keeps a gain margin of {_f(srv[2]['loop'].gain_margin)} (the phase "
        f"reaches -180 deg only at the Nyquist frequency) and {srv[2]['loop'].phase_margin_deg:.0f} deg.",
        "",
        "![contraction, tau models, stress run](stability/fig_contraction.png)",
        "",
    ]
    return md, files, claims
