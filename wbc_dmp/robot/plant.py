"""The simulated arm: forward dynamics (``pinocchio.aba``) integrated at its own rate.

The plant knows no controller. It holds the last torque command (zero-order hold
between control ticks), saturates it like a drive, adds optional joint friction and
integrates the rigid-body dynamics

    M(q) q̈ + h(q, v) = τ_sat + τ_friction

with a fixed step ``dt`` (default 1 ms). It never raises inside the loop: limit
crossings and non-finite commands are *recorded* (:class:`PlantRecord`).

Integrators
-----------
``"semi_implicit_euler"`` (default, symplectic Euler)::

    a_k     = aba(q_k, v_k, τ)
    v_{k+1} = v_k + dt a_k
    q_{k+1} = q_k + dt v_{k+1}

First order, but for Hamiltonian systems its energy error stays bounded instead of
drifting (exactly symplectic for separable Hamiltonians; an arm's ``M(q)`` makes it
non-separable, and the measured drift of the unactuated UR5 without gravity, 2 s at
1 kHz, is quoted in ``tests/test_robot_plant.py``). One ``aba`` per step.

``"rk4"``: classical fourth-order Runge-Kutta on ``(q, v)`` with the torque held
constant over the step; four ``aba`` per step, much smaller energy error.

Friction (off by default)::

    τ_friction = -viscous ⊙ v - coulomb ⊙ tanh(v / coulomb_smoothing)

Non-finite torque command
-------------------------
If any element of a command is NaN or ±inf, the whole command is replaced, for as
long as it is held, by the plant's own safe braking command
``sat(g(q) - D v)`` (gravity compensation plus joint damping ``D =
config.brake_damping``), recomputed every physics step, and the event is recorded.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..validation import real_array
from .config import PlantConfig
from .model import Robot

__all__ = ["Plant", "PlantRecord", "MAX_STEPS_PER_CALL"]

try:
    from . import _plant  # type: ignore[attr-defined]  # the compiled per-step arithmetic, when built
except ImportError:  # pragma: no cover - depends on the build
    _plant = None

#: Whether new plants do their per-step arithmetic in ``_plant.c`` (the extension is built and
#: ``WBC_DMP_PURE_PYTHON`` is not set, the switch of the controller's and the DMP's modules); the
#: numpy code below is the reference (``tests/test_plant_compiled.py``).
ACCELERATED = _plant is not None and os.environ.get("WBC_DMP_PURE_PYTHON", "0") in ("", "0")

#: Physics steps one :meth:`Plant.step_to` call integrates at most (~3 h at 1 kHz; ~10 min of wall time)
MAX_STEPS_PER_CALL = 10_000_000


@dataclass
class PlantRecord:
    """What went wrong during a run, for the metrics (mutable; reset with the plant).

    Attributes
    ----------
    position_violations : array of int, shape (n,)
        Physics steps after which ``q_j`` was outside the hard limits.
    velocity_violations : array of int, shape (n,)
        Physics steps after which ``|v_j| > v_max,j`` (hard limit).
    first_position_violation : array of float, shape (n,)
        Time (s) of the first position violation per joint, NaN if none.
    first_velocity_violation : array of float, shape (n,)
        Time (s) of the first velocity violation per joint, NaN if none.
    max_position_excess : array of float, shape (n,)
        Largest distance (rad) beyond a hard position limit, 0 if none.
    max_velocity_excess : array of float, shape (n,)
        Largest speed (rad/s) beyond the hard velocity limit, 0 if none.
    saturated_commands : array of int, shape (n,)
        Commands whose element ``j`` exceeded the effort limit and was clipped.
    nonfinite_commands : int
        Commands containing NaN or inf (replaced by the safe braking command).
    first_nonfinite_command : float
        Time (s) of the first such command, NaN if none.
    """

    n: int
    position_violations: np.ndarray = field(init=False)
    velocity_violations: np.ndarray = field(init=False)
    first_position_violation: np.ndarray = field(init=False)
    first_velocity_violation: np.ndarray = field(init=False)
    max_position_excess: np.ndarray = field(init=False)
    max_velocity_excess: np.ndarray = field(init=False)
    saturated_commands: np.ndarray = field(init=False)
    nonfinite_commands: int = 0
    first_nonfinite_command: float = math.nan

    def __post_init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        """Forget everything recorded."""
        n = self.n
        self.position_violations = np.zeros(n, dtype=np.int64)
        self.velocity_violations = np.zeros(n, dtype=np.int64)
        self.first_position_violation = np.full(n, math.nan)
        self.first_velocity_violation = np.full(n, math.nan)
        self.max_position_excess = np.zeros(n)
        self.max_velocity_excess = np.zeros(n)
        self.saturated_commands = np.zeros(n, dtype=np.int64)
        self.nonfinite_commands = 0
        self.first_nonfinite_command = math.nan

    @property
    def any_violation(self) -> bool:
        """True if a position or velocity limit was ever crossed."""
        return bool(self.position_violations.any() or self.velocity_violations.any())

    def summary(self) -> dict:
        """Plain-Python summary (lists and floats), e.g. for a JSON metrics file."""
        return {
            "position_violations": self.position_violations.tolist(),
            "velocity_violations": self.velocity_violations.tolist(),
            "first_position_violation": self.first_position_violation.tolist(),
            "first_velocity_violation": self.first_velocity_violation.tolist(),
            "max_position_excess": self.max_position_excess.tolist(),
            "max_velocity_excess": self.max_velocity_excess.tolist(),
            "saturated_commands": self.saturated_commands.tolist(),
            "nonfinite_commands": self.nonfinite_commands,
            "first_nonfinite_command": self.first_nonfinite_command,
        }


class Plant:
    """Simulated UR5 driven by a held torque command.

    Parameters
    ----------
    robot : Robot
        From :func:`wbc_dmp.robot.load_ur5`; its ``hard_limits`` are the drive's
        saturation and the violation thresholds.
    config : PlantConfig, optional
        Rate, integrator, friction. Default: ``robot.config.plant``.
    q, v : array, shape (6,), optional
        Initial state (rad, rad/s). Default: ``robot.q0`` at rest.
    gravity : bool
        Simulate gravity (default). ``False`` uses a copy of the model with zero
        gravity (energy tests).

    Attributes
    ----------
    dt : float
        Physics step (s).

    Notes
    -----
    Time is kept as an integer step count, ``t = t0 + k dt``, so it does not drift.
    ``q``, ``v``, ``tau`` return copies.
    """

    def __init__(
        self,
        robot: Robot,
        config: PlantConfig | None = None,
        *,
        q: np.ndarray | None = None,
        v: np.ndarray | None = None,
        gravity: bool = True,
    ) -> None:
        cfg = robot.config.plant if config is None else config
        if not isinstance(cfg, PlantConfig):
            raise ValueError(f"config must be a PlantConfig, got {cfg!r}")
        self.config = cfg
        self.robot = robot
        if gravity:
            self.model = robot.model
        else:
            self.model = pin.Model(robot.model)
            self.model.gravity = pin.Motion.Zero()
        if self.model.nq != self.model.nv:
            raise ValueError(f"Plant needs nq == nv (revolute/prismatic joints), got nq={self.model.nq}")
        self.data = self.model.createData()
        n = self.model.nv
        self.n = n
        self.dt = cfg.dt
        self._rk4 = cfg.integrator == "rk4"
        lim = robot.hard_limits
        self._q_min = np.array(lim.q_min)
        self._q_max = np.array(lim.q_max)
        self._v_max = np.array(lim.v_max)
        self._tau_max = np.array(lim.tau_max)
        self._neg_tau_max = -self._tau_max
        self._viscous = np.array(cfg.viscous)
        self._coulomb = np.array(cfg.coulomb)
        self._friction = bool(self._viscous.any() or self._coulomb.any())
        self._inv_smooth = 1.0 / cfg.coulomb_smoothing
        self._brake_D = np.array(cfg.brake_damping)
        # state and workspaces
        # [q; v] in one buffer: the limit check is then four ufunc calls on 2n numbers
        # [q; v; tau_applied] in one buffer: an observer checks the step in a few ufunc calls
        self._zt = np.zeros(3 * n)
        self._z = self._zt[: 2 * n]
        self._q = self._z[:n]
        self._v = self._z[n:]
        self._z_mid = np.concatenate([0.5 * (self._q_max + self._q_min), np.zeros(n)])
        self._z_half = np.concatenate([0.5 * (self._q_max - self._q_min), self._v_max])
        self._z_tmp = np.empty(2 * n)
        self._tau_cmd = np.zeros(n)  # held (saturated) command
        self._tau_applied = self._zt[2 * n :]  # torque applied now: the held command or the braking one, excl. friction
        self._tau_total = np.zeros(n)
        self._tmp = np.empty(n)
        self._braking = False
        # the saturation and the Euler step in _plant.c (same operations on these buffers), or None
        self._kernel = None
        if ACCELERATED and _plant is not None:
            self._kernel = _plant.Kernel(
                self._q,
                self._v,
                self._tmp,
                self._z,
                self._z_mid,
                self._z_half,
                self._z_tmp,
                self._tau_max,
                self._neg_tau_max,
                self._tau_cmd,
                self._tau_applied,
            )
        self.record = PlantRecord(n)
        self.observer = None
        """Called after every physics step as ``observer(t, zt)`` with ``zt = [q; v; tau]`` (3n,), the state
        after the step and the torque it applied (excluding friction), a read-only view (e.g.
        :class:`wbc_dmp.sim.checker.StepChecker`)."""
        self.reset(robot.q0 if q is None else q, np.zeros(n) if v is None else v)

    # ------------------------------------------------------------------ state
    def reset(self, q: np.ndarray, v: np.ndarray | None = None, t: float = 0.0) -> None:
        """Set the state, the clock, a zero command, and clear the record.

        Parameters
        ----------
        q : array, shape (n,)
            Joint positions (rad), finite.
        v : array, shape (n,), optional
            Joint velocities (rad/s), finite. Default zero.
        t : float
            Start time (s).

        Raises
        ------
        ValueError
            On a wrong shape or a non-finite value, naming ``q``, ``v`` or ``t``.
        """
        q = real_array("q", q, f"({self.n},)")
        v = np.zeros(self.n) if v is None else real_array("v", v, f"({self.n},)")
        for name, a in (("q", q), ("v", v)):
            if a.shape != (self.n,) or not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be a finite array of shape ({self.n},), got {a!r}")
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t!r}")
        self._q[:] = q
        self._v[:] = v
        self._t0 = float(t)
        self._k = 0
        self._tau_cmd[:] = 0.0
        self._tau_applied[:] = 0.0
        self._braking = False
        self.record.clear()

    @property
    def q(self) -> np.ndarray:
        """Joint positions (rad), shape (n,), a copy."""
        return self._q.copy()

    @property
    def v(self) -> np.ndarray:
        """Joint velocities (rad/s), shape (n,), a copy."""
        return self._v.copy()

    @property
    def t(self) -> float:
        """Simulated time (s)."""
        return self._t0 + self._k * self.dt

    @property
    def tau(self) -> np.ndarray:
        """Torque (N·m) applied in the last physics step, after saturation or braking
        replacement, before friction; shape (n,), a copy."""
        return self._tau_applied.copy()

    @property
    def braking(self) -> bool:
        """True while a non-finite command is replaced by the safe braking command."""
        return self._braking

    # --------------------------------------------------------------- commands
    def set_torque(self, tau: np.ndarray) -> None:
        """Hold a new torque command (N·m), shape (n,), until the next call.

        Saturated at the effort limit like a drive (each clipped element is
        counted). A command with any non-finite element is replaced by the safe
        braking command (recorded). Never raises on the values.
        """
        if type(tau) is not np.ndarray or tau.dtype.kind != "f":
            tau = real_array("tau", tau, f"({self.n},)")
        if tau.shape != (self.n,):
            raise ValueError(f"tau must have shape ({self.n},), got {tau.shape}")
        kernel = self._kernel
        if kernel is not None:  # the same arithmetic in _plant.c: 0 not finite, 1 held, 2 clipped
            code = kernel.command(tau)
            if code:
                self._braking = False
                if code == 2:
                    self.record.saturated_commands += np.abs(tau) > self._tau_max
                return
            s = math.inf
        else:
            s = float(np.dot(tau, tau))
        if not math.isfinite(s):
            self._braking = True
            rec = self.record
            rec.nonfinite_commands += 1
            if rec.nonfinite_commands == 1:
                rec.first_nonfinite_command = self.t
            return
        self._braking = False
        cmd = self._tau_cmd
        np.minimum(tau, self._tau_max, out=cmd)
        np.maximum(cmd, self._neg_tau_max, out=cmd)
        if float(np.dot(cmd, cmd)) != s:  # something was clipped: count which
            self.record.saturated_commands += np.abs(tau) > self._tau_max
        self._tau_applied[:] = cmd

    def step(self, n_steps: int = 1) -> None:
        """Integrate ``n_steps`` physics steps with the held command."""
        for _ in range(int(n_steps)):
            self._step_once()

    def step_to(self, t_end: float, tau: np.ndarray | None = None) -> int:
        """Hold ``tau`` (if given) and integrate until ``t >= t_end`` (to within dt/1000).

        Parameters
        ----------
        t_end : float
            End time (s). If it is not after the current time, nothing is integrated.
        tau : array, shape (n,), optional
            New command (N·m), see :meth:`set_torque`. Default: keep the held one.

        Returns
        -------
        n_steps : int
            Physics steps taken: ``ceil((t_end - t) / dt - 1e-3)``.
        """
        if tau is not None:
            self.set_torque(tau)
        if not math.isfinite(t_end):
            raise ValueError(f"t_end must be finite, got {t_end!r}")
        n = math.ceil((t_end - self.t) / self.dt - 1e-3)
        if n > MAX_STEPS_PER_CALL:
            raise ValueError(
                f"t_end: {t_end!r} s is {n} physics steps of {self.dt:g} s ahead of t = {self.t:g} s; "
                f"one call integrates at most {MAX_STEPS_PER_CALL} (call it in pieces)"
            )
        for _ in range(max(n, 0)):
            self._step_once()
        return max(n, 0)

    # -------------------------------------------------------------- internals
    def _torque(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Total joint torque (N·m) for state (q, v): held or braking command, plus friction."""
        if self._braking:
            g = pin.computeGeneralizedGravity(self.model, self.data, q)
            np.multiply(self._brake_D, v, out=self._tmp)
            np.subtract(g, self._tmp, out=self._tau_applied)
            np.minimum(self._tau_applied, self._tau_max, out=self._tau_applied)
            np.maximum(self._tau_applied, self._neg_tau_max, out=self._tau_applied)
        if not self._friction:
            return self._tau_applied
        out = self._tau_total
        np.multiply(v, self._inv_smooth, out=self._tmp)
        np.tanh(self._tmp, out=self._tmp)
        self._tmp *= self._coulomb
        np.subtract(self._tau_applied, self._tmp, out=out)
        np.multiply(self._viscous, v, out=self._tmp)
        out -= self._tmp
        return out

    def _accel(self, q, v) -> np.ndarray:
        return pin.aba(self.model, self.data, q, v, self._torque(q, v))

    def _step_once(self) -> None:
        dt = self.dt
        q, v = self._q, self._v
        within = None  # None: _check_limits tests the step's state
        if self._rk4:
            k1v = self._accel(q, v).copy()
            k1q = v.copy()
            q2 = q + 0.5 * dt * k1q
            v2 = v + 0.5 * dt * k1v
            k2v = self._accel(q2, v2).copy()
            q3 = q + 0.5 * dt * v2
            v3 = v + 0.5 * dt * k2v
            k3v = self._accel(q3, v3).copy()
            q4 = q + dt * v3
            v4 = v + dt * k3v
            k4v = self._accel(q4, v4)
            q += (dt / 6.0) * (k1q + 2.0 * v2 + 2.0 * v3 + v4)
            v += (dt / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        elif self._kernel is not None:  # the Euler step below and _check_limits' test, in _plant.c
            within = self._kernel.euler(self._accel(q, v), dt)
        else:
            a = self._accel(q, v)  # pinocchio's data.ddq, overwritten next call
            a *= dt
            v += a
            np.multiply(v, dt, out=self._tmp)
            q += self._tmp
        self._k += 1
        if within is None:
            self._check_limits()
        elif not within:
            self._violation()
        if self.observer is not None:
            self.observer(self._t0 + self._k * dt, self._zt)

    def _check_limits(self) -> None:
        w = self._z_tmp
        np.subtract(self._z, self._z_mid, out=w)
        np.abs(w, out=w)
        w -= self._z_half
        if not w.max() <= 0.0:  # also true for NaN
            self._violation()

    def _violation(self) -> None:
        q, v = self._q, self._v
        self._record_violation((q > self._q_max) | (q < self._q_min), np.abs(v) > self._v_max)

    def _record_violation(self, pos: np.ndarray, fast: np.ndarray) -> None:
        rec, t = self.record, self.t
        q, v = self._q, self._v
        if not np.all(np.isfinite(q)) or not np.all(np.isfinite(v)):
            # A diverged state counts as a violation of every limit it cannot be shown to meet.
            bad = ~(np.isfinite(q) & np.isfinite(v))
            pos = pos | bad
            fast = fast | bad
        first = pos & (rec.position_violations == 0)
        rec.first_position_violation[first] = t
        rec.position_violations += pos
        excess = np.maximum(q - self._q_max, self._q_min - q)
        np.maximum(
            rec.max_position_excess, np.where(pos, np.nan_to_num(excess, nan=np.inf), 0.0), out=rec.max_position_excess
        )
        first = fast & (rec.velocity_violations == 0)
        rec.first_velocity_violation[first] = t
        rec.velocity_violations += fast
        vex = np.abs(v) - self._v_max
        np.maximum(
            rec.max_velocity_excess, np.where(fast, np.nan_to_num(vex, nan=np.inf), 0.0), out=rec.max_velocity_excess
        )

    # -------------------------------------------------------------- utilities
    def energy(self) -> float:
        """Mechanical energy (J): kinetic ``½ vᵀ M v`` plus potential (zero without gravity)."""
        ek = pin.computeKineticEnergy(self.model, self.data, self._q, self._v)
        ep = pin.computePotentialEnergy(self.model, self.data, self._q)
        return float(ek + ep)
