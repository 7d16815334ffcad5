"""The stability study (section III-C) on real DMP rollouts: its files, its claims, and its checkers."""

from __future__ import annotations

import csv
import math
from dataclasses import replace

import numpy as np
import pytest

from wbc_dmp.analysis.stability import (
    check_contraction,
    check_lyapunov_decay,
    check_phase,
    check_tau,
    check_trajectory,
    paper_P,
)
from wbc_dmp.cli import available_studies, run_studies
from wbc_dmp.sim.scenarios import paper_scenarios
from wbc_dmp.studies import stability as st
from wbc_dmp.studies.paper_setup import DT

STATIONARY_CLAIMS = (
    "s_monotone",
    "tau_positive_bounded",
    "contraction_once_s0",
    "V_decay_once_s0",
    "incremental_V_decay",
)


def read_csv(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    results, report = run_studies(["stability"], out, quick=True, progress=False)
    return out, results[0], report


# ------------------------------------------------------------------ the study and its files
def test_study_is_listed_and_writes_its_files(study):
    out, res, report = study
    assert "stability" in available_studies()
    d = out / "stability"
    for name in ("fig_V.png", "fig_speed_limit.png"):
        assert (d / name).stat().st_size > 10_000
    rows = read_csv(d / "results.csv")
    assert list(rows[0]) == st.HEADER
    assert {r["part"] for r in rows} == {"trajectory", "speed-limit"}
    assert {r["scenario"] for r in rows if r["part"] == "trajectory"} == {"S-1", "S-2", "S-3", "S-4"}
    assert {r["target"] for r in rows if r["part"] == "trajectory"} == set(st.TARGETS)
    assert {r["system"] for r in rows} == {"exponential", "polynomial"}
    assert set(st.TRAJ_CLAIMS) == {r["claim"] for r in rows if r["part"] == "trajectory"}
    assert read_csv(d / "lyapunov.csv") and read_csv(d / "speed_limits.csv")
    assert all(p.exists() for p in res.files)
    assert res.report_md.startswith("## stability")
    text = report.read_text()
    assert "## stability" in text and "stability/fig_V.png" in text
    for c in res.claims:
        assert set(c) == {"claim", "paper", "measured", "holds", "tolerance"}  # tolerance: the test behind holds
        assert isinstance(c["holds"], bool)


# ------------------------------------------------------------------ part 1
@pytest.mark.parametrize("K", [1000.0, 800.0])
def test_lyapunov_residual_tiny_for_both_gains(K):
    rows = [r for r in st.lyapunov_table() if r["K"] == K]
    assert len(rows) == len(st.LYAP_TAUS)
    for r in rows:
        assert r["holds"], r["reason"]
        assert r["rel_residual"] < 1e-13
        assert r["rel_diff_lyap"] < 1e-13
        assert r["P_eig_min"] > 0
        # rate bound 1/(tau lambda_max(P)), far below the true 2 sqrt(K)/tau
        assert r["decay_rate_bound"] == pytest.approx(1.0 / (r["tau_s"] * r["P_eig_max"]))
        assert r["decay_rate_true"] == pytest.approx(2 * math.sqrt(K) / r["tau_s"], rel=1e-6)
        assert r["decay_rate_bound"] < r["decay_rate_true"] / 100
    np.testing.assert_allclose(
        [rows[0]["P11"], rows[0]["P12"], rows[0]["P22"]], paper_P(K, 2 * math.sqrt(K))[[0, 0, 1], [0, 1, 1]]
    )


def test_lyapunov_claim_holds(study):
    c = next(c for c in study[1].claims if c["claim"].startswith("printed P solves"))
    assert c["holds"]


# ------------------------------------------------------------------ part 2
def test_every_stationary_trajectory_passes(study):
    rows = [
        r
        for r in read_csv(study[0] / "stability" / "results.csv")
        if r["part"] == "trajectory" and r["target"] == "stationary"
    ]
    assert len(rows) == 8 * len(st.TRAJ_CLAIMS)
    for r in rows:
        if r["claim"] in STATIONARY_CLAIMS:
            assert r["holds"] == "True", r
        if r["claim"] == "contraction_once_s0":
            assert float(r["value"]) < -0.01  # max eigenvalue of sym(Theta J Theta^-1) [1/s]
        if r["claim"] in ("V_decay_once_s0", "incremental_V_decay"):
            assert float(r["value"]) < 1e-2  # V(end)/V(t0)
        if r["claim"] == "tau_positive_bounded":
            assert float(r["value"]) >= 0.5 - 1e-9  # tau_min [s]


@pytest.mark.parametrize("system", ["exponential", "polynomial"])
def test_stationary_checks_numerically(system):
    for sc in paper_scenarios().values():
        res = st.check_rollout(system, sc, "stationary", incremental=False)
        r = res["rollout"]
        K, D = res["K"], res["D"]
        rep = check_trajectory(r.t, r.s, r.tau, r.x, r.v, r.goal, K, D, s_eps=st.S_EPS)
        assert rep.holds, rep.reason
        # contraction rate in the paper's metric: -1/(2 tau lambda_max(P)) at the largest tau after t0
        lam = np.linalg.eigvalsh(paper_P(K, D)).max()
        tau_after = r.tau[rep.contraction.start_index :]
        assert rep.contraction.max_eig == pytest.approx(-1.0 / (2 * tau_after.max() * lam), rel=1e-9)
        assert np.all(np.diff(r.s) <= 1e-12) and r.s[-1] < st.S_EPS
        assert rep.decay.V_final_ratio < 1e-2


def test_polynomial_phase_not_contracting_above_delta(study):
    rows = [r for r in read_csv(study[0] / "stability" / "results.csv") if r["claim"] == "phase_contracting_in_s"]
    for r in rows:
        if r["system"] == "polynomial":
            assert r["holds"] == "False" and float(r["value"]) > 0
        else:
            assert r["holds"] == "True" and float(r["value"]) < 0
    c = next(c for c in study[1].claims if c["claim"].startswith("polynomial phase"))
    assert not c["holds"]


def test_moving_targets(study):
    """Paper's random-velocity target: V kicked every step (fails); constant speed: V decays; two starts contract."""
    rows = [r for r in read_csv(study[0] / "stability" / "results.csv") if r["part"] == "trajectory"]
    by = lambda tg, claim: [r["holds"] == "True" for r in rows if r["target"] == tg and r["claim"] == claim]
    assert not any(by("moving", "V_decay_once_s0"))
    assert all(by("moving-const", "V_decay_once_s0"))
    assert all(by("moving", "incremental_V_decay")) and len(by("moving", "incremental_V_decay")) == 8
    for tg in ("moving", "moving-const"):
        for claim in ("s_monotone", "tau_positive_bounded", "contraction_once_s0"):
            assert all(by(tg, claim))


def test_moving_const_floor_is_half_sample_of_goal_motion():
    sc = paper_scenarios()["S-3"]
    res = st.check_rollout("polynomial", sc, "moving-const", seed=0, incremental=False)
    c = np.linalg.norm(st.target_path("moving-const", 2, 0)[1][0])
    P11 = paper_P(1000.0, 2 * math.sqrt(1000.0))[0, 0]
    assert res["V_end"] == pytest.approx(P11 * (c * DT / 2) ** 2, rel=0.05)


# ------------------------------------------------------------------ part 3
def test_speed_limit_on_real_rollouts():
    """Printed (21), polynomial system, T_hat = 4 s -> tau = 2 s: c* = mu |g0 - x0| K / (D (tau - 1))."""
    K, D = 1000.0, 2 * math.sqrt(1000.0)
    mu_d = 0.01 * math.sqrt(2.0)
    lim = mu_d * K / (D * 1.0)
    assert lim == pytest.approx(math.sqrt(0.05))
    below = st.speed_rollout("polynomial", 4.0, 0.9 * lim)
    above = st.speed_rollout("polynomial", 4.0, 1.1 * lim)
    assert below["tau"] == pytest.approx(2.0, abs=1e-9)
    assert below["within"] and below["steady_error"] < mu_d
    assert not above["within"] and above["steady_error"] > mu_d
    for r in (below, above):
        assert r["limit_analytic"] == pytest.approx(lim, rel=1e-9)
        assert r["steady_error"] == pytest.approx(r["predicted_sampled"], rel=2e-3)
    # the consistent reading has no steady lag at the same speed (only the dt/2 sample-and-hold)
    cons = st.speed_rollout("polynomial", 4.0, 1.1 * lim, goal_feedback="scaled")
    assert cons["within"] and cons["steady_error"] == pytest.approx(1.1 * lim * DT / 2, rel=2e-3)


def test_speed_limit_table_and_claims(study):
    rows = st.speed_limit_table(taus=(0.5, 1.0, 2.0))
    r05, r1, r2 = rows
    assert r2["printed_analytic"] == pytest.approx(math.sqrt(0.05)) == r2["printed_simulated"]
    assert r1["printed_analytic"] == math.inf and r2["consistent_analytic"] == math.inf
    assert r05["printed_sampled"] > r05["printed_analytic"] and r2["printed_sampled"] < r2["printed_analytic"]
    assert r2["consistent_sampled"] == pytest.approx(0.01 * math.sqrt(2) / (DT / 2))
    claims = {c["claim"]: c for c in study[1].claims}
    assert not claims["printed (21), tau = 2 s: convergence within mu at the paper's goal speeds"]["holds"]
    assert any(
        k.startswith("printed (21): real rollouts on the side of the sampled") and v["holds"] for k, v in claims.items()
    )
    # quick grid: tau = 0.5 at 1.1 x the continuous limit stays within mu (the dt/2 delay): reported, not hidden
    c = next(v for k, v in claims.items() if "analytic limit" in k)
    assert not c["holds"] and "tau=0.50" in c["measured"]


# ------------------------------------------------------------------ checkers on violating real rollouts
@pytest.fixture(scope="module")
def real():
    sc = paper_scenarios()["S-1"]
    res = st.check_rollout("polynomial", sc, "stationary", incremental=False)
    return res["rollout"], res["K"], res["D"]


def test_negative_tau_in_real_rollout_is_reported(real):
    r, K, D = real
    k0 = int(np.argmax(r.s <= st.S_EPS))
    tau = r.tau.copy()
    tau[k0 + 20 :] *= -1.0
    bad = replace(r, tau=tau)
    tc = check_tau(bad.tau)
    assert not tc.holds and tc.first_violation == k0 + 20 and tc.tau_min < 0
    cc = check_contraction(bad.t, bad.s, bad.tau, K, D, s_eps=st.S_EPS)
    assert not cc.holds and cc.max_eig > 0
    dc = check_lyapunov_decay(bad.t, bad.s, bad.tau, bad.x, bad.v, bad.goal, K, D, s_eps=st.S_EPS)
    assert not dc.holds and "tau <= 0" in dc.reason
    # through the study's own path
    res = st.check_rollout(
        "polynomial",
        paper_scenarios()["S-1"],
        "stationary",
        incremental=False,
        rollout_override=lambda ro: replace(ro, tau=np.where(ro.s < 0.5, -ro.tau, ro.tau)),
    )
    for name in ("tau_positive_bounded", "contraction_once_s0", "V_decay_once_s0"):
        assert not res["claims"][name][0], name


def test_rising_phase_in_real_rollout_is_reported(real):
    r, K, D = real
    s = r.s.copy()
    s[150] = s[100]
    ph = check_phase(r.t, s)
    assert not ph.holds and ph.first_violation == 150 and "increases" in ph.reason
    assert check_phase(r.t, r.s).holds


def test_unstable_gains_on_real_rollout_are_reported(real):
    r, K, D = real
    for Kb, Db in ((-K, D), (K, -D)):
        cc = check_contraction(r.t, r.s, r.tau, Kb, Db, s_eps=st.S_EPS)
        assert not cc.holds and "not positive definite" in cc.reason
        dc = check_lyapunov_decay(r.t, r.s, r.tau, r.x, r.v, r.goal, Kb, Db, s_eps=st.S_EPS)
        assert not dc.holds and "not positive definite" in dc.reason


def test_growing_error_in_real_rollout_is_reported(real):
    """Manipulated arrays: the error after t0 grows like exp(+t) (what an unstable K would do)."""
    r, K, D = real
    k0 = int(np.argmax(r.s <= st.S_EPS))
    grow = np.ones_like(r.t)
    grow[k0:] = np.exp(r.t[k0:] - r.t[k0])
    e = r.x[k0] - r.goal[k0] + 1e-3  # a non-zero error at t0
    x = r.x.copy()
    x[k0:] = r.goal[k0:] + e * grow[k0:, None]
    dc = check_lyapunov_decay(r.t, r.s, r.tau, x, r.v, r.goal, K, D, s_eps=st.S_EPS)
    assert not dc.holds and "V increases" in dc.reason and dc.V_final_ratio > 1.0


def test_printed_goal_above_limit_fails_decay_on_real_rollout():
    """A printed-(21) rollout with the goal above the speed limit keeps a steady lag: V stays put."""
    r = st.speed_rollout("polynomial", 4.0, 0.3)
    ro = r["rollout"]
    m = st.fitted("polynomial", "printed")
    c = np.array([0.3, 0.3]) / math.sqrt(2.0)
    gd = np.tile(c, (len(ro.t), 1))
    dc = check_lyapunov_decay(
        ro.t, ro.s, ro.tau, ro.x, ro.v, ro.goal, m.config.K, m.config.damping, s_eps=st.S_EPS, goal_dot=gd
    )
    assert not dc.holds and "exponential bound" in dc.reason
    assert not r["within"]


# ------------------------------------------------------------------ parts 4-6: measured contraction, tau models, limits
def test_contraction_csv_and_verdicts(study):
    d = study[0] / "stability"
    for name in ("fig_contraction.png",):
        assert (d / name).stat().st_size > 10_000
    rows = read_csv(d / "contraction.csv")
    assert list(rows[0])[:5] == ["case", "tau_model", "predicted_rate", "measured_rate", "contracting"]
    assert {r["tau_model"] for r in rows} == {"held", "feedback"}
    by = {(r["case"], r["tau_model"]): r for r in rows}
    # the shipped readings: every displaced pair contracts at (20)'s rate under both tau models
    for case in ("position", "phase", "moving goal: position", "moving goal: phase"):
        for tm in ("held", "feedback"):
            r = by[(case, tm)]
            assert r["contracting"] == "True" and r["agrees"] == "True", r
            assert float(r["measured_rate"]) == pytest.approx(float(r["predicted_rate"]), rel=0.05)
            assert float(r["measured_rate"]) > 100 * float(r["certificate_rate"])
    # fails where it should
    assert by[("printed (21): phase", "feedback")]["contracting"] == "False"
    assert by[("test double: negative damping", "held")]["contracting"] == "False"
    assert by[("test double: explicit Euler, dt/tau = 0.01", "held")]["agrees"] == "False"
    assert by[("test double: explicit Euler, dt/tau = 0.1", "held")]["contracting"] == "False"
    assert by[("test double: exact step", "held")]["contracting"] == "True"
    # the phase above delta: expanding with tau held, contracting with tau fed back, both as modelled
    assert by[("phase above delta", "held")]["contracting"] == "False"
    assert by[("phase above delta", "feedback")]["contracting"] == "True"
    assert all(by[("phase above delta", tm)]["agrees"] == "True" for tm in ("held", "feedback"))


def test_phase_rejection_and_cost(study):
    d = study[0] / "stability"
    rej = read_csv(d / "phase_rejection.csv")
    for r in rej:
        late = float(r["phase_end"]) - float(r["deadline"])
        if r["tau_model"] == "feedback" or float(r["ds"]) == 0.0:
            assert abs(late) <= DT + 1e-9 and r["deadline_missed"] == "False", r
    held = {float(r["ds"]): r for r in rej if r["tau_model"] == "held"}
    assert float(held[-0.05]["phase_end"]) < 3.0 - 0.1  # runs ahead: ends early
    assert held[0.05]["deadline_missed"] == "True"  # behind: rescued only by the missed branch
    cost = {r["tau_model"]: r for r in read_csv(d / "step_cost.csv")}
    assert set(cost) == {"held", "feedback"} and all(float(r["median_us"]) > 0 for r in cost.values())


def test_loop_limits_and_servo_files(study):
    d = study[0] / "stability"
    lim = {r["quantity"]: float(r["value"]) for r in read_csv(d / "loop_limits.csv")}
    assert lim["n_active"] > 0 and lim["k_eff_active_min"] < lim["k_eff_free_p5"]
    assert lim["bandwidth_effective"] < lim["bandwidth_nominal"]
    srv = read_csv(d / "servo_loop.csv")
    assert srv[0]["variant"].startswith("torque-level")
    assert float(srv[0]["phase_margin_deg"]) == pytest.approx(46.9, abs=0.1)  # the loop study's 60 Hz figure
    assert float(srv[1]["w_crossover_rad_s"]) == pytest.approx(float(srv[0]["w_crossover_rad_s"]), rel=1e-3)
    assert all(r["stable"] == "True" for r in srv)
    claims = {c["claim"]: c for c in study[1].claims}
    assert claims["contraction measured on the real step (displaced pairs, both tau models) = (20)'s rate"]["holds"]
    assert not claims["polynomial phase contracting above delta, tau held"]["holds"]
    assert claims["polynomial phase contracting above delta, tau feedback"]["holds"]
    assert "### 4. Contraction measured on the real step" in study[1].report_md
