"""The stability study's CSV files: ``results.csv``, ``lyapunov.csv``, ``speed_limits.csv`` (parts 1-3) and
``contraction.csv``, ``phase_rejection.csv``, ``step_cost.csv``, ``loop_limits.csv``, ``servo_loop.csv`` (parts 4-6).
"""

from __future__ import annotations

from pathlib import Path

from .._common import write_csv
from .measured import Measured
from .parameters import CONTRACTION_HEADER, HEADER, TRAJ_CLAIMS
from .rollouts import Checks


def write_check_csvs(d: Path, ch: Checks) -> list[Path]:
    """Parts 1-3: one row per claim and rollout, the Lyapunov table and the speed limits."""
    lyap, checks, limits, speed_runs = ch.lyap, ch.checks, ch.limits, ch.speed_runs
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
    return files


def write_measured_csvs(d: Path, m: Measured) -> list[Path]:
    """Parts 4-6: the contraction pairs, phase rejection, step cost, loop under limits and servo loop."""
    rows, rej, cost, lim, srv_all = m.rows, m.rej, m.cost, m.lim, m.srv_all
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

    return files
