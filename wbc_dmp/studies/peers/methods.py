"""One adapter per method of the ``peers`` study, all with the same two verbs.

Every method is driven the same way by the study::

    m.reset(start, goal, deadline)                       # start, goal: (d,) m; deadline: s
    x, xd, xdd = m.step(dt, deadline, goal_meas, goal_vel)   # each (d,): m, m/s, m/s^2

and, optionally, ``m.initial() -> (x, xd, xdd)``, the reference at t = 0 when it is not the start
at rest (wbc-dmp's has the forcing term's acceleration).

``goal_meas`` is the measured goal position (d,) m; ``goal_vel`` its measured velocity (d,) m/s,
or ``None`` when the task gives no velocity (stationary target). The returned arrays may be the
adapter's own buffers: the caller copies what it keeps.

The peers are imported lazily (they are the ``bench`` extra, ``pip install "wbc-dmp[bench]"``): building
an adapter whose package is missing raises :class:`Unsupported` with the reason, the study writes an
``unsupported`` row instead of a silent gap, and says in one line which peers are missing and how to add
them (:func:`missing_peers`, :func:`missing_line`). The environment variable ``WBC_DMP_SKIP_PEERS``
(:data:`SKIP_ENV`, comma-separated method names) makes the study treat installed peers as missing: the run a
machine without them gets.

Choices that could be disputed (each is also stated in the REPORT section):

- **Ruckig** re-plans every cycle from its own last output state to the
  target state ``(p, v, a) = (g + v_g max(T_hat - t, 0), v_g, 0)``: the goal position predicted
  at the deadline with the measured velocity (constant-velocity prediction), the measured velocity,
  zero acceleration (no method is given a goal acceleration; a difference of the S-k target's
  velocity, redrawn every 10 ms, would be +-50 m/s^2 of noise). ``minimum_duration = T_hat - t``
  synchronises the arrival. Limits per axis, the same on every axis: the demonstration's peak
  speed, acceleration and jerk (norms, from ``np.gradient`` of the samples) scaled to the deadline
  (``(T_d / T_hat)^k`` for the k-th derivative) and to the goal's distance
  (``|g_pred - x0| / |g_d - x_d0|``, the dilation of (8)) (``limits="deadline"``), or the same
  with the time factor never below 1 (``limits="deadline-floor"``: never slower than the
  demonstration itself); the target velocity is clipped to 0.99 of the velocity limit (Ruckig
  rejects a target state outside its limits). Variants: the measured instead of the predicted goal
  (``goal_mode``), a zero target velocity (``target_velocity="zero"``).
- **movement_primitives** ``DMP`` (rk4-cython step, 100 weights per axis, its defaults otherwise).
  Its phase is ``exp(-alpha_z t / T)`` of the DMP's own clock, and the API offers two ways to change
  T mid-run: assigning ``execution_time_`` (the forcing term is rebuilt with the same weights, the
  clock keeps running, so the phase jumps) or restarting (``configure(start_y=y, start_yd=yd)`` +
  ``reset()`` with ``execution_time_ = T_hat - t``: the whole demonstrated shape is replayed from
  where the DMP is). ``mode`` chooses; the study reports both and keeps the better one. The goal is
  ``configure(goal_y=...)`` each step; the ``DMP`` takes no goal velocity, ``DMPWithFinalVelocity``
  (its moving-attractor variant, a quintic from start to goal, Euler-integrated at 1 ms) is given the
  measured one (``configure(goal_yd=...)``). ``final_velocity`` is ``imitate``'s
  ``allow_final_velocity`` (both demonstrations end in motion). It returns no acceleration: ``xdd``
  is the backward difference of its velocity.
- **pydmps** ``DMPs_discrete`` (100 basis functions, ``ay = 25``, ``by = ay / 4``): its time unit is
  one demonstration (``run_time = 1``), so it is built with ``dt = dt_control / T_d`` and its
  velocity and acceleration are converted (``xd = dy / T_d``, ``xdd = ddy tau / T_d^2``). Its
  per-step factor ``tau`` ("increase tau to make the system execute faster") is set each step to
  the remaining phase time over the remaining time, ``tau = T_d (1 - t_c) / (T_hat - t)`` with
  ``t_c = -ln(x) / ax`` (``mode="remaining"``; the nominal ``T_d / T_hat`` once the phase or the
  deadline is over), or always to the nominal ``T_d / T_hat`` (``mode="nominal"``); tau is kept
  within [0.05, 20] (pydmps integrates with one explicit Euler step per call). ``dmp.goal`` is set each step.
- **Goal for the DMP peers**: neither takes a goal velocity, so with a moving target they are given
  either the measured goal (``goal_mode="measured"``) or the same constant-velocity prediction at the
  deadline as Ruckig (``"predicted"``); the study reports both and keeps the better one.
- **wbc-dmp** gets the measurement as its ``Execution.step`` documents it: position and velocity
  (eqs. 21-22), position only for a stationary target.
"""

from __future__ import annotations

import importlib
import math
import os
from typing import Any

import numpy as np

from ...dmp import Dmp, Reference
from ...validation import choice

#: learned weights of the DMP peers, by (class, demonstration bytes, settings): a fit is
#: deterministic, and movement_primitives' (a pseudo-inverse) costs ~0.5 s for the E-3 demonstration
_FITS: dict = {}


def _cached_weights(key, fit):
    """``fit()`` once per key; a copy of the weights each time."""
    if key not in _FITS:
        _FITS[key] = np.array(fit(), copy=True)
    return _FITS[key].copy()


class Unsupported(RuntimeError):
    """The method cannot run here (its package is missing, or its API cannot express the task)."""


#: the peers' packages: method -> (the module its adapter imports, what ``pip install`` needs for it alone)
PEERS = {
    "ruckig": ("ruckig", "ruckig"),
    "movement_primitives": ("movement_primitives.dmp", "movement-primitives pytransform3d"),
    "pydmps": ("pydmps.dmp_discrete", "pydmps"),
}
#: the study's availability switch: peers (comma-separated method names of :data:`PEERS`) treated as not
#: installed even when they are
SKIP_ENV = "WBC_DMP_SKIP_PEERS"
#: what brings every peer
INSTALL_ALL = 'pip install "wbc-dmp[bench]"'


def skipped_peers() -> set[str]:
    """The peers :data:`SKIP_ENV` switches off (empty when it is unset)."""
    raw = os.environ.get(SKIP_ENV, "")
    names = {s.strip() for s in raw.split(",") if s.strip()}
    if names - set(PEERS):
        raise ValueError(f"{SKIP_ENV} must list peers among {', '.join(PEERS)}, got {raw!r}")
    return names


def import_peer(method: str):
    """The module ``method``'s adapter uses (:data:`PEERS`); :class:`Unsupported` when it is not installed
    (or switched off by :data:`SKIP_ENV`)."""
    module, pip = PEERS[method]
    if method in skipped_peers():
        raise Unsupported(f"{method} is not installed here ({SKIP_ENV}); pip install {pip}")
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        raise Unsupported(f"{method} is not installed ({exc.name}); pip install {pip}") from None


def missing_peers() -> list[str]:
    """The peers of :data:`PEERS` that cannot be imported here, in table order."""
    missing = []
    for method in PEERS:
        try:
            import_peer(method)
        except Unsupported:
            missing.append(method)
    return missing


def missing_line(missing: list[str]) -> str:
    """The one line the study prints (and writes in its report) when peers are missing."""
    return (
        f"peers not installed: {', '.join(missing)} (their rows are marked unsupported); add them with: {INSTALL_ALL}"
    )


def _predicted_goal(goal_meas, goal_vel, t, deadline, out):
    """``g + v_g max(T_hat - t, 0)`` into ``out`` (d,); the measurement itself without velocity."""
    out[:] = goal_meas
    if goal_vel is not None:
        out += goal_vel * max(deadline - t, 0.0)
    return out


def demo_peaks(t, Y):
    """Peak speed, acceleration and jerk norms of a demonstration (m/s, m/s^2, m/s^3).

    Derivatives by ``np.gradient`` (second-order central differences) of the samples.
    """
    d1 = np.gradient(Y, t, axis=0, edge_order=2)
    d2 = np.gradient(d1, t, axis=0, edge_order=2)
    d3 = np.gradient(d2, t, axis=0, edge_order=2)
    return tuple(float(np.max(np.linalg.norm(a, axis=1))) for a in (d1, d2, d3))


class WbcDmp:
    """wbc-dmp's own :class:`~wbc_dmp.dmp.Execution` (polynomial or exponential system).

    Parameters
    ----------
    name : str
        Method name in the tables.
    dmp : Dmp
        Learned from the task's demonstration.
    """

    gives_acceleration = True

    def __init__(self, name: str, dmp: Dmp):
        self.name = name
        self.dmp = dmp
        self.ref = Reference.zeros(dmp.n_dims)

    def reset(self, start, goal, deadline):
        self.ex = self.dmp.start(deadline, x0=np.asarray(start, float), goal=np.asarray(goal, float))

    def initial(self):
        """The reference at t = 0 (``Execution.reference``: its acceleration is not zero), as the
        closed loop of :mod:`wbc_dmp.sim.runner` hands it to the controller on the first tick."""
        ref = self.ex.reference()
        return ref.x, ref.xd, ref.xdd

    def step(self, dt, deadline, goal_meas, goal_vel):
        ref = self.ex.step(dt, deadline, goal_meas, goal_vel, out=self.ref)
        return ref.x, ref.xd, ref.xdd


class RuckigMethod:
    """Ruckig (community version) re-planning every cycle to the target state; see the module notes.

    Parameters
    ----------
    t_demo : array, shape (n,)
    Y_demo : array, shape (n, d)
        The demonstration: only its duration, length and peak derivatives are used.
    """

    name = "ruckig"
    gives_acceleration = True

    def __init__(
        self, t_demo, Y_demo, limits: str = "deadline", goal_mode: str = "predicted", target_velocity: str = "measured"
    ):
        choice("limits", limits, {"deadline", "deadline-floor"})
        choice("goal_mode", goal_mode, {"predicted", "measured"})
        choice("target_velocity", target_velocity, {"measured", "zero"})
        self.limit_mode, self.goal_mode, self.target_velocity = limits, goal_mode, target_velocity
        ruckig = self._rk = import_peer("ruckig")
        self.d = Y_demo.shape[1]
        self.T_d = float(t_demo[-1] - t_demo[0])
        self.L_d = float(np.linalg.norm(Y_demo[-1] - Y_demo[0]))
        self.peaks = demo_peaks(t_demo, Y_demo)
        self.inp = ruckig.InputParameter(self.d)
        self.otg = None
        self._g = np.zeros(self.d)
        self.errors = 0
        self.first_error = None

    def reset(self, start, goal, deadline):
        self.x0 = np.array(start, float)
        inp = self.inp
        inp.current_position = self.x0.tolist()
        inp.current_velocity = [0.0] * self.d
        inp.current_acceleration = [0.0] * self.d
        self.t = 0.0
        self.errors = 0
        self.first_error = None
        self.otg = None
        self.x = self.x0.copy()
        self.xd = np.zeros(self.d)
        self.xdd = np.zeros(self.d)

    def limits(self, goal, deadline):
        """Per-axis (v_max, a_max, j_max) for a goal (d,) and a deadline (s): see the module notes."""
        scale = max(float(np.linalg.norm(goal - self.x0)) / self.L_d, 1e-3)
        r = self.T_d / deadline
        if self.limit_mode == "deadline-floor":
            r = max(r, 1.0)
        v, a, j = self.peaks
        return v * scale * r, a * scale * r * r, j * scale * r**3

    def step(self, dt, deadline, goal_meas, goal_vel):
        rk = self._rk
        if self.otg is None:
            self.otg = rk.Ruckig(self.d)
            self._traj, self._spare = None, rk.Trajectory(self.d)
        inp = self.inp
        g = _predicted_goal(goal_meas, goal_vel if self.goal_mode == "predicted" else None, self.t, deadline, self._g)
        vmax, amax, jmax = self.limits(g, deadline)
        inp.max_velocity = [vmax] * self.d
        inp.max_acceleration = [amax] * self.d
        inp.max_jerk = [jmax] * self.d
        inp.target_position = g.tolist()
        if goal_vel is None or self.target_velocity == "zero":
            inp.target_velocity = [0.0] * self.d
        else:
            lim = 0.99 * vmax
            inp.target_velocity = [min(max(float(v), -lim), lim) for v in goal_vel]
        inp.target_acceleration = [0.0] * self.d
        inp.minimum_duration = max(deadline - self.t, 0.0)
        # the online loop of Ruckig's update(), written out with calculate() + at_time() so that a
        # failed calculation can keep following the last valid trajectory (update() raises and
        # leaves nothing to follow)
        try:
            ok = self.otg.calculate(inp, self._spare) in (rk.Result.Working, rk.Result.Finished)
        except rk.RuckigError as exc:
            ok = False
            if self.first_error is None:
                self.first_error = (self.t, str(exc).strip().splitlines()[0])
        self.t += dt
        if ok:
            self._traj, self._spare = self._spare, self._traj or rk.Trajectory(self.d)
            self._age = 0.0
        else:
            self.errors += 1
        if self._traj is None:  # nothing to follow yet: hold
            self.xd[:] = 0.0
            self.xdd[:] = 0.0
            return self.x, self.xd, self.xdd
        self._age += dt
        p, v, a = self._traj.at_time(self._age)[:3]
        self.x[:], self.xd[:], self.xdd[:] = p, v, a
        inp.current_position, inp.current_velocity, inp.current_acceleration = p, v, a
        return self.x, self.xd, self.xdd


class MovementPrimitivesMethod:
    """movement_primitives' ``DMP`` or ``DMPWithFinalVelocity``; see the module notes.

    Parameters
    ----------
    mode : {"execution_time", "restart"}
        How a new deadline reaches the DMP.
    goal_mode : {"predicted", "measured"}
    dmp : {"DMP", "DMPWithFinalVelocity"}
        The second is given the measured goal velocity (``configure(goal_yd=...)``).
    final_velocity : bool
        ``DMP.imitate(..., allow_final_velocity=...)`` (the demonstrations end in motion).
    """

    name = "movement_primitives"
    gives_acceleration = False

    def __init__(
        self,
        t_demo,
        Y_demo,
        mode: str = "execution_time",
        goal_mode: str = "predicted",
        dmp: str = "DMP",
        final_velocity: bool = False,
        n_weights: int = 100,
    ):
        mp_dmp = import_peer("movement_primitives")
        choice("mode", mode, {"execution_time", "restart"})
        choice("goal_mode", goal_mode, {"predicted", "measured"})
        choice("dmp", dmp, {"DMP", "DMPWithFinalVelocity"})
        self.mode, self.goal_mode, self.kind, self.final_velocity = mode, goal_mode, dmp, bool(final_velocity)
        self.d = Y_demo.shape[1]
        self.T_d = float(t_demo[-1] - t_demo[0])
        self._DMP = getattr(mp_dmp, dmp)
        self._t_demo = np.asarray(t_demo, float) - t_demo[0]
        self._Y_demo = np.asarray(Y_demo, float)
        self.n_weights = n_weights
        self.dmp = None
        self._dt = None
        self._g = np.zeros(self.d)

    def _build(self, dt):
        dmp = self._DMP(n_dims=self.d, execution_time=self.T_d, dt=dt, n_weights_per_dim=self.n_weights)

        def fit():
            if self.kind == "DMP":
                dmp.imitate(self._t_demo, self._Y_demo, allow_final_velocity=self.final_velocity)
            else:
                dmp.imitate(self._t_demo, self._Y_demo)
            return dmp.forcing_term.weights_

        key = ("mp", self.kind, self.final_velocity, self._t_demo.tobytes(), self._Y_demo.tobytes(), self.n_weights)
        dmp.forcing_term.weights_[:, :] = _cached_weights(key, fit)
        self.dmp = dmp
        self._dt = dt

    def reset(self, start, goal, deadline):
        self._start = np.array(start, float)
        self._goal0 = np.array(goal, float)
        self._T0 = float(deadline)
        self.dmp = None if self._dt is None else self.dmp
        self._pending = True

    def _begin(self, dt):
        if self.dmp is None or dt != self._dt:
            self._build(dt)
        dmp = self.dmp
        dmp.execution_time_ = self._T0
        dmp.configure(start_y=self._start.copy(), start_yd=np.zeros(self.d), goal_y=self._goal0.copy())
        dmp.reset()
        self.y, self.yd = self._start.copy(), np.zeros(self.d)
        self.xdd = np.zeros(self.d)
        self.t = 0.0
        self.t_origin = 0.0  # wall time of the current phase's start (restart mode)
        self.T_cur = self._T0  # the deadline the running phase was set for
        self._pending = False

    def step(self, dt, deadline, goal_meas, goal_vel):
        if self._pending:
            self._begin(dt)
        dmp = self.dmp
        if deadline != self.T_cur:
            if self.mode == "execution_time":
                dmp.execution_time_ = deadline
            else:
                # restart: a new phase from the current state, lasting the remaining time
                dmp.configure(start_y=self.y.copy(), start_yd=self.yd.copy())
                dmp.reset()
                dmp.execution_time_ = max(deadline - self.t, dt)
                self.t_origin = self.t
            self.T_cur = deadline
        g = (
            _predicted_goal(goal_meas, goal_vel, self.t, deadline, self._g)
            if self.goal_mode == "predicted"
            else goal_meas
        )
        if self.kind == "DMP":
            dmp.configure(goal_y=np.array(g, float))
        else:
            dmp.configure(
                goal_y=np.array(g, float), goal_yd=np.zeros(self.d) if goal_vel is None else np.array(goal_vel, float)
            )
        yd_prev = self.yd
        self.y, self.yd = dmp.step(self.y, self.yd)
        self.xdd = (self.yd - yd_prev) / dt
        self.t += dt
        return self.y, self.yd, self.xdd


class PydmpsMethod:
    """pydmps' ``DMPs_discrete`` with its per-step ``tau``; ``mode`` in {"remaining", "nominal"}."""

    name = "pydmps"
    gives_acceleration = True
    TAU_RANGE = (0.05, 20.0)

    def __init__(
        self, t_demo, Y_demo, mode: str = "remaining", goal_mode: str = "predicted", n_bfs: int = 100, ax: float = 1.0
    ):
        DMPs_discrete = import_peer("pydmps").DMPs_discrete
        choice("mode", mode, {"remaining", "nominal"})
        choice("goal_mode", goal_mode, {"predicted", "measured"})
        self.mode, self.goal_mode = mode, goal_mode
        self._cls = DMPs_discrete
        self.d = Y_demo.shape[1]
        self.T_d = float(t_demo[-1] - t_demo[0])
        self._Y_demo = np.asarray(Y_demo, float)
        self.n_bfs, self.ax = n_bfs, ax
        self.dmp = None
        self._dt = None
        self._g = np.zeros(self.d)
        self.xd = np.zeros(self.d)
        self.xdd = np.zeros(self.d)

    def _build(self, dt):
        # pydmps' time unit is one demonstration: run_time = 1 <-> T_d seconds
        dmp = self._cls(n_dmps=self.d, n_bfs=self.n_bfs, dt=dt / self.T_d, ax=self.ax)

        def fit():
            dmp.imitate_path(y_des=self._Y_demo.T.copy())
            return dmp.w

        dmp.w = _cached_weights(("pydmps", self._Y_demo.tobytes(), dt, self.T_d, self.n_bfs, self.ax), fit)
        self.dmp = dmp
        self._dt = dt

    def reset(self, start, goal, deadline):
        self._start = np.array(start, float)
        self._goal0 = np.array(goal, float)
        self._pending = True

    def _begin(self, dt):
        if self.dmp is None or dt != self._dt:
            self._build(dt)
        dmp = self.dmp
        dmp.y0 = self._start.copy()
        dmp.goal = self._goal0.copy()
        dmp.reset_state()
        self.t = 0.0
        self.tau = 1.0
        self._pending = False

    def step(self, dt, deadline, goal_meas, goal_vel):
        if self._pending:
            self._begin(dt)
        dmp = self.dmp
        if self.mode == "nominal":
            tau = self.T_d / deadline
        else:
            t_c = -math.log(dmp.cs.x) / dmp.cs.ax  # phase time elapsed, in demonstrations
            rem = deadline - self.t
            # after the phase's end or the deadline: the nominal factor (the attractor converges)
            tau = self.T_d * (1.0 - t_c) / rem if (t_c < 1.0 and rem > 0.5 * dt) else self.T_d / deadline
        lo, hi = self.TAU_RANGE
        self.tau = tau = min(max(tau, lo), hi)
        g = (
            _predicted_goal(goal_meas, goal_vel, self.t, deadline, self._g)
            if self.goal_mode == "predicted"
            else goal_meas
        )
        dmp.goal = np.array(g, float)
        y, dy, ddy = dmp.step(tau=tau)  # pydmps returns its own state arrays: copied below
        self.t += dt
        self.y = np.array(y)
        np.divide(dy, self.T_d, out=self.xd)
        np.multiply(ddy, tau / (self.T_d * self.T_d), out=self.xdd)
        return self.y, self.xd, self.xdd


METHODS = ("wbc-dmp-polynomial", "wbc-dmp-exponential", "ruckig", "movement_primitives", "pydmps")


def make_methods(t_demo, Y_demo, dmps: dict, variants: dict | None = None, only=METHODS):
    """Build every method for one demonstration.

    Parameters
    ----------
    t_demo : array, shape (n,) ; Y_demo : array, shape (n, d)
    dmps : dict
        ``{"wbc-dmp-polynomial": Dmp, "wbc-dmp-exponential": Dmp}`` learned from the same demo.
    variants : dict, optional
        Keyword arguments per peer name (``mode``, ``goal_mode``, ...).
    only : sequence of str
        Build only these methods.

    Returns
    -------
    dict
        name -> adapter, or name -> ``Unsupported`` (the reason) when it cannot be built.
    """
    variants = variants or {}
    out: dict[str, Any] = {}
    for name in only:
        try:
            if name.startswith("wbc-dmp"):
                out[name] = WbcDmp(name, dmps[name])
            elif name == "ruckig":
                out[name] = RuckigMethod(t_demo, Y_demo, **variants.get(name, {}))
            elif name == "movement_primitives":
                out[name] = MovementPrimitivesMethod(t_demo, Y_demo, **variants.get(name, {}))
            else:
                out[name] = PydmpsMethod(t_demo, Y_demo, **variants.get(name, {}))
        except Unsupported as exc:
            out[name] = exc
    return out
