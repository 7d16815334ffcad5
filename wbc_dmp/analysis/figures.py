"""Figures of the analysis (matplotlib, Agg canvas; pyplot and the global backend are not touched).

Each helper returns a :class:`matplotlib.figure.Figure` and, if ``path`` is given, saves a PNG.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["plot_bode_nyquist", "plot_pole_map", "plot_V", "unwrapped_phase_deg"]


def _new_figure(figsize) -> Figure:
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path) -> None:
    if path is not None:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=120)


def _as_mapping(analyses) -> dict:
    if isinstance(analyses, Mapping):
        return dict(analyses)
    return {getattr(a, "label", str(i)): a for i, a in enumerate(analyses)}


def _freq_resp(sys, w):
    dt = sys.dt
    if dt is None or dt == 0:
        return np.squeeze(sys(1j * w))
    return np.squeeze(sys(np.exp(1j * w * dt)))


def unwrapped_phase_deg(w, H, anchor: tuple[float, float] | None = None) -> np.ndarray:
    """The phase of ``H`` [deg], unwrapped along ``w`` and placed on the branch that meets ``anchor``.

    Parameters
    ----------
    w : array_like, shape (m,)
        Increasing frequencies [rad/s].
    H : array_like of complex, shape (m,)
        Frequency response at ``w``.
    anchor : (w_a, phase_a), optional
        A point the curve must pass through, e.g. the gain crossover at ``-180 + phase margin``: the
        unwrapped curve is shifted by the multiple of 360 deg that puts it closest to ``phase_a`` at
        ``w_a`` (interpolated in log ``w``). Without one, the curve starts in (-360, 0] deg (a loop
        with integrators lags).

    Returns
    -------
    ndarray, shape (m,)
    """
    w = np.asarray(w, float)
    ph = np.degrees(np.unwrap(np.angle(np.asarray(H))))
    if ph.size == 0:
        return ph
    if anchor is not None:
        w_a, p_a = anchor
        at = float(np.interp(np.log(w_a), np.log(w), ph))
        return ph + 360.0 * np.round((p_a - at) / 360.0)
    return ph - 360.0 * np.ceil(ph[0] / 360.0)


def plot_bode_nyquist(analyses, path=None, omega=None, title: str = "Loop L = C P") -> Figure:
    """Bode magnitude/phase and Nyquist plot of the loop transfer of several loops.

    Parameters
    ----------
    analyses : mapping label -> LoopAnalysis or LTI, or sequence of LoopAnalysis
        Loops to draw (a LoopAnalysis contributes its ``L``).
    path : str or Path, optional
        PNG file to write.
    omega : array_like, shape (m,), optional
        Frequencies [rad/s]; default logspace(-1, 4); discrete loops are cut at Nyquist.
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    items = _as_mapping(analyses)
    w_all = np.logspace(-1, 4, 2000) if omega is None else np.asarray(omega, float)
    fig = _new_figure((11, 6.5))
    gs = fig.add_gridspec(2, 2)
    ax_m = fig.add_subplot(gs[0, 0])
    ax_p = fig.add_subplot(gs[1, 0], sharex=ax_m)
    ax_n = fig.add_subplot(gs[:, 1])
    for label, a in items.items():
        L = getattr(a, "L", a)
        w = w_all
        if L.dt not in (None, 0):
            w = w[w < np.pi / L.dt]
        H = _freq_resp(L, w)
        (line,) = ax_m.semilogx(w, 20 * np.log10(np.abs(H)), label=label)
        pm, wgc = (getattr(a, k, None) for k in ("phase_margin_deg", "w_gain_cross"))
        pm, wgc = (np.nan if v is None else float(v) for v in (pm, wgc))
        marked = bool(np.isfinite(wgc) and np.isfinite(pm))
        phase = unwrapped_phase_deg(w, H, (wgc, pm - 180.0) if marked else None)
        ax_p.semilogx(w, phase, color=line.get_color())
        ax_n.plot(H.real, H.imag, color=line.get_color(), label=label)
        ax_n.plot(H.real, -H.imag, color=line.get_color(), ls=":", lw=0.8)
        if marked:
            ax_p.plot([wgc], [pm - 180.0], "o", color=line.get_color())
            ax_m.plot([wgc], [0.0], "o", color=line.get_color())
    ax_m.axhline(0.0, color="k", lw=0.6)
    ax_m.set_ylabel("|L| [dB]")
    ax_m.set_title(title)
    ax_m.legend(fontsize=8)
    ax_m.grid(True, which="both", alpha=0.3)
    ax_p.axhline(-180.0, color="k", lw=0.6)
    ax_p.plot([], [], "o", color="0.4", label="gain crossover: phase = -180 + phase margin")
    ax_p.legend(fontsize=8, loc="lower left")
    ax_p.set_ylabel("phase [deg]")
    ax_p.set_xlabel("omega [rad/s]")
    ax_p.grid(True, which="both", alpha=0.3)
    ax_n.plot([-1], [0], "r+", ms=12, mew=2)
    th = np.linspace(0, 2 * np.pi, 200)
    ax_n.plot(np.cos(th), np.sin(th), color="0.7", lw=0.6)
    ax_n.set_xlim(-3, 1)
    ax_n.set_ylim(-3, 3)
    ax_n.set_aspect("equal")
    ax_n.set_xlabel("Re L")
    ax_n.set_ylabel("Im L")
    ax_n.set_title("Nyquist (zoom around -1)")
    ax_n.grid(True, alpha=0.3)
    _save(fig, path)
    return fig


def plot_pole_map(analyses, path=None, title: str = "Closed-loop poles") -> Figure:
    """Closed-loop poles: s-plane for continuous loops, z-plane with the unit circle for discrete.

    Parameters
    ----------
    analyses : mapping label -> LoopAnalysis (or anything with ``poles`` and ``dt``), or sequence
    path : str or Path, optional
        PNG file to write.
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    items = _as_mapping(analyses)
    fig = _new_figure((11, 5))
    ax_s, ax_z = fig.subplots(1, 2)
    markers = "xo^sdv<>"
    for i, (label, a) in enumerate(items.items()):
        p = np.asarray(a.poles)
        dt = getattr(a, "dt", None)
        if dt is None:
            ax_s.plot(p.real, p.imag, markers[i % len(markers)], label=label, mfc="none")
        else:
            ax_z.plot(
                p.real, p.imag, markers[i % len(markers)], mfc="none", label=f"{label}: max|z| = {np.abs(p).max():.4f}"
            )
    ax_s.axvline(0.0, color="k", lw=0.6)
    ax_s.set_xlabel("Re s [1/s]")
    ax_s.set_ylabel("Im s [1/s]")
    ax_s.set_title(title + " (continuous)")
    ax_s.grid(True, alpha=0.3)
    if any(not ln.get_label().startswith("_") for ln in ax_s.lines):
        ax_s.legend(fontsize=8)
    th = np.linspace(0, 2 * np.pi, 400)
    ax_z.plot(np.cos(th), np.sin(th), "k", lw=0.8)
    ax_z.set_aspect("equal")
    ax_z.set_xlabel("Re z")
    ax_z.set_ylabel("Im z")
    ax_z.set_title(title + " (discrete)")
    ax_z.grid(True, alpha=0.3)
    ax_z.legend(fontsize=8)
    _save(fig, path)
    return fig


def plot_V(
    t, V=None, bound=None, path=None, t_start: float | None = None, title: str = "Lyapunov function V = z^T P z"
) -> Figure:
    """V along a trajectory with its exponential bound (log scale).

    Parameters
    ----------
    t : array_like, shape (n,)
        Time [s].
    V : array_like, shape (n,), or DecayCheck
        V [m^2]; for a :class:`~wbc_dmp.analysis.stability.DecayCheck` its ``V``, ``V_bound``
        and ``t_start`` are used.
    bound : array_like, shape (n,), optional
        Upper bound [m^2].
    path : str or Path, optional
    t_start : float, optional
        Start of the check (s <= s_eps) [s], drawn as a vertical line.
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    t = np.asarray(t, dtype=float)
    if hasattr(V, "V") and hasattr(V, "V_bound"):
        dc = V
        V, bound = dc.V, dc.V_bound if bound is None else bound
        t_start = dc.t_start if t_start is None else t_start
    V = np.asarray(V, dtype=float)
    fig = _new_figure((7, 4))
    ax = fig.subplots()
    pos = np.where(V > 0, V, np.nan)
    ax.semilogy(t, pos, label="V")
    if bound is not None:
        b = np.asarray(bound, dtype=float)
        ax.semilogy(t, np.where(b > 0, b, np.nan), "--", label="exp. bound")
    if t_start is not None and np.isfinite(t_start):
        ax.axvline(t_start, color="0.5", lw=0.8, ls=":", label="s <= s_eps")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("V [m^2]")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)
    return fig
