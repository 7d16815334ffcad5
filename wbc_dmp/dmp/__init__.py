"""The paper's contribution: DMPs whose execution time is controlled in real time (numpy; the step compiled).

Public API::

    dmp = Dmp.fit(t, Y, system="polynomial")          # learn from one demonstration
    ex = dmp.start(deadline=2.0)                       # one run (mutable state)
    ref = ex.step(dt, deadline, goal, goal_velocity)   # Reference(x, xd, xdd), shape (d,) each
    run = dmp.rollout(dt, deadline=..., goal=...)      # a whole profile at once

    pose = Dmp.fit(t, Y, orientation=Q)                # full pose: + unit quaternions (n, 4), w first
    ex = pose.start(); ex.step(...)                    # ex.orientation_reference: q, w, wd (same clock)

Layout: ``core`` (the step, written once: the execution's Model and Data and the step over them,
compiled by Cython where a compiler was there, run as Python otherwise), ``clock`` (time: phase, tau law,
deadline, sub-steps), ``position`` and ``orientation`` (the transformation systems the clock drives),
``primitive`` (Dmp, DmpConfig, Execution), ``demo_file``.
"""

from .basis import Forcing, activations, features, fit_weights, kernel_widths
from .clock import Clock
from .goal import goal_estimate, goal_estimate_gain, prediction_gain
from .orientation import OrientationReference, QuaternionSystem
from .phase import ExponentialPhase, PolynomialPhase, make_phase
from .position import PositionSystem
from .primitive import Dmp, DmpConfig, Execution, Reference, Rollout
from .spatial import rotodilation
from .transform import Discretisation

__all__ = [
    "Dmp",
    "DmpConfig",
    "Execution",
    "Reference",
    "Rollout",
    "OrientationReference",
    "Clock",
    "PositionSystem",
    "QuaternionSystem",
    "ExponentialPhase",
    "PolynomialPhase",
    "make_phase",
    "Forcing",
    "activations",
    "features",
    "fit_weights",
    "kernel_widths",
    "goal_estimate",
    "goal_estimate_gain",
    "prediction_gain",
    "rotodilation",
    "Discretisation",
]
