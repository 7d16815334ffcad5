"""The stability study's report text and claims for parts 1-3 (the printed P, the claims of III-C on real
rollouts, the moving goal (21) and its goal-speed assumption)."""

from __future__ import annotations

import math

import numpy as np

from ...analysis.stability import paper_P
from ..paper_setup import BASE, DT, MU, demo
from .parameters import K_SIM, NAME, S_EPS, damping
from .rollouts import Checks, target_path


def _f(x, nd=3):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if isinstance(x, float) and math.isinf(x):
        return "∞"
    return f"{x:.{nd}g}"


def _yes(h):
    return "yes" if h else "**no**"


def report_checks(ch: Checks) -> tuple[list[str], list[dict]]:
    """Markdown lines and claims of parts 1-3."""
    seeds, lyap, checks, limits, speed_runs = ch.seeds, ch.lyap, ch.checks, ch.limits, ch.speed_runs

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
    return md, claims
