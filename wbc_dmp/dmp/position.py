"""The position transformation system (7)/(21) of one run, in phase time, exact (no robot).

:class:`PositionSystem` shows the state ``e = x - g``, ``v = tau x'`` and the forcing inputs of one
execution, which :func:`.core.position_advance` advances over the sub-step grid of the run's
:class:`~wbc_dmp.dmp.clock.Clock` (phase and tau come from there; nothing about time is decided
here). Per sub-step it evaluates the forcing input ``F`` of (7)/(21) at the phase ``s_j``
(:func:`.core.forcing`) and applies the exact phase-time discretisation (:func:`.core.discretise`);
at the end of the step it writes ``x``, ``x' = v / tau`` and ``x'' = (dv/dtheta - v tau') / tau^2``.
This class takes the goal measurements (checks, faults, (22)) and builds the goal frame (8).

:class:`Reference` is the output handed to a tracking controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..validation import finite_array, real_array
from .goal import goal_estimate_gain
from .spatial import rotodilation


@dataclass
class Reference:
    """Cartesian reference handed to a tracking controller, shape (d,) each (SI units).

    ``block`` is an optional (3, d) array whose rows *are* ``x``, ``xd`` and ``xdd`` (as made
    by :meth:`zeros`): :meth:`Execution.step` then writes all three with one product. Assigning
    ``ref.x = ...`` writes the values into the row (a wrong shape raises), so the row stays part of
    the block. The block is dropped (set to None) when the three arrays are not its rows, e.g.
    after ``dataclasses.replace(ref, x=...)``; copies and pickles keep the rows as views of their
    own block.
    """

    x: np.ndarray
    xd: np.ndarray
    xdd: np.ndarray
    block: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        b = self.block
        if b is not None:
            rows = (self.x, self.xd, self.xdd)
            ok = (
                isinstance(b, np.ndarray)
                and b.ndim == 2
                and b.shape[0] == 3
                and b.flags.c_contiguous
                and b.dtype == np.float64
                and all(
                    isinstance(r, np.ndarray)
                    and r.base is b
                    and r.shape == b.shape[1:]
                    and r.ctypes.data == b[i].ctypes.data
                    for i, r in enumerate(rows)
                )
            )
            if not ok:
                self.block = None

    @classmethod
    def zeros(cls, d: int) -> Reference:
        """Zeros, with the three rows in one (3, d) ``block``."""
        b = np.zeros((3, d))
        return cls(b[0], b[1], b[2], b)

    def __setattr__(self, name, value):
        # a row of the block is written in place, not rebound: `ref.x = ...` must not detach it from
        # the block the step writes (and the controller reads)
        if name in _ROWS and self.__dict__.get("block") is not None:
            row = self.__dict__[name]
            a = real_array(name, value, str(row.shape))
            if a.shape != row.shape:
                raise ValueError(f"{name} must have shape {row.shape}, got {a.shape}")
            row[:] = a
            return
        object.__setattr__(self, name, value)

    def __getstate__(self):
        # numpy pickles and deep-copies a view as an independent array: keep only the block
        if self.block is None:
            return dict(self.__dict__)
        return {"block": self.block}

    def __setstate__(self, state):
        if "x" in state:
            self.__dict__.update(state)
            return
        b = state["block"]
        self.__dict__.update(x=b[0], xd=b[1], xdd=b[2], block=b)


_ROWS = ("x", "xd", "xdd")


class PositionSystem:
    """The position transformation system of one run, driven by a :class:`~.clock.Clock`.

    Parameters
    ----------
    dmp : Dmp
        The learned DMP (forcing weights, demonstration, config).
    clock : Clock
        The run's temporal core: its model and data are this system's too.
    x0 : array, shape (d,), optional
        The start: a constant of the execution's model, given to the :class:`~.clock.Clock`; another
        value here is a ValueError.
    goal : array, shape (d,), optional
        Goal (default: the demonstration's).

    Attributes (read them; do not write them)
    ----------
    x, v : array, shape (d,)
        Position and tau-scaled velocity (views of the execution's data).
    goal : array, shape (d,)
        Goal currently used (estimate (22) when a goal velocity is given).
    goal_faults : int
        Goal measurements that were not finite (the last valid goal was held).
    """

    def __init__(self, dmp, clock, x0=None, goal=None):
        cfg = dmp.config
        if x0 is not None and not np.array_equal(_vec("x0", x0, dmp.n_dims), np.asarray(clock.model.x0)):
            raise ValueError(f"x0: the start is the clock's (Clock(dmp, deadline, x0)), got {x0!r}")
        self.dmp = dmp
        self.cfg = cfg
        self.clock = clock
        self.d = d = dmp.n_dims
        self._eq22 = cfg.goal_estimate == "eq22"
        self._bind()
        data = clock.data
        self._x[:] = self.x0
        self._goal[:] = dmp.goal_demo if goal is None else _vec("goal", goal, d)
        np.asarray(data.goal_meas)[:] = self._goal
        self._set_goal_frame()

    def _bind(self):
        """Views of the data's arrays under the names the system always had."""
        data = self.clock.data
        self._zf = np.asarray(data.zf)
        self._z = self._zf[:2]
        self._x = np.asarray(data.x)
        self._goal = np.asarray(data.goal)
        self._psi = np.asarray(data.psi)
        self._delta = np.asarray(data.delta)
        self._SBT = np.asarray(data.SBT)
        self._S_aug = np.asarray(data.S_aug)
        self._ref = np.asarray(data.ref)

    def __getstate__(self):
        state = self.__dict__.copy()
        for k in ("_zf", "_z", "_x", "_goal", "_psi", "_delta", "_SBT", "_S_aug", "_ref"):
            state.pop(k, None)
        return state

    def __setstate__(self, state):
        """Copies (``copy.deepcopy``, pickle) get their own views of their own buffers."""
        self.__dict__.update(state)
        self._bind()

    # -------------------------------------------------------------- the state, read from data
    x0 = property(lambda self: np.asarray(self.clock.model.x0), doc="The start (d,) (m).")
    v = property(lambda self: self._zf[1], doc="tau-scaled velocity (d,), a view of the state.")
    goal_faults = property(lambda self: self.clock.data.goal_faults)
    _tol2 = property(lambda self: self.clock.data.tol2)
    _delta_norm = property(lambda self: self.clock.data.delta_norm)
    _has_gd = property(lambda self: bool(self.clock.data.has_gd))
    _K = property(lambda self: self.clock.model.K)
    _D = property(lambda self: self.clock.model.D)

    @property
    def x(self) -> np.ndarray:
        """Position (d,) (m), a view of the state (``x += dx`` writes it)."""
        return self._x

    @x.setter
    def x(self, value) -> None:
        if value is not self._x:
            self._x[:] = value

    @property
    def goal(self) -> np.ndarray:
        """Goal in use (d,) (m), a view of the state."""
        return self._goal

    @property
    def _Fa_valid(self) -> bool:
        """Whether the forcing input cached for the next step's start is current."""
        return bool(self.clock.data.Fa_valid)

    @_Fa_valid.setter
    def _Fa_valid(self, value: bool) -> None:
        self.clock.data.Fa_valid = bool(value)

    @property
    def _y_phase(self) -> float:
        """Phase of the kernel values in ``_psi``."""
        return self.clock.data.y_phase

    @_y_phase.setter
    def _y_phase(self, value: float) -> None:
        self.clock.data.y_phase = float(value)

    # -------------------------------------------------------------- helpers
    def _set_goal_frame(self, goal: list | None = None) -> None:
        """Recompute everything that depends on the goal (``goal``, default the goal in use): S (eq. 8),
        the input map, (12)'s axes (:func:`.core.goal_frame`; S of any d other than 3, or of an
        antiparallel goal, from :func:`.spatial.rotodilation`)."""
        clock = self.clock
        if goal is not None:
            self._goal[:] = goal
        if not clock.core.goal_frame(clock.model, clock.data):
            self._generic_frame()

    def _generic_frame(self) -> None:
        """The goal frame's S for any case :func:`.core.goal_frame` leaves to its caller: the generic (8)
        (d other than 3, or an antiparallel goal) or the identity (``spatial="none"``)."""
        clock = self.clock
        core, m, data = clock.core, clock.model, clock.data
        if self.cfg.spatial == "rotodilation":
            S = rotodilation(self.dmp.goal_demo - self.dmp.x0_demo, self._delta)
        else:
            S = np.eye(self.d)
        core.set_frame(m, data, S)

    def kernels(self, s: float, out: np.ndarray) -> np.ndarray:
        """Kernel values ``psi_i = exp(-h_i (s - c_i)^2)`` up to a common factor (the largest is 1) at
        phase s into ``out`` (n_kernels,) (:func:`.core.kernels`)."""
        self.clock.core.kernels(self.clock.model, float(s), out)
        return out

    # -------------------------------------------------------------- the baseline's predictor
    def predict_finish_time(self, tau: float, dt: float, max_time: float | None = None) -> float:
        """Forward-simulate the rest of the run with constant ``tau`` (the predictor of (9)).

        Returns the predicted time (s, from the start) of convergence, or ``t + max_time`` when
        it does not converge within ``max_time`` (default ``10 T_d``). The state is not changed.
        """
        max_time = 10.0 * self.dmp.duration if max_time is None else max_time
        c = self.clock
        return c.core.predict_finish_time(c.model, c.data, float(tau), float(dt), float(max_time))

    def reference(self, out: Reference | None = None) -> Reference:
        """The reference at the current time without advancing: ``x``, ``v / tau`` and the
        acceleration with tau held (use it for the first tick of a loop; :meth:`step` returns
        the next ones)."""
        if out is None:
            out = Reference.zeros(self.d)
        c = self.clock
        B = out.block
        c.core.position_reference(c.model, c.data, self._ref if B is None else B)
        if B is None:
            out.x[:], out.xd[:], out.xdd[:] = self._ref
        return out

    # -------------------------------------------------------------- the step
    def take_goal(self, dt: float, deadline: float, goal=None, goal_velocity=None) -> None:
        """Take this step's goal measurement and goal velocity (before the clock advances).

        ``goal`` (d,) and ``goal_velocity`` (d,) are as in :meth:`~.primitive.Execution.step`:
        a non-finite measurement is held over and counted in ``goal_faults``; a wrong shape is
        a programming error (ValueError). With a goal velocity and ``goal_estimate="eq22"`` the
        estimate (22) is evaluated at the clock's current ``t`` when a measurement arrives or the
        deadline (s) jumps, and held in between (:func:`.core.take_measurements`, :func:`.core.use_goal`).
        """
        c = self.clock
        core, m, data = c.core, c.model, c.data
        has_g = goal is not None
        has_v = goal_velocity is not None
        g = self._vector("goal", goal) if has_g else self._goal
        gv = self._vector("goal_velocity", goal_velocity) if has_v else self._goal
        jump = abs(deadline - data.last_deadline) > m.max_rate * dt
        r = core.take_goal(m, data, g, has_g, gv, has_v, self._eq22, jump)
        if r == 2:
            # eq. (22), evaluated when a measurement arrives or the deadline jumps, and held in
            # between (a smoothly moving deadline moves the estimate by far less than the goal's
            # own motion between two measurements)
            if core.use_goal(m, data, goal_estimate_gain(data.t, deadline, self.cfg.prediction_horizon)):
                self._set_goal_frame()
        elif r == 1:
            self._generic_frame()

    def _vector(self, name: str, value) -> np.ndarray:
        """``value`` as a float64 array of shape (d,) (a wrong shape is a ValueError naming ``name``)."""
        a = value if type(value) is np.ndarray and value.dtype == np.float64 else _as_vector(name, value, self.d)
        if a.shape != (self.d,):
            raise ValueError(f"{name} must have shape ({self.d},), got {a.shape}")
        return a

    def advance(self, out: Reference) -> bool:
        """Walk the clock's sub-step grid of this step (after :meth:`.Clock.advance`), write the
        outputs into ``out`` and return whether ``|g - x| < mu |g - x0|`` now
        (:func:`.core.position_advance`)."""
        c = self.clock
        B = out.block
        done = c.core.position_advance(c.model, c.data, self._ref if B is None else B)
        if B is None:
            out.x[:], out.xd[:], out.xdd[:] = self._ref
        return bool(done)


def _usable(values: list) -> bool:
    """A measurement whose squared norm is finite: no NaN or inf, and no overflow in the
    products that use it (no floating-point warning either)."""
    h = math.hypot(*values)
    return math.isfinite(h * h)


def _as_vector(name, value, d):
    return real_array(name, value, f"({d},)")


def _vec(name, value, d):
    a = finite_array(name, value, 1)
    if a.shape != (d,):
        raise ValueError(f"{name} must have shape ({d},), got {a.shape}")
    return a.copy()
