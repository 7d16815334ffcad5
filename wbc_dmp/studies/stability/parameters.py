"""The stability study's parameters: what is checked, at which gains, displacements and rates."""

from __future__ import annotations

import math

import numpy as np

from ..paper_setup import BASE

NAME = "stability"
HEADER = ["part", "scenario", "target", "seed", "system", "claim", "holds", "value", "detail"]
K_SIM = float(BASE.K)
K_UR5 = 800.0
S_EPS = 1e-3  #: phase below which the fixed-point argument of (20) is applied
X0_SHIFT = np.array([0.05, -0.05])  #: second start of the incremental check [m]
SYSTEMS = ("exponential", "polynomial")
TARGETS = ("stationary", "moving", "moving-const")
LYAP_TAUS = (0.05, 0.5, 1.0, 2.0, 3.6, 40.0)
LIMIT_TAUS = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 3.6, 4.0)
LIMIT_TAUS_QUICK = (0.5, 1.0, 2.0, 3.0, 4.0)
TRAJ_CLAIMS = (
    "s_monotone",
    "tau_positive_bounded",
    "phase_contracting_in_s",
    "contraction_once_s0",
    "V_decay_once_s0",
    "incremental_V_decay",
)


def damping(K: float) -> float:
    """D = 2 sqrt(K) (section IV-A)."""
    return 2.0 * math.sqrt(K)


#: real-rollout checks of the limit: (system, T_hat) -> tau = T_hat / 2 (polynomial), ~T_hat (exponential)
LIMIT_CASES_FULL = (("polynomial", 1.0), ("polynomial", 4.0), ("polynomial", 6.0), ("exponential", 2.0))


LIMIT_CASES_QUICK = (("polynomial", 1.0), ("polynomial", 4.0))


FACTORS = (0.9, 1.1)


#: tau model (the analysis' name) -> DmpConfig.tau_update
TAU_UPDATE = {"held": "on_change", "feedback": "every_step"}


PERTURB_SCENARIO = "S-3"  #: deadline profile of every pair: T_hat 2 -> 3 s at t = 1 s


PERTURB_AT = 1.5  #: time of the displacement [s] (after the deadline change: T_hat constant)


DX = (0.01, 0.01)  #: position displacement [m]


DV = (0.01, -0.01)  #: displacement of v = tau xdot [m]


DS = -0.02  #: phase displacement of the contraction pairs [-] (the phase runs ahead)


DS_REJECT = (-0.05, 0.05)  #: phase errors injected for the disturbance-rejection runs [-]


GOAL_SPEED = (0.2, 0.1)  #: constant goal velocity of the moving-goal pairs [m/s]


CONTRACTION_HEADER = [
    "case",
    "tau_model",
    "predicted_rate",
    "measured_rate",
    "contracting",
    "certificate_rate",
    "agrees",
    "quantity",
    "t_start",
    "t_stop",
    "detail",
]


#: case -> (displacement, target, goal_feedback of (21))
REAL_CASES: dict[str, tuple[dict, str, str]] = {
    "position": (dict(dx=DX), "stationary", "scaled"),
    "velocity": (dict(dv=DV), "stationary", "scaled"),
    "phase": (dict(ds=DS), "stationary", "scaled"),
    "moving goal: position": (dict(dx=DX), "moving-const", "scaled"),
    "moving goal: phase": (dict(ds=DS), "moving-const", "scaled"),
    "printed (21): position": (dict(dx=DX), "moving-const", "printed"),
    "printed (21): phase": (dict(ds=DS), "moving-const", "printed"),
}


#: test doubles of the step: case -> (sign of D in the step, tau [s], scheme)
DOUBLE_CASES = {
    "test double: exact step": (1.0, 1.0, "exact"),
    "test double: negative damping": (-1.0, 1.0, "exact"),
    "test double: explicit Euler, dt/tau = 0.01": (1.0, 1.0, "euler"),
    "test double: explicit Euler, dt/tau = 0.1": (1.0, 0.1, "euler"),
}


STRESS_RATE_HZ = 125.0  #: control rate of the stress run compared with the linear loop


SERVO_RATE_HZ = 60.0  #: the paper's outer-loop rate


SERVO_T = 0.02  #: stated time constant of the UR5 joint position servo [s] (assumption)


SERVO_T_RANGE = (0.005, 0.01, 0.02, 0.05, 0.1)
