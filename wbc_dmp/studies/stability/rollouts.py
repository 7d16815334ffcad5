r"""Parts 1-3 of the stability study, computed: the printed P against ``control.lyap``, every claim of
III-C on real rollouts, and the moving goal (21) with its goal-speed limit (analytic and on real rollouts).
:func:`compute_checks` runs them all and returns a :class:`Checks`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from ...analysis.stability import (
    check_contraction,
    check_lyapunov,
    check_lyapunov_decay,
    check_phase,
    check_tau,
    goal_speed_limit,
    phase_jacobian,
    steady_state_tracking_error,
)
from ...dmp import Dmp
from ...sim.scenarios import paper_scenarios, random_velocity_target
from .._common import Progress
from ..paper_setup import BASE, DEFAULT_READING, DT, MU, READINGS, demo, dmp
from .parameters import (
    FACTORS,
    K_SIM,
    K_UR5,
    LIMIT_CASES_FULL,
    LIMIT_CASES_QUICK,
    LIMIT_TAUS,
    LIMIT_TAUS_QUICK,
    LYAP_TAUS,
    S_EPS,
    SYSTEMS,
    TARGETS,
    X0_SHIFT,
    damping,
)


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


@dataclass
class Checks:
    """The results of parts 1-3 (one dict per table row, as the functions above return them).

    Attributes
    ----------
    scen : dict
        The paper's scenarios S-1..S-4 (name -> deadline profile).
    seeds : list of int
        Seeds of each moving target.
    lyap : list of dict
        Part 1, :func:`lyapunov_table`.
    checks : list of dict
        Part 2, one :func:`check_rollout` per (system, scenario, target, seed).
    limits : list of dict
        Part 3, :func:`speed_limit_table`.
    speed_runs : list of dict
        Part 3, :func:`speed_limit_rollouts`.
    """

    scen: dict
    seeds: list
    lyap: list
    checks: list
    limits: list
    speed_runs: list


def compute_checks(quick: bool = False, progress: bool = True) -> Checks:
    """Parts 1-3: the Lyapunov table, the trajectory checks of every rollout and the speed limits."""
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
    return Checks(scen=scen, seeds=seeds, lyap=lyap, checks=checks, limits=limits, speed_runs=speed_runs)
