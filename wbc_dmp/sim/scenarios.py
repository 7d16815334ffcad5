"""Scenarios of the paper: the demonstrations, the deadline profiles T_hat(t) and target motions."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..validation import positive


def rotated_sinusoid(
    duration: float = 2.0,
    dt: float = 0.01,
    start=(0.0, 0.0),
    goal=(1.0, 1.0),
    amplitude: float = 0.2,
    periods: float = 1.0,
):
    """The 2-DOF demonstration of section IV-A: a sinusoid laid along the line start -> goal.

    Progress along the line is linear in time (constant speed) and the lateral offset is
    ``amplitude * sin(2 pi periods p)``, p in [0, 1], so the curve is a sinusoid rotated onto
    the diagonal. The paper gives no amplitude; 0.2 m is used. Linear progress is the literal
    reading of "a rotated sinusoid"; it makes the demonstration enter the mu = 1 % ball around
    the goal within one sample of its end, as the paper's exact final times require.

    Returns
    -------
    t : array, shape (n,)
        Times (s), n = duration / dt + 1.
    Y : array, shape (n, 2)
        Positions (m).
    """
    duration = positive("duration", duration)
    dt = positive("dt", dt)
    n = int(round(duration / dt)) + 1
    t = np.linspace(0.0, duration, n)
    p = t / duration
    a = np.asarray(start, float)
    b = np.asarray(goal, float)
    axis = b - a
    length = np.linalg.norm(axis)
    u = axis / length
    normal = np.array([-u[1], u[0]])
    Y = a + p[:, None] * axis + (amplitude * np.sin(2 * np.pi * periods * p))[:, None] * normal
    return t, Y


@dataclass(frozen=True)
class DeadlineProfile:
    """A desired-execution-time profile T_hat(t) (s)."""

    name: str
    fn: Callable[[float], float]
    final: float
    description: str

    def __call__(self, t: float) -> float:
        return self.fn(t)


def ramp(T_start: float, T_end: float, t0: float, t1: float) -> Callable[[float], float]:
    """T_hat moving linearly from T_start at t0 to T_end at t1, constant outside."""

    def f(t):
        if t <= t0:
            return T_start
        if t >= t1:
            return T_end
        return T_start + (T_end - T_start) * (t - t0) / (t1 - t0)

    return f


def step(T_before: float, T_after: float, t_step: float) -> Callable[[float], float]:
    """T_hat switching from T_before to T_after at t_step (the new value holds from t_step on)."""
    return lambda t: T_before if t < t_step - 1e-9 else T_after


def paper_scenarios() -> dict[str, DeadlineProfile]:
    """S-1..S-4 of section IV-A.

    The paper does not say over which interval the gradual changes of S-1 and S-2 happen;
    here T_hat moves linearly over t in [0.5, 1.5] s (S-1) and [0.5, 1.0] s (S-2), both inside
    the motion and before the new deadline.
    """
    return {
        "S-1": DeadlineProfile("S-1", ramp(2.0, 3.6, 0.5, 1.5), 3.6, "T_hat ramps 2 -> 3.6 s over [0.5, 1.5] s"),
        "S-2": DeadlineProfile("S-2", ramp(2.0, 1.5, 0.5, 1.0), 1.5, "T_hat ramps 2 -> 1.5 s over [0.5, 1.0] s"),
        "S-3": DeadlineProfile("S-3", step(2.0, 3.0, 1.0), 3.0, "T_hat steps 2 -> 3 s at t = 1 s"),
        "S-4": DeadlineProfile("S-4", step(2.0, 1.5, 1.0), 1.5, "T_hat steps 2 -> 1.5 s at t = 1 s"),
    }


def random_velocity_target(goal0, dt: float, n_steps: int, seed: int, v_max: float = 0.5):
    """A target whose velocity is drawn uniformly in [0, v_max] per DOF at every step.

    Returns
    -------
    goal : array, shape (n_steps, d)
        Target position at each step start (m).
    velocity : array, shape (n_steps, d)
        Its velocity over that step (m/s).
    """
    rng = np.random.default_rng(seed)
    g0 = np.asarray(goal0, float)
    vel = rng.uniform(0.0, v_max, size=(n_steps, g0.shape[0]))
    pos = g0 + np.vstack([np.zeros((1, g0.shape[0])), np.cumsum(vel[:-1] * dt, axis=0)])
    return pos, vel
