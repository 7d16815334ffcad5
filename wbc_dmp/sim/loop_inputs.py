"""The closed loop's checks of what it is given: argument types, the demonstration's placement, the deadline."""

from __future__ import annotations

import math

import numpy as np

from ..dmp import Dmp

#: how many times the arm's reach a demonstration's start or end may lie from the shoulder (ClosedLoop)
PLAUSIBLE_REACH = 2.0


def _check_demo_placement(dmp: Dmp, shell) -> None:
    """A ValueError when the demonstration's start or end (its raw coordinates, m) lies farther than
    :data:`PLAUSIBLE_REACH` times the arm's reach from its shoulder: implausible in metres."""
    centre, radius = np.asarray(shell.centre, float), float(shell.radius)
    for what, x in (("start", dmp.x0_demo), ("end", dmp.goal_demo)):
        d = float(np.linalg.norm(np.asarray(x, float) - centre))
        if not d <= PLAUSIBLE_REACH * radius:
            raise ValueError(
                f"dmp: its demonstration's {what} ({', '.join(f'{v:.4g}' for v in x)}) is {d:.4g} m from the arm's "
                f"shoulder, more than {PLAUSIBLE_REACH:g} x its reach ({radius:.3g} m): implausible in metres (a "
                "demonstration in millimetres? positions must be in metres, robot base frame)"
            )


def _check_type(name: str, value, cls, what: str) -> None:
    if not isinstance(value, cls):
        raise TypeError(f"{name} must be {what}, got {type(value).__name__}")


def _check_sensor(sensor) -> None:
    """A target sensor has ``poll(t)``, ``reset()``, a sample ``period`` > 0 (s) and a ``target`` with
    ``position(t)`` (:class:`~wbc_dmp.sim.target.TrackerSensor` has them all)."""
    missing = [m for m in ("poll", "reset") if not callable(getattr(sensor, m, None))]
    if not callable(getattr(getattr(sensor, "target", None), "position", None)):
        missing.append("target.position")
    if missing:
        raise TypeError(
            f"sensor must be a TrackerSensor (poll(t), reset(), period, target.position(t)), got "
            f"{type(sensor).__name__} without {', '.join(missing)}"
        )
    p = getattr(sensor, "period", None)
    if isinstance(p, bool) or not isinstance(p, (int, float, np.integer, np.floating)) or not 0.0 < p < math.inf:
        raise ValueError(f"sensor: its period must be a time > 0 (s), got {p!r}")


def _deadline_profile(deadline):
    """``deadline`` as a callable ``t -> T_hat``: a number is a constant deadline (s, finite and > 0)."""
    if isinstance(deadline, (int, float, np.integer, np.floating)) and not isinstance(deadline, bool):
        T = float(deadline)
        if not (math.isfinite(T) and T > 0.0):
            raise ValueError(f"deadline must be a time > 0 (s) or a callable t -> T_hat, got {deadline!r}")

        def constant(t: float) -> float:
            return T

        return constant
    if not callable(deadline):
        raise TypeError(f"deadline must be a time > 0 (s) or a callable t -> T_hat (s), got {type(deadline).__name__}")
    return deadline


#: what a requested deadline <= 0 s (before the start: already past) is handed on as
MIN_DEADLINE = 1e-6


def _safe_deadline(T_hat, T_last) -> float:
    """A deadline the DMP accepts for a requested one that is not a time > 0 (see ``RunLog.deadline_faults``)."""
    try:
        T = float(T_hat)
    except (TypeError, ValueError):  # not a real scalar: held like a NaN
        T = math.nan
    if math.isnan(T) or T == math.inf:
        T = T_last if 0.0 < T_last < math.inf else MIN_DEADLINE
    return max(T, MIN_DEADLINE)
