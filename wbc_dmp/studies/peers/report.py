"""The peers study's report text: the summary and winners tables per task family, the closed loop, the
variants tried, how each method is used (:data:`CHOICES`), the line naming the peers not installed, and the claims."""

from __future__ import annotations

import math

import numpy as np

from ..paper_setup import DT, fmt
from .methods import METHODS, missing_line
from .metrics import _variant_name, arrival_score
from .tasks import QUICK_CL_S, QUICK_E3_S


def family_of(task_name: str) -> str:
    if task_name.startswith("fig5-"):
        return task_name.rsplit("-t", 1)[0]
    if task_name.startswith("S-"):
        return "S-" + task_name.split("-", 2)[2]
    return task_name


def summarise(rows) -> list[dict]:
    """Per (method, task family): arrival (mean |error|, worst, arrived/total), shape, peaks, cost."""
    fams = []
    for r in rows:
        f = family_of(r["task"])
        if f not in fams:
            fams.append(f)
    out = []
    for f in fams:
        for name in METHODS:
            rr = [r for r in rows if r["method"] == name and family_of(r["task"]) == f]
            if not rr:
                continue
            if any(r["converged"] == "unsupported" for r in rr):
                out.append(dict(method=name, family=f, unsupported=rr[0]["note"]))
                continue
            arr = [r["arrival_error_s"] for r in rr if r["converged"]]

            def mx(k, rr=rr):
                v = [r[k] for r in rr if isinstance(r.get(k), float) and math.isfinite(r[k])]
                return max(v) if v else math.nan

            def mean(k, rr=rr):
                v = [r[k] for r in rr if isinstance(r.get(k), float) and math.isfinite(r[k])]
                return float(np.mean(v)) if v else math.nan

            pool = np.concatenate([r["_step_us"] for r in rr])
            out.append(
                dict(
                    method=name,
                    family=f,
                    n=len(rr),
                    arrived=len(arr),
                    arr_mean=float(np.mean(np.abs(arr))) if arr else math.nan,
                    arr_min=min(arr) if arr else math.nan,
                    arr_max=max(arr) if arr else math.nan,
                    err_T=mean("error_at_deadline_mm"),
                    shape=mean("shape_error_mm"),
                    v=mx("max_speed"),
                    a=mx("max_acceleration"),
                    j=mx("max_jerk"),
                    med=float(np.median(pool)) if pool.size else math.nan,
                    p99=float(np.percentile(pool, 99)) if pool.size else math.nan,
                )
            )
    return out


def summary_table(rows) -> list[str]:
    lines = [
        "| task family | method | arrived | arrival error (s) | at T (mm) | shape (mm) | peak v / a / jerk | "
        "step median / p99 (µs, pooled) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in summarise(rows):
        if "unsupported" in s:
            lines.append(f"| {s['family']} | {s['method']} | unsupported: {s['unsupported']} | | | | | |")
            continue
        arr = (
            "—"
            if s["arrived"] == 0
            else (f"{s['arr_min']:+.2f}" if s["n"] == 1 else f"{s['arr_min']:+.2f} .. {s['arr_max']:+.2f}")
        )
        lines.append(
            f"| {s['family']} | {s['method']} | {s['arrived']}/{s['n']} | {arr} | {fmt(s['err_T'], 1)} | "
            f"{fmt(s['shape'], 1)} | {s['v']:.2f} / {s['a']:.1f} / {s['j']:.0f} | "
            f"{fmt(s['med'], 1)} / {fmt(s['p99'], 1)} |"
        )
    return lines


def winners_table(rows) -> list[str]:
    """Per task family: the method with the best value of each figure, and the value."""
    crit = [
        ("closest arrival (mean abs. error, s; none = 2 s)", "arr", min),
        ("closest at T (mm)", "err_T", min),
        ("best shape (mm)", "shape", min),
        ("lowest peak jerk (m/s³)", "j", min),
        ("cheapest step (median µs)", "med", min),
    ]
    summ = [x for x in summarise(rows) if "unsupported" not in x]
    for x in summ:
        rr = [r for r in rows if r["method"] == x["method"] and family_of(r["task"]) == x["family"]]
        x["arr"] = arrival_score(rr)
    lines = ["| task family | " + " | ".join(c[0] for c in crit) + " |", "|---" * (len(crit) + 1) + "|"]
    fams = list(dict.fromkeys(x["family"] for x in summ))
    for f in fams:
        cells = []
        for _, key, _pick in crit:
            cand = [x for x in summ if x["family"] == f and math.isfinite(x[key])]
            if not cand:
                cells.append("—")
                continue
            b = min(cand, key=lambda x: x[key])
            nd = 0 if key == "j" else (2 if key == "arr" else 1)
            cells.append(f"{b['method']} ({b[key]:.{nd}f})")
        lines.append(f"| {f} | " + " | ".join(cells) + " |")
    return lines


def report(
    rows, variant_rows, best, variants, cl, quick, missing: list[str] | None = None, e3_s=QUICK_E3_S, cl_s=QUICK_CL_S
) -> str:
    """The REPORT.md section (Markdown); ``missing``: the peers not installed (:func:`missing_line`); ``e3_s``,
    ``cl_s``: a quick run's horizons (s) of E-3 and of the closed loop."""
    lines = [
        "## peers: Ruckig, movement_primitives and pydmps on the same tasks",
        "",
        "Each method on the same tasks, demonstration, goal measurements and deadline profiles, stepped in "
        "lockstep (per-step cost measured interleaved). Arrival error: first time within the paper's "
        "`mu = 1 %` ball of the true target, minus the final deadline (range over the family's tasks; "
        "'arrived' counts tasks where it happened within 2 s after the deadline). 'At T': distance to the "
        "true target at the deadline (mean). Shape: mean distance of the executed path to the demonstration's "
        "path roto-dilated (8) onto start -> target(T) (mean over tasks). Peaks are the largest over the "
        "family (m/s, m/s², m/s³; units of the task: the S-k and Fig. 5 tasks move 1.4 m in 2 s, E-3 0.3 m in "
        "25-40 s). On E-3 the target moves by up to 0.3 m during the run, so its shape reference (the "
        "demonstration carried onto start -> target(T)) is one the goal estimate reaches only near the end: "
        "E-3's shape figures mix shape and goal-following. Step cost: median and p99 over every step of the "
        "family's tasks, all methods interleaved; on this shared 2-core host the p99 is mostly the host "
        "(a time slice lost inside a step), so compare p99s within one run only. Full rows: "
        "`peers/peers.csv`.",
        "",
        *([f"**{missing_line(missing)}**", ""] if missing else []),
        *summary_table(rows),
        "",
        "Who wins what, per family:",
        "",
        *winners_table(rows),
        "",
    ]
    lines += [
        "Closed loop, E-3 at 125 Hz (TSID + UR5 plant; the same loop for every method):",
        "",
        "| method | robot arrival error (s) | settle (s) | at T (mm) | max / mean tracking error (mm) | "
        "max torque / speed ratio | limit violations | QP fallbacks | note |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in cl.values():
        if "max_tracking_error_mm" not in r:
            lines.append(f"| {r['method']} | {r['note']} | | | | | | | |")
            continue
        lines.append(
            f"| {r['method']} | {fmt(r['robot_arrival_error_s'])} | {fmt(r['robot_settle_error_s'])} | "
            f"{fmt(r['robot_error_at_deadline_mm'], 1)} | {r['max_tracking_error_mm']:.2f} / "
            f"{r['mean_tracking_error_mm']:.2f} | {r['max_torque_ratio']:.2f} / {r['max_velocity_ratio']:.2f} | "
            f"{r['limit_violations']} | {r['qp_failures']} | {r['note']} |"
        )
    if quick:
        lines += [
            "",
            f"_Quick run: reduced grid; E-3 over its first {e3_s:g} s only, the closed loop over {cl_s:g} s._",
        ]
    lines += [
        "",
        "Variants of the peers tried (arrival score: mean |arrival error| over every task, 2 s where "
        "none; ties: lower shape error); the kept one is the one in the tables above:",
        "",
        "| method | variant | arrival score (s) | mean shape (mm) | arrived |",
        "|---|---|---|---|---|",
    ]
    for peer in variants:
        for opt in variants[peer]:
            vn = _variant_name(opt)
            rr = [r for r in variant_rows if r["method"] == peer and r["variant"] == vn]
            if not rr:
                continue
            mark = " **(kept)**" if best.get(peer) == opt else ""
            lines.append(
                f"| {peer} | {vn}{mark} | {arrival_score(rr):.3f} | "
                f"{np.mean([r['shape_error_mm'] for r in rr]):.1f} | "
                f"{sum(bool(r['converged']) for r in rr)}/{len(rr)} |"
            )
    lines += ["", CHOICES, "", "![paths](peers/paths.png)", ""]
    return "\n".join(lines)


CHOICES = """How each method is used (every choice that could be disputed):

- **wbc-dmp**: `Execution.step` with the goal position and velocity (eqs. 21-22; position only for a
  stationary target); polynomial = the default reading, exponential = the literal law (10)-(14). On E-3 the
  exponential DMP (not in the paper) uses K = 800, N = 100 and alpha = 4.
- **Ruckig** 0.19.4 (community): re-plans every cycle from its own last output to the target state
  (goal predicted at the deadline with the measured velocity, `g + v_g (T_hat - t)`; the measured velocity;
  zero acceleration, since no method gets a goal acceleration and a difference of the S-k target's velocity,
  redrawn every 10 ms, is noise of +-50 m/s²). `minimum_duration = T_hat - t`. Limits, the same on every axis:
  the demonstration's peak speed, acceleration and jerk norms scaled to the deadline ((T_d / T_hat)^k) and to
  the distance (|g - x0| / |g_d - x_d0|), or the same never below the demonstration's own peaks (time factor
  >= 1); the target velocity is clipped to 0.99 of the velocity limit; variants with the measured goal instead
  of the prediction, and with a zero target velocity. Without
  waypoints Ruckig knows nothing of the demonstrated shape (its path is the time-synchronised per-axis profile):
  the community version sends intermediate positions to Ruckig's cloud API, a network service. On a failed
  calculation (0.19.4 raised `RuckigError` "error in step 2 ... for t sync" on feasible states at its velocity
  limit) the adapter keeps following the last valid trajectory; the rows say how often.
- **movement_primitives** 0.9.1 `DMP` (rk4-cython, 100 weights per axis, alpha_y = 25, beta_y = 6.25): the only
  ways its API changes the execution time are assigning `execution_time_` (the forcing term is rebuilt with the
  same weights; the phase `exp(-alpha_z t / T)` of the running clock jumps) or restarting the phase
  (`configure(start_y, start_yd)` + `reset()` with the remaining time, at every change of T_hat, so every step
  of a ramp); the goal is set with `configure(goal_y=...)` every step; `DMP` takes no goal velocity, its
  `DMPWithFinalVelocity` (a quintic moving attractor, Euler at 1 ms) is given the measured one
  (`configure(goal_yd=...)`); `imitate(..., allow_final_velocity=...)` both ways (both demonstrations end in
  motion). It returns no acceleration: `xdd` is the backward difference of its velocity.
- **pydmps** 0.2 `DMPs_discrete` (100 basis functions, ay = 25, by = ay / 4; ax = 1 as shipped, or 4): runs on
  numpy 2 unchanged. Its time unit is one demonstration, so it is built with `dt = dt_control / T_d` and its
  outputs converted (`xd = dy / T_d`, `xdd = ddy tau / T_d²`; its `ddy` is per unit of its own time and
  tau). Its per-step `tau` is the remaining phase time over the remaining time, and the nominal `T_d / T_hat`
  once the phase or the deadline is over (variant: always the nominal), within [0.05, 20] (one explicit Euler
  step per call); `dmp.goal` is set every step.
- **Goal of the DMP peers**: with a moving target they get the measured goal or the same constant-velocity
  prediction as Ruckig; both were run and the better (by arrival) kept.
- **Metrics**: all from the references at the control rate, each trace starting from the start at rest; jerk
  is the backward difference of the acceleration, so every DMP's first step (its acceleration jumps from rest to
  the forcing term's) and every deadline step (the acceleration jumps again) show as Delta a / dt; Ruckig starts
  at zero acceleration with bounded jerk. The shape window runs from t = 0 to the later of the deadline and the
  arrival (to the horizon without arrival)."""


def claims(rows) -> list[dict]:
    """The study's claims, from the ``peers.csv`` rows."""
    by = {(r["method"], r["task"]): r for r in rows}
    claims = []
    found = [by.get(("ruckig", f"{k}-stationary")) for k in ("S-1", "S-3")]
    feasible = [r for r in found if r is not None and r.get("converged") is True]
    if feasible:
        worst = max(r["error_at_deadline_mm"] for r in feasible)
        claims.append(
            dict(
                claim="Ruckig reaches a stationary goal exactly at T when its limits allow (S-1, S-3)",
                paper="-",
                measured=f"worst distance at T {worst:.4f} mm",
                holds=worst < 0.1,
                tolerance="worst distance at T < 0.1 mm",
            )
        )
    cuts = [r for r in rows if r["task"].startswith("fig5-2to1")]
    poly = [r for r in cuts if r["method"] == "wbc-dmp-polynomial"]
    rk = [r for r in cuts if r["method"] == "ruckig"]
    if poly and rk and all(r.get("converged") in (True, False) for r in poly + rk):
        worst_p = max(abs(r["arrival_error_s"]) if r["converged"] else math.inf for r in poly)
        worst_r = max(r["arrival_error_s"] if r["converged"] else math.inf for r in rk)
        claims.append(
            dict(
                claim="2 -> 1 s cuts: the polynomial DMP meets every one; Ruckig with deadline-scaled "
                "limits is late on the later ones",
                paper="-",
                measured=f"worst {worst_p:+.2f} s vs Ruckig {worst_r:+.2f} s",
                holds=worst_p <= DT + 1e-9 and worst_r > DT,
                tolerance="polynomial's worst |error| <= one step (0.01 s) and Ruckig's worst > 0.01 s",
            )
        )
    jerk: dict[str, dict[str, list[float]]] = {}
    for r in rows:
        if isinstance(r.get("max_jerk"), float) and math.isfinite(r["max_jerk"]):
            f = family_of(r["task"])
            jerk.setdefault(f, {}).setdefault(r["method"], []).append(r["max_jerk"])
    lower = [
        f
        for f, by_m in jerk.items()
        if "ruckig" in by_m and max(by_m["ruckig"]) < min(min(v) for m, v in by_m.items() if m != "ruckig")
    ]
    if jerk and all("ruckig" in by_m for by_m in jerk.values()):
        claims.append(
            dict(
                claim="Ruckig's peak jerk is below every DMP's, in every task family",
                paper="-",
                measured=f"{len(lower)} of {len(jerk)} families",
                holds=len(lower) == len(jerk),
                tolerance="Ruckig's highest peak below every other method's lowest, in every family",
            )
        )
    shape = {}
    for name in ("wbc-dmp-polynomial", "ruckig"):
        v = [r["shape_error_mm"] for r in rows if r["method"] == name and isinstance(r.get("shape_error_mm"), float)]
        shape[name] = float(np.mean(v)) if v else math.nan
    if all(math.isfinite(v) for v in shape.values()):
        claims.append(
            dict(
                claim="the DMP keeps the demonstrated shape better than Ruckig (mean over tasks)",
                paper="-",
                measured=f"{shape['wbc-dmp-polynomial']:.1f} mm vs {shape['ruckig']:.1f} mm",
                holds=shape["wbc-dmp-polynomial"] < shape["ruckig"],
                tolerance="the DMP's mean shape error below Ruckig's",
            )
        )
    return claims
