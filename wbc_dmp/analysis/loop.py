r"""The Cartesian tracking loop per axis, as the task sees it after inverse dynamics (python-control).

With exact inverse dynamics (TSID/QP, no saturation) each Cartesian axis is a double integrator
``xddot = a`` [m/s^2].  The task command is feedforward + PID::

    a* = xddot_r + Kd (xdot_r - xdot) + Kp (x_r - x) + Ki int (x_r - x) dt

with ``Kp`` [1/s^2], ``Kd`` [1/s], ``Ki`` [1/s^3].  Continuous time::

    P(s) = 1/s^2,  C(s) = Kp + Kd s + Ki/s,  L = C P,
    T_fb   = L / (1 + L)                   x / x_r, error feedback only (no xddot_r)
    T_ff   = (1 + L) / (1 + L) = 1          x / x_r with feedforward: exact tracking
    T_step = (Kp + Ki/s) P / (1 + L)        set-point step: x_r = step, xdot_r = xddot_r = 0
    S      = 1 / (1 + L)

Discrete time (control period ``Ts``): the plant is sampled with a zero-order hold
(``control.sample_system``, states ``[x, xdot]`` both measured), the command computed from the
samples at step k is applied at k + ``delay`` (one period of computation by default, ``z^-1``),
the integral is a backward-rectangle sum.  The loop broken at the acceleration input is
``L_d = z^-d (C_x(z) P_x(z) + Kd P_v(z))`` with ``C_x = Kp + Ki Ts z/(z - 1)``.  For a reference
that is itself a ZOH double integrator driven by ``xddot_r`` (what the closed loop hands the
controller: the reference's mean acceleration over each tick, ``wbc_dmp.sim.runner``; the DMP's
instantaneous acceleration at the tick is not that when its spring is faster than the tick),
the sampled ``xdot_r`` equals the Tustin derivative of ``x_r`` and::

    T_fb,d   = L_d / (1 + L_d)
    T_ff,d   = (z^-d + L_d) / (1 + L_d)     (= 1 for d = 0; the delay alone causes tracking error)
    T_step,d = z^-d C_x P_x / (1 + L_d)
    1 - T_ff,d = (1 - z^-d) / (1 + L_d)    tracking error per unit reference

python-control 0.10.2 caveat: ``control.bandwidth`` evaluates ``sys(1j w)`` also for
discrete-time systems (i.e. at ``z = jw`` instead of ``z = exp(jw Ts)``) and fails or is wrong;
fixed upstream in python-control PR #1212.  :func:`bandwidth` here uses ``control.bandwidth`` for
continuous systems and its own bisection on ``z = exp(j w Ts)`` for discrete ones.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

import control as ct

__all__ = [
    "PIDGains",
    "DEFAULT_GAINS",
    "DEFAULT_RATES_HZ",
    "plant",
    "controller",
    "loop_transfer",
    "bandwidth",
    "LoopAnalysis",
    "analyse_loop",
    "analyse_rates",
    "plot_bode_nyquist",
    "plot_pole_map",
    "plot_V",
]

DEFAULT_RATES_HZ: tuple[float, ...] = (60.0, 125.0, 500.0)


@dataclass(frozen=True)
class PIDGains:
    """Per-axis Cartesian PID gains.

    Attributes
    ----------
    Kp : float
        Proportional gain [1/s^2] (default 400: with Kd = 40 the error poles are a double pole
        at -20 rad/s, critically damped).
    Kd : float
        Derivative gain [1/s].
    Ki : float
        Integral gain [1/s^3].
    """

    Kp: float = 400.0
    Kd: float = 40.0
    Ki: float = 0.0


DEFAULT_GAINS = PIDGains()


def plant(dt: float | None = None) -> ct.StateSpace:
    """Double integrator per axis, input acceleration [m/s^2], outputs ``[x, xdot]`` [m, m/s].

    Parameters
    ----------
    dt : float, optional
        Sample period [s]; None -> continuous, else ZOH discretisation (``control.sample_system``).

    Returns
    -------
    control.StateSpace
        1 input, 2 outputs, 2 states.
    """
    sysc = ct.ss(
        [[0.0, 1.0], [0.0, 0.0]],
        [[0.0], [1.0]],
        np.eye(2),
        np.zeros((2, 1)),
        inputs=["a"],
        outputs=["x", "xdot"],
        name="plant",
    )
    if dt is None:
        return sysc
    return ct.sample_system(sysc, dt, "zoh", name="plant_d")


def controller(gains: PIDGains = DEFAULT_GAINS, dt: float | None = None) -> ct.StateSpace:
    """Feedback part of the PID: inputs ``[x_r - x, xdot_r - xdot]``, output acceleration.

    Parameters
    ----------
    gains : PIDGains
    dt : float, optional
        None -> ``Kp + Ki/s`` on the position error and ``Kd`` on the velocity error; else a
        backward-rectangle integral ``I_k = I_{k-1} + Ts e_k``.

    Returns
    -------
    control.StateSpace
        2 inputs, 1 output; 1 state if ``Ki != 0`` else static.
    """
    Kp, Kd, Ki = float(gains.Kp), float(gains.Kd), float(gains.Ki)
    kw = dict(inputs=["e", "edot"], outputs=["a_fb"], name="pid")
    if Ki == 0.0:
        Dm = np.array([[Kp, Kd]])
        if dt is None:
            return ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), Dm, **kw)
        return ct.ss(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), Dm, dt, **kw)
    if dt is None:
        return ct.ss([[0.0]], [[1.0, 0.0]], [[Ki]], [[Kp, Kd]], **kw)
    return ct.ss([[1.0]], [[dt, 0.0]], [[Ki]], [[Kp + Ki * dt, Kd]], dt, **kw)


def _delay(dt: float, steps: int) -> ct.StateSpace:
    """``z^-steps`` as a state-space system (identity for 0 steps)."""
    if steps == 0:
        return ct.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[1.0]], dt)
    A = np.eye(steps, k=-1)
    B = np.zeros((steps, 1))
    B[0, 0] = 1.0
    C = np.zeros((1, steps))
    C[0, -1] = 1.0
    return ct.ss(A, B, C, [[0.0]], dt, name=f"delay{steps}")


def loop_transfer(gains: PIDGains = DEFAULT_GAINS, dt: float | None = None, delay_steps: int = 1) -> ct.StateSpace:
    """Loop transfer at the plant input, ``L = C P`` (continuous) or ``z^-d C_d P_d`` (discrete).

    Parameters
    ----------
    gains : PIDGains
    dt : float, optional
        Control period [s]; None -> continuous (no delay).
    delay_steps : int
        Computational delay in periods (discrete only).

    Returns
    -------
    control.StateSpace
        SISO, ``1 + L = 0`` gives the closed-loop poles.
    """
    P = plant(dt)
    C = controller(gains, dt)
    L = ct.series(P, C)  # C * P: a -> [x, xdot] -> a_fb
    if dt is not None:
        L = ct.series(_delay(dt, delay_steps), L)
    return L


def bandwidth(sys, dbdrop: float = -3.0) -> float:
    """First frequency [rad/s] where ``|sys|`` drops ``dbdrop`` dB below its DC gain.

    Uses ``control.bandwidth`` for continuous systems; for discrete systems evaluates
    ``z = exp(j w Ts)`` up to the Nyquist frequency (python-control 0.10.2's ``bandwidth`` is wrong
    there).  Returns inf if the gain never drops that much (below Nyquist), nan for infinite DC
    gain.

    Parameters
    ----------
    sys : control.LTI
        SISO system.
    dbdrop : float
        Negative dB drop.

    Returns
    -------
    float
    """
    if sys.isctime():
        return float(ct.bandwidth(sys, dbdrop))
    Ts = sys.dt
    dc = complex(sys(1.0))
    if not np.isfinite(abs(dc)):
        return float("nan")
    level = abs(dc) * 10 ** (dbdrop / 20)
    w = np.linspace(1e-6, np.pi / Ts, 20001)
    mag = np.abs(np.squeeze(sys(np.exp(1j * w * Ts))))
    below = np.nonzero(mag < level)[0]
    if below.size == 0:
        return float("inf")
    i = int(below[0])
    lo, hi = w[max(i - 1, 0)], w[i]
    f = lambda om: abs(complex(sys(np.exp(1j * om * Ts)))) - level
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0:
            lo = mid
        else:
            hi = mid
    return float(0.5 * (lo + hi))


def _tracking_error_bandwidth(E, level: float, Ts: float | None) -> float:
    """First frequency [rad/s] where ``|E(jw)|`` (tracking error per unit reference) exceeds level."""
    if Ts is None:
        w = np.logspace(-2, 5, 20001)
        mag = np.abs(np.squeeze(E(1j * w)))
    else:
        w = np.linspace(1e-6, np.pi / Ts, 20001)
        mag = np.abs(np.squeeze(E(np.exp(1j * w * Ts))))
    above = np.nonzero(mag > level)[0]
    return float(w[above[0]]) if above.size else float("inf")


@dataclass
class LoopAnalysis:
    """Result of :func:`analyse_loop` for one control period.

    Attributes
    ----------
    holds : bool
        Closed loop stable (continuous: all poles Re < 0; discrete: all |z| < 1) and, if stable,
        gain margin > 1 (0 dB) and phase margin > 0.
    gains : PIDGains
    dt : float or None
        Control period [s] (None = continuous).
    delay_steps : int
    L : control.TransferFunction
        Loop transfer at the plant input (exact polynomials, equal to ``ss2tf(loop_transfer())``).
    T_fb, T_ff, T_step, S : control.TransferFunction
        See the module docstring (``T_ff`` is the reference-to-output loop with feedforward).
    poles : ndarray, shape (m,)
        Closed-loop poles (of ``feedback(L, 1)`` in state space, so nothing is cancelled).
    max_real : float
        Continuous: ``max Re(p)`` [1/s] (nan for discrete).
    max_abs_z : float
        Discrete: ``max |z|`` (nan for continuous).
    stable : bool
    gain_margin : float
        Upper gain margin [-]: smallest ``control.stability_margins(L, returnall=True)`` gain
        margin above 1 (inf if none).
    gain_margin_db : float
    gain_margin_lower : float
        Lower (gain-reduction) margin [-]: largest margin below 1 (0 if none; an integrator makes
        the loop conditionally stable).
    phase_margin_deg : float
        Smallest phase margin over all gain crossovers [deg].
    w_gain_cross, w_phase_cross : float
        Crossover frequencies [rad/s] of the phase margin and of the upper gain margin.
    stability_margin : float
        Minimum distance of the Nyquist curve to -1 [-].
    bandwidth_fb : float
        -3 dB bandwidth of ``T_fb`` [rad/s].
    bandwidth_ff : float
        -3 dB bandwidth of ``T_ff`` [rad/s] (inf continuous; also inf when the delay only shifts
        the phase).
    tracking_bandwidth : float
        Frequency [rad/s] below which the tracking error with feedforward ``|1 - T_ff|`` stays
        under ``tracking_level`` (inf continuous).
    tracking_level : float
    rise_time : float
        10-90 % rise time of ``T_step`` [s] (``control.step_info``).
    overshoot : float
        Overshoot of ``T_step`` [%].
    settling_time : float
        2 % settling time of ``T_step`` [s].
    step_info : dict
        Everything ``control.step_info`` returned.
    reason : str
    """

    holds: bool
    gains: PIDGains
    dt: float | None
    delay_steps: int
    L: ct.TransferFunction
    T_fb: ct.TransferFunction
    T_ff: ct.TransferFunction
    T_step: ct.TransferFunction
    S: ct.TransferFunction
    poles: np.ndarray
    max_real: float
    max_abs_z: float
    stable: bool
    gain_margin: float
    gain_margin_db: float
    gain_margin_lower: float
    phase_margin_deg: float
    w_gain_cross: float
    w_phase_cross: float
    stability_margin: float
    bandwidth_fb: float
    bandwidth_ff: float
    tracking_bandwidth: float
    tracking_level: float
    rise_time: float
    overshoot: float
    settling_time: float
    step_info: dict = field(default_factory=dict)
    reason: str = ""

    @property
    def rate_hz(self) -> float:
        """Control rate [Hz] (inf for continuous)."""
        return float("inf") if self.dt is None else 1.0 / self.dt

    @property
    def label(self) -> str:
        return "continuous" if self.dt is None else f"{self.rate_hz:g} Hz"


def _loop_polynomials(gains: PIDGains, dt: float | None, delay_steps: int):
    """Exact numerator/denominator polynomials of L and of its pieces (highest power first).

    ``L = N / Dn`` with ``N = Nc Npx + Kd Dc Npv`` and ``Dn = z^d Dc Dp`` where ``Px = Npx/Dp``,
    ``Pv = Npv/Dp`` (ZOH double integrator: ``Dp = (z - 1)^2``, ``Npx = Ts^2 (z + 1)/2``,
    ``Npv = Ts (z - 1)``; continuous: ``s^2``, ``1``, ``s``) and ``C_x = Nc/Dc``.  Building the
    closed loops from these polynomials avoids the numerically fragile pole-zero cancellations
    at z = 1 that transfer-function algebra + ``minreal`` leave behind.
    """
    Kp, Kd, Ki = float(gains.Kp), float(gains.Kd), float(gains.Ki)
    if dt is None:
        Dp, Npx, Npv = np.array([1.0, 0.0, 0.0]), np.array([1.0]), np.array([1.0, 0.0])
        Nc, Dc = (np.array([Kp, Ki]), np.array([1.0, 0.0])) if Ki else (np.array([Kp]), np.array([1.0]))
        zd = np.array([1.0])
    else:
        Dp = np.array([1.0, -2.0, 1.0])
        Npx = 0.5 * dt**2 * np.array([1.0, 1.0])
        Npv = dt * np.array([1.0, -1.0])
        if Ki:
            Nc, Dc = np.array([Kp + Ki * dt, -Kp]), np.array([1.0, -1.0])
        else:
            Nc, Dc = np.array([Kp]), np.array([1.0])
        zd = np.concatenate([[1.0], np.zeros(delay_steps)])
    N = np.polyadd(np.polymul(Nc, Npx), Kd * np.polymul(Dc, Npv))
    DcDp = np.polymul(Dc, Dp)
    Dn = np.polymul(zd, DcDp)
    return dict(N=np.trim_zeros(N, "f"), Dn=Dn, DcDp=DcDp, Nc=Nc, Npx=Npx)


def _margins(L) -> tuple[float, float, float, float, float, float]:
    """(upper GM, lower GM, min PM [deg], stability margin, w_pc of upper GM, w_gc of min PM)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gms, pms, sms, wpcs, wgcs, _ = ct.stability_margins(L, returnall=True)
    gms, pms, wpcs, wgcs = map(np.atleast_1d, (gms, pms, wpcs, wgcs))
    up = gms > 1.0
    lo = (gms < 1.0) & (gms > 1e-6)  # ~0 entries are the double integrator's -180 deg at w -> 0
    gm_up = float(gms[up].min()) if up.any() else float("inf")
    w_pc = float(wpcs[up][np.argmin(gms[up])]) if up.any() else float("nan")
    gm_lo = float(gms[lo].max()) if lo.any() else 0.0
    if pms.size:
        j = int(np.argmin(pms))
        pm, w_gc = float(pms[j]), float(wgcs[j])
    else:
        pm, w_gc = float("inf"), float("nan")
    sm = float(np.min(sms)) if np.size(sms) else float("inf")
    return gm_up, gm_lo, pm, sm, w_pc, w_gc


def analyse_loop(
    gains: PIDGains = DEFAULT_GAINS, dt: float | None = None, delay_steps: int = 1, tracking_level: float = 0.1
) -> LoopAnalysis:
    """Margins, poles, bandwidths and step metrics of the per-axis tracking loop.

    Parameters
    ----------
    gains : PIDGains
        ``Kp`` [1/s^2], ``Kd`` [1/s], ``Ki`` [1/s^3].
    dt : float, optional
        Control period [s] (e.g. 1/60, 1/125, 1/500); None = continuous, no delay.
    delay_steps : int
        Computational delay in control periods (discrete only), default 1.
    tracking_level : float
        Level of ``|1 - T_ff|`` defining ``tracking_bandwidth`` (0.1 = 10 % amplitude error).

    Returns
    -------
    LoopAnalysis

    Notes
    -----
    The poles come from the state-space interconnection (``control.sample_system`` plant, delay,
    PID) closed with ``control.feedback``; the closed-loop transfer functions are assembled from
    the exact polynomials of :func:`_loop_polynomials` (their denominator ``Dn + N`` has the same
    roots, checked in the tests).  With an integrator the loop is conditionally stable: the
    gain can be *reduced* only down to ``gain_margin_lower``.
    """
    L_ss = loop_transfer(gains, dt, delay_steps)
    poles = np.asarray(ct.feedback(L_ss, 1).poles())
    pol = _loop_polynomials(gains, dt, delay_steps)
    N, Dn, DcDp = pol["N"], pol["Dn"], pol["DcDp"]
    char = np.polyadd(Dn, N)
    tfk = {} if dt is None else {"dt": dt}
    L = ct.tf(N, Dn, **tfk)
    T_fb = ct.tf(N, char, **tfk)
    S = ct.tf(Dn, char, **tfk)
    T_ff = ct.tf(np.polyadd(DcDp, N), char, **tfk)  # (z^-d + L)/(1 + L); = 1 for d = 0
    if dt is None:
        T_ff = ct.tf([1.0], [1.0])
    T_step = ct.tf(np.polymul(pol["Nc"], pol["Npx"]), char, **tfk)
    if dt is None:
        stable = bool(np.all(poles.real < 0))
        max_real, max_abs = float(poles.real.max()), float("nan")
    else:
        stable = bool(np.all(np.abs(poles) < 1.0))
        max_real, max_abs = float("nan"), float(np.abs(poles).max())
    gm, gm_lo, pm, sm, wpc, wgc = _margins(L)
    info: dict = {}
    rise = over = settle = float("nan")
    if stable:
        if dt is None:
            T_end = 20.0 / max(-max_real, 1e-6)
            tt: np.ndarray = np.linspace(0.0, T_end, 20001)
        else:
            n = int(np.ceil(20.0 / max(-np.log(max(max_abs, 1e-12)), 1e-6))) + 50
            tt = np.arange(min(max(n, 200), 200000)) * dt
        resp = ct.step_response(T_step, tt)
        y = np.squeeze(resp.outputs)
        info = dict(ct.step_info(y, np.asarray(resp.time), final_output=1.0))
        rise, over, settle = float(info["RiseTime"]), float(info["Overshoot"]), float(info["SettlingTime"])
    if dt is None:
        track_bw = float("inf")
    else:
        # 1 - T_ff = (Dn - DcDp) / char = (z^d - 1) Dc Dp / (z^d char)... evaluated directly
        E = ct.tf(np.polysub(Dn, DcDp), char, dt=dt)
        track_bw = _tracking_error_bandwidth(E, tracking_level, dt)
    bw_fb = bandwidth(T_fb) if stable else float("nan")
    bw_ff = (float("inf") if dt is None else bandwidth(T_ff)) if stable else float("nan")
    reasons = []
    if not stable:
        where = f"max Re(p) = {max_real:.4g} 1/s" if dt is None else f"max |z| = {max_abs:.6g}"
        reasons.append(f"closed loop unstable ({where}; poles {np.round(poles, 5)})")
    else:
        if not gm > 1.0:
            reasons.append(f"gain margin {gm:.4g} <= 1")
        if not gm_lo < 1.0:
            reasons.append(f"lower gain margin {gm_lo:.4g} >= 1")
        if not pm > 0.0:
            reasons.append(f"phase margin {pm:.4g} deg <= 0")
    return LoopAnalysis(
        holds=not reasons,
        gains=gains,
        dt=dt,
        delay_steps=delay_steps if dt is not None else 0,
        L=L,
        T_fb=T_fb,
        T_ff=T_ff,
        T_step=T_step,
        S=S,
        poles=poles,
        max_real=max_real,
        max_abs_z=max_abs,
        stable=stable,
        gain_margin=gm,
        gain_margin_db=float(20 * np.log10(gm)) if gm > 0 else float("-inf"),
        gain_margin_lower=gm_lo,
        phase_margin_deg=pm,
        w_gain_cross=wgc,
        w_phase_cross=wpc,
        stability_margin=sm,
        bandwidth_fb=bw_fb,
        bandwidth_ff=bw_ff,
        tracking_bandwidth=track_bw,
        tracking_level=tracking_level,
        rise_time=rise,
        overshoot=over,
        settling_time=settle,
        step_info=info,
        reason="; ".join(reasons),
    )


def analyse_rates(
    gains: PIDGains = DEFAULT_GAINS,
    rates_hz: Sequence[float] = DEFAULT_RATES_HZ,
    delay_steps: int = 1,
    include_continuous: bool = True,
) -> dict[str, LoopAnalysis]:
    """:func:`analyse_loop` for the continuous loop and each control rate.

    Parameters
    ----------
    gains : PIDGains
    rates_hz : sequence of float
        Control rates [Hz].
    delay_steps : int
    include_continuous : bool

    Returns
    -------
    dict
        ``{"continuous": ..., "60 Hz": ..., ...}`` of LoopAnalysis.
    """
    out: dict[str, LoopAnalysis] = {}
    if include_continuous:
        out["continuous"] = analyse_loop(gains, None)
    for r in rates_hz:
        a = analyse_loop(gains, 1.0 / r, delay_steps)
        out[a.label] = a
    return out


from .figures import plot_bode_nyquist, plot_pole_map, plot_V  # noqa: E402  (re-export)
