"""Limits -> acceleration bounds, the task-space PID, and the ProxQP TSID QP.

One concept per module: :mod:`.limits` (joint acceleration bounds), :mod:`.pid` (the Cartesian PID),
:mod:`.tasks` (the QP's tasks), :mod:`.problem` (the QP as data), :mod:`.ladder` (the fallback ladder),
:mod:`.controller` (a tick), :mod:`.tick_step` (their per-tick arithmetic, written once: compiled
where built, else run as Python), :mod:`.tsid` (the problem as math; the public names).

Public API
----------
::

    import numpy as np
    from wbc_dmp.robot import load_ur5, Plant
    from wbc_dmp.control import TsidController, TickStatus, load_tsid_config

    robot = load_ur5()
    ctrl = TsidController(robot, load_tsid_config("controllers/tsid.toml"))   # = TsidController(robot)
    plant = Plant(robot)
    ctrl.reset(plant.q)                 # new run: PID integral, warm start, orientation reference
    tau = np.zeros(6)
    for k in range(n_ticks):
        t = k * ctrl.dt
        ctrl.compute(plant.q, plant.v, x_ref, xd_ref, xdd_ref, ctrl.dt, out=tau)   # N·m, finite, within limits
        ctrl.status                     # TickStatus of this tick: SOLVED, COLD_RETRY, RELAXED, BRAKE, HOLD
        plant.step_to(t + ctrl.dt, tau)

Signatures
----------
``TsidController(robot, config=None, *, profile=False)``
``TsidController.compute(q, v, x_ref, xd_ref, xdd_ref, dt=None, out=None) -> tau (6,)``
    ``out``: float64 array of shape (6,), written and returned; else a new array.
``TsidController.build_problem(q, v, x_ref, xd_ref, xdd_ref, dt=None) -> QpProblem``  (the QP as data)
``TsidController.solve() -> TickStatus``,  ``TsidController.decode(out=None) -> tau``
``TsidController.reset(q=None, *, posture=None)``, ``.set_orientation_reference(R)``
``TsidController.status``, ``.counts`` (5,), ``.qdd`` (6,), ``.dt``, ``.stage_ns`` (profile=True), ``.twist`` (6,),
``.uses_orientation``, ``.ladder.qp`` / ``.ladder.qp_relaxed`` (the ProxQP solvers),
``.data.oMf[.fid]`` (tool placement of the last tick), ``.bounds.lo / .bounds.hi`` (last bounds)
``QpProblem``: ``H, g, C, l, u, l_box, u_box, M, h, J, Jdot_v, a_task``, ``.copy()``,
    ``.qpsolvers_kwargs()``, ``.torque(qdd)``
``CartesianPid(config).update(x, xd, x_ref, xd_ref, xdd_ref, dt, out=None) -> a* (3,)``
``JointAccelerationBounds(q_min, q_max, v_max, brake_accel, dt).compute(q, v, lo=None, hi=None) -> (lo, hi)``
``acceleration_bounds(q, v, dt, q_min, q_max, v_max, brake_accel) -> (lo, hi)``  (reference implementation)
``is_viable(q, v, q_min, q_max, v_max, brake_accel, tol=0.0) -> (n,) bool``
``load_tsid_config(path=DEFAULT_TSID_TOML) -> TsidConfig``

Shapes and units: q (6,) rad, v (6,) rad/s, x (3,) m, xd (3,) m/s, xdd (3,) m/s², tau (6,) N·m,
the tool (``tool0``) in the world frame. ``compute`` never raises on non-finite values and never
returns a non-finite torque: it degrades and says so in ``status`` (see :mod:`wbc_dmp.control.tsid`).
It raises ``ValueError`` only on programming errors (bad ``dt``, wrong shapes).
"""

from .config import (
    DEFAULT_TSID_TOML,
    OrientationConfig,
    PidConfig,
    PostureConfig,
    SolverConfig,
    TaskWeights,
    TsidConfig,
    load_tsid_config,
)
from .controller import STAGES, TsidController
from .ladder import FallbackLadder, TickStatus
from .limits import JointAccelerationBounds, acceleration_bounds, is_viable
from .pid import CartesianPid
from .problem import QpProblem

__all__ = [
    "TsidController",
    "TickStatus",
    "QpProblem",
    "FallbackLadder",
    "STAGES",
    "CartesianPid",
    "JointAccelerationBounds",
    "acceleration_bounds",
    "is_viable",
    "TsidConfig",
    "PidConfig",
    "TaskWeights",
    "PostureConfig",
    "OrientationConfig",
    "SolverConfig",
    "load_tsid_config",
    "DEFAULT_TSID_TOML",
]
