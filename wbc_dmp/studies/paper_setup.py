"""The simulation setup of the paper's section IV-A, shared by the studies, and the readings compared."""

from __future__ import annotations

from functools import cache

import numpy as np

from ..dmp import Dmp, DmpConfig
from ..sim.scenarios import rotated_sinusoid

DT = 0.01
MU = 0.01
#: section IV-A: K = 1000, D = 2 sqrt(K), alpha = 4, N = 100, k_tau = 1, delta = 0.01, mu = 0.01
BASE = DmpConfig(K=1000.0, alpha=4.0, n_kernels=100, k_tau=1.0, delta=0.01, mu=MU)

#: (system, reading) -> config overrides. The first reading of each system is its default.
READINGS = {
    ("exponential", "literal"): dict(system="exponential"),
    ("exponential", "direct-tau"): dict(system="exponential", tau_response="direct"),
    ("exponential", "exact"): dict(system="exponential", law="exponential_exact"),
    ("polynomial", "consistent"): dict(system="polynomial"),
    ("polynomial", "literal"): dict(system="polynomial", tau_reading="literal"),
    ("baseline", "corrected"): dict(system="exponential", law="forward_simulation"),
    ("baseline", "literal"): dict(system="exponential", law="forward_simulation", baseline_sign="literal"),
}

READING_NOTES = {
    ("exponential", "literal"): "(10)-(14) as printed: first-order tau with k_tau = 1 s^-1",
    ("exponential", "direct-tau"): "tau = u at every step (no first-order lag)",
    ("exponential", "exact"): "beyond the paper: tau = alpha (T_hat - t) / ln(s / s_end), s_end = exp(-alpha), "
    "recomputed when T_hat changes",
    ("polynomial", "consistent"): "(16) with alpha in the denominator: s reaches 0 at T_hat",
    ("polynomial", "literal"): "(16) as printed: tau = 2 alpha (T_hat - t)/s^2",
    ("baseline", "corrected"): "(9) with -k_p: forward simulation every step",
    ("baseline", "literal"): "(9) as printed, +k_p",
}

DEFAULT_READING = {"exponential": "literal", "polynomial": "consistent", "baseline": "corrected"}


@cache
def demo():
    """The 2-DOF rotated sinusoid demonstration, (0, 0) -> (1, 1) in 2 s at dt = 0.01 s."""
    return rotated_sinusoid(2.0, DT)


@cache
def dmp(system: str, reading: str | None = None) -> Dmp:
    """The DMP learned from :func:`demo` for one (system, reading)."""
    reading = reading or DEFAULT_READING[system]
    t, Y = demo()
    return Dmp.fit(t, Y, config=BASE, **READINGS[(system, reading)])


def final_time_to_target(run, target: np.ndarray, x0: np.ndarray, mu: float = MU):
    """First time ``|x_g(t) - x(t)| < mu |x_g(t) - x0|`` against the true target (s), or None.

    Parameters
    ----------
    run : Rollout
    target : array, shape (n, d)
        True target position at each recorded sample (row 0 = start).
    """
    n = min(len(run.t), len(target))
    err = np.linalg.norm(target[:n] - run.x[:n], axis=1)
    ref = mu * np.linalg.norm(target[:n] - x0, axis=1)
    k = np.nonzero(err < ref)[0]
    return float(run.t[k[0]]) if k.size else None


def fmt(x, nd=2):
    return "—" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{x:.{nd}f}"
