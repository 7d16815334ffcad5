r"""Where the linear tracking-loop analysis stops describing the robot, and the paper's servo loop.

:mod:`.loop` analyses the Cartesian PID per axis as if inverse dynamics were exact: the task sees
``xddot = a*``.  That holds while no constraint of the QP is active.  Two pieces here:

1. **The loop under active limits** (:func:`compare_under_limits`).  From a closed-loop
   :class:`~wbc_dmp.sim.runner.RunLog` (the stress run spends ~0.1 s at the torque and velocity
   limits) the commanded task acceleration ``a*`` is rebuilt with the shipped PID
   (:class:`~wbc_dmp.control.pid.CartesianPid`, the same clamp on the integral) from the logged
   reference and the measured tool state, and set beside the achieved one
   ``a = (xdot_{k+1} - xdot_k) / dt`` (tool velocity ``J(q) v`` from Pinocchio).  Per tick the
   *effective gain* ``k = a . a* / |a*|^2`` is 1 when the model holds; under a limit it is the
   describing-function gain of the saturation, and the loop behaves like the linear one with all
   gains (feedforward included) scaled by k: its bandwidth is that of
   :func:`~wbc_dmp.analysis.loop.analyse_loop` with ``k Kp, k Kd, k Ki``.  With an integrator the
   linear loop is conditionally stable: below its lower gain margin it would be unstable, and
   the integral winds up to its clamp.  The linear model (ZOH double integrator, no delay, as
   the simulator applies each torque within its own tick) is run on the same reference from the
   same start (prediction), and restarted from the measured state once every limit has released
   (does it describe the recovery?).

2. **The paper's position-servo loop on paper** (:func:`servo_loop`).  The UR5 of section IV-B
   ran a 60 Hz outer PID on the robot's own joint position servo.  Per joint: the servo as a
   first-order lag ``q = q_cmd / (T_s s + 1)`` (T_s stated, not measured), the outer law
   ``q_cmd = q_r + C(z) (q_r - q)`` with ``C(z) = Kp + Ki Ts z/(z - 1) + Kd (1 - z^-1)/Ts``
   applied one tick later (``z^-1``), the servo sampled with a zero-order hold:
   ``L(z) = z^-1 C(z) P_zoh(z)``, ``P_zoh = (1 - a)/(z - a)``, ``a = exp(-Ts/T_s)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import control as ct

from .loop import PIDGains, _margins, analyse_loop, bandwidth

__all__ = [
    "task_velocity",
    "rebuild_command",
    "simulate_linear_loop",
    "LimitedLoop",
    "compare_under_limits",
    "ServoLoop",
    "servo_loop",
    "design_servo_gain",
]


def task_velocity(robot, q, v) -> np.ndarray:
    """Tool-frame linear velocity ``J(q) v`` in the world axes (LOCAL_WORLD_ALIGNED) [m/s].

    Parameters
    ----------
    robot : Robot
    q, v : array_like, shape (n, nv)
        Joint positions [rad] and velocities [rad/s].

    Returns
    -------
    ndarray, shape (n, 3)
    """
    import pinocchio as pin

    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    if q.ndim != 2 or v.shape != q.shape:
        raise ValueError(f"q and v must have the same shape (n, nv), got {q.shape} and {v.shape}")
    model, data = robot.model, robot.model.createData()
    out = np.empty((q.shape[0], 3))
    for k in range(q.shape[0]):
        pin.forwardKinematics(model, data, q[k], v[k])
        pin.updateFramePlacements(model, data)
        out[k] = pin.getFrameVelocity(model, data, robot.tool_frame_id, pin.LOCAL_WORLD_ALIGNED).linear
    return out


def rebuild_command(pid_config, dt: float, ref_x, ref_xd, ref_xdd, x, xd):
    """The PID command ``a*`` of each tick, recomputed with the shipped :class:`CartesianPid`.

    Parameters
    ----------
    pid_config : PidConfig
        Gains and integral clamp of the run's controller.
    dt : float
        Control period [s].
    ref_x, ref_xd, ref_xdd : array_like, shape (n, 3)
        Reference [m, m/s, m/s^2] each tick tracked.
    x, xd : array_like, shape (n, 3)
        Measured tool position and velocity [m, m/s].

    Returns
    -------
    a_star : ndarray, shape (n, 3)
        [m/s^2].
    integral : ndarray, shape (n, 3)
        ``I`` after each tick [m s].
    """
    from ..control.pid import CartesianPid

    pid = CartesianPid(pid_config)
    n = len(ref_x)
    a = np.empty((n, 3))
    integral = np.empty((n, 3))
    for k in range(n):
        pid.update(x[k], xd[k], ref_x[k], ref_xd[k], ref_xdd[k], dt, out=a[k])
        integral[k] = pid.integral
    return a, integral


def simulate_linear_loop(gains: PIDGains, dt: float, ref_x, ref_xd, ref_xdd, x0, xd0, I0=None) -> tuple:
    r"""The per-axis linear loop of :mod:`.loop` (no delay, no clamp) driven by a logged reference.

    ``a_k = xddot_r,k + Kd (xdot_r,k - xdot_k) + Kp (x_r,k - x_k) + Ki I_k``,
    ``I_k = I_{k-1} + dt (x_r,k - x_k)``; the double integrator is advanced exactly with a_k
    held over the period (ZOH): ``x += dt xdot + dt^2 a / 2``, ``xdot += dt a``.

    Parameters
    ----------
    gains : PIDGains
    dt : float
        [s].
    ref_x, ref_xd, ref_xdd : array_like, shape (n, 3)
    x0, xd0 : array_like, shape (3,)
        Start state [m, m/s].
    I0 : array_like, shape (3,), optional
        Start integral [m s] (that of the tick before the first one).

    Returns
    -------
    x, xd : ndarray, shape (n, 3)
        Model state at each tick [m, m/s].
    """
    ref_x, ref_xd, ref_xdd = (np.asarray(a, dtype=float) for a in (ref_x, ref_xd, ref_xdd))
    n = ref_x.shape[0]
    x, xd = np.empty((n, 3)), np.empty((n, 3))
    xk, vk = np.array(x0, dtype=float), np.array(xd0, dtype=float)
    I = np.zeros(3) if I0 is None else np.array(I0, dtype=float)
    for k in range(n):
        x[k], xd[k] = xk, vk
        e = ref_x[k] - xk
        I = I + dt * e
        a = ref_xdd[k] + gains.Kd * (ref_xd[k] - vk) + gains.Kp * e + gains.Ki * I
        xk = xk + dt * vk + 0.5 * dt * dt * a
        vk = vk + dt * a
    return x, xd


@dataclass
class LimitedLoop:
    r"""Result of :func:`compare_under_limits` (lengths in m, rates in 1/s, frequencies in rad/s).

    Attributes
    ----------
    active : ndarray of bool, shape (n,)
        Ticks with a torque or joint-velocity limit active: some ``|tau_j| >= tol_tau`` or
        ``|v_j| >= tol_v`` of the controller's (margined) limits.
    clamped : ndarray of bool, shape (n,)
        Ticks with a component of the PID integral at its clamp.
    t_active : tuple of float
        First and last active tick [s].
    n_active : int
    k_eff : ndarray, shape (n,)
        ``a . a* / |a*|^2`` per tick (nan where ``|a*|`` is below 1e-3 m/s^2).
    k_eff_active_median, k_eff_active_min : float
        Over the active ticks.
    k_eff_free : tuple of float
        5th and 95th percentiles over the free ticks with ``|a*| >= 1 m/s^2`` (1 when the model holds;
        below that the posture task and the variation of J within a tick, ~0.01-0.1 m/s^2, blur the ratio).
    err_sim, err_model : ndarray, shape (n,)
        ``|x_r - x|`` of the robot and of the linear model run from the same start.
    err_sim_active, err_model_active : float
        Their maxima over the active ticks.
    gain_margin_lower : float
        The linear loop's lower gain margin (gain reduction below which it is unstable).
    bandwidth_nominal, bandwidth_effective, bandwidth_effective_min : float
        -3 dB bandwidth of ``T_fb`` of the linear loop and of the loop with gains scaled by
        ``k_eff_active_median`` / ``k_eff_active_min`` (nan if that loop is unstable).
    t_release : float
        First tick after the active window with no limit and no clamp active [s].
    plateau_predicted : float
        ``Ki |I(t_release)| / Kp``: the error the wound-up integral holds against the proportional term
        once the limits have released (quasi-static, ``Kp e = -Ki I``); the clamp bounds each axis'
        share at ``Ki I_lim / Kp``.
    err_plateau : float
        Robot error, max over [t_release + 0.4 s, t_release + 0.6 s] (compare ``plateau_predicted``).
    err_restart_diff_max : float
        Max over the rest of the run of ``| |x_r - x| - |x_r - x_model'| |``, model restarted at
        t_release from the measured state and integral.
    tail_rate_measured, tail_rate_model : float
        Decay rate of the robot's error over the tail (fit of ``ln |x_r - x|`` from
        t_release + 0.5 s) and of the restarted model's; the slowest pole's rate is
        ``tail_rate_pole``.
    tail_rate_pole : float
        ``-ln|z_max| / dt`` of the linear loop.
    """

    active: np.ndarray
    clamped: np.ndarray
    t_active: tuple
    n_active: int
    k_eff: np.ndarray
    k_eff_active_median: float
    k_eff_active_min: float
    k_eff_free: tuple
    err_sim: np.ndarray
    err_model: np.ndarray
    err_sim_active: float
    err_model_active: float
    gain_margin_lower: float
    bandwidth_nominal: float
    bandwidth_effective: float
    bandwidth_effective_min: float
    t_release: float
    plateau_predicted: float
    err_plateau: float
    err_restart_diff_max: float
    tail_rate_measured: float
    tail_rate_model: float
    tail_rate_pole: float


def compare_under_limits(log, robot, pid_config, tol_tau: float = 0.999, tol_v: float = 0.99) -> LimitedLoop:
    """The closed loop of ``log`` against the linear loop model while limits are active.

    Parameters
    ----------
    log : RunLog
        A closed-loop run (fields t, q, v, tau, tool, ref_x, ref_xd, and ff_xdd, the feedforward the
        controller was handed, or ref_xdd without it); uniform ticks.
    robot : Robot
        Its ``limits`` (the controller's margined limits) define "active".
    pid_config : PidConfig
        The run's PID (x-axis gains are used for the per-axis model; the shipped files use the
        same gains on every axis).
    tol_tau, tol_v : float
        Fractions of the torque / velocity limits counted as "at the limit".

    Returns
    -------
    LimitedLoop
    """
    t = np.asarray(log.t, dtype=float)
    if t.size < 10:
        raise ValueError(f"log must hold at least 10 ticks, got {t.size}")
    dt = float(np.median(np.diff(t)))
    gains = PIDGains(pid_config.kp[0], pid_config.kd[0], pid_config.ki[0])
    xd = task_velocity(robot, log.q, log.v)
    # the acceleration the controller was handed (the tick's mean, wbc_dmp.sim.runner), or the DMP's
    ff = log.ff_xdd if getattr(log, "ff_xdd", None) is not None else log.ref_xdd
    a_star, integral = rebuild_command(pid_config, dt, log.ref_x, log.ref_xd, ff, log.tool, xd)
    a_ach = np.full_like(a_star, np.nan)
    a_ach[:-1] = np.diff(xd, axis=0) / dt
    n2 = np.einsum("ij,ij->i", a_star, a_star)
    with np.errstate(invalid="ignore", divide="ignore"):
        k_eff = np.where(n2 > 1e-6, np.einsum("ij,ij->i", a_ach, a_star) / n2, np.nan)
    lim = robot.limits
    tr = np.max(np.abs(log.tau) / np.asarray(lim.tau_max), axis=1)
    vr = np.max(np.abs(log.v) / np.asarray(lim.v_max), axis=1)
    active = (tr >= tol_tau) | (vr >= tol_v)
    I_lim = np.asarray(pid_config.integral_limit, dtype=float)
    clamped = np.any(np.abs(integral) >= I_lim * (1 - 1e-12), axis=1)
    lin = analyse_loop(gains, dt=dt, delay_steps=0)
    x_m, _ = simulate_linear_loop(gains, dt, log.ref_x, log.ref_xd, ff, log.tool[0], xd[0])
    err_sim = np.linalg.norm(log.ref_x - log.tool, axis=1)
    err_model = np.linalg.norm(log.ref_x - x_m, axis=1)
    nan = float("nan")
    if not active.any():
        return LimitedLoop(
            active,
            clamped,
            (nan, nan),
            0,
            k_eff,
            nan,
            nan,
            _free(k_eff, active, n2),
            err_sim,
            err_model,
            nan,
            nan,
            lin.gain_margin_lower,
            lin.bandwidth_fb,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            nan,
            _pole_rate(lin, dt),
        )
    ia = np.nonzero(active)[0]
    k_act = k_eff[ia]
    k_med = float(np.nanmedian(k_act))
    k_min = float(np.nanmin(k_act))
    scaled, scaled_min = (
        analyse_loop(PIDGains(k * gains.Kp, k * gains.Kd, k * gains.Ki), dt=dt, delay_steps=0) for k in (k_med, k_min)
    )
    busy = active | clamped
    free_after = np.nonzero(~busy & (np.arange(t.size) > ia[-1]))[0]
    t_rel = err_rel = diff = tail_m = tail_mod = plateau = nan
    if free_after.size:
        r = int(free_after[0])
        t_rel = float(t[r])
        plateau = float(gains.Ki * np.linalg.norm(integral[r]) / gains.Kp)
        x_r, _ = simulate_linear_loop(
            gains, dt, log.ref_x[r:], log.ref_xd[r:], ff[r:], log.tool[r], xd[r], integral[r - 1]
        )
        e_r = np.linalg.norm(log.ref_x[r:] - x_r, axis=1)
        diff = float(np.max(np.abs(err_sim[r:] - e_r)))
        err_rel = float(np.max(err_sim[(t >= t_rel + 0.4) & (t <= t_rel + 0.6)]))
        tail = t[r:] >= t_rel + 0.5
        if tail.sum() >= 10:
            tail_m = -_slope(t[r:][tail], err_sim[r:][tail])
            tail_mod = -_slope(t[r:][tail], e_r[tail])
    return LimitedLoop(
        active=active,
        clamped=clamped,
        t_active=(float(t[ia[0]]), float(t[ia[-1]])),
        n_active=int(ia.size),
        k_eff=k_eff,
        k_eff_active_median=k_med,
        k_eff_active_min=k_min,
        k_eff_free=_free(k_eff, active, n2),
        err_sim=err_sim,
        err_model=err_model,
        err_sim_active=float(err_sim[ia].max()),
        err_model_active=float(err_model[ia].max()),
        gain_margin_lower=lin.gain_margin_lower,
        bandwidth_nominal=lin.bandwidth_fb,
        bandwidth_effective=scaled.bandwidth_fb if scaled.stable else nan,
        bandwidth_effective_min=scaled_min.bandwidth_fb if scaled_min.stable else nan,
        t_release=t_rel,
        plateau_predicted=plateau,
        err_plateau=err_rel,
        err_restart_diff_max=diff,
        tail_rate_measured=tail_m,
        tail_rate_model=tail_mod,
        tail_rate_pole=_pole_rate(lin, dt),
    )


def _free(k_eff, active, n2) -> tuple:
    sel = ~active & (n2 >= 1.0) & np.isfinite(k_eff)
    if not sel.any():
        return (float("nan"), float("nan"))
    return (float(np.percentile(k_eff[sel], 5)), float(np.percentile(k_eff[sel], 95)))


def _pole_rate(lin, dt: float) -> float:
    return float(-np.log(lin.max_abs_z) / dt)


def _slope(t, y) -> float:
    A = np.stack([t - t[0], np.ones_like(t)], axis=1)
    return float(np.linalg.lstsq(A, np.log(np.maximum(y, 1e-300)), rcond=None)[0][0])


# --------------------------------------------------------------------------------------------
# The paper's 60 Hz outer loop on a position-servoed joint
# --------------------------------------------------------------------------------------------
@dataclass
class ServoLoop:
    r"""Result of :func:`servo_loop`.

    Attributes
    ----------
    rate_hz, T_servo : float
        Outer-loop rate [Hz] and servo time constant [s].
    Kp, Ki, Kd : float
        Outer PID gains [-], [1/s], [s].
    delay_steps : int
    L : control.TransferFunction
        ``z^-d C(z) P_zoh(z)``.
    poles : ndarray
        Closed-loop poles (z).
    stable : bool
    gain_margin, phase_margin_deg : float
        [-], [deg] (``control.stability_margins`` via :func:`.loop._margins`; the gain margin also
        counts a phase crossover exactly at the Nyquist frequency, ``1/|L(-1)|`` when ``L(-1) < 0``).
    w_gain_cross : float
        Phase-margin crossover [rad/s].
    bandwidth_fb : float
        -3 dB bandwidth of ``L/(1 + L)`` [rad/s].
    bandwidth_ff : float
        -3 dB bandwidth from ``q_r`` to q with the feedforward ``q_cmd = q_r + ...``,
        ``z^-d P (1 + C) / (1 + L)`` [rad/s].
    """

    rate_hz: float
    T_servo: float
    Kp: float
    Ki: float
    Kd: float
    delay_steps: int
    L: ct.TransferFunction
    poles: np.ndarray
    stable: bool
    gain_margin: float
    phase_margin_deg: float
    w_gain_cross: float
    bandwidth_fb: float
    bandwidth_ff: float


def _servo_polys(rate_hz, T_servo, Kp, Ki, Kd, delay_steps):
    Ts = 1.0 / rate_hz
    a = float(np.exp(-Ts / T_servo))
    # P = (1 - a) / (z - a);  C = Nc / Dc with Dc = z (z - 1) (covers the I and D terms)
    Np, Dp = np.array([1.0 - a]), np.array([1.0, -a])
    Nc = Kp * np.array([1.0, -1.0, 0.0]) + Ki * Ts * np.array([1.0, 0.0, 0.0]) + Kd / Ts * np.array([1.0, -2.0, 1.0])
    Dc = np.array([1.0, -1.0, 0.0])
    zd = np.concatenate([[1.0], np.zeros(delay_steps)])
    return Ts, Np, Dp, Nc, Dc, zd


def servo_loop(
    rate_hz: float = 60.0,
    T_servo: float = 0.02,
    Kp: float = 1.0,
    Ki: float = 0.0,
    Kd: float = 0.0,
    delay_steps: int = 1,
    with_bandwidth: bool = True,
) -> ServoLoop:
    r"""Margins of an outer PID on a position-servoed joint (see the module docstring, part 2).

    Parameters
    ----------
    rate_hz : float
        Outer-loop rate [Hz] (the paper: 60 Hz).
    T_servo : float
        Time constant of the joint position servo, a first-order lag [s] (> 0).
    Kp, Ki, Kd : float
        ``q_cmd = q_r + Kp e + Ki sum(e) Ts + Kd (e_k - e_{k-1})/Ts``, ``e = q_r - q``.
    delay_steps : int
        Ticks between the measurement and the command reaching the servo (default 1).
    with_bandwidth : bool
        Also compute the bandwidths (nan otherwise; the design loops skip them).

    Returns
    -------
    ServoLoop
    """
    for name, val in (("rate_hz", rate_hz), ("T_servo", T_servo)):
        if not (val > 0 and np.isfinite(val)):
            raise ValueError(f"{name} must be a finite number > 0, got {val!r}")
    if not (Kp >= 0 and Ki >= 0 and Kd >= 0 and Kp + Ki + Kd > 0):
        raise ValueError(f"Kp, Ki, Kd must be >= 0 and not all 0, got {Kp!r}, {Ki!r}, {Kd!r}")
    if delay_steps < 0 or int(delay_steps) != delay_steps:
        raise ValueError(f"delay_steps must be an integer >= 0, got {delay_steps!r}")
    import warnings

    Ts, Np, Dp, Nc, Dc, zd = _servo_polys(rate_hz, T_servo, Kp, Ki, Kd, int(delay_steps))
    N = np.polymul(Nc, Np)
    Dn = np.polymul(zd, np.polymul(Dc, Dp))
    L = ct.tf(np.trim_zeros(N, "f"), Dn, dt=Ts)
    char = np.polyadd(Dn, N)
    poles = np.roots(char)
    stable = bool(np.all(np.abs(poles) < 1.0))
    T_fb = ct.tf(np.trim_zeros(N, "f"), char, dt=Ts)
    # feedforward: q = z^-d P (q_r + C e)  ->  q / q_r = z^-d P (1 + C) / (1 + L)
    T_ff = ct.tf(np.polymul(Np, np.polyadd(Dc, Nc)), char, dt=Ts)
    with warnings.catch_warnings():  # L has its integrator's pole on z = 1
        warnings.simplefilter("ignore", RuntimeWarning)
        gm, _, pm, _, _, wgc = _margins(L)
        # L(-1) is real: when negative, the Nyquist frequency is a phase crossover that
        # control.stability_margins does not report (it only looks strictly inside the band)
        L_nyq = complex(L(-1.0)).real
        if L_nyq < 0.0 and 1.0 / abs(L_nyq) > 1.0:
            gm = min(gm, 1.0 / abs(L_nyq))
        bw_fb = bandwidth(T_fb) if stable and with_bandwidth else float("nan")
        bw_ff = bandwidth(T_ff) if stable and with_bandwidth else float("nan")
    return ServoLoop(
        float(rate_hz),
        float(T_servo),
        float(Kp),
        float(Ki),
        float(Kd),
        int(delay_steps),
        L,
        poles,
        stable,
        gm,
        pm,
        wgc,
        bw_fb,
        bw_ff,
    )


def design_servo_gain(
    rate_hz: float = 60.0,
    T_servo: float = 0.02,
    pm_target: float | None = 45.0,
    w_crossover: float | None = None,
    delay_steps: int = 1,
) -> ServoLoop:
    r"""An outer PI for the position-servoed joint, for a phase margin or for a crossover frequency.

    The servo has unit DC gain, so a proportional outer gain alone has no crossover below 1 and is
    marginal at 1; the outer loop needs integral action.  Design (the IMC / lambda-tuning choice
    for a first-order lag): the PI zero on the servo pole, ``Kp = Ki T_servo``, which leaves
    ``L ~ Ki Ts z/(z - 1) z^-d z^-1`` (a discrete integrator, the delay, and the one sample a held
    command takes to show in the sampled position): ``PM ~ 90 deg - (d + 1/2) w_c Ts``; ``Ki`` is found
    by bisection: the largest keeping ``pm_target`` degrees of phase margin, or, with ``w_crossover``,
    the one whose gain crossover is there.

    Parameters
    ----------
    rate_hz, T_servo, delay_steps
        See :func:`servo_loop`.
    pm_target : float, optional
        Phase margin [deg], in (0, 90); ignored when ``w_crossover`` is given.
    w_crossover : float, optional
        Gain-crossover frequency [rad/s], below the Nyquist frequency.

    Returns
    -------
    ServoLoop
    """
    if w_crossover is None:
        if pm_target is None or not 0.0 < pm_target < 90.0:
            raise ValueError(f"pm_target must be in (0, 90) deg, got {pm_target!r}")
    elif not 0.0 < w_crossover < np.pi * rate_hz:
        raise ValueError(f"w_crossover must be in (0, pi rate_hz) rad/s, got {w_crossover!r}")

    def ok(r):
        if w_crossover is not None:
            return np.isfinite(r.w_gain_cross) and r.w_gain_cross <= w_crossover
        return r.stable and r.phase_margin_deg >= pm_target

    lo, hi = 1e-3, 1e4
    for _ in range(45):
        mid = np.sqrt(lo * hi)
        if ok(servo_loop(rate_hz, T_servo, mid * T_servo, mid, 0.0, delay_steps, with_bandwidth=False)):
            lo = mid
        else:
            hi = mid
    return servo_loop(rate_hz, T_servo, lo * T_servo, lo, 0.0, delay_steps)
