"""The position transformation system (7)/(21) of one run, in phase time, exact (no robot).

:class:`PositionSystem` holds the state ``e = x - g``, ``v = tau x'`` and the forcing inputs
of one execution, and advances them over the sub-step grid of the run's
:class:`~wbc_dmp.dmp.clock.Clock` (phase and tau come from there; nothing about time is
decided here). Per sub-step it evaluates the forcing input ``F`` of (7)/(21) at the phase
``s_j`` and applies the exact phase-time discretisation of :class:`.transform.Discretisation`;
at the end of the step it writes ``x``, ``x' = v / tau`` and
``x'' = (dv/dtheta - v tau') / tau^2`` with one product.

:class:`Reference` is the output handed to a tracking controller.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from dataclasses import dataclass, field

import numpy as np

from ..validation import finite_array, real_array
from . import compiled
from .goal import goal_estimate_gain
from .spatial import rotodilation, rotodilation3_values, unit3
from .transform import Discretisation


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
        The run's temporal core; this system reads ``s``, ``tau`` and the sub-step grid from it.
    x0, goal : array, shape (d,), optional
        Start (default: the demonstration's) and goal (default: the demonstration's).

    Attributes (read them; do not write them)
    ----------
    x, v : array, shape (d,)
        Position and tau-scaled velocity.
    goal : array, shape (d,)
        Goal currently used (estimate (22) when a goal velocity is given).
    goal_faults : int
        Goal measurements that were not finite (the last valid goal was held).
    """

    # attributes that are views of other attributes: numpy's deepcopy/pickle would detach them
    # (and _frame, the compiled goal frame bound to these arrays, and its bound take)
    _VIEWS = ("_z", "v", "_FF", "_Fa", "_Fb", "_S", "_S_aug_flat", "_SBT_top", "_u", "_frame", "_frame_take")

    def _bind_views(self):
        d = self.d
        zf = self._zf
        self._z = zf[:2]
        self.v = zf[1]
        self._FF = zf[2:4]
        self._Fa = zf[2]
        self._Fb = zf[3]
        self._S = self._S_aug[:, :d]
        self._S_aug_flat = self._S_aug.reshape(-1)
        self._SBT_top = self._SBT[:d]
        self._u = self._y[:d]
        if "_gd" in self.__dict__:  # (__init__ binds the frame once its arrays exist)
            self._bind_frame()

    def _bind_frame(self):
        self._frame = None
        self._frame_take = None  # _frame.take when take_goal's common case is compiled (no (22) in the DMP)
        if self._frame_c and compiled._goal is not None:
            self._frame = compiled._goal.GoalFrame(
                self._demo_unit,
                self._x0_list,
                self.cfg.mu,
                self.x,
                self._delta,
                self._S_aug_flat,
                self._BT,
                self._SBT_top,
                self._zf,
                self.goal,
                self._gd,
            )
            if not self._eq22:
                self._frame_take = self._frame.take

    def __getstate__(self):
        state = self.__dict__.copy()
        for k in self._VIEWS:
            state.pop(k, None)
        return state

    def __setstate__(self, state):
        """Copies (``copy.deepcopy``, pickle) get their own views of their own buffers."""
        self.__dict__.update(state)
        self._bind_views()

    def __init__(self, dmp, clock, x0=None, goal=None):
        cfg = dmp.config
        self.dmp = dmp
        self.cfg = cfg
        self.clock = clock
        d = dmp.n_dims
        self.d = d
        self.x0 = dmp.x0_demo.copy() if x0 is None else _vec("x0", x0, d)
        self.goal = dmp.goal_demo.copy() if goal is None else _vec("goal", goal, d)
        self._goal_list = self.goal.tolist()
        self._goal_used_list = self.goal.tolist()
        self._gd_list = [0.0] * d
        self._zero = np.zeros(d)
        self.x = self.x0.copy()
        self._zf = np.zeros((5, d))  # rows: e = x - goal, v, F_a, F_b, goal (one product per step)
        self.goal_faults = 0
        self._K = cfg.K
        self._D = cfg.damping
        self._disc = Discretisation(cfg.K, cfg.damping)
        self._s_list = dmp._s_table.tolist()
        self._has_gd = False
        # preallocated work arrays
        n_k = dmp.forcing.centres.shape[0]
        self._delta = np.empty(d)
        self._delta_demo = dmp.goal_demo - dmp.x0_demo
        self._delta_demo_list = self._delta_demo.tolist()
        self._demo_unit = unit3(self._delta_demo_list) if d == 3 and cfg.spatial == "rotodilation" else None
        self._x0_list = self.x0.tolist()
        self._BT = np.empty((d + 1, n_k))  # B^T psi -> [W^T psi, total]
        self._BT[:d] = dmp.forcing.weights.T
        self._BT[d] = 1.0
        self._S_aug = np.zeros((d, d + 1))  # [S | -delta], S the roto-dilation (8), written in place
        self._S_aug[:, :d] = np.eye(d)
        # [S_aug B^T; 1^T]: psi -> [u; total] with F = K (s / total) u, refreshed on a goal change
        self._SBT = np.empty((d + 1, n_k))
        self._SBT[d] = 1.0
        self._c_last = 0.0  # K s / total of the last forcing evaluation (reused on a goal change)
        self._y_phase = math.nan  # phase of that evaluation
        self._psi = np.empty(n_k)
        fc = dmp.forcing
        # -h (s - c)^2 = [s^2, s, 1] @ expo
        self._expo = np.stack([-fc.widths, 2.0 * fc.widths * fc.centres, -fc.widths * fc.centres**2])
        self._s3 = np.ones(3)
        self._y = np.empty(d + 1)  # [u; total] of the last forcing evaluation
        # the goal frame in _goal.c (compiled.goal_kernels), when built and selected: d = 3, (8)
        self._frame_c = self._demo_unit is not None and compiled.goal_kernels() is not None
        self._bind_views()
        # one step: [e'; v'; F_a'] = M3 @ [e; v; F_a; F_b; g], M3 = [[P | G | 0]; [0 0 0 1 0]]
        # (the discretisation, plus F_b carried into the next step's F_a), refreshed when h changes
        self._M3 = np.zeros((3, 5))
        self._M3[2, 3] = 1.0
        self._M3_h = math.nan
        self._tmp3 = np.empty((3, d))
        # [x; xd; xdd] = O @ [e; v; F_a; F_b; g]; O depends on tau and taudot only (cached)
        self._O = np.zeros((3, 5))
        self._O[0, 0] = self._O[0, 4] = 1.0
        self._O_key = (math.nan, math.nan)
        self._gd = np.zeros(d)
        self._kgd = np.zeros(d)  # the feedback term of (21), D tau gd (or D gd), cached
        self._k_gd = math.nan  # the factor it was computed with (nan: stale)
        self._eq22 = cfg.goal_estimate == "eq22"
        self._inv_delta = np.zeros(d)
        self._Fa_valid = False
        self._bind_frame()
        self._set_goal_frame()

    # -------------------------------------------------------------- helpers
    def _set_goal_frame(self, goal: list | None = None):
        """Recompute everything that depends on the goal: S (eq. 8), the input map, (12)'s axes.

        ``goal`` is ``self.goal.tolist()`` when the caller has it. Scalar arithmetic: for a
        handful of coordinates it is cheaper than numpy's calls (this runs at the goal
        sensor's rate). For d = 3 and the roto-dilation, ``_goal.GoalFrame.set`` does the same
        arithmetic in one call (S, ``[S | -delta]``, its product with the weights, ``zf``) when
        built and selected (:func:`.compiled.goal_kernels`); this body is its reference.
        """
        cfg, d = self.cfg, self.d
        if goal is None:
            goal = self.goal.tolist()
        dl = [g - x for g, x in zip(goal, self._x0_list, strict=False)]
        nd = math.hypot(*dl)
        self._delta_norm = nd
        m = cfg.mu * nd
        self._tol2 = m * m  # (a float ** raises on overflow; * gives inf)
        if self._frame is not None and self._frame.set(dl, goal):
            self._goal_used_list = goal
            self._Fa_valid = False
            self._axes_valid = False
            return
        self._delta[:] = dl
        # F = K (s / total) [S | -delta] [W^T psi; total]: a new goal only changes this d x (d+1),
        # folded into the forcing weights once here rather than at every evaluation
        vals = None
        if cfg.spatial == "rotodilation" and d == 3:
            vals = rotodilation3_values(self._delta_demo_list, dl, self._demo_unit)
        if vals is not None:
            self._S_aug_flat[:] = (
                vals[0],
                vals[1],
                vals[2],
                -dl[0],
                vals[3],
                vals[4],
                vals[5],
                -dl[1],
                vals[6],
                vals[7],
                vals[8],
                -dl[2],
            )
        else:
            if cfg.spatial == "rotodilation":
                rotodilation(self._delta_demo, self._delta, out=self._S)
            np.negative(self._delta, out=self._S_aug[:, d])
        np.dot(self._S_aug, self._BT, out=self._SBT_top)
        zf = self._zf
        zf[4] = goal
        np.subtract(self.x, self.goal, out=zf[0])
        self._goal_used_list = goal
        self._Fa_valid = False
        self._axes_valid = False

    def _update_axes(self):
        """Axes used by the fractions of (12): displacement above fraction_axis_tol of the total."""
        nd = self._delta_norm
        axes = np.abs(self._delta) > self.cfg.fraction_axis_tol * nd if nd > 0 else np.zeros(self.d, bool)
        self._inv_delta[:] = 0.0
        self._inv_delta[axes] = 1.0 / self._delta[axes]
        self._any_axis = bool(axes.any())
        self._inv_list = self._inv_delta.tolist()
        self._ratio_rows = [(self._S[i] * self._inv_delta[i]).tolist() for i in range(self.d) if axes[i]]
        self._mu2 = self.cfg.mu**2
        self._axes_valid = True

    def _input(self, s, tau, out):
        """F of the phase-time system (eq. 21 with K f) at phase s, written into out (d,)."""
        psi = self.kernels(s, self._psi)
        y = self._y
        np.dot(self._SBT, psi, out=y)
        self._y_phase = s
        total = y[self.d]
        if total > 0.0:
            c = self._c_last = self._K * s / total
            np.multiply(self._u, c, out=out)
        else:
            self._c_last = 0.0
            np.multiply(self._delta, -self._K * s, out=out)
        if self._has_gd:
            self._add_feedback(tau, out)
        return out

    def kernels(self, s: float, out: np.ndarray) -> np.ndarray:
        """Kernel values ``psi_i = exp(-h_i (s - c_i)^2)``, up to a common factor, at phase s into ``out`` (n_kernels,).

        The factor makes ``max_i psi_i = 1`` (see the body); every user takes ratios of them.

        The orientation system shares these kernels (same phase, same centres): it reads
        :attr:`_psi` when ``_y_phase == s`` and calls this with its own buffer otherwise.
        """
        s3 = self._s3
        s3[0] = s * s
        s3[1] = s
        np.dot(s3, self._expo, out=out)  # -h (s - c)^2 expanded: one product
        # shifted by the largest exponent, so the largest kernel is exactly 1: the forcing term
        # uses psi only through ratios (W^T psi / sum psi), which the common factor leaves
        # unchanged, and far from every centre (s -> 0 with many or narrow kernels) the raw
        # values underflow to a subnormal or zero sum and their ratio to NaN
        out -= out.max()
        return np.exp(out, out=out)

    def _add_feedback(self, tau, out):
        """``out += D tau gd`` (the consistent (21)) or ``D gd`` (the printed one)."""
        k = self._D * (tau if self.cfg.goal_feedback == "scaled" else 1.0)
        if k != self._k_gd:
            np.multiply(self._gd, k, out=self._kgd)
            self._k_gd = k
        out += self._kgd

    def _input_again(self, s, tau, out):
        """F at the phase of the last forcing evaluation, in the current goal frame.

        The kernel values ``psi`` depend on the phase only, so a new goal needs one product
        with the refreshed weights, not a new evaluation of the kernels.
        """
        if self._c_last > 0.0:
            np.dot(self._SBT, self._psi, out=self._y)
            np.multiply(self._u, self._c_last, out=out)
        else:
            np.multiply(self._delta, -self._K * s, out=out)
        if self._has_gd:
            self._add_feedback(tau, out)
        return out

    def _ratio(self):
        """|x_bar| / |x_bar_d| of eq. (12) at the current phase (1 when ill-defined).

        ``x_bar_d`` is the transformed demonstration's remaining fraction, interpolated linearly
        between demonstration samples: ``S (g_d - x_d(s)) / (g - x0)`` per axis. Scalar
        arithmetic: for a handful of coordinates it is cheaper than numpy's calls.
        """
        if not self._axes_valid:
            self._update_axes()
        if not self._any_axis:
            return 1.0
        st = self._s_list
        rt = self.dmp._r_list
        s = self.clock.s
        i = bisect_left(st, s)
        if i <= 0:
            rd = rt[0]
        elif i >= len(st):
            rd = rt[-1]
        else:
            w = (s - st[i - 1]) / (st[i] - st[i - 1])
            rd = [a + w * (b - a) for a, b in zip(rt[i - 1], rt[i], strict=False)]
        xbar_d2 = 0.0
        for row in self._ratio_rows:  # rows of S scaled by 1 / (g - x0), used axes only
            y = 0.0
            for r, c in zip(row, rd, strict=False):
                y += r * c
            xbar_d2 += y * y
        if xbar_d2 <= self._mu2:
            return 1.0
        xbar2 = 0.0
        for e, inv in zip(self._zf[0].tolist(), self._inv_list, strict=False):
            y = e * inv
            xbar2 += y * y
        return math.sqrt(xbar2 / xbar_d2)

    # -------------------------------------------------------------- the baseline's predictor
    def predict_finish_time(self, tau: float, dt: float, max_time: float | None = None) -> float:
        """Forward-simulate the rest of the run with constant ``tau`` (the predictor of (9)).

        Returns the predicted time (s, from the start) of convergence, or ``t + max_time`` when
        it does not converge within ``max_time`` (default ``10 T_d``). The state is not changed.
        """
        max_time = 10.0 * self.dmp.duration if max_time is None else max_time
        disc = Discretisation(self._K, self._D)
        dtheta = dt / tau
        disc.update(dtheta)
        zf = self._zf[:4].copy()
        tmp = np.empty((2, self.d))
        s = self.clock.s
        Fa, Fb = zf[2], zf[3]
        self._input(s, tau, Fa)
        tol2 = (self.cfg.mu * self._delta_norm) ** 2
        e = zf[0]
        integrate = self.dmp.phase.integrate_step
        for k in range(1, int(max_time / dt) + 1):
            s = integrate(s, dtheta)
            self._input(s, tau, Fb)
            disc.step(zf, tmp)
            Fa[:] = Fb
            if float(e @ e) < tol2:
                return self.clock.t + k * dt
        return self.clock.t + max_time

    def reference(self, out: Reference | None = None) -> Reference:
        """The reference at the current time without advancing: ``x``, ``v / tau`` and the
        acceleration with tau held (use it for the first tick of a loop; :meth:`step` returns
        the next ones)."""
        if out is None:
            out = Reference.zeros(self.d)
        s, tau = self.clock.s, self.clock.tau
        F = self._input(s, tau, np.empty(self.d))
        out.x[:] = self.x
        np.divide(self.v, tau, out=out.xd)
        out.xdd[:] = (-self._K * self._zf[0] - self._D * self.v + F) / (tau * tau)
        return out

    # -------------------------------------------------------------- the step
    def take_goal(self, dt: float, deadline: float, goal=None, goal_velocity=None) -> None:
        """Take this step's goal measurement and goal velocity (before the clock advances).

        ``goal`` (d,) and ``goal_velocity`` (d,) are as in :meth:`~.primitive.Execution.step`:
        a non-finite measurement is held over and counted in ``goal_faults``; a wrong shape is
        a programming error (ValueError). With a goal velocity and ``goal_estimate="eq22"`` the
        estimate (22) is evaluated at the clock's current ``t`` when a measurement arrives or the
        deadline (s) jumps, and held in between.
        """
        take = self._frame_take
        if take is not None and (goal is not None or goal_velocity is not None):
            # the common case (float64 3-vectors, usable values) in _goal.c; -1: not handled there
            done = take(self, goal, goal_velocity)
            if done >= 0:
                if done == 1:  # an antiparallel goal: the generic goal frame
                    self._set_goal_frame(self._goal_list)
                return
        cfg = self.cfg
        new_meas = False
        if goal is not None:
            g = goal if type(goal) is np.ndarray and goal.dtype.kind == "f" else _as_vector("goal", goal, self.d)
            gl = g.tolist()
            if gl != self._goal_list:  # an unchanged value was checked when it arrived
                if g.shape != (self.d,):
                    raise ValueError(f"goal must have shape ({self.d},), got {g.shape}")
                if _usable(gl):
                    self._goal_list = gl
                    new_meas = True
                else:
                    self.goal_faults += 1
        if goal_velocity is not None:
            gv = (
                goal_velocity
                if type(goal_velocity) is np.ndarray and goal_velocity.dtype.kind == "f"
                else _as_vector("goal_velocity", goal_velocity, self.d)
            )
            if gv.shape != (self.d,):
                raise ValueError(f"goal_velocity must have shape ({self.d},), got {gv.shape}")
            gl = gv.tolist()
            if gl != self._gd_list and not _usable(gl):
                self.goal_faults += 1
                gv = self._zero
                gl = self._zero.tolist()
            if gl != self._gd_list or not self._has_gd:
                self._gd_list = gl
                self._gd[:] = gv
                self._k_gd = math.nan
                self._has_gd = True
                new_meas = True
                self._Fa_valid = False
        if self._has_gd and self._eq22:
            # eq. (22), evaluated when a measurement arrives or the deadline jumps, and held in
            # between (a smoothly moving deadline moves the estimate by far less than the goal's
            # own motion between two measurements)
            clock = self.clock
            if new_meas or abs(deadline - clock._last_deadline) > cfg.max_deadline_rate * dt:
                # goal_estimate(goal_meas, gd, t, deadline), in scalars
                k = goal_estimate_gain(clock.t, deadline)
                ghat = [k * v + g for g, v in zip(self._goal_list, self._gd_list, strict=False)]
                if ghat != self._goal_used_list:
                    self.goal[:] = ghat
                    self._set_goal_frame(ghat)
        elif new_meas and self._goal_list != self._goal_used_list:
            self.goal[:] = self._goal_list
            self._set_goal_frame(self._goal_list)

    def advance(self, out: Reference) -> bool:
        """Walk the clock's sub-step grid of this step (after :meth:`.Clock.advance`), write the
        outputs into ``out`` and return whether ``|g - x| < mu |g - x0|`` now.

        Per sub-step, exact in phase time: ``[e'; v'] = Phi [e; v] + G0 F_a + G1 (F_b - F_a)``
        (:class:`.transform.Discretisation`), F of (7)/(21) at the sub-step's phase and tau.
        Outputs ``x = e + g``, ``x' = v / tau``, ``x'' = (dv/dtheta - v tau') / tau^2`` with
        ``dv/dtheta = -K e - D v + F_b`` (eq. 7 and the tau-dot term), all from one product.
        """
        clock = self.clock
        zf = self._zf
        n_sub = clock.n_sub
        h = clock.h
        tau_a = clock.tau_start
        if h != self._M3_h:  # (the orientation system reads the same discretisation after this)
            disc = self._disc
            disc.update(h)
            self._M3[:2, :4] = disc.M
            self._M3_h = h
        if not self._Fa_valid:
            s0 = clock.s_start
            if self._y_phase == s0:
                self._input_again(s0, tau_a, self._Fa)
            else:
                self._input(s0, tau_a, self._Fa)
        Fb, M3, tmp = self._Fb, self._M3, self._tmp3
        if n_sub == 1:
            self._input(clock.s, clock.tau, Fb)
            np.dot(M3, zf, out=tmp)  # Discretisation.step, with F_a <- F_b in the same product
            zf[:3] = tmp
        else:
            s_sub, tau_sub = clock.s_sub, clock.tau_sub
            for j in range(n_sub):
                self._input(s_sub[j], tau_sub[j], Fb)
                np.dot(M3, zf, out=tmp)
                zf[:3] = tmp
        self._Fa_valid = True
        # --- outputs: [x; xd; xdd] = O zf, x = e + g, xdd = (dv/dtheta - v taudot) / tau^2,
        # dv/dtheta = -K e - D v + F_b
        tau_b = clock.tau
        taudot = clock.taudot
        O = self._O
        if tau_b != self._O_key[0] or taudot != self._O_key[1]:
            itau2 = 1.0 / (tau_b * tau_b)
            O[1, 1] = 1.0 / tau_b
            O[2] = (-self._K * itau2, -(self._D + taudot) * itau2, 0.0, itau2, 0.0)
            self._O_key = (tau_b, taudot)
        B = out.block
        if B is not None:
            np.dot(O, zf, out=B)
            x = out.x  # B[0], checked when out was made
            if x.base is not B:
                x = B[0]  # a row reassigned since: the state never reads a stale array
            self.x[:] = x
        else:
            np.add(self.goal, zf[0], out=self.x)
            out.x[:] = self.x
            np.dot(O[1], zf, out=out.xd)
            np.dot(O[2], zf, out=out.xdd)
        e = zf[0]
        return float(e @ e) < self._tol2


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
