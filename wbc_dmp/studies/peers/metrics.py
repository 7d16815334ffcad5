"""The peers study's metrics of one trace (arrival, settling, distance at the deadline, shape against the
roto-dilated demonstration, peaks, step cost) and the rows of ``peers.csv`` they make."""

from __future__ import annotations

import math

import numpy as np

from ...dmp.spatial import rotodilation
from ..paper_setup import MU
from .methods import METHODS
from .tasks import Task


def arrival_times(t, x, target, x0, mu: float = MU):
    """(first entry, settle) times (s) of ``|target - x| < mu |target - x0|``, None when absent.

    Parameters
    ----------
    t : (n,) ; x, target : (n, d) ; x0 : (d,)
    """
    err = np.linalg.norm(target - x, axis=1)
    inside = err < mu * np.linalg.norm(target - x0, axis=1)
    if not inside.any():
        return None, None
    first = float(t[np.argmax(inside)])
    if not inside[-1]:
        return first, None
    out = np.nonzero(~inside)[0]
    settle = float(t[out[-1] + 1]) if out.size else float(t[0])
    return first, settle


def path_distance(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance (same unit) from each point (m, d) to the polyline ``path`` (p, d), shape (m,)."""
    a, b = path[:-1], path[1:]
    ab = b - a
    L2 = np.maximum(np.einsum("sd,sd->s", ab, ab), 1e-300)
    out = np.empty(len(points))
    for i0 in range(0, len(points), 256):
        P = points[i0 : i0 + 256]
        ap = P[:, None, :] - a[None]
        u = np.clip(np.einsum("msd,sd->ms", ap, ab) / L2, 0.0, 1.0)
        diff = ap - u[..., None] * ab[None]
        out[i0 : i0 + 256] = np.sqrt(np.min(np.einsum("msd,msd->ms", diff, diff), axis=1))
    return out


def demo_path_to(Y_demo: np.ndarray, x0: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The demonstration's path carried onto ``x0 -> goal`` by the roto-dilation (8), (n, d)."""
    S = rotodilation(Y_demo[-1] - Y_demo[0], goal - x0)
    return x0 + (Y_demo - Y_demo[0]) @ S.T


def metrics(task: Task, rec: dict, Y_demo: np.ndarray) -> dict:
    """The peers.csv metrics of one trace (see the module docstring)."""
    n, dt = task.n, task.dt
    t = np.arange(n) * dt
    x, xd, xdd = rec["x"], rec["xd"], rec["xdd"]
    x0 = x[0]
    ok = np.all(np.isfinite(x), axis=1)
    n_ok = int(np.argmin(ok)) if not ok.all() else n
    first, settle = arrival_times(t[:n_ok], x[:n_ok], task.target[:n_ok], x0)
    kT = min(int(round(task.final / dt)), n - 1)
    if first is None:
        k_stop = n_ok - 1
    else:
        k_stop = max(kT, int(round(first / dt)))
    k_stop = min(k_stop, n_ok - 1)
    win = slice(0, k_stop + 1)
    path = demo_path_to(Y_demo, x0, task.target[kT])
    pts = x[win]
    if len(pts) > 2000:
        pts = pts[np.linspace(0, len(pts) - 1, 2000).round().astype(int)]
    jerk = np.linalg.norm(np.diff(xdd[win], axis=0), axis=1) / dt
    sec = lambda v: (v - task.final) if v is not None else math.nan  # noqa: E731
    step_us = rec["step_s"][np.isfinite(rec["step_s"])] * 1e6
    return dict(
        arrival_error_s=sec(first),
        settle_error_s=sec(settle),
        error_at_deadline_mm=float(np.linalg.norm(task.target[kT] - x[kT]) * 1e3) if kT < n_ok else math.nan,
        shape_error_mm=float(np.mean(path_distance(pts, path)) * 1e3),
        max_speed=float(np.max(np.linalg.norm(xd[win], axis=1))),
        max_acceleration=float(np.max(np.linalg.norm(xdd[win], axis=1))),
        max_jerk=float(np.max(jerk)) if jerk.size else math.nan,
        step_median_us=float(np.median(step_us)) if step_us.size else math.nan,
        step_p99_us=float(np.percentile(step_us, 99)) if step_us.size else math.nan,
        converged=first is not None,
        _step_us=step_us,
    )


def task_rows(task: Task, methods: dict, recs: dict, Y_demo: np.ndarray, best: dict | None = None) -> list[dict]:
    """One peers.csv row per method of :data:`METHODS` for one task: its metrics, or
    ``converged = "unsupported"`` with the reason when the method could not be built."""
    rows = []
    for name in METHODS:
        m = methods.get(name, None)
        if m is None or isinstance(m, Exception):
            rows.append(
                dict(
                    method=name, task=task.name, converged="unsupported", note=str(m) if m is not None else "not built"
                )
            )
            continue
        rec = recs[name]
        mt = metrics(task, rec, Y_demo)
        note = []
        if rec["error"]:
            note.append(rec["error"])
        if not m.gives_acceleration:
            note.append("xdd by backward difference")
        if best and name in best:
            note.append(_variant_name(best[name]))
        if getattr(m, "errors", 0):
            t_e, msg = m.first_error or (math.nan, "")
            note.append(
                f"{m.errors} failed Ruckig calculations (the last trajectory followed), first at t = {t_e:.2f} s: {msg}"
            )
        rows.append(dict(method=name, task=task.name, **mt, note="; ".join(note)))
    return rows


def arrival_score(rows) -> float:
    """Mean |arrival error| (s) over rows, a row without arrival counting as 2 s (the horizon)."""
    v = [abs(r["arrival_error_s"]) if r["converged"] else 2.0 for r in rows]
    return float(np.mean(v)) if v else math.inf


def _variant_name(opt: dict) -> str:
    return " ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in opt.items())
