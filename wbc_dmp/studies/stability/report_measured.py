"""The stability study's report text and claims for parts 4-6 (contraction on the real step, both tau models,
the loop under active limits and the position-servo loop)."""

from __future__ import annotations

import numpy as np

from ...analysis.stability import TAU_MODELS
from ...sim.scenarios import paper_scenarios
from ..paper_setup import DT
from .measured import Measured
from .parameters import (
    DS,
    DS_REJECT,
    DV,
    DX,
    GOAL_SPEED,
    PERTURB_AT,
    PERTURB_SCENARIO,
    SERVO_RATE_HZ,
    SERVO_T,
    STRESS_RATE_HZ,
)
from .report_checks import _f, _yes


def report_measured(m: Measured) -> tuple[list[str], list[dict]]:
    """Markdown lines and claims of parts 4-6."""
    rows, rej, cost, lim, log, tq, srv, srv_all = m.rows, m.rej, m.cost, m.lim, m.log, m.tq, m.srv, m.srv_all
    by = {(r["case"], r["tau_model"]): r for r in rows}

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
    return md, claims
