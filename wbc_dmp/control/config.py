"""The controller's configuration as data: ``controllers/tsid.toml`` <-> frozen dataclasses.

The defaults below equal the shipped ``controllers/tsid.toml``; a test keeps them equal.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .._resources import data_path
from ..config_toml import check_float, check_int, check_vector, load_toml

__all__ = [
    "PidConfig",
    "TaskWeights",
    "PostureConfig",
    "OrientationConfig",
    "SolverConfig",
    "TsidConfig",
    "load_tsid_config",
    "DEFAULT_TSID_TOML",
]

DEFAULT_TSID_TOML = data_path("controllers", "tsid.toml")


@dataclass(frozen=True)
class PidConfig:
    """Cartesian PID on the tool position, per axis (x, y, z of the world frame).

    ``a* = ẍ_r + kd (ẋ_r - ẋ) + kp (x_r - x) + ki ∫(x_r - x) dt``.
    The defaults place the closed-loop poles of the (exactly linearised) error
    dynamics ``s³ + kd s² + kp s + ki`` at ``-20, -20`` and ``-2``
    (``(s + 20)² (s + 2) = s³ + 42 s² + 480 s + 800``): a critically damped PD pair
    and a slow integral that only removes steady model errors.

    Attributes
    ----------
    kp : tuple of 3 float
        Proportional gain (1/s²), >= 0.
    kd : tuple of 3 float
        Derivative gain (1/s), >= 0.
    ki : tuple of 3 float
        Integral gain (1/s³), >= 0.
    integral_limit : tuple of 3 float
        Anti-windup clamp (m·s) on each component of ``∫(x_r - x) dt``, >= 0.
    """

    kp: tuple[float, ...] = (480.0, 480.0, 480.0)
    kd: tuple[float, ...] = (42.0, 42.0, 42.0)
    ki: tuple[float, ...] = (800.0, 800.0, 800.0)
    integral_limit: tuple[float, ...] = (0.01, 0.01, 0.01)

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "ki", "integral_limit"):
            object.__setattr__(self, name, check_vector(f"PidConfig.{name}", getattr(self, name), 3, lo=0.0))


@dataclass(frozen=True)
class TaskWeights:
    """Weights of the QP cost terms (dimensionless, relative).

    Attributes
    ----------
    position : float
        Tool position task ``‖J_p q̈ + J̇_p q̇ - a*‖²``, > 0.
    orientation : float
        Tool orientation task, >= 0 (0 switches it off and skips its computation).
    posture : float
        Joint posture term ``‖q̈ - q̈_post‖²``, > 0: keeps the Hessian positive definite.
    """

    position: float = 1.0
    orientation: float = 30.0
    posture: float = 1e-3

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", check_float("TaskWeights.position", self.position, lo=0.0, lo_open=True))
        object.__setattr__(self, "orientation", check_float("TaskWeights.orientation", self.orientation, lo=0.0))
        object.__setattr__(self, "posture", check_float("TaskWeights.posture", self.posture, lo=0.0, lo_open=True))


@dataclass(frozen=True)
class _PdGains:
    """A PD pair; subclasses set the defaults and say what it acts on."""

    kp: float
    kd: float

    def __post_init__(self) -> None:
        name = type(self).__name__
        object.__setattr__(self, "kp", check_float(f"{name}.kp", self.kp, lo=0.0))
        object.__setattr__(self, "kd", check_float(f"{name}.kd", self.kd, lo=0.0))


@dataclass(frozen=True)
class PostureConfig(_PdGains):
    """Joint-space PD of the posture term: ``q̈_post = kp (q_post - q) - kd v``.

    Attributes
    ----------
    kp : float
        Stiffness (1/s²), >= 0.
    kd : float
        Damping (1/s), >= 0.
    """

    kp: float = 25.0
    kd: float = 10.0


@dataclass(frozen=True)
class OrientationConfig:
    """PID of the tool orientation task, per world axis, the structure of :class:`PidConfig`.

    ``ω̇* = ω̇_r + kd (ω_r - ω) + kp e + ki ∫e dt`` with ``e = log(R_r Rᵀ)`` (the rotation vector
    from the tool's orientation R to the reference R_r, world frame). With a position-only DMP
    the reference is the start orientation held (``ω_r = ω̇_r = 0``); a full-pose DMP feeds its
    quaternion system's q, ω, ω̇. ``kp, kd`` place the error poles of ``s² + kd s + kp`` at
    ``-10, -10``; ``ki = 0``: the 6-joint UR5 realises the position and orientation tasks
    together (the posture term aside), so there is no steady error to integrate; raise it if
    a model error leaves one.

    Attributes
    ----------
    kp : tuple of 3 float
        Stiffness (1/s²), >= 0.
    kd : tuple of 3 float
        Damping (1/s), >= 0.
    ki : tuple of 3 float
        Integral gain (1/s³), >= 0.
    integral_limit : tuple of 3 float
        Anti-windup clamp (rad·s) on each component of ``∫e dt``, >= 0.
    """

    kp: tuple[float, ...] = (100.0, 100.0, 100.0)
    kd: tuple[float, ...] = (20.0, 20.0, 20.0)
    ki: tuple[float, ...] = (0.0, 0.0, 0.0)
    integral_limit: tuple[float, ...] = (0.05, 0.05, 0.05)

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "ki", "integral_limit"):
            object.__setattr__(self, name, check_vector(f"OrientationConfig.{name}", getattr(self, name), 3, lo=0.0))


@dataclass(frozen=True)
class SolverConfig:
    """ProxQP settings for a control loop (warm start, duality-gap check: see the fields).

    Attributes
    ----------
    eps_abs : float
        Absolute primal/dual residual tolerance, > 0.
    eps_duality_gap_abs : float
        Absolute duality-gap tolerance, > 0 (``check_duality_gap`` is always on: without
        it warm-started solves were seen stopping at feasible, suboptimal points).
    max_iter : int
        Iteration cap per solve (>= 1); reaching it counts as a failure. With ``max_iter_in`` it bounds
        one tick's time: the worst tick runs the warm solve, the cold retry and the relaxed solve each to
        its cap (``wbc-dmp bench worst``). Normal solves take <= 12 iterations (33,619 solves of 30
        campaign episodes), the shipped files cap at 50.
    max_iter_in : int
        Inner-iteration cap per outer iteration (>= 1; ProxQP's own default is 1500: an ill-conditioned
        QP then spent 0.5 s in one tick).
    """

    eps_abs: float = 1e-7
    eps_duality_gap_abs: float = 1e-6
    max_iter: int = 50
    max_iter_in: int = 50

    def __post_init__(self) -> None:
        object.__setattr__(self, "eps_abs", check_float("SolverConfig.eps_abs", self.eps_abs, lo=0.0, lo_open=True))
        object.__setattr__(
            self,
            "eps_duality_gap_abs",
            check_float("SolverConfig.eps_duality_gap_abs", self.eps_duality_gap_abs, lo=0.0, lo_open=True),
        )
        object.__setattr__(self, "max_iter", check_int("SolverConfig.max_iter", self.max_iter, lo=1))
        object.__setattr__(self, "max_iter_in", check_int("SolverConfig.max_iter_in", self.max_iter_in, lo=1))


@dataclass(frozen=True)
class TsidConfig:
    """Everything ``controllers/tsid.toml`` holds.

    Attributes
    ----------
    dt : float
        Nominal control period (s), in ``(0, 0.1]``. Default 2 ms (500 Hz). The
        controller accepts another ``dt`` per call (the bounds are then rebuilt).
    pid : PidConfig
    weights : TaskWeights
    posture : PostureConfig
    orientation : OrientationConfig
    solver : SolverConfig
    """

    dt: float = 0.002
    pid: PidConfig = field(default_factory=PidConfig)
    weights: TaskWeights = field(default_factory=TaskWeights)
    posture: PostureConfig = field(default_factory=PostureConfig)
    orientation: OrientationConfig = field(default_factory=OrientationConfig)
    solver: SolverConfig = field(default_factory=SolverConfig)

    def __post_init__(self) -> None:
        object.__setattr__(self, "dt", check_float("TsidConfig.dt", self.dt, lo=0.0, hi=0.1, lo_open=True))
        for name, cls in (
            ("pid", PidConfig),
            ("weights", TaskWeights),
            ("posture", PostureConfig),
            ("orientation", OrientationConfig),
            ("solver", SolverConfig),
        ):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"TsidConfig.{name} must be a {cls.__name__}, got {getattr(self, name)!r}")


def load_tsid_config(path: str | Path = DEFAULT_TSID_TOML) -> TsidConfig:
    """Read ``controllers/tsid.toml`` (or another file of the same shape).

    Top-level key ``dt``; tables ``[pid]``, ``[weights]``, ``[posture]``,
    ``[orientation]``, ``[solver]``. Unknown keys raise ``ValueError``.
    """
    return load_toml(TsidConfig, path)
