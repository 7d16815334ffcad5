"""Reference signals and measured step responses, beside the loop model of :mod:`.loop`: the bandwidth a DMP
reference needs (:func:`reference_bandwidth`), a step response's metrics (:func:`step_metrics`) and its comparison
with the model's (:func:`compare_step`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import control as ct

from .loop import LoopAnalysis


@dataclass
class ReferenceBandwidth:
    """Result of :func:`reference_bandwidth`.

    Attributes
    ----------
    freq_hz : float
        Frequency [Hz] below which ``fraction`` of the (detrended) signal energy lies.
    omega : float
        Same in rad/s.
    fraction : float
    freqs_hz : ndarray, shape (m,)
        One-sided FFT frequencies [Hz].
    cumulative : ndarray, shape (m,)
        Cumulative energy fraction at each frequency.
    """

    freq_hz: float
    omega: float
    fraction: float
    freqs_hz: np.ndarray
    cumulative: np.ndarray


def reference_bandwidth(t, x, fraction: float = 0.99, detrend: str = "line") -> ReferenceBandwidth:
    """Frequency below which ``fraction`` of a reference signal's energy lies (FFT).

    A point-to-point reference has most of its energy at DC; ``detrend="line"`` removes the
    straight line between the first and last samples (making the signal start and end at zero, so
    the periodic FFT sees no jump), ``"mean"`` removes the mean, ``"none"`` nothing.  The DC bin is
    excluded.  For ``x`` of shape (n, d) the energies of the d axes are summed.

    Parameters
    ----------
    t : array_like, shape (n,)
        Uniform sample times [s].
    x : array_like, shape (n,) or (n, d)
        Reference [m].
    fraction : float
        Energy fraction in (0, 1).
    detrend : {"line", "mean", "none"}

    Returns
    -------
    ReferenceBandwidth
        Compare ``omega`` with :attr:`LoopAnalysis.bandwidth_fb` / ``tracking_bandwidth``.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if t.ndim != 1 or x.shape[0] != t.size or t.size < 4:
        raise ValueError("t must be (n,), x (n,) or (n, d), n >= 4")
    dts = np.diff(t)
    dt = float(np.mean(dts))
    if np.max(np.abs(dts - dt)) > 1e-6 * dt:
        raise ValueError("t must be uniformly sampled")
    if not 0.0 < fraction < 1.0:
        raise ValueError("fraction must be in (0, 1)")
    if detrend == "line":
        r = (t - t[0]) / (t[-1] - t[0])
        y = x - (x[0] + r[:, None] * (x[-1] - x[0]))
    elif detrend == "mean":
        y = x - x.mean(axis=0)
    elif detrend == "none":
        y = x
    else:
        raise ValueError("detrend must be 'line', 'mean' or 'none'")
    X = np.fft.rfft(y, axis=0)
    Ek = (np.abs(X) ** 2).sum(axis=1)
    freqs = np.fft.rfftfreq(t.size, dt)
    Ek = Ek[1:]
    freqs = freqs[1:]
    tot = Ek.sum()
    if tot <= 0:
        cum = np.ones_like(Ek)
        return ReferenceBandwidth(0.0, 0.0, fraction, freqs, cum)
    cum = np.cumsum(Ek) / tot
    k = int(np.searchsorted(cum, fraction))
    f = float(freqs[min(k, freqs.size - 1)])
    return ReferenceBandwidth(f, 2 * np.pi * f, fraction, freqs, cum)


def step_metrics(t, y, y0: float | None = None, y_final: float | None = None) -> dict:
    """10-90 % rise time, overshoot, settling time of a measured step (``control.step_info``).

    Parameters
    ----------
    t : array_like, shape (n,)
        Time [s], starting at the step.
    y : array_like, shape (n,)
        Response [any unit].
    y0, y_final : float, optional
        Initial and final values (default: ``y[0]`` and ``y[-1]``).

    Returns
    -------
    dict
        ``control.step_info`` keys for the normalised response (0 -> 1): RiseTime [s],
        Overshoot [%], SettlingTime [s], Peak, ...
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    y0 = float(y[0]) if y0 is None else float(y0)
    yf = float(y[-1]) if y_final is None else float(y_final)
    if yf == y0:
        raise ValueError("step amplitude is zero")
    yn = (y - y0) / (yf - y0)
    return dict(ct.step_info(yn, t - t[0], final_output=1.0))


@dataclass
class StepComparison:
    """Result of :func:`compare_step`.

    Attributes
    ----------
    holds : bool
    rise_time_meas, rise_time_model : float
        [s].
    rise_time_rel_err : float
    overshoot_meas, overshoot_model : float
        [%].
    overshoot_abs_err : float
        [percentage points].
    measured : dict
        :func:`step_metrics` of the measurement.
    reason : str
    """

    holds: bool
    rise_time_meas: float
    rise_time_model: float
    rise_time_rel_err: float
    overshoot_meas: float
    overshoot_model: float
    overshoot_abs_err: float
    measured: dict
    reason: str = ""


def compare_step(
    t_meas,
    y_meas,
    model_info,
    rel_tol: float = 0.1,
    overshoot_atol: float = 2.0,
    y0: float | None = None,
    y_final: float | None = None,
) -> StepComparison:
    """Compare a measured step response with the loop model.

    Parameters
    ----------
    t_meas : array_like, shape (n,)
        Time from the step [s].
    y_meas : array_like, shape (n,)
        Measured output along the stepped axis [m] (normalised internally by its first and last
        samples, so it must have settled).
    model_info : LoopAnalysis or dict
        The model: a :class:`LoopAnalysis` (its ``step_info``) or a ``control.step_info`` dict.
    rel_tol : float
        Allowed relative error of the rise time, and of the overshoot (in addition to
        ``overshoot_atol``).
    overshoot_atol : float
        Allowed absolute overshoot error [percentage points] (overshoots near 0 make a pure
        relative tolerance meaningless).
    y0, y_final : float, optional
        Start and final value of the step (default: first and last samples). Pass the
        commanded values when a slow integral mode has not settled by the last sample.

    Returns
    -------
    StepComparison
    """
    info = model_info.step_info if isinstance(model_info, LoopAnalysis) else dict(model_info)
    m = step_metrics(t_meas, y_meas, y0, y_final)
    tr_m, tr_r = float(info["RiseTime"]), float(m["RiseTime"])
    os_m, os_r = float(info["Overshoot"]), float(m["Overshoot"])
    tr_err = abs(tr_r - tr_m) / tr_m if tr_m > 0 else float("inf")
    os_err = abs(os_r - os_m)
    reasons = []
    if not tr_err <= rel_tol:
        reasons.append(f"rise time {tr_r:.4g} s vs model {tr_m:.4g} s (rel. error {tr_err:.3g} > {rel_tol:g})")
    if not os_err <= overshoot_atol + rel_tol * abs(os_m):
        reasons.append(
            f"overshoot {os_r:.3g} % vs model {os_m:.3g} % (error {os_err:.3g} pp > "
            f"{overshoot_atol:g} + {rel_tol:g}*{abs(os_m):.3g})"
        )
    return StepComparison(
        holds=not reasons,
        rise_time_meas=tr_r,
        rise_time_model=tr_m,
        rise_time_rel_err=tr_err,
        overshoot_meas=os_r,
        overshoot_model=os_m,
        overshoot_abs_err=os_err,
        measured=m,
        reason="; ".join(reasons),
    )
