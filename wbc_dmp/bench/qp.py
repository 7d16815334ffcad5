"""Per-tick cost of the UR5 controller, stage by stage, against a qpsolvers baseline.

Usage::

    python benchmarks/bench_qp.py [--ticks 12000] [--seed 0] [--passes 3] [--json FILE]

1. Closes the loop (TsidController at the shipped ``controllers/tsid.toml`` rate, Plant at
   1 kHz) on a chain of minimum-jerk Cartesian segments between random targets around the home
   pose, a few of them aggressive enough to make the torque / velocity bounds bind, and records
   every tick's state, reference and QP.
2. Replays the recorded ticks through each stage separately, timing every call with
   ``perf_counter_ns`` (garbage collector off; best of ``--passes`` passes, i.e. the pass
   with the lowest median, to reject passes slowed down by neighbours on a shared machine):

   ``limits``      joint acceleration bounds (JointAccelerationBounds.compute_stacked, the numpy path)
   ``kinematics``  computeAllTerms (FK, J, M, h) + frame Jacobian + J̇q̇ + frame placement
   ``qp``          proxsuite dense QP update + warm-started solve (built once)
   ``decode``      τ = M q̈ + h, finiteness check, clip (numpy)
   ``controller``  the whole TsidController.compute (limits + kinematics + PID + QP data + QP + decode),
                   with the compiled per-tick arithmetic when it is built
   ``controller, numpy glue``  the same with ``accelerated=False``
   ``aba``         one Plant physics step (pinocchio.aba + semi-implicit Euler + limit check),
                   timed in the closed-loop run
   ``closed-loop tick``  controller + the plant steps of one control period, in the closed loop
   ``baseline``    qpsolvers.solve_qp(..., solver="proxqp") on the same QPs (rebuilds every call)

and prints median / p99 per stage, the ratio baseline / ``qp``, and the largest difference
between the two solvers' q̈.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import sys
import time

import numpy as np
import pinocchio as pin
import proxsuite
import qpsolvers

from wbc_dmp.control import STAGES, TickStatus, TsidController
from wbc_dmp.control.tsid import ACCELERATED
from wbc_dmp.robot import Plant, load_ur5

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
TARGET_US = 35.0


def min_jerk(t, T):
    """Minimum-jerk blend s(t), s'(t), s''(t) on [0, T] (clamped outside)."""
    if t >= T:
        return 1.0, 0.0, 0.0
    s = t / T
    return (
        10 * s**3 - 15 * s**4 + 6 * s**5,
        (30 * s**2 - 60 * s**3 + 30 * s**4) / T,
        (60 * s - 180 * s**2 + 120 * s**3) / T**2,
    )


def reference_chain(x0, n_ticks, dt, rng):
    """Tool references (n_ticks, 3) x3: min-jerk segments between random targets."""
    X = np.empty((n_ticks, 3))
    Xd = np.empty((n_ticks, 3))
    Xdd = np.empty((n_ticks, 3))
    k = 0
    a = x0.copy()
    seg = 0
    while k < n_ticks:
        b = x0 + rng.uniform([-0.25, -0.25, -0.2], [0.15, 0.25, 0.2])
        aggressive = seg % 5 == 4
        T = rng.uniform(0.25, 0.35) if aggressive else rng.uniform(0.6, 1.4)
        hold = rng.uniform(0.1, 0.3)
        m = int(round((T + hold) / dt))
        for i in range(m):
            if k >= n_ticks:
                break
            s, sd, sdd = min_jerk(i * dt, T)
            X[k] = a + s * (b - a)
            Xd[k] = sd * (b - a)
            Xdd[k] = sdd * (b - a)
            k += 1
        a = b
        seg += 1
    return X, Xd, Xdd


def stats(ns):
    us = np.asarray(ns, dtype=float) / 1e3
    return float(np.median(us)), float(np.percentile(us, 99))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=12000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--passes", type=int, default=3, help="replay passes per stage (best kept)")
    ap.add_argument("--json", type=str, default=None)
    args = ap.parse_args(argv)
    if args.ticks < 10000:
        print(f"note: --ticks {args.ticks} < 10000", file=sys.stderr)

    robot = load_ur5()
    ctrl = TsidController(robot)
    dt = ctrl.dt
    plant = Plant(robot)
    rng = np.random.default_rng(args.seed)
    N = args.ticks
    X, Xd, Xdd = reference_chain(robot.tool_position(robot.q0), N, dt, rng)

    # ---- 1. closed loop, recording states, problems and plant step times
    Q = np.empty((N, 6))
    V = np.empty((N, 6))
    problems = []
    status = np.empty(N, dtype=int)
    qdd_ours = np.empty((N, 6))
    aba_ns = []
    tick_ns = []
    ctrl.reset(plant.q)
    tau = np.zeros(6)
    gc.disable()
    for k in range(N):
        t_tick = time.perf_counter_ns()
        q, v = plant.q, plant.v
        ctrl.compute(q, v, X[k], Xd[k], Xdd[k], dt, out=tau)
        plant.set_torque(tau)
        t_next = (k + 1) * dt
        while plant.t < t_next - 1e-9:
            t0 = time.perf_counter_ns()
            plant.step()
            aba_ns.append(time.perf_counter_ns() - t0)
        tick_ns.append(time.perf_counter_ns() - t_tick)
        Q[k], V[k] = q, v
        status[k] = int(ctrl.status)
        qdd_ours[k] = ctrl.qdd
    gc.enable()
    rec = plant.record

    # the recorded QPs (rebuilt from the recorded states with a fresh controller: same sequence)
    c2 = TsidController(robot)
    c2.reset(Q[0])
    for k in range(N):
        problems.append(c2.build_problem(Q[k], V[k], X[k], Xd[k], Xdd[k], dt).copy())
        c2.solve()

    res = {}
    R = args.passes
    model, data, fid = robot.model, robot.create_data(), robot.tool_frame_id
    tmax = np.array(robot.limits.tau_max)
    ntmax = -tmax
    tau_buf = np.empty(6)

    def p_limits():
        b = ctrl.bounds
        z = np.ones(13)
        ns = []
        for k in range(N):
            z[:6] = Q[k]
            z[6:12] = V[k]
            t0 = time.perf_counter_ns()
            b.compute_stacked(z)
            ns.append(time.perf_counter_ns() - t0)
        return ns

    def p_kinematics():
        ns = []
        for k in range(N):
            q, v = Q[k], V[k]
            t0 = time.perf_counter_ns()
            pin.computeAllTerms(model, data, q, v)
            pin.getFrameJacobian(model, data, fid, LWA)
            _ = pin.getFrameClassicalAcceleration(model, data, fid, LWA).vector
            pin.updateFramePlacement(model, data, fid)
            ns.append(time.perf_counter_ns() - t0)
        return ns

    qdd_qp = np.empty((N, 6))
    s_ctrl = ctrl._qp.settings
    bad = [0]

    def p_qp():
        # one QP object, settings as the controller's, warm-started through the sequence
        qp = proxsuite.proxqp.dense.QP(6, 0, 6, box_constraints=True)
        for name in (
            "eps_abs",
            "eps_rel",
            "check_duality_gap",
            "eps_duality_gap_abs",
            "eps_duality_gap_rel",
            "max_iter",
            "verbose",
            "compute_timings",
        ):
            setattr(qp.settings, name, getattr(s_ctrl, name))
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        p = problems[0]
        qp.init(H=p.H, g=p.g, C=p.C, l=p.l, u=p.u, l_box=p.l_box, u_box=p.u_box)
        qp.solve()
        qdd_qp[0] = qp.results.x
        ns = []
        bad[0] = 0
        for k in range(1, N):
            p = problems[k]
            t0 = time.perf_counter_ns()
            qp.update(H=p.H, g=p.g, C=p.C, l=p.l, u=p.u, l_box=p.l_box, u_box=p.u_box)
            qp.solve()
            ns.append(time.perf_counter_ns() - t0)
            bad[0] += qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
            qdd_qp[k] = qp.results.x
        return ns

    def p_decode():
        ns = []
        for k in range(N):
            p = problems[k]
            M, h, x = p.M, p.h, qdd_qp[k]
            t0 = time.perf_counter_ns()
            M.dot(x, out=tau_buf)
            np.add(tau_buf, h, out=tau_buf)
            math.isfinite(tau_buf.dot(tau_buf))
            np.minimum(tau_buf, tmax, out=tau_buf)
            np.maximum(tau_buf, ntmax, out=tau_buf)
            ns.append(time.perf_counter_ns() - t0)
        return ns

    def p_controller(accelerated=None):
        # the whole TsidController.compute, replayed on the recorded states (same sequence)
        c3 = TsidController(robot, accelerated=accelerated)
        c3.reset(Q[0])
        ns = []
        for k in range(N):
            q, v = Q[k], V[k]
            t0 = time.perf_counter_ns()
            c3.compute(q, v, X[k], Xd[k], Xdd[k], dt, out=tau_buf)
            ns.append(time.perf_counter_ns() - t0)
        return ns

    dq = [0.0]

    def p_baseline():
        # qpsolvers' proxqp wrapper on the same problems, same tolerances (it rebuilds everything)
        ns = []
        dq[0] = 0.0
        for k in range(N):
            kw = problems[k].qpsolvers_kwargs()
            t0 = time.perf_counter_ns()
            x = qpsolvers.solve_qp(**kw, solver="proxqp", eps_abs=s_ctrl.eps_abs, eps_rel=0.0)
            ns.append(time.perf_counter_ns() - t0)
            if x is not None:
                dq[0] = max(dq[0], float(np.max(np.abs(x - qdd_qp[k]))))
        return ns

    def best(fn):
        """Best of R passes (lowest median): rejects passes slowed down by neighbours on a shared VM."""
        runs = []
        for _ in range(R):
            gc.disable()
            try:
                runs.append(stats(fn()))
            finally:
                gc.enable()
        return min(runs, key=lambda mp: mp[0])

    for name, fn in (
        ("limits", p_limits),
        ("kinematics", p_kinematics),
        ("qp", p_qp),
        ("decode", p_decode),
        ("controller", p_controller),
        ("controller, numpy glue", lambda: p_controller(False)),
        ("baseline", p_baseline),
    ):
        res[name] = best(fn)
    res["aba"] = stats(aba_ns)
    res["closed-loop tick"] = stats(tick_ns)
    dq_max = dq[0]

    # in-situ breakdown of the controller (profile=True adds ~0.5 µs)
    c4 = TsidController(robot, profile=True)
    c4.reset(Q[0])
    prof = np.empty((N, len(STAGES)))
    gc.disable()
    for k in range(N):
        c4.compute(Q[k], V[k], X[k], Xd[k], Xdd[k], dt, out=tau_buf)
        prof[k] = c4.stage_ns
    gc.enable()

    # ---- report
    cnt = np.bincount(status, minlength=len(TickStatus))
    active_box = sum(
        bool(
            np.any(
                np.isclose(qdd_qp[k], problems[k].l_box, atol=1e-6)
                | np.isclose(qdd_qp[k], problems[k].u_box, atol=1e-6)
            )
        )
        for k in range(N)
    )
    tq = np.array([p.M @ x + p.h for p, x in zip(problems, qdd_qp, strict=True)])
    active_tau = int(np.sum(np.any(np.abs(tq) > 0.999 * tmax, axis=1)))
    print(f"UR5 TSID benchmark: {N} ticks at {1 / dt:.0f} Hz control, plant {1 / plant.dt:.0f} Hz, seed {args.seed}")
    print(
        f"closed loop: status counts {dict((TickStatus(i).name, int(c)) for i, c in enumerate(cnt))}; "
        f"ticks with an active joint-acceleration bound {active_box}, with a torque at its limit {active_tau}; "
        f"plant limit violations: {'yes' if rec.any_violation else 'none'}; replay QP failures {bad[0]}"
    )
    print(
        f"per-stage replays: best of {R} passes over {N} ticks (gc off); aba and the closed-loop "
        f"tick from the closed-loop run itself"
    )
    print(f"{'stage':<24} {'median µs':>10} {'p99 µs':>10}")
    for name in (
        "limits",
        "kinematics",
        "qp",
        "decode",
        "controller",
        "controller, numpy glue",
        "aba",
        "closed-loop tick",
        "baseline",
    ):
        m, p99 = res[name]
        print(f"{name:<24} {m:10.2f} {p99:10.2f}")
    med = np.median(prof, axis=0) / 1e3
    print(
        "in-situ breakdown of compute() (median µs, profile=True): "
        + ", ".join(f"{s} {m:.1f}" for s, m in zip(STAGES, med, strict=False))
        + f"; sum {med.sum():.1f}"
    )
    ratio = res["baseline"][0] / res["qp"][0]
    print(
        f"baseline / qp (median): {ratio:.1f}x; baseline / whole controller: "
        f"{res['baseline'][0] / res['controller'][0]:.2f}x; numpy glue / compiled glue (controller): "
        f"{res['controller, numpy glue'][0] / res['controller'][0]:.2f}x (compiled glue "
        f"{'built' if ACCELERATED else 'NOT built: both rows are the numpy path'})"
    )
    print(f"max |q̈ ours − q̈ qpsolvers| = {dq_max:.2e} rad/s²")
    ok = res["controller"][0] <= TARGET_US
    print(f"controller median {res['controller'][0]:.1f} µs vs target {TARGET_US:.0f} µs: {'met' if ok else 'NOT met'}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                dict(
                    ticks=N,
                    stages_us={k: dict(median=v[0], p99=v[1]) for k, v in res.items()},
                    ratio_baseline_over_qp=ratio,
                    max_qdd_diff=dq_max,
                    status_counts=cnt.tolist(),
                ),
                fh,
                indent=2,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
