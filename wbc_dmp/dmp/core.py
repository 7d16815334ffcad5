"""One DMP control step, written once: the model / data contract and the step (Cython pure-Python mode).

This module is the only statement of the per-step equations of an execution: the phase (2)/(15) stepped
exactly, tau's laws (10)-(14), (16) and the exponential system's exact law, the sub-step grid, the
Gaussian kernels (4) and the forcing input of (7)/(21), the exact phase-time discretisation of the spring,
the reference outputs with the tau-dot term, the goal frame (8), the remaining-way ratio (12), the unit
quaternion system in the goal's chart, and the forward-simulation predictor of the baseline (9). It is
compiled by Cython where a compiler was there at install time and runs as plain Python otherwise (or under
``WBC_DMP_PURE_PYTHON=1``); :mod:`wbc_dmp._compiled` says which.

The contract, as Pinocchio's ``Model`` / ``Data``:

* :class:`Model` holds the constants of one execution: the law and its readings as integer codes
  (:data:`LAW_CODES`), the phase parameters, gains, bounds, the kernels' exponent coefficients, the
  forcing weights, the demonstration's remaining-way table, the start. Built once when an execution
  starts, never written.
* :class:`Data` holds the per-tick state in typed fields: the clock (t, s, tau, the deadline state,
  the sub-step grid), the position system (``zf`` = rows ``[e = x - g; v; F_a; F_b; g]``, x, the goal,
  the goal frame, the kernel values), the quaternion system (z, zeta, its forcing, its 10-value output).
* A step is a function of (model, data, inputs): :func:`step` (``dt``, ``deadline``, an output block)
  advances the clock, the position and the quaternion system and books convergence and the deadline;
  it touches only the two objects and the arrays it is handed, never looks up an attribute by name and
  never calls back into Python.

The classes :class:`~.clock.Clock`, :class:`~.position.PositionSystem`,
:class:`~.orientation.QuaternionSystem` and :class:`~.primitive.Execution` are thin wrappers that own one
model and one data object and show their state as properties.
"""

from __future__ import annotations

import cython  # type: ignore[import-untyped]
import numpy as np
from cython.cimports.libc.math import ceil, cos, cosh, exp, fabs, log, sin, sinh, sqrt  # type: ignore[import-untyped]

#: Most sub-steps one control step is split into (a deadline cut to tau ~ 1e-3 s still fits).
MAX_SUBSTEPS = 1000

#: Temporal laws, as the model's integer ``law``: (16), constant tau, the exponential system's exact
#: law, the adaptive law (10)-(14), and the baseline (9), whose tau the caller sets (``Data.tau_cmd``)
LAW_CODES = {"polynomial": 0, "constant": 1, "exponential_exact": 2, "adaptive": 3, "forward_simulation": 4}

_POLY = cython.declare(cython.int, 0)
_CONSTANT = cython.declare(cython.int, 1)
_EXP_EXACT = cython.declare(cython.int, 2)
_ADAPTIVE = cython.declare(cython.int, 3)
_GIVEN = cython.declare(cython.int, 4)
_NSUB = cython.declare(cython.int, 1000)


# ====================================================================== the contract
@cython.cclass
class Model:
    """The constants of one execution (read-only).

    Integer codes: ``law`` (:data:`LAW_CODES`); flags ``poly`` (polynomial phase (15), else (2)),
    ``literal`` ((16) as printed), ``every_step`` ((16) recomputed every step), ``analytic`` ((13)'s
    desired phase in closed form), ``first_order`` ((10) as a first-order response, else tau = u),
    ``scaled_fb`` ((21)'s feedback ``D tau gd``, else ``D gd``), ``roto3`` (d = 3 with the roto-dilation
    (8) in closed form), ``has_ori`` (a quaternion system).

    Arrays: ``expo`` (3, n_k) with ``-h (s - c)^2 = [s^2, s, 1] @ expo``; ``BT`` (d + 1, n_k), rows
    ``[W^T; 1]``; ``s_table`` (n_t,) ascending phases of the demonstration and ``r_table`` (n_t, d) its
    remaining way ``g_d - x_d(s)``; ``x0`` (d,) the start (m); ``demo_unit`` (4,) ``(u, 1 / |g_d - x_d0|)``;
    ``oWT`` (3, n_k) the quaternion system's weights (demonstration frame).
    """

    law = cython.declare(cython.int, visibility="readonly")
    poly = cython.declare(cython.bint, visibility="readonly")
    literal = cython.declare(cython.bint, visibility="readonly")
    every_step = cython.declare(cython.bint, visibility="readonly")
    analytic = cython.declare(cython.bint, visibility="readonly")
    first_order = cython.declare(cython.bint, visibility="readonly")
    scaled_fb = cython.declare(cython.bint, visibility="readonly")
    roto3 = cython.declare(cython.bint, visibility="readonly")
    has_ori = cython.declare(cython.bint, visibility="readonly")
    d = cython.declare(cython.int, visibility="readonly")
    nk = cython.declare(cython.int, visibility="readonly")
    nt = cython.declare(cython.int, visibility="readonly")
    alpha = cython.declare(cython.double, visibility="readonly")
    delta = cython.declare(cython.double, visibility="readonly")
    alpha_prime = cython.declare(cython.double, visibility="readonly")
    tau_min = cython.declare(cython.double, visibility="readonly")
    tau_max = cython.declare(cython.double, visibility="readonly")
    theta_max = cython.declare(cython.double, visibility="readonly")
    max_rate = cython.declare(cython.double, visibility="readonly")
    k_tau = cython.declare(cython.double, visibility="readonly")
    tau_demo = cython.declare(cython.double, visibility="readonly")
    duration = cython.declare(cython.double, visibility="readonly")
    K = cython.declare(cython.double, visibility="readonly")
    D = cython.declare(cython.double, visibility="readonly")
    mu = cython.declare(cython.double, visibility="readonly")
    axis_tol = cython.declare(cython.double, visibility="readonly")
    expo = cython.declare(cython.double[:, ::1], visibility="readonly")
    BT = cython.declare(cython.double[:, ::1], visibility="readonly")
    s_table = cython.declare(cython.double[::1], visibility="readonly")
    r_table = cython.declare(cython.double[:, ::1], visibility="readonly")
    x0 = cython.declare(cython.double[::1], visibility="readonly")
    demo_unit = cython.declare(cython.double[::1], visibility="readonly")
    oWT = cython.declare(cython.double[:, ::1], visibility="readonly")

    def __init__(
        self,
        law: cython.int,
        poly: cython.bint,
        literal: cython.bint,
        every_step: cython.bint,
        analytic: cython.bint,
        first_order: cython.bint,
        scaled_fb: cython.bint,
        roto3: cython.bint,
        alpha: cython.double,
        delta: cython.double,
        alpha_prime: cython.double,
        tau_min: cython.double,
        tau_max: cython.double,
        theta_max: cython.double,
        max_rate: cython.double,
        k_tau: cython.double,
        tau_demo: cython.double,
        duration: cython.double,
        K: cython.double,
        D: cython.double,
        mu: cython.double,
        axis_tol: cython.double,
        expo,
        BT,
        s_table,
        r_table,
        x0,
        demo_unit,
        oWT=None,
    ):
        if law < 0 or law > 4:
            raise ValueError(f"law must be one of {sorted(LAW_CODES.values())}, got {law!r}")
        self.law = law
        self.poly = poly
        self.literal = literal
        self.every_step = every_step
        self.analytic = analytic
        self.first_order = first_order
        self.scaled_fb = scaled_fb
        self.roto3 = roto3
        self.alpha = alpha
        self.delta = delta
        self.alpha_prime = alpha_prime
        self.tau_min = tau_min
        self.tau_max = tau_max
        self.theta_max = theta_max
        self.max_rate = max_rate
        self.k_tau = k_tau
        self.tau_demo = tau_demo
        self.duration = duration
        self.K = K
        self.D = D
        self.mu = mu
        self.axis_tol = axis_tol
        self.expo = _frozen(expo, 2)
        self.BT = _frozen(BT, 2)
        self.s_table = _frozen(s_table, 1)
        self.r_table = _frozen(r_table, 2)
        self.x0 = _frozen(x0, 1)
        self.demo_unit = _frozen(demo_unit, 1)
        d = self.x0.shape[0]
        nk = self.expo.shape[1]
        if self.BT.shape[0] != d + 1 or self.expo.shape[0] != 3:
            raise ValueError(f"expo / BT: expected shapes (3, n_k) and ({d + 1}, n_k)")
        self.d = d
        self.nk = nk
        self.nt = self.s_table.shape[0]
        if self.expo.shape[0] != 3 or self.BT.shape[0] != d + 1 or self.BT.shape[1] != nk:
            raise ValueError(
                f"expo / BT: expected shapes (3, n_k) and ({d + 1}, n_k), got {np.shape(expo)}, {np.shape(BT)}"
            )
        if self.r_table.shape[0] != self.nt or self.r_table.shape[1] != d or self.demo_unit.shape[0] != 4:
            raise ValueError("s_table / r_table / demo_unit: shapes disagree with d")
        self.has_ori = oWT is not None
        self.oWT = _frozen(np.zeros((3, nk)) if oWT is None else oWT, 2)
        if self.oWT.shape[0] != 3 or self.oWT.shape[1] != nk:
            raise ValueError(f"oWT: expected shape (3, {nk}), got {np.shape(oWT)}")

    def __reduce__(self):
        return (_rebuild_model, (_state(self, _MODEL_FIELDS),))

    def __deepcopy__(self, memo):
        return self  # constants: a copy of an execution shares them


@cython.cclass
class Data:
    """The per-tick state of one execution (typed fields; the step writes them).

    Clock: ``t`` (s), ``s``, ``tau`` (s), ``tau0``, ``s_start`` / ``tau_start`` (start of the last step),
    ``taudot``, ``h`` (phase time of one sub-step), ``n_sub``, ``s_sub`` / ``tau_sub`` (:data:`MAX_SUBSTEPS`,
    the grid's first ``n_sub``), ``substeps_taken``, ``deadline_missed``, ``converged``, ``final_time``
    (s, NaN until converged), ``last_deadline`` (s), ``s_hat`` ((13) integrated); the baseline (9):
    ``lam`` (its factor), ``t_pred_prev`` (s, its last prediction) and ``tau_cmd`` (the tau it sets).

    Position: ``zf`` (5, d) rows ``[e; v; F_a; F_b; g]``; ``x``, ``goal`` (in use), ``goal_meas`` (the last
    valid measurement), ``gd`` (goal velocity) (d,); ``has_gd``; ``Fa_valid`` (F_a belongs to the current
    phase and goal frame); ``psi`` (n_k,) kernel values at phase ``y_phase``; ``y`` (d + 1,); ``SBT``
    (d + 1, n_k) = ``[S_aug B^T; 1^T]``; ``S_aug`` (d, d + 1) = ``[S | -delta]``; ``delta`` = g - x0,
    ``delta_norm``, ``tol2`` (``(mu |g - x0|)^2``); (12)'s axes: ``axes_valid``, ``any_axis``,
    ``inv_delta``; the discretisation ``M`` (8,) = ``[P | G]`` row by row for phase time ``M_h``;
    ``goal_faults``; ``ref`` (3, d) an output block of its own.

    Orientation: ``oz`` (3,) = -e, ``zeta`` (3,), ``oFa`` (3,), ``oFa_valid``, ``ogoal`` (4,) (w, x, y, z),
    ``e0`` (3,), ``otol2``, ``oB`` (4, n_k) = ``[S_o W^T; 1]``, ``opsi`` (n_k,), ``oblock`` (10,) the output
    q, omega, omega'.

    Scratch (no state between steps): ``rd`` (d,), ``pz`` (4, d) and ``pM`` (8,) (the predictor), ``S9`` (9,),
    ``oFb`` (3,), ``oy`` (4,), ``jr`` (4,); ``out_obj`` / ``out_mv`` the caller's output block, bound once.
    """

    t = cython.declare(cython.double, visibility="public")
    s = cython.declare(cython.double, visibility="public")
    tau = cython.declare(cython.double, visibility="public")
    tau0 = cython.declare(cython.double, visibility="public")
    s_start = cython.declare(cython.double, visibility="public")
    tau_start = cython.declare(cython.double, visibility="public")
    taudot = cython.declare(cython.double, visibility="public")
    h = cython.declare(cython.double, visibility="public")
    n_sub = cython.declare(cython.int, visibility="public")
    substeps_taken = cython.declare(cython.long, visibility="public")
    deadline_missed = cython.declare(cython.bint, visibility="public")
    converged = cython.declare(cython.bint, visibility="public")
    final_time = cython.declare(cython.double, visibility="public")
    last_deadline = cython.declare(cython.double, visibility="public")
    s_hat = cython.declare(cython.double, visibility="public")
    lam = cython.declare(cython.double, visibility="public")
    t_pred_prev = cython.declare(cython.double, visibility="public")
    tau_cmd = cython.declare(cython.double, visibility="public")
    s_sub = cython.declare(cython.double[::1], visibility="public")
    tau_sub = cython.declare(cython.double[::1], visibility="public")
    # position
    zf = cython.declare(cython.double[:, ::1], visibility="public")
    x = cython.declare(cython.double[::1], visibility="public")
    goal = cython.declare(cython.double[::1], visibility="public")
    goal_meas = cython.declare(cython.double[::1], visibility="public")
    gd = cython.declare(cython.double[::1], visibility="public")
    has_gd = cython.declare(cython.bint, visibility="public")
    Fa_valid = cython.declare(cython.bint, visibility="public")
    y_phase = cython.declare(cython.double, visibility="public")
    psi = cython.declare(cython.double[::1], visibility="public")
    y = cython.declare(cython.double[::1], visibility="public")
    SBT = cython.declare(cython.double[:, ::1], visibility="public")
    S_aug = cython.declare(cython.double[:, ::1], visibility="public")
    delta = cython.declare(cython.double[::1], visibility="public")
    delta_norm = cython.declare(cython.double, visibility="public")
    tol2 = cython.declare(cython.double, visibility="public")
    axes_valid = cython.declare(cython.bint, visibility="public")
    any_axis = cython.declare(cython.bint, visibility="public")
    inv_delta = cython.declare(cython.double[::1], visibility="public")
    rd = cython.declare(cython.double[::1], visibility="public")
    M = cython.declare(cython.double[::1], visibility="public")
    M_h = cython.declare(cython.double, visibility="public")
    goal_faults = cython.declare(cython.long, visibility="public")
    ref = cython.declare(cython.double[:, ::1], visibility="public")
    pz = cython.declare(cython.double[:, ::1], visibility="public")
    pM = cython.declare(cython.double[::1], visibility="public")
    S9 = cython.declare(cython.double[::1], visibility="public")
    # orientation
    oz = cython.declare(cython.double[::1], visibility="public")
    zeta = cython.declare(cython.double[::1], visibility="public")
    oFa = cython.declare(cython.double[::1], visibility="public")
    oFb = cython.declare(cython.double[::1], visibility="public")
    oFa_valid = cython.declare(cython.bint, visibility="public")
    ogoal = cython.declare(cython.double[::1], visibility="public")
    e0 = cython.declare(cython.double[::1], visibility="public")
    otol2 = cython.declare(cython.double, visibility="public")
    oB = cython.declare(cython.double[:, ::1], visibility="public")
    opsi = cython.declare(cython.double[::1], visibility="public")
    oy = cython.declare(cython.double[::1], visibility="public")
    oblock = cython.declare(cython.double[::1], visibility="public")
    jr = cython.declare(cython.double[::1], visibility="public")
    # the caller's output block of the last step (bound once, rebound when another is handed)
    out_obj = cython.declare(object, visibility="public")
    out_mv = cython.declare(cython.double[:, ::1], visibility="public")

    def __init__(self, d: cython.int, nk: cython.int, tau0: cython.double):
        if d < 1 or nk < 2 or not tau0 > 0.0:
            raise ValueError(f"Data: need d >= 1, n_kernels >= 2, tau0 > 0, got {d!r}, {nk!r}, {tau0!r}")
        self.t = 0.0
        self.s = 1.0
        self.tau = tau0
        self.tau0 = tau0
        self.s_start = 1.0
        self.tau_start = tau0
        self.taudot = 0.0
        self.h = 0.0
        self.n_sub = 1
        self.substeps_taken = 0
        self.deadline_missed = False
        self.converged = False
        self.final_time = float("nan")
        self.last_deadline = float("nan")
        self.s_hat = 1.0
        self.lam = 1.0
        self.t_pred_prev = float("nan")
        self.tau_cmd = tau0
        z = np.zeros
        sbt = z((d + 1, nk))
        sbt[d] = 1.0
        sa = z((d, d + 1))
        sa[:, :d] = np.eye(d)
        ob = z((4, nk))
        ob[3] = 1.0
        self.s_sub = _buf(np.ones(MAX_SUBSTEPS))
        self.tau_sub = _buf(np.full(MAX_SUBSTEPS, tau0))
        self.zf = _buf(z((5, d)))
        self.x = _buf(z(d))
        self.goal = _buf(z(d))
        self.goal_meas = _buf(z(d))
        self.gd = _buf(z(d))
        self.has_gd = False
        self.Fa_valid = False
        self.y_phase = float("nan")
        self.psi = _buf(z(nk))
        self.y = _buf(z(d + 1))
        self.SBT = _buf(sbt)
        self.S_aug = _buf(sa)
        self.delta = _buf(z(d))
        self.delta_norm = 0.0
        self.tol2 = 0.0
        self.axes_valid = False
        self.any_axis = False
        self.inv_delta = _buf(z(d))
        self.rd = _buf(z(d))
        self.M = _buf(np.array([1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]))
        self.M_h = float("nan")
        self.goal_faults = 0
        self.ref = _buf(z((3, d)))
        self.pz = _buf(z((4, d)))
        self.pM = _buf(z(8))
        self.S9 = _buf(z(9))
        self.oz = _buf(z(3))
        self.zeta = _buf(z(3))
        self.oFa = _buf(z(3))
        self.oFb = _buf(z(3))
        self.oFa_valid = False
        self.ogoal = _buf(np.array([1.0, 0.0, 0.0, 0.0]))
        self.e0 = _buf(z(3))
        self.otol2 = 0.0
        self.oB = _buf(ob)
        self.opsi = _buf(z(nk))
        self.oy = _buf(z(4))
        self.oblock = _buf(np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
        self.jr = _buf(z(4))
        self.out_obj = None
        self.out_mv = self.ref

    def __reduce__(self):
        return (_rebuild_data, (_state(self, _DATA_FIELDS),))


_MODEL_FIELDS = (
    "law", "poly", "literal", "every_step", "analytic", "first_order", "scaled_fb", "roto3", "alpha", "delta",
    "alpha_prime", "tau_min", "tau_max", "theta_max", "max_rate", "k_tau", "tau_demo", "duration", "K", "D", "mu",
    "axis_tol", "expo", "BT", "s_table", "r_table", "x0", "demo_unit", "oWT", "has_ori",
)  # fmt: skip
_DATA_FIELDS = (
    "t", "s", "tau", "tau0", "s_start", "tau_start", "taudot", "h", "n_sub", "substeps_taken", "deadline_missed",
    "converged", "final_time", "last_deadline", "s_hat", "lam", "t_pred_prev",
    "tau_cmd", "s_sub", "tau_sub", "zf", "x", "goal",
    "goal_meas", "gd", "has_gd", "Fa_valid", "y_phase", "psi", "y", "SBT", "S_aug", "delta", "delta_norm", "tol2",
    "axes_valid", "any_axis", "inv_delta", "rd", "M", "M_h", "goal_faults", "ref", "pz", "pM", "S9", "oz", "zeta", "oFa",
    "oFb", "oFa_valid", "ogoal", "e0", "otol2", "oB", "opsi", "oy", "oblock", "jr",
)  # fmt: skip


def _buf(a):
    """The buffer a field holds: a Python ``memoryview`` of the float64 array ``a`` (C-contiguous). Compiled,
    the typed field views the same memory; run as Python, element access through it costs a fraction of
    numpy's scalar indexing. Either way ``np.asarray(field)`` is a numpy view of it."""
    return memoryview(np.ascontiguousarray(a, dtype=np.float64))


def _frozen(a, ndim: int):
    """A C-contiguous float64 copy of ``a`` (``ndim`` dimensions) as a field's buffer (:func:`_buf`)."""
    out = np.array(a, dtype=np.float64, order="C", copy=True)
    if out.ndim != ndim:
        raise ValueError(f"expected a {ndim}-D array, got shape {out.shape}")
    return _buf(out)


def _state(obj, fields) -> dict:
    """Copies of ``obj``'s fields by name (pickling and copying only; never the step)."""
    state = {}
    for name in fields:
        v = getattr(obj, name)
        state[name] = v if isinstance(v, (bool, int, float)) else np.array(v, dtype=np.float64)
    return state


def _rebuild_model(state: dict) -> Model:
    keys = [k for k in _MODEL_FIELDS if k not in ("oWT", "has_ori")]
    return Model(**{k: state[k] for k in keys}, oWT=state["oWT"] if state["has_ori"] else None)


def _rebuild_data(state: dict) -> Data:
    zf = state["zf"]
    data = Data(zf.shape[1], state["psi"].shape[0], state["tau0"])
    for name in _DATA_FIELDS:
        v = state[name]
        setattr(data, name, _buf(v) if isinstance(v, np.ndarray) else v)
    data.out_mv = data.ref
    return data


# ====================================================================== scalar equations
@cython.ccall
@cython.inline
def integrate_phase(
    poly: cython.bint,
    alpha: cython.double,
    delta: cython.double,
    alpha_prime: cython.double,
    s: cython.double,
    dtheta: cython.double,
) -> cython.double:
    """Advance the phase ``s`` by the phase-time increment ``dtheta`` exactly: the exponential system (2),
    ``s exp(-alpha dtheta)``, or the polynomial one (15), ``s^2 - 2 dtheta / alpha`` above ``delta`` and
    the exponential tail ``exp(-alpha' dtheta)`` below it (across the switch within one increment)."""
    s2: cython.double
    if not poly:
        return s * exp(-alpha * dtheta)
    if s > delta:
        s2 = s * s - 2.0 * dtheta / alpha
        if s2 >= delta * delta:
            return sqrt(s2)
        dtheta -= alpha * (s * s - delta * delta) / 2.0
        s = delta
    return s * exp(-alpha_prime * dtheta)


@cython.ccall
@cython.inline
def tau_eq16(literal: cython.bint, alpha: cython.double, s: cython.double, remaining: cython.double) -> cython.double:
    """tau of eq. (16) for phase ``s`` and ``remaining`` = T_hat - t (s): ``2 (T_hat - t) / (alpha s^2)``
    (the consistent reading, alpha in the denominator) or ``2 alpha (T_hat - t) / s^2`` (as printed)."""
    if literal:
        return 2.0 * alpha * remaining / (s * s)
    return 2.0 * remaining / (alpha * s * s)


@cython.ccall
@cython.inline
def tau_rate_eq16(literal: cython.bint, alpha: cython.double, s: cython.double, rate: cython.double) -> cython.double:
    """d tau / dt of (16) along the phase for a deadline moving at ``rate`` (s/s): ``2 T_hat' / (alpha s^2)``
    (consistent: the -1 of d(T - t)/dt and the phase's own decay cancel), or, printed and recomputed every
    step, ``2 alpha (T_hat' - 1) / s^2 + 2 / (alpha s^2)``."""
    if literal:
        return (2.0 * alpha * (rate - 1.0) + 2.0 / alpha) / (s * s)
    return 2.0 * rate / (alpha * s * s)


@cython.ccall
@cython.inline
def tau_exponential_exact(alpha: cython.double, s: cython.double, remaining: cython.double) -> cython.double:
    """tau that brings the exponential phase (2) from ``s`` to the demonstration's end phase
    ``s_end = exp(-alpha)`` in ``remaining`` seconds: ``alpha (T_hat - t) / ln(s / s_end)`` (needs s > s_end)."""
    return alpha * remaining / log(s / exp(-alpha))


@cython.cfunc
@cython.inline
def _clamp(x: cython.double, lo: cython.double, hi: cython.double) -> cython.double:
    """Python's ``min(max(x, lo), hi)`` (NaN stays NaN only where Python's would)."""
    a: cython.double = lo if lo > x else x
    return hi if hi < a else a


@cython.ccall
def discretise(K: cython.double, D: cython.double, h: cython.double, m: cython.double[::1]) -> cython.void:
    """The exact discretisation of ``dx/dtheta = v, dv/dtheta = -K x - D v + F`` over phase time ``h`` with F
    linear in phase time between ``F_a`` and ``F_b`` (first-order hold): ``m`` (8,) = ``[P | G_a G_b]`` row by
    row, so that ``[e'; v'] = P [e; v] + G_a F_a + G_b F_b``, with ``P = exp(A h)``, ``A = [[0, 1], [-K, -D]]``,
    ``G_a = G0 - G1``, ``G_b = G1``, ``G0 = int_0^h exp(A (h - r)) e2 dr`` and ``G1`` the same weighted by r / h.
    Closed form of ``exp(A h) = e^{mu h} [(C - mu S) I + S A]``; series below ``h (D + sqrt K) < 0.02``."""
    mu: cython.double = -0.5 * D
    disc: cython.double = 0.25 * D * D - K
    z: cython.double = disc * h * h
    C: cython.double
    Sn: cython.double
    w: cython.double
    if fabs(z) < 1e-6:
        C = 1.0 + z / 2.0 + z * z / 24.0
        Sn = h * (1.0 + z / 6.0 + z * z / 120.0)
    elif disc > 0.0:
        w = sqrt(disc)
        C = cosh(w * h)
        Sn = sinh(w * h) / w
    else:
        w = sqrt(-disc)
        C = cos(w * h)
        Sn = sin(w * h) / w
    ex: cython.double = exp(mu * h)
    # exp(A h) = e^{mu h} [(C - mu S) I + S A]
    p01: cython.double = ex * Sn
    p11: cython.double = ex * (C - mu * Sn - D * Sn)
    g0e: cython.double
    g0v: cython.double
    g1e: cython.double
    g1v: cython.double
    h2: cython.double
    h3: cython.double
    h4: cython.double
    if h * (D + sqrt(K)) < 0.02:
        # series of G0 = sum A^k e2 h^(k+1)/(k+1)! and G1 = sum A^k e2 h^(k+1)/(k+2)!: the closed forms
        # below cancel catastrophically for tiny phase steps (tau near tau_max)
        h2 = h * h
        h3 = h2 * h
        h4 = h3 * h
        g0e = h2 / 2 + (-D) * h3 / 6 + (D * D - K) * h4 / 24
        g0v = h + (-D) * h2 / 2 + (D * D - K) * h3 / 6 + (2.0 * K * D - D * D * D) * h4 / 24
        g1e = h2 / 6 + (-D) * h3 / 24 + (D * D - K) * h4 / 120
        g1v = h / 2 + (-D) * h2 / 6 + (D * D - K) * h3 / 24 + (2.0 * K * D - D * D * D) * h4 / 120
    else:
        # A^-1 = (1/K) [[-D, -1], [K, 0]];  G0 = A^-1 (Phi - I) e2;  G1 = A^-1 (G0 - h e2) / h
        g0e = (-D * p01 - (p11 - 1.0)) / K
        g0v = p01
        g1e = (-D * g0e - (g0v - h)) / (K * h)
        g1v = g0e / h
    m[0] = ex * (C - mu * Sn)
    m[1] = p01
    m[2] = g0e - g1e
    m[3] = g1e
    m[4] = -K * p01
    m[5] = p11
    m[6] = g0v - g1v
    m[7] = g1v


@cython.ccall
def rotodilation3(
    u0: cython.double,
    u1: cython.double,
    u2: cython.double,
    ia: cython.double,
    b0: cython.double,
    b1: cython.double,
    b2: cython.double,
    S: cython.double[::1],
) -> cython.bint:
    """The roto-dilation (8) in 3-D, closed form: ``S`` (9,) row by row, ``S = (|b| / |a|) R`` with R the
    smallest rotation taking the demonstrated displacement a (given as its unit vector ``u`` and
    ``ia = 1 / |a|``) to ``b`` (Rodrigues: ``R = c I + [k]x + (1 - c) / |k|^2 k k^T``, ``k = u x w``).
    S = 0 for b = 0. Returns False, writing nothing, for an antiparallel pair (no unique rotation)."""
    i: cython.int
    nb: cython.double = sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    if nb == 0.0:
        for i in range(9):
            S[i] = 0.0
        return True
    ib: cython.double = 1.0 / nb
    w0: cython.double = b0 * ib
    w1: cython.double = b1 * ib
    w2: cython.double = b2 * ib
    c: cython.double = u0 * w0 + u1 * w1 + u2 * w2
    k0: cython.double = u1 * w2 - u2 * w1
    k1: cython.double = u2 * w0 - u0 * w2
    k2: cython.double = u0 * w1 - u1 * w0
    sn2: cython.double = k0 * k0 + k1 * k1 + k2 * k2
    sc: cython.double = nb * ia
    if sn2 < 1e-24:
        if not c > 0.0:
            return False
        for i in range(9):
            S[i] = sc if i % 4 == 0 else 0.0
        return True
    f: cython.double = (1.0 - c) / sn2  # (1 - cos) / sin^2
    S[0] = sc * (c + f * k0 * k0)
    S[1] = sc * (-k2 + f * k0 * k1)
    S[2] = sc * (k1 + f * k0 * k2)
    S[3] = sc * (k2 + f * k1 * k0)
    S[4] = sc * (c + f * k1 * k1)
    S[5] = sc * (-k0 + f * k1 * k2)
    S[6] = sc * (-k1 + f * k2 * k0)
    S[7] = sc * (k0 + f * k2 * k1)
    S[8] = sc * (c + f * k2 * k2)
    return True


@cython.ccall
def jr_output_coeffs(th2: cython.double, out: cython.double[::1]) -> cython.void:
    """``out`` (4,) = ``(c2, c3, c2'/theta, c3'/theta)`` of the right Jacobian of SO(3) at ``theta^2 = th2``:
    ``J_r(e) v = v - c2 e x v + c3 e x (e x v)``, and the derivatives of c2, c3 by theta over theta, for
    ``(dJ_r/dtheta) v`` along a moving rotation vector (series below 1e-4 rad)."""
    th: cython.double
    sn: cython.double
    cs: cython.double
    c2: cython.double
    c3: cython.double
    if th2 < 1e-8:
        out[0] = 0.5 - th2 / 24.0
        out[1] = 1.0 / 6.0 - th2 / 120.0
        out[2] = -1.0 / 12.0 + th2 / 180.0
        out[3] = -1.0 / 60.0 + th2 / 1260.0
        return
    th = sqrt(th2)
    sn = sin(th)
    cs = cos(th)
    c2 = (1.0 - cs) / th2
    c3 = (th - sn) / (th2 * th)
    out[0] = c2
    out[1] = c3
    out[2] = (sn / th - 2.0 * c2) / th2
    out[3] = (c2 - 3.0 * c3) / th2


# ====================================================================== the clock
@cython.cfunc
def _advance_tau(m: Model, data: Data, dt: cython.double, deadline: cython.double) -> cython.double:
    """tau over one step by the model's law; writes ``data.tau``, ``data.taudot`` (d tau / dt at the end of
    the step) and ``deadline_missed``; returns the exact phase-time increment ``dtheta = int dt / tau``."""
    tau: cython.double = data.tau
    s: cython.double = data.s
    t: cython.double = data.t
    last: cython.double = data.last_deadline
    remaining: cython.double
    missed: cython.bint
    jump: cython.bint
    clamped: cython.bint
    rate: cython.double
    taudot: cython.double = 0.0
    if m.law == _POLY:
        # (16) "needs to be updated only when there is a change in T_hat": with the exact phase step tau
        # stays correct in between (the printed reading is recomputed every step: that is how it integrates
        # to (17); tau_update="every_step" recomputes the consistent one too: (16) as feedback on s)
        if s > m.delta and (deadline != last or t == 0.0 or data.deadline_missed or m.literal or m.every_step):
            remaining = deadline - t
            missed = remaining < dt  # a deadline closer than one step is treated as one step away
            tau = _clamp(tau_eq16(m.literal, m.alpha, s, remaining if remaining > dt else dt), m.tau_min, m.tau_max)
            if missed:
                data.deadline_missed = True
            jump = fabs(deadline - last) > m.max_rate * dt
            clamped = tau <= m.tau_min or tau >= m.tau_max
            if not (missed or clamped):  # (0 while tau is clamped or the deadline is past)
                taudot = tau_rate_eq16(m.literal, m.alpha, s, 0.0 if jump else (deadline - last) / dt)
        data.tau = tau
        data.taudot = taudot
        return dt / tau
    if m.law == _CONSTANT:
        data.taudot = 0.0
        return dt / tau
    if m.law == _EXP_EXACT:
        if s > exp(-m.alpha) and (deadline != last or t == 0.0 or data.deadline_missed):
            remaining = deadline - t
            missed = remaining < dt
            tau = _clamp(tau_exponential_exact(m.alpha, s, remaining if remaining > dt else dt), m.tau_min, m.tau_max)
            if missed:
                data.deadline_missed = True
            jump = fabs(deadline - last) > m.max_rate * dt
            clamped = tau <= m.tau_min or tau >= m.tau_max
            rate = 0.0 if (jump or missed or clamped) else (deadline - last) / dt
            data.tau = tau
            # d tau / dt = alpha T_hat' / ln(s / s_end) along a moving deadline
            data.taudot = tau_exponential_exact(m.alpha, s, rate)
            return dt / tau
        data.taudot = 0.0
        return dt / tau
    if m.law == _GIVEN:  # the baseline (9): tau set by the caller before the step
        data.taudot = (data.tau_cmd - tau) / dt
        data.tau = data.tau_cmd
        return dt / data.tau
    # the adaptive law (10)-(14)
    tau_hat: cython.double = m.tau_demo * deadline / m.duration  # eq. (14)
    s_hat: cython.double
    if m.analytic:  # (13) in closed form: the phase had the current T_hat been known from the start
        s_hat = exp(-m.alpha * t / tau_hat)
    else:  # (13) integrated with the current tau_hat
        s_hat = data.s_hat
        data.s_hat = s_hat * exp(-m.alpha * dt / tau_hat)
    u: cython.double
    if s > m.delta:  # eq. (11) with (12)'s spatial ratio
        u = (s_hat / s) * _ratio(m, data, s) * tau_hat
    else:
        u = tau_hat
    u = _clamp(u, m.tau_min, m.tau_max)
    tau_end: cython.double
    dtheta: cython.double
    if m.first_order:
        # exact step of (10), dtau/dt = -k_tau (tau - u) with u held over dt
        tau_end = u + (tau - u) * exp(-m.k_tau * dt)
        dtheta = dt / u + log(tau_end / tau) / (u * m.k_tau)
        data.taudot = -m.k_tau * (tau_end - u)
        data.tau = tau_end
        return dtheta
    # tau = u: a change larger than a deadline moving at max_rate would cause is a jump, whose (impulsive)
    # derivative is left out of the acceleration
    jump = fabs(u - tau) > m.max_rate * dt * m.tau_demo / m.duration
    data.taudot = 0.0 if jump else (u - tau) / dt
    data.tau = u
    return dt / u


@cython.ccall
def clock_advance(m: Model, data: Data, dt: cython.double, deadline: cython.double) -> cython.int:
    """Advance tau, the sub-step grid, the phase and t by one control step; return ``n_sub``.

    ``dtheta`` from the law; ``n = ceil(dtheta / theta_max)`` sub-steps (at most :data:`MAX_SUBSTEPS`),
    ``h = dtheta / n``; ``s_j`` the exact phase step (2)/(15) of ``s_{j-1}`` over h and
    ``tau_j = tau_a + (tau_b - tau_a) j / n``; ``dt`` (s) and ``deadline`` (s) were checked by the caller.
    """
    tau_a: cython.double = data.tau
    s: cython.double = data.s
    data.s_start = s
    data.tau_start = tau_a
    dtheta: cython.double = _advance_tau(m, data, dt, deadline)
    tau_b: cython.double = data.tau
    n_sub: cython.int = 1
    q: cython.double
    if dtheta > m.theta_max:  # the forcing term is sampled at least once per kernel spacing
        q = ceil(dtheta / m.theta_max)
        n_sub = cython.cast(cython.int, q) if q < _NSUB else _NSUB
        data.substeps_taken += n_sub - 1
    h: cython.double = dtheta / n_sub
    data.h = h
    data.n_sub = n_sub
    j: cython.int
    for j in range(1, n_sub + 1):
        s = integrate_phase(m.poly, m.alpha, m.delta, m.alpha_prime, s, h)
        data.s_sub[j - 1] = s
        data.tau_sub[j - 1] = tau_b if j == n_sub else tau_a + (tau_b - tau_a) * (cython.cast(cython.double, j) / n_sub)
    data.s = s
    data.t += dt
    data.last_deadline = deadline
    return n_sub


@cython.ccall
def finish(data: Data, done: cython.bint, deadline: cython.double) -> cython.void:
    """End-of-step bookkeeping for every system at once: ``done`` (all within their convergence balls)
    sets ``converged`` and ``final_time`` (s) the first time; still running later than ``deadline`` (s)
    sets ``deadline_missed``."""
    if data.converged:
        return
    if done:
        data.converged = True
        data.final_time = data.t
    elif data.t > deadline + 1e-9:
        data.deadline_missed = True


# ====================================================================== the position system
@cython.ccall
def kernels(m: Model, s: cython.double, out: cython.double[::1]) -> cython.void:
    """Kernel values ``psi_i = exp(-h_i (s - c_i)^2)`` (eq. 4), up to a common factor, at phase ``s`` into
    ``out`` (n_k,): shifted by the largest exponent, so the largest kernel is exactly 1. Every user takes
    ratios of them (W^T psi / sum psi), which the factor leaves unchanged, and far from every centre
    (s -> 0 with many or narrow kernels) the raw values underflow to a zero sum and their ratio to NaN."""
    nk: cython.int = m.nk
    s2: cython.double = s * s
    mx: cython.double = -1e308
    v: cython.double
    i: cython.int
    for i in range(nk):
        v = s2 * m.expo[0, i] + s * m.expo[1, i] + m.expo[2, i]  # -h (s - c)^2 expanded
        out[i] = v
        if v > mx:
            mx = v
    for i in range(nk):
        v = out[i] - mx
        out[i] = 0.0 if v < -746.0 else exp(v)  # (exp rounds to 0 there)


@cython.ccall
def forcing(
    m: Model, data: Data, s: cython.double, tau: cython.double, F: cython.double[:, ::1], row: cython.int
) -> cython.void:
    """The input of the phase-time system at phase ``s`` into ``F[row]`` (d,): (7)'s
    ``K f(s) - K (g - x0) s`` in the goal frame, ``F = K (s / sum psi) [S | -delta] [W^T psi; sum psi]``
    (the roto-dilation (8) folded into the weights, :func:`goal_frame`), plus (21)'s goal-velocity feedback
    ``D tau gd`` (consistent) or ``D gd`` (printed) once a goal velocity was given. Leaves the kernel
    values in ``data.psi`` (phase ``data.y_phase``), which the quaternion system reuses."""
    d: cython.int = m.d
    nk: cython.int = m.nk
    i: cython.int
    r: cython.int
    acc: cython.double
    kernels(m, s, data.psi)
    data.y_phase = s
    for r in range(d + 1):
        acc = 0.0
        for i in range(nk):
            acc += data.SBT[r, i] * data.psi[i]
        data.y[r] = acc
    total: cython.double = data.y[d]
    c: cython.double
    if total > 0.0:
        c = m.K * s / total
        for i in range(d):
            F[row, i] = data.y[i] * c
    else:
        c = -m.K * s
        for i in range(d):
            F[row, i] = data.delta[i] * c
    if data.has_gd:
        c = m.D * (tau if m.scaled_fb else 1.0)
        for i in range(d):
            F[row, i] += data.gd[i] * c


@cython.cfunc
def _update_axes(m: Model, data: Data) -> cython.void:
    """Axes used by the fractions of (12): goal displacement above ``axis_tol`` of the total."""
    i: cython.int
    nd: cython.double = data.delta_norm
    data.any_axis = False
    for i in range(m.d):
        if nd > 0.0 and fabs(data.delta[i]) > m.axis_tol * nd:
            data.inv_delta[i] = 1.0 / data.delta[i]
            data.any_axis = True
        else:
            data.inv_delta[i] = 0.0
    data.axes_valid = True


@cython.cfunc
def _ratio(m: Model, data: Data, s: cython.double) -> cython.double:
    """``|x_bar| / |x_bar_d|`` of eq. (12) at phase s (1 when ill-defined): ``x_bar_d`` the transformed
    demonstration's remaining fraction ``S (g_d - x_d(s)) / (g - x0)`` per used axis (the demonstration
    interpolated linearly between samples), ``x_bar = (x - g) / (g - x0)``; 1 while ``|x_bar_d| <= mu``
    (at the end of the demonstration the printed ratio is unbounded)."""
    if not data.axes_valid:
        _update_axes(m, data)
    if not data.any_axis:
        return 1.0
    d: cython.int = m.d
    nt: cython.int = m.nt
    lo: cython.int = 0
    hi: cython.int = nt
    mid: cython.int
    i: cython.int
    k: cython.int
    while lo < hi:  # bisect_left
        mid = (lo + hi) // 2
        if m.s_table[mid] < s:
            lo = mid + 1
        else:
            hi = mid
    w: cython.double
    if lo <= 0:
        for k in range(d):
            data.rd[k] = m.r_table[0, k]
    elif lo >= nt:
        for k in range(d):
            data.rd[k] = m.r_table[nt - 1, k]
    else:
        w = (s - m.s_table[lo - 1]) / (m.s_table[lo] - m.s_table[lo - 1])
        for k in range(d):
            data.rd[k] = m.r_table[lo - 1, k] + w * (m.r_table[lo, k] - m.r_table[lo - 1, k])
    xbar_d2: cython.double = 0.0
    y: cython.double
    inv: cython.double
    for i in range(d):
        inv = data.inv_delta[i]
        if inv == 0.0:
            continue  # an axis left out of (12)
        y = 0.0
        for k in range(d):
            y += (data.S_aug[i, k] * inv) * data.rd[k]
        xbar_d2 += y * y
    if xbar_d2 <= m.mu * m.mu:
        return 1.0
    xbar2: cython.double = 0.0
    for i in range(d):
        y = data.zf[0, i] * data.inv_delta[i]
        xbar2 += y * y
    return sqrt(xbar2 / xbar_d2)


@cython.cfunc
def _bring_discretisation(m: Model, data: Data, h: cython.double) -> cython.void:
    if h != data.M_h:
        discretise(m.K, m.D, h, data.M)
        data.M_h = h


@cython.cfunc
def _spring_step(m: Model, data: Data, Z: cython.double[:, ::1]) -> cython.void:
    """``[e; v; F_a] <- [P | G] [e; v; F_a; F_b]`` on the rows of ``Z`` (F_a <- F_b): one exact sub-step."""
    i: cython.int
    e1: cython.double
    v1: cython.double
    M = data.M
    for i in range(m.d):
        e1 = M[0] * Z[0, i] + M[1] * Z[1, i] + M[2] * Z[2, i] + M[3] * Z[3, i]
        v1 = M[4] * Z[0, i] + M[5] * Z[1, i] + M[6] * Z[2, i] + M[7] * Z[3, i]
        Z[0, i] = e1
        Z[1, i] = v1
        Z[2, i] = Z[3, i]


@cython.cfunc
def _write_position(
    m: Model, data: Data, B: cython.double[:, ::1], tau: cython.double, taudot: cython.double
) -> cython.void:
    """``B`` (3, d) = ``x``, ``x' = v / tau`` and ``x'' = (dv/dtheta - v tau') / tau^2`` with
    ``dv/dtheta = -K e - D v + F`` (eq. 7 and the tau-dot term), from ``zf`` (F in row 3); x into data.x."""
    i: cython.int
    it: cython.double = 1.0 / tau
    it2: cython.double = 1.0 / (tau * tau)
    ke: cython.double = -m.K * it2
    kv: cython.double = -(m.D + taudot) * it2
    for i in range(m.d):
        B[0, i] = data.zf[0, i] + data.zf[4, i]
        B[1, i] = it * data.zf[1, i]
        B[2, i] = ke * data.zf[0, i] + kv * data.zf[1, i] + it2 * data.zf[3, i]


@cython.cfunc
def _check_block(m: Model, B: cython.double[:, ::1]) -> cython.int:
    if B.shape[0] != 3 or B.shape[1] != m.d:
        raise ValueError(f"out: expected a float64 block of shape (3, {m.d}), got {tuple(B.shape)[:2]}")
    return 0


@cython.ccall
def position_advance(m: Model, data: Data, B: cython.double[:, ::1]) -> cython.bint:
    """Walk the clock's sub-step grid of this step (after :func:`clock_advance`), exactly in phase time:
    ``[e'; v'] = P [e; v] + G_a F_a + G_b F_b`` (:func:`discretise`), F of (7)/(21) at each sub-step's
    phase and tau; write the outputs into ``B`` (3, d); return whether ``|x - g| < mu |g - x0|`` now."""
    j: cython.int
    i: cython.int
    _check_block(m, B)
    _bring_discretisation(m, data, data.h)
    if not data.Fa_valid:
        forcing(m, data, data.s_start, data.tau_start, data.zf, 2)
    for j in range(data.n_sub):
        forcing(m, data, data.s_sub[j], data.tau_sub[j], data.zf, 3)
        _spring_step(m, data, data.zf)
    data.Fa_valid = True
    _write_position(m, data, B, data.tau, data.taudot)
    ee: cython.double = 0.0
    for i in range(m.d):
        data.x[i] = B[0, i]
        ee += data.zf[0, i] * data.zf[0, i]
    return ee < data.tol2


@cython.ccall
def position_reference(m: Model, data: Data, B: cython.double[:, ::1]) -> cython.void:
    """The outputs at the current time without advancing (tau held: no tau-dot term) into ``B`` (3, d)."""
    _check_block(m, B)
    i: cython.int
    forcing(m, data, data.s, data.tau, data.zf, 3)  # (row 3, F_b, is scratch between steps)
    _write_position(m, data, B, data.tau, 0.0)
    for i in range(m.d):
        B[0, i] = data.x[i]


@cython.ccall
def goal_frame(m: Model, data: Data) -> cython.bint:
    """Everything that depends on the goal ``data.goal`` (d,): ``delta = g - x0``, the convergence ball,
    the roto-dilation (8) folded into the forcing weights (``S_aug = [S | -delta]``, ``SBT = [S_aug B^T; 1]``),
    ``zf``'s goal row and ``e = x - g``. S in closed form for d = 3 (``m.roto3``); for any other case
    (``m.roto3`` off, or an antiparallel goal) returns False having set delta, the ball and zf only: the
    caller then computes S (identity or the generic (8)) and hands it to :func:`set_frame`."""
    d: cython.int = m.d
    i: cython.int
    k: cython.int
    nd2: cython.double = 0.0
    for i in range(d):
        data.delta[i] = data.goal[i] - m.x0[i]
        data.zf[4, i] = data.goal[i]
        data.zf[0, i] = data.x[i] - data.goal[i]
    data.delta_norm = _hypot(data.delta, d)
    nd2 = m.mu * data.delta_norm
    data.tol2 = nd2 * nd2
    data.Fa_valid = False
    data.axes_valid = False
    if not m.roto3:
        return False
    if not rotodilation3(
        m.demo_unit[0],
        m.demo_unit[1],
        m.demo_unit[2],
        m.demo_unit[3],
        data.delta[0],
        data.delta[1],
        data.delta[2],
        data.S9,
    ):
        return False
    for i in range(3):
        for k in range(3):
            data.S_aug[i, k] = data.S9[3 * i + k]
    _fold_frame(m, data)
    return True


@cython.ccall
def set_frame(m: Model, data: Data, S: cython.double[:, ::1]) -> cython.void:
    """The goal frame from a given roto-dilation ``S`` (d, d) (after :func:`goal_frame` returned False)."""
    i: cython.int
    k: cython.int
    for i in range(m.d):
        for k in range(m.d):
            data.S_aug[i, k] = S[i, k]
    _fold_frame(m, data)


@cython.cfunc
def _fold_frame(m: Model, data: Data) -> cython.void:
    """``S_aug[:, d] = -delta``; ``SBT[:d] = S_aug @ BT``: F = K (s / total) [S | -delta] [W^T psi; total]."""
    d: cython.int = m.d
    i: cython.int
    k: cython.int
    j: cython.int
    acc: cython.double
    for i in range(d):
        data.S_aug[i, d] = -data.delta[i]
    for i in range(d):
        for j in range(m.nk):
            acc = 0.0
            for k in range(d + 1):
                acc += data.S_aug[i, k] * m.BT[k, j]
            data.SBT[i, j] = acc


@cython.cfunc
def _hypot(a: cython.double[::1], n: cython.int) -> cython.double:
    """``|a|`` with math.hypot's scaling (no overflow or underflow of the squares)."""
    i: cython.int
    big: cython.double = 0.0
    acc: cython.double = 0.0
    r: cython.double
    for i in range(n):
        if fabs(a[i]) > big:
            big = fabs(a[i])
    if big == 0.0 or big != big or big > 1.7976931348623157e308:
        return big
    for i in range(n):
        r = a[i] / big
        acc += r * r
    return big * sqrt(acc)


@cython.cfunc
def _usable(a: cython.double[:], n: cython.int) -> cython.bint:
    """A measurement whose squared norm is finite: no NaN or inf, no overflow in the products using it."""
    i: cython.int
    big: cython.double = 0.0
    acc: cython.double = 0.0
    r: cython.double
    for i in range(n):
        if not fabs(a[i]) <= 1.7976931348623157e308:  # NaN or inf
            return False
        if fabs(a[i]) > big:
            big = fabs(a[i])
    if big == 0.0:
        return True
    for i in range(n):
        r = a[i] / big
        acc += r * r
    r = big * sqrt(acc)
    return r * r <= 1.7976931348623157e308


@cython.ccall
def take_measurements(
    m: Model, data: Data, g: cython.double[:], has_g: cython.bint, gv: cython.double[:], has_gv: cython.bint
) -> cython.bint:
    """This step's goal measurement ``g`` (d,) and goal velocity ``gv`` (d,) (each used when its flag is set);
    return whether either is new. A changed measurement that is not usable is held over and counted in
    ``goal_faults`` (a goal velocity then counts as zero); a goal velocity (re)arms (21)'s feedback."""
    d: cython.int = m.d
    i: cython.int
    same: cython.bint
    new: cython.bint = False
    if has_g:
        same = True
        for i in range(d):
            if g[i] != data.goal_meas[i]:
                same = False
        if not same:
            if _usable(g, d):
                for i in range(d):
                    data.goal_meas[i] = g[i]
                new = True
            else:
                data.goal_faults += 1
    if has_gv:
        same = True
        for i in range(d):
            if gv[i] != data.gd[i]:
                same = False
        if not same and not _usable(gv, d):
            data.goal_faults += 1
            same = True
            for i in range(d):
                if data.gd[i] != 0.0:
                    same = False
            if not same or not data.has_gd:
                for i in range(d):
                    data.gd[i] = 0.0
                data.has_gd = True
                data.Fa_valid = False
                new = True
        elif not same or not data.has_gd:
            for i in range(d):
                data.gd[i] = gv[i]
            data.has_gd = True
            data.Fa_valid = False
            new = True
    return new


@cython.ccall
def use_goal(m: Model, data: Data, k22: cython.double) -> cython.bint:
    """The goal to use from the last measurement: ``x_g + k22 xd_g`` (eq. 22 with its gain ``k22`` (s);
    0: the measurement as it is). Returns True when it differs from the goal in use, which it then
    replaces (the caller then builds its frame: :func:`goal_frame`)."""
    d: cython.int = m.d
    i: cython.int
    v: cython.double
    same: cython.bint = True
    for i in range(d):
        v = k22 * data.gd[i] + data.goal_meas[i] if k22 != 0.0 else data.goal_meas[i]
        if v != data.goal[i]:
            same = False
    if same:
        return False
    for i in range(d):
        data.goal[i] = k22 * data.gd[i] + data.goal_meas[i] if k22 != 0.0 else data.goal_meas[i]
    return True


@cython.ccall
def take_goal(
    m: Model,
    data: Data,
    g: cython.double[:],
    has_g: cython.bint,
    gv: cython.double[:],
    has_gv: cython.bint,
    eq22: cython.bint,
    jump: cython.bint,
) -> cython.int:
    """This step's goal measurements (:func:`take_measurements`) and the goal they give, in one call.

    With a goal velocity and ``eq22`` (the goal estimate (22) inside the DMP), returns 2 when (22) is due (a new
    measurement, or ``jump``: the deadline jumped) and leaves it to the caller (its gain, then
    :func:`use_goal`); otherwise a new goal measurement becomes the goal in use with its frame
    (:func:`goal_frame`), and 1 is returned when the caller must hand the frame its S (:func:`set_frame`).
    0: nothing more to do."""
    new: cython.bint = take_measurements(m, data, g, has_g, gv, has_gv)
    if data.has_gd and eq22:
        return 2 if (new or jump) else 0
    if new and use_goal(m, data, 0.0) and not goal_frame(m, data):
        return 1
    return 0


# ====================================================================== the quaternion system
@cython.cfunc
def _ori_input(m: Model, data: Data, s: cython.double, F: cython.double[::1]) -> cython.void:
    """F of the orientation system at phase s: ``K s (S_o W^T psi / sum psi - e0)`` (3,); the position
    system's kernel values when they are at this phase (same phase, same centres)."""
    i: cython.int
    r: cython.int
    acc: cython.double
    psi = data.psi
    if data.y_phase != s:
        kernels(m, s, data.opsi)
        psi = data.opsi
    for r in range(4):
        acc = 0.0
        for i in range(m.nk):
            acc += data.oB[r, i] * psi[i]
        data.oy[r] = acc
    Ks: cython.double = m.K * s
    c: cython.double
    if data.oy[3] > 0.0:
        c = Ks / data.oy[3]
        for i in range(3):
            F[i] = c * data.oy[i] - Ks * data.e0[i]
    else:
        for i in range(3):
            F[i] = -Ks * data.e0[i]


@cython.cfunc
def _write_orientation(
    data: Data, F: cython.double[::1], tau: cython.double, taudot: cython.double, K: cython.double, D: cython.double
) -> cython.void:
    """q, omega, omega' from (z, zeta) and the input ``F`` (3,) into ``oblock`` (10,): ``q = exp(z/2) (x) g``,
    ``omega = J_r(e) zeta / tau``, ``omega' = [J_r(e) (zdd - zeta tau') + (dJ_r/dtheta) zeta] / tau^2``, e = -z,
    ``zdd = dzeta/dtheta = -K z - D zeta + F``, with ``J_r(e) v = v + c2 z x v + c3 z x (z x v)`` and, along
    ``dz/dtheta = zeta``, ``(dJ_r/dtheta) zeta = (z . zeta) (c2'/theta z x zeta + c3'/theta z x (z x zeta))
    + c3 zeta x (z x zeta)``."""
    z0: cython.double = data.oz[0]
    z1: cython.double = data.oz[1]
    z2: cython.double = data.oz[2]
    n0: cython.double = data.zeta[0]
    n1: cython.double = data.zeta[1]
    n2: cython.double = data.zeta[2]
    th2: cython.double = z0 * z0 + z1 * z1 + z2 * z2
    hth: cython.double = 0.5 * sqrt(th2)
    ew: cython.double = cos(hth)
    k: cython.double = 0.5 * sin(hth) / hth if hth > 1e-8 else 0.5 - th2 / 48.0
    ex: cython.double = k * z0
    ey: cython.double = k * z1
    ez: cython.double = k * z2
    gw: cython.double = data.ogoal[0]
    gx: cython.double = data.ogoal[1]
    gy: cython.double = data.ogoal[2]
    gz: cython.double = data.ogoal[3]
    w: cython.double = ew * gw - ex * gx - ey * gy - ez * gz
    x: cython.double = ew * gx + ex * gw + ey * gz - ez * gy
    y: cython.double = ew * gy - ex * gz + ey * gw + ez * gx
    zz: cython.double = ew * gz + ex * gy - ey * gx + ez * gw
    r: cython.double = 1.0 / sqrt(w * w + x * x + y * y + zz * zz)  # round-off only
    jr_output_coeffs(th2, data.jr)
    c2: cython.double = data.jr[0]
    c3: cython.double = data.jr[1]
    k2: cython.double = data.jr[2]
    k3: cython.double = data.jr[3]
    b0: cython.double = z1 * n2 - z2 * n1  # z x zeta
    b1: cython.double = z2 * n0 - z0 * n2
    b2: cython.double = z0 * n1 - z1 * n0
    d0: cython.double = z1 * b2 - z2 * b1  # z x (z x zeta)
    d1: cython.double = z2 * b0 - z0 * b2
    d2: cython.double = z0 * b1 - z1 * b0
    f0: cython.double = n1 * b2 - n2 * b1  # zeta x (z x zeta)
    f1: cython.double = n2 * b0 - n0 * b2
    f2: cython.double = n0 * b1 - n1 * b0
    a0: cython.double = (-K * z0 - D * n0 + F[0]) - n0 * taudot
    a1: cython.double = (-K * z1 - D * n1 + F[1]) - n1 * taudot
    a2: cython.double = (-K * z2 - D * n2 + F[2]) - n2 * taudot
    g0: cython.double = z1 * a2 - z2 * a1  # z x a
    g1: cython.double = z2 * a0 - z0 * a2
    g2: cython.double = z0 * a1 - z1 * a0
    h0: cython.double = z1 * g2 - z2 * g1  # z x (z x a)
    h1: cython.double = z2 * g0 - z0 * g2
    h2: cython.double = z0 * g1 - z1 * g0
    dot: cython.double = z0 * n0 + z1 * n1 + z2 * n2
    it: cython.double = 1.0 / tau
    it2: cython.double = it * it
    out = data.oblock
    out[0] = w * r
    out[1] = x * r
    out[2] = y * r
    out[3] = zz * r
    out[4] = (n0 + c2 * b0 + c3 * d0) * it
    out[5] = (n1 + c2 * b1 + c3 * d1) * it
    out[6] = (n2 + c2 * b2 + c3 * d2) * it
    out[7] = (a0 + c2 * g0 + c3 * h0 + dot * (k2 * b0 + k3 * d0) + c3 * f0) * it2
    out[8] = (a1 + c2 * g1 + c3 * h1 + dot * (k2 * b1 + k3 * d1) + c3 * f1) * it2
    out[9] = (a2 + c2 * g2 + c3 * h2 + dot * (k2 * b2 + k3 * d2) + c3 * f2) * it2


@cython.ccall
def orientation_advance(m: Model, data: Data) -> cython.bint:
    """The quaternion system over the clock's sub-step grid (after :func:`position_advance`, whose
    discretisation it shares: same K, D, h), ``[z'; zeta'] = P [z; zeta] + G_a F_a + G_b F_b``; write q,
    omega, omega' into ``oblock``; return whether the angle to the goal is below its tolerance now."""
    j: cython.int
    i: cython.int
    z1: cython.double
    n1: cython.double
    _bring_discretisation(m, data, data.h)
    M = data.M
    if not data.oFa_valid:
        _ori_input(m, data, data.s_start, data.oFa)
    for j in range(data.n_sub):
        _ori_input(m, data, data.s_sub[j], data.oFb)
        for i in range(3):
            z1 = M[0] * data.oz[i] + M[1] * data.zeta[i] + M[2] * data.oFa[i] + M[3] * data.oFb[i]
            n1 = M[4] * data.oz[i] + M[5] * data.zeta[i] + M[6] * data.oFa[i] + M[7] * data.oFb[i]
            data.oz[i] = z1
            data.zeta[i] = n1
            data.oFa[i] = data.oFb[i]
    data.oFa_valid = True
    _write_orientation(data, data.oFa, data.tau, data.taudot, m.K, m.D)
    return data.oz[0] * data.oz[0] + data.oz[1] * data.oz[1] + data.oz[2] * data.oz[2] < data.otol2


@cython.ccall
def orientation_reference(m: Model, data: Data) -> cython.void:
    """q, omega, omega' at the current time without advancing (tau held) into ``oblock``."""
    _ori_input(m, data, data.s, data.oFb)
    _write_orientation(data, data.oFb, data.tau, 0.0, m.K, m.D)


# ====================================================================== the step
@cython.ccall
def step(m: Model, data: Data, dt: cython.double, deadline: cython.double, out: object) -> cython.bint:
    """One control step of an execution: :func:`clock_advance`, :func:`position_advance` into ``out``
    (a C-contiguous float64 (3, d) block, rows x, x', x''; None: ``data.ref``), :func:`orientation_advance`
    when the model has a quaternion system, :func:`finish`. Returns whether every system is converged now.
    """
    if out is None:
        out = data.ref
    if out is not data.out_obj:  # bind the caller's block once (it is the same object every tick)
        data.out_mv = memoryview(out)  # type: ignore[arg-type]
        data.out_obj = out
    clock_advance(m, data, dt, deadline)
    done: cython.bint = position_advance(m, data, data.out_mv)
    if m.has_ori:
        done = orientation_advance(m, data) and done
    finish(data, done, deadline)
    return done


# ====================================================================== the baseline's predictor (9)
@cython.ccall
def predict_finish_time(
    m: Model, data: Data, tau: cython.double, dt: cython.double, max_time: cython.double
) -> cython.double:
    """Forward-simulate the rest of the run with constant ``tau`` (s), one sub-step per control step ``dt``
    (s): the predictor of the baseline (9). Returns the predicted time of convergence (s, from the start),
    or ``t + max_time`` when it does not converge within ``max_time``. The state is not changed (the
    kernel values and ``y_phase`` are: they are a cache)."""
    d: cython.int = m.d
    i: cython.int
    k: cython.int
    e1: cython.double
    v1: cython.double
    ee: cython.double
    dtheta: cython.double = dt / tau
    P = data.pM
    discretise(m.K, m.D, dtheta, P)
    Z = data.pz
    for k in range(4):
        for i in range(d):
            Z[k, i] = data.zf[k, i]
    s: cython.double = data.s
    forcing(m, data, s, tau, Z, 2)
    n: cython.long = cython.cast(cython.long, max_time / dt)
    kk: cython.long
    for kk in range(1, n + 1):
        s = integrate_phase(m.poly, m.alpha, m.delta, m.alpha_prime, s, dtheta)
        forcing(m, data, s, tau, Z, 3)
        ee = 0.0
        for i in range(d):
            e1 = P[0] * Z[0, i] + P[1] * Z[1, i] + P[2] * Z[2, i] + P[3] * Z[3, i]
            v1 = P[4] * Z[0, i] + P[5] * Z[1, i] + P[6] * Z[2, i] + P[7] * Z[3, i]
            Z[0, i] = e1
            Z[1, i] = v1
            Z[2, i] = Z[3, i]
            ee += e1 * e1
        if ee < data.tol2:
            return data.t + kk * dt
    return data.t + max_time
