"""The configuration of a DMP: :class:`DmpConfig` (the paper's parameters, the readings of its equations)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..validation import choice, positive
from . import timing
from .goal import PREDICTION_HORIZON

MAX_KERNELS = 1000
"""Largest ``DmpConfig.n_kernels``: a step is O(n_kernels), and 1000 kernels already resolve a
demonstration far finer than its samples usually justify."""


@dataclass(frozen=True)
class DmpConfig:
    """Parameters of a DMP and of its temporal law (defaults: section IV-A of the paper).

    Attributes
    ----------
    system : {"polynomial", "exponential"}
        Canonical system: (15)-(17) or (2).
    law : {"auto", "adaptive", "polynomial", "forward_simulation", "constant", "exponential_exact"}
        Temporal law. ``"auto"``: ``"polynomial"`` (16) for the polynomial system and
        ``"adaptive"`` (10)-(14) for the exponential one. ``"forward_simulation"`` is the baseline
        (9) (exponential system); ``"constant"`` keeps tau from the initial deadline;
        ``"exponential_exact"`` (exponential system, beyond the paper): tau = alpha (T_hat - t) / ln(s / s_end),
        see :mod:`.timing`.
    K, D : float
        Stiffness (1/s^2 in phase time) and damping; ``D=None`` means ``2 sqrt(K)``.
    alpha, delta : float
        Phase decay constant and switching phase.
    n_kernels : int
        2 <= N <= :data:`MAX_KERNELS` Gaussian kernels.
    k_tau : float
        Gain of (10), 1/s.
    mu : float
        Convergence tolerance: converged when ``|g - x| < mu |g - x0|``.
    regression : {"lwr", "ridge"}
        Weight fit (locally weighted regression by default).
    ridge : float
        Tikhonov term of the ridge fit.
    tau_reading, tau_response, desired_phase, baseline_sign : str
        Readings of (16), (10), (13) and (9), see :mod:`.timing`.
    tau_update : {"on_change", "every_step"}
        When the polynomial law recomputes tau from (16) while ``s > delta``: ``"on_change"``
        (default) only when the deadline changes, tau held in between, as section III-B says
        ("needs to be updated only when there is a change in T_hat"); ``"every_step"`` at every
        step from the current phase, i.e. (16) fed back continuously: then ``ds/dt =
        -s / (2 (T_hat - t))``, so a phase disturbance is corrected and the deadline still met.
        Unperturbed, both give the same tau (to round-off); see
        :mod:`wbc_dmp.analysis.stability` for the contraction of each.
    goal_feedback : {"scaled", "printed"}
        (21): ``D (v - tau gd)`` (consistent with ``tau x' = v``) or ``D (v - gd)`` as printed.
    goal_estimate : {"eq22", "external"}
        What a goal passed together with a goal velocity is. ``"eq22"``: a measurement, turned
        into the final-goal estimate (22) inside the step. ``"external"``: the goal to use as it
        is (a front-end such as :class:`~wbc_dmp.tracking.TrackerFrontEnd` has already
        estimated, projected and rate-limited it); the velocity then only feeds (21).
    prediction_horizon : float
        Largest horizon (s) of the DMP's own (22) (``goal_estimate="eq22"``); ``math.inf``: (22) as
        printed, whose horizon grows with the deadline (up to T_hat / 4). The default leaves (22) as
        printed for deadlines up to 50 s; see :func:`wbc_dmp.dmp.goal.prediction_gain`.
    spatial : {"rotodilation", "none"}
        Generalisation of the forcing term to new goals: eq. (8), or the demonstrated forcing as is.
    baseline_kp, baseline_kd : float or None
        Gains of (9) in 1/s; ``kp=None`` means ``1 / T_demo``.
    tau_min_ratio, tau_max_ratio : float
        tau is kept within ``[ratio_min, ratio_max] * tau_demo``.
    fraction_axis_tol : float
        Axes whose goal displacement is below this fraction of the total are left out of (12).
    max_deadline_rate : float
        Deadline changes faster than this (s/s) are jumps: they move tau at once, and the
        returned acceleration does not contain their (impulsive) derivative.
    substep_theta : float or None
        Largest phase-time sub-step; ``None`` means one kernel spacing of the demonstration.
    """

    system: str = "polynomial"
    law: str = "auto"
    K: float = 1000.0
    D: float | None = None
    alpha: float = 4.0
    delta: float = 0.01
    n_kernels: int = 100
    k_tau: float = 1.0
    mu: float = 0.01
    regression: str = "lwr"
    ridge: float = 1e-8
    tau_reading: str = "consistent"
    tau_update: str = "on_change"
    tau_response: str = "first_order"
    desired_phase: str = "analytic"
    baseline_sign: str = "corrected"
    goal_feedback: str = "scaled"
    goal_estimate: str = "eq22"
    prediction_horizon: float = PREDICTION_HORIZON
    spatial: str = "rotodilation"
    baseline_kp: float | None = None
    baseline_kd: float = 0.0
    tau_min_ratio: float = 0.01
    tau_max_ratio: float = 100.0
    fraction_axis_tol: float = 0.05
    max_deadline_rate: float = 2.0
    substep_theta: float | None = None

    def __post_init__(self):
        choice("system", self.system, {"polynomial", "exponential"})
        choice("law", self.law, timing.LAWS | {"auto"})
        positive("K", self.K)
        if self.D is not None:
            positive("D", self.D)
        positive("alpha", self.alpha)
        positive("delta", self.delta)
        if not self.delta < 1.0:
            raise ValueError(f"delta must be < 1, got {self.delta!r}")
        if isinstance(self.n_kernels, bool) or not isinstance(self.n_kernels, (int, np.integer)) or self.n_kernels < 2:
            raise ValueError(f"n_kernels must be an integer >= 2, got {self.n_kernels!r}")
        if self.n_kernels > MAX_KERNELS:
            raise ValueError(
                f"n_kernels must be <= {MAX_KERNELS} (a step costs O(n_kernels): ~17 us at 1000 here), "
                f"got {self.n_kernels!r}"
            )
        positive("k_tau", self.k_tau)
        positive("mu", self.mu)
        choice("regression", self.regression, {"lwr", "ridge"})
        positive("ridge", self.ridge)
        choice("tau_reading", self.tau_reading, {"consistent", "literal"})
        choice("tau_update", self.tau_update, {"on_change", "every_step"})
        choice("tau_response", self.tau_response, {"first_order", "direct"})
        choice("desired_phase", self.desired_phase, {"analytic", "integrated"})
        choice("baseline_sign", self.baseline_sign, {"corrected", "literal"})
        choice("goal_feedback", self.goal_feedback, {"scaled", "printed"})
        choice("goal_estimate", self.goal_estimate, {"eq22", "external"})
        choice("spatial", self.spatial, {"rotodilation", "none"})
        h = self.prediction_horizon
        if isinstance(h, bool) or not isinstance(h, (int, float, np.floating)) or not h > 0.0:
            raise ValueError(f"prediction_horizon must be a number > 0 (math.inf: as printed), got {h!r}")
        if self.baseline_kp is not None:
            positive("baseline_kp", self.baseline_kp)
        if not (self.baseline_kd >= 0.0 and math.isfinite(self.baseline_kd)):
            raise ValueError(f"baseline_kd must be >= 0, got {self.baseline_kd!r}")
        positive("tau_min_ratio", self.tau_min_ratio)
        positive("tau_max_ratio", self.tau_max_ratio)
        if self.tau_min_ratio >= self.tau_max_ratio:
            raise ValueError(f"tau_min_ratio must be < tau_max_ratio, got {self.tau_min_ratio!r}")
        positive("fraction_axis_tol", self.fraction_axis_tol)
        positive("max_deadline_rate", self.max_deadline_rate)
        if self.substep_theta is not None:
            positive("substep_theta", self.substep_theta)
        law = self.resolved_law
        if law == "polynomial" and self.system != "polynomial":
            raise ValueError("law 'polynomial' (eq. 16) needs system='polynomial', got system='exponential'")
        if self.tau_update == "every_step" and law != "polynomial":
            raise ValueError(
                f"tau_update 'every_step' recomputes tau from (16): it needs law='polynomial', got law={law!r}"
            )
        if law in ("adaptive", "forward_simulation", "exponential_exact") and self.system != "exponential":
            raise ValueError(f"law {law!r} (eqs. 9-14) needs system='exponential', got system={self.system!r}")

    @property
    def resolved_law(self) -> str:
        if self.law != "auto":
            return self.law
        return "polynomial" if self.system == "polynomial" else "adaptive"

    @property
    def damping(self) -> float:
        return 2.0 * math.sqrt(self.K) if self.D is None else float(self.D)
