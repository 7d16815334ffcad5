"""Fault injection: the vocabulary of ``wbc-dmp run --fault KIND[:ARG][@T]`` and of the robustness campaign.

Every fault acts on a real component, the way it would fail in a cell; none replaces one:

============================  =========  =========================================================================
kind                          ARG        what happens (from time T, default: half the first deadline)
============================  =========  =========================================================================
``dropout``                   s (1.5)    the tracker delivers nothing for ARG s (>= 1 s), then comes back
``lost``                      --         the tracker goes silent for good
``noise``                     x (10)     measurement noise times ARG, for the whole run
``sample-loss``               p (0.2)    each sample lost with probability ARG, for the whole run
``nan``                       p (0.05)   each sample arrives as NaN with probability ARG
``outliers``                  p (0.05)   each sample is an outlier (0.2 m off) with probability ARG
``jump``                      m (1.0)    the object teleports ARG m sideways (+y) at T
``qp-fail``                   ticks (50) ProxQP fails (an iteration budget of 1, tolerance 0) on ARG ticks
``qp-fail-relaxed``           ticks (50) the main and the relaxed (closest feasible) QP both fail on ARG ticks
``qp-nan``                    ticks (50) the QP solution is NaN but reported as solved, ARG ticks
``dmp-nan``                   ticks (50) the DMP's reference is NaN on ARG ticks
============================  =========  =========================================================================

The QP faults run ProxQP for real with a budget it cannot meet (it then reports
``PROXQP_MAX_ITER_REACHED``) or overwrite its solution after a real solve; the controller's fallback
chain (cold retry, relaxed, braking) takes it from there. The sensor faults are the
:class:`~wbc_dmp.sim.target.TrackerSensor`'s own options.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: kind -> (ARG's meaning, default ARG, lower bound of ARG, upper bound, description)
FAULT_KINDS: dict[str, tuple[str, float | None, float, float, str]] = {
    "dropout": ("seconds", 1.5, 1.0, 1e6, "the tracker delivers nothing for ARG s (>= 1), then comes back"),
    "lost": ("", None, 0.0, 0.0, "the tracker goes silent for good"),
    "noise": ("factor", 10.0, 0.0, 1e6, "measurement noise x ARG"),
    "sample-loss": ("probability", 0.2, 0.0, 1.0, "each sample lost with probability ARG"),
    "nan": ("probability", 0.05, 0.0, 1.0, "each sample NaN with probability ARG"),
    "outliers": ("probability", 0.05, 0.0, 1.0, "each sample an outlier (0.2 m) with probability ARG"),
    "jump": ("metres", 1.0, 0.0, 100.0, "the object teleports ARG m sideways (+y) at T"),
    "qp-fail": ("ticks", 50, 1, 10**9, "ProxQP fails (iteration budget 1) for ARG ticks from T"),
    "qp-fail-relaxed": ("ticks", 50, 1, 10**9, "the main and the relaxed QP both fail for ARG ticks"),
    "qp-nan": ("ticks", 50, 1, 10**9, "a NaN QP solution reported as solved, ARG ticks"),
    "dmp-nan": ("ticks", 50, 1, 10**9, "the DMP's reference is NaN for ARG ticks"),
}
_QP_KINDS = frozenset({"qp-fail", "qp-fail-relaxed", "qp-nan"})
TICK_KINDS = (*sorted(_QP_KINDS), "dmp-nan")


def fault_help() -> str:
    """One line per kind, for ``--help``."""
    lines = []
    for k, (what, default, _, _, desc) in FAULT_KINDS.items():
        arg = f":{what.upper()} (default {default:g})" if default is not None else ""
        lines.append(f"  {k}{arg}: {desc}")
    return "\n".join(lines)


@dataclass(frozen=True)
class Fault:
    """One injected fault: ``kind`` (a key of :data:`FAULT_KINDS`), its argument and start time (s).

    ``t_start`` None means: half the run's first deadline (:meth:`FaultPlan.resolve`)."""

    kind: str
    arg: float | None = None
    t_start: float | None = None

    def __post_init__(self):
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"fault kind must be one of {sorted(FAULT_KINDS)}, got {self.kind!r}")
        what, default, lo, hi, _ = FAULT_KINDS[self.kind]
        if self.arg is None:
            object.__setattr__(self, "arg", default)
        elif default is None:
            raise ValueError(f"fault {self.kind!r} takes no argument, got {self.arg!r}")
        else:
            a = self.arg
            if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a) or not lo <= a <= hi:
                raise ValueError(f"fault {self.kind!r}: ARG ({what}) must be in [{lo:g}, {hi:g}], got {a!r}")
            if self.kind in TICK_KINDS:
                if a != int(a):
                    raise ValueError(f"fault {self.kind!r}: ARG (ticks) must be an integer, got {a!r}")
                object.__setattr__(self, "arg", int(a))
        if self.t_start is not None and not (math.isfinite(self.t_start) and self.t_start >= 0.0):
            raise ValueError(f"fault {self.kind!r}: T (start time, s) must be >= 0, got {self.t_start!r}")

    def __str__(self) -> str:
        s = self.kind if FAULT_KINDS[self.kind][1] is None else f"{self.kind}:{self.arg:g}"
        return s if self.t_start is None else f"{s}@{self.t_start:g}"


def parse_fault(text: str) -> Fault:
    """``"KIND[:ARG][@T]"`` -> :class:`Fault`; a ValueError names the part that is wrong."""
    body, _, at = str(text).strip().partition("@")
    kind, _, arg = body.partition(":")
    if kind not in FAULT_KINDS:
        raise ValueError(f"fault kind must be one of {', '.join(FAULT_KINDS)}, got {kind!r} (in {text!r})")
    value: float | None = None
    if arg:
        try:
            value = float(arg)
        except ValueError:
            raise ValueError(f"fault {kind!r}: ARG must be a number, got {arg!r} (in {text!r})") from None
    t_start = None
    if at:
        try:
            t_start = float(at)
        except ValueError:
            raise ValueError(f"fault {kind!r}: T after '@' must be a time in s, got {at!r} (in {text!r})") from None
    return Fault(kind, value, t_start)


class _QpFault:
    """Stands in front of one ProxQP solver (delegating everything) and, while armed, makes it fail:
    ``mode="fail"`` solves with an iteration budget of 1 and a zero tolerance (ProxQP reports
    MAX_ITER_REACHED), ``mode="nan"`` solves for real and then overwrites the solution with NaN."""

    def __init__(self, qp, mode: str):
        self._qp = qp
        self.mode = mode
        self.armed = False

    def __getattr__(self, name):
        return getattr(self._qp, name)

    def solve(self):
        qp = self._qp
        if not self.armed:
            return qp.solve()
        if self.mode == "nan":
            qp.solve()
            qp.results.x[:] = math.nan
            return None
        st = qp.settings
        keep = (st.max_iter, st.max_iter_in, st.eps_abs)
        st.max_iter, st.max_iter_in, st.eps_abs = 1, 1, 0.0
        try:
            qp.solve()
        finally:
            st.max_iter, st.max_iter_in, st.eps_abs = keep
        return None


class FaultPlan:
    """The faults of one run, applied to the loop's sensor, target, controller and reference.

    Parameters
    ----------
    faults : sequence of Fault
    """

    def __init__(self, faults=()):
        self.faults = tuple(f if isinstance(f, Fault) else parse_fault(f) for f in faults)
        self._windows: list = []
        self._qp_main: _QpFault | None = None
        self._qp_relaxed: _QpFault | None = None
        self.injected_ticks = 0

    def __bool__(self) -> bool:
        return bool(self.faults)

    def __str__(self) -> str:
        return ";".join(str(f) for f in self.faults)

    def resolve(self, first_deadline: float) -> FaultPlan:
        """A copy with every unset start time set to half of ``first_deadline`` (s)."""
        t = 0.5 * float(first_deadline)
        return FaultPlan([f if f.t_start is not None else Fault(f.kind, f.arg, t) for f in self.faults])

    def check_start_times(self, t_end: float) -> None:
        """Raise a ValueError naming the first fault that starts after ``t_end`` (s): it would never fire
        (an unset start time counts as 0 here; :meth:`resolve` sets it)."""
        for f in self.faults:
            t0 = f.t_start or 0.0
            if t0 > t_end + 1e-9:
                raise ValueError(
                    f"fault {str(f)!r}: starts at {t0:g} s, after the run's end at {t_end:g} s, so it would never "
                    f"fire (give T <= {t_end:g} with KIND[:ARG]@T)"
                )

    # ---------------------------------------------------------------- sensor and target
    def sensor_kwargs(self, base: dict) -> dict:
        """:class:`~wbc_dmp.sim.target.TrackerSensor` keyword arguments with the sensor faults added."""
        kw = dict(base)
        blackouts = list(kw.get("blackouts", ()))
        for f in self.faults:
            t0 = f.t_start or 0.0
            if f.kind == "dropout":
                blackouts.append((t0, t0 + float(f.arg)))
            elif f.kind == "lost":
                blackouts.append((t0, math.inf))
            elif f.kind == "noise":
                kw["noise_std"] = kw.get("noise_std", 0.00025) * float(f.arg)
            elif f.kind == "sample-loss":
                kw["dropout"] = min(1.0, kw.get("dropout", 0.0) + float(f.arg))
            elif f.kind == "nan":
                kw["nan_rate"] = kw.get("nan_rate", 0.0) + float(f.arg)
            elif f.kind == "outliers":
                kw["jump_rate"] = kw.get("jump_rate", 0.0) + float(f.arg)
        if blackouts:
            kw["blackouts"] = tuple(blackouts)
        return kw

    def target(self, target):
        """``target`` with the ``jump`` faults applied (a :class:`~wbc_dmp.sim.target.JumpTarget` each)."""
        from .target import JumpTarget

        for f in self.faults:
            if f.kind == "jump":
                target = JumpTarget(target, f.t_start or 0.0, [0.0, float(f.arg), 0.0])
        return target

    # ---------------------------------------------------------------- controller and DMP
    def attach(self, ctrl) -> None:
        """Put the QP faults in front of the controller's solvers (idempotent)."""
        if any(f.kind in _QP_KINDS for f in self.faults) and self._qp_main is None:
            # unarmed until tick() arms them (and sets the main solver's mode for the tick)
            self._qp_main = ctrl._qp = _QpFault(ctrl._qp, "fail")
            self._qp_relaxed = ctrl._qp_relaxed = _QpFault(ctrl._qp_relaxed, "fail")
        dt = ctrl.dt
        self._windows = []
        for f in self.faults:
            if f.kind in TICK_KINDS:
                k0 = math.ceil((f.t_start or 0.0) / dt - 1e-9)
                self._windows.append((f.kind, k0, k0 + int(f.arg)))
        self.injected_ticks = 0

    def spoils_reference(self, k: int) -> bool:
        """Whether the DMP's reference for tick ``k`` is to be made NaN (a ``dmp-nan`` window holds ``k``)."""
        return any(kind == "dmp-nan" and a <= k < b for kind, a, b in self._windows)

    def tick(self, k: int) -> None:
        """Arm the controller faults whose window holds tick ``k`` (before its controller runs); the DMP's
        are asked for with :meth:`spoils_reference`."""
        if not self._windows:
            return
        active = {kind for kind, a, b in self._windows if a <= k < b}
        main, relaxed = self._qp_main, self._qp_relaxed
        if main is not None and relaxed is not None:
            nan_now = "qp-nan" in active and not active & {"qp-fail", "qp-fail-relaxed"}
            main.mode = "nan" if nan_now else "fail"
            main.armed = bool(active & _QP_KINDS)
            relaxed.armed = "qp-fail-relaxed" in active
        if active:
            self.injected_ticks += 1
