"""The robot description as data: ``models/ur5.toml`` <-> frozen dataclasses.

The defaults below equal the shipped ``models/ur5.toml`` (a test keeps them
equal). Limits themselves (effort, velocity, position) are *not* here: they are
read from the URDF that ``example_robot_data`` loads; this file holds what the
URDF does not say: the tool frame, the home pose, the fractions of each limit
the controller keeps in reserve, how the braking acceleration is estimated, and
the simulated plant's rate and friction.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .._resources import data_path
from ..config_toml import check_choice, check_float, check_int, check_vector, load_toml

__all__ = [
    "N_JOINTS",
    "LimitMargins",
    "BrakingConfig",
    "PlantConfig",
    "RobotConfig",
    "load_robot_config",
    "DEFAULT_ROBOT_TOML",
]

#: UR5: six revolute joints.
N_JOINTS = 6

#: Path of the shipped file, for studies and the CLI (in the checkout, or the copy in an installed wheel).
DEFAULT_ROBOT_TOML = data_path("models", "ur5.toml")

INTEGRATORS = ("semi_implicit_euler", "rk4")


@dataclass(frozen=True)
class LimitMargins:
    """Fractions of the URDF limits the controller keeps in reserve.

    Attributes
    ----------
    position : float
        Fraction of each joint's range ``q_max - q_min`` removed at *each* end,
        in ``[0, 0.5)``. 0.05 leaves 0.63 rad on the ±2π joints, 0.31 rad on the elbow.
    velocity : float
        Fraction of ``velocityLimit`` removed, in ``[0, 1)``.
    effort : float
        Fraction of ``effortLimit`` removed, in ``[0, 1)``. The plant saturates at
        the full limit; the controller commands at most ``(1 - effort)`` of it.
    """

    position: float = 0.05
    velocity: float = 0.10
    effort: float = 0.10

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "position", check_float("LimitMargins.position", self.position, lo=0.0, hi=0.5, hi_open=True)
        )
        object.__setattr__(
            self, "velocity", check_float("LimitMargins.velocity", self.velocity, lo=0.0, hi=1.0, hi_open=True)
        )
        object.__setattr__(
            self, "effort", check_float("LimitMargins.effort", self.effort, lo=0.0, hi=1.0, hi_open=True)
        )


@dataclass(frozen=True)
class BrakingConfig:
    """How the braking acceleration assumed by the viability bounds is estimated.

    See :func:`wbc_dmp.robot.braking.achievable_braking`.

    Attributes
    ----------
    safety : float
        Fraction in ``(0, 1]`` of the sampled achievable braking acceleration that
        is actually assumed (the sampling bound is not a certificate).
    n_samples : int
        Number of sampled states ``(q, v)`` (>= 10).
    seed : int
        Seed of the sampler (the result is deterministic).
    """

    safety: float = 0.9
    n_samples: int = 4000
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "safety", check_float("BrakingConfig.safety", self.safety, lo=0.0, hi=1.0, lo_open=True)
        )
        object.__setattr__(self, "n_samples", check_int("BrakingConfig.n_samples", self.n_samples, lo=10))
        object.__setattr__(self, "seed", check_int("BrakingConfig.seed", self.seed, lo=0))


@dataclass(frozen=True)
class PlantConfig:
    """The simulated arm (see :class:`wbc_dmp.robot.Plant`).

    Attributes
    ----------
    dt : float
        Physics step (s), in ``(0, 0.01]``. Default 1 ms (1 kHz).
    integrator : str
        ``"semi_implicit_euler"`` (default) or ``"rk4"``.
    viscous : tuple of 6 float
        Viscous friction coefficients (N·m·s/rad), >= 0. Default 0 (off).
    coulomb : tuple of 6 float
        Coulomb friction torques (N·m), >= 0. Default 0 (off).
    coulomb_smoothing : float
        Velocity (rad/s) of the ``tanh(v / coulomb_smoothing)`` smoothing of the
        Coulomb term, > 0.
    brake_damping : tuple of 6 float
        Damping (N·m·s/rad) of the plant's own safe command ``g(q) - D v``, used when
        a non-finite torque command arrives. Default ``0.5 * effortLimit / velocityLimit``
        rounded: a drive that can stop the arm from full speed with half its torque.
    """

    dt: float = 0.001
    integrator: str = "semi_implicit_euler"
    viscous: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    coulomb: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    coulomb_smoothing: float = 0.01
    brake_damping: tuple[float, ...] = (24.0, 24.0, 24.0, 4.4, 4.4, 4.4)

    def __post_init__(self) -> None:
        object.__setattr__(self, "dt", check_float("PlantConfig.dt", self.dt, lo=0.0, hi=0.01, lo_open=True))
        object.__setattr__(self, "integrator", check_choice("PlantConfig.integrator", self.integrator, INTEGRATORS))
        for name in ("viscous", "coulomb", "brake_damping"):
            object.__setattr__(self, name, check_vector(f"PlantConfig.{name}", getattr(self, name), N_JOINTS, lo=0.0))
        object.__setattr__(
            self,
            "coulomb_smoothing",
            check_float("PlantConfig.coulomb_smoothing", self.coulomb_smoothing, lo=0.0, lo_open=True),
        )


@dataclass(frozen=True)
class RobotConfig:
    """Everything ``models/ur5.toml`` holds.

    Attributes
    ----------
    tool_frame : str
        Name of the controlled frame in the URDF (``"tool0"``).
    q0 : tuple of 6 float
        Home pose (rad). The default puts ``tool0`` 0.58 m in front of the base,
        0.30 m above it, pointing down: elbow bent (1.6 rad, far from the elbow
        singularity at 0), wrist 2 at -π/2 (far from the wrist singularity at 0),
        wrist centre well off the shoulder axis. Smallest singular value of the
        6x6 tool Jacobian there: 0.23.
    margins : LimitMargins
    braking : BrakingConfig
    plant : PlantConfig
    """

    tool_frame: str = "tool0"
    q0: tuple[float, ...] = (0.0, -1.3, 1.6, -1.87, -1.57, 0.0)
    margins: LimitMargins = field(default_factory=LimitMargins)
    braking: BrakingConfig = field(default_factory=BrakingConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.tool_frame, str) or not self.tool_frame:
            raise ValueError(f"RobotConfig.tool_frame must be a non-empty string, got {self.tool_frame!r}")
        object.__setattr__(self, "q0", check_vector("RobotConfig.q0", self.q0, N_JOINTS))
        for name, cls in (("margins", LimitMargins), ("braking", BrakingConfig), ("plant", PlantConfig)):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"RobotConfig.{name} must be a {cls.__name__}, got {getattr(self, name)!r}")


def load_robot_config(path: str | Path = DEFAULT_ROBOT_TOML) -> RobotConfig:
    """Read ``models/ur5.toml`` (or another file of the same shape).

    Parameters
    ----------
    path : str or Path
        TOML file. Top-level keys: ``tool_frame``, ``q0``; tables ``[margins]``,
        ``[braking]``, ``[plant]``. Unknown keys raise ``ValueError``.
    """
    return load_toml(RobotConfig, path)
