"""The UR5 model, its limits and its home pose."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from .braking import achievable_braking
from .config import N_JOINTS, BrakingConfig, LimitMargins, RobotConfig, load_robot_config

__all__ = ["JointLimits", "Robot", "load_ur5"]


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Joint limits, each an read-only array of shape (n,).

    Attributes
    ----------
    q_min, q_max : array, shape (n,)
        Position limits (rad).
    v_max : array, shape (n,)
        Speed limit (rad/s), symmetric: ``|v| <= v_max``.
    tau_max : array, shape (n,)
        Torque limit (N·m), symmetric: ``|tau| <= tau_max``.
    """

    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    tau_max: np.ndarray

    def __post_init__(self) -> None:
        for name in ("q_min", "q_max", "v_max", "tau_max"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        n = self.q_min.shape
        for name in ("q_max", "v_max", "tau_max"):
            if getattr(self, name).shape != n:
                raise ValueError(f"JointLimits.{name} must have shape {n}, got {getattr(self, name).shape}")
        if np.any(self.q_max <= self.q_min):
            raise ValueError(f"JointLimits.q_max must exceed q_min, got {self.q_min!r}, {self.q_max!r}")
        if np.any(self.v_max <= 0) or np.any(self.tau_max <= 0):
            raise ValueError(f"JointLimits.v_max and tau_max must be > 0, got {self.v_max!r}, {self.tau_max!r}")

    def with_margins(self, margins: LimitMargins) -> JointLimits:
        """Limits shrunk by ``margins`` (fractions, see :class:`LimitMargins`)."""
        span = self.q_max - self.q_min
        return JointLimits(
            q_min=self.q_min + margins.position * span,
            q_max=self.q_max - margins.position * span,
            v_max=(1.0 - margins.velocity) * self.v_max,
            tau_max=(1.0 - margins.effort) * self.tau_max,
        )


@dataclass(frozen=True, eq=False)
class Robot:
    """One arm: Pinocchio model, tool frame, home pose and limits.

    Build with :func:`load_ur5`. ``model`` is shared, never modified; make one
    ``pinocchio.Data`` per user with :meth:`create_data`.

    Attributes
    ----------
    model : pinocchio.Model
        ``nq == nv == 6``, gravity (0, 0, -9.81) m/s².
    tool_frame : str
        Controlled frame name (``"tool0"``).
    tool_frame_id : int
        Its Pinocchio frame index.
    q0 : array, shape (6,)
        Home pose (rad), read-only.
    hard_limits : JointLimits
        The URDF limits: what the plant saturates at and what counts as a violation.
    limits : JointLimits
        ``hard_limits`` shrunk by ``config.margins``: what the controller respects.
    brake_accel : array, shape (6,)
        Braking acceleration (rad/s²) the viability bounds may assume; achievable
        within ``limits.tau_max`` in every state (see :mod:`wbc_dmp.robot.braking`).
    config : RobotConfig
        The configuration the robot was built from (margins possibly overridden).
    """

    model: pin.Model
    tool_frame: str
    tool_frame_id: int
    q0: np.ndarray
    hard_limits: JointLimits
    limits: JointLimits
    brake_accel: np.ndarray
    config: RobotConfig

    @property
    def nv(self) -> int:
        """Number of joints (velocity dimension)."""
        return self.model.nv

    def create_data(self) -> pin.Data:
        """A fresh Pinocchio workspace for ``model``."""
        return self.model.createData()

    def tool_position(self, q: np.ndarray) -> np.ndarray:
        """Position of the tool frame in the world (m), shape (3,). Not for the hot path."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, np.asarray(q, float))
        return data.oMf[self.tool_frame_id].translation.copy()

    def tool_placement(self, q: np.ndarray) -> pin.SE3:
        """Placement of the tool frame in the world. Not for the hot path."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, np.asarray(q, float))
        return pin.SE3(data.oMf[self.tool_frame_id])


@lru_cache(maxsize=1)
def _ur5_model() -> pin.Model:
    """The URDF model, parsed once per process (``load_ur5`` hands out copies)."""
    import example_robot_data  # heavy import, kept local

    return example_robot_data.load("ur5").model


@lru_cache(maxsize=16)
def _braking(tau_max: tuple, braking: BrakingConfig) -> tuple:
    """Cached :func:`achievable_braking` for the UR5 (deterministic for a given seed)."""
    model = _ur5_model()
    b = achievable_braking(
        model,
        model.lowerPositionLimit,
        model.upperPositionLimit,
        model.velocityLimit,
        np.array(tau_max),
        safety=braking.safety,
        n_samples=braking.n_samples,
        seed=braking.seed,
    )
    return tuple(b)


def load_ur5(
    margins: LimitMargins | Mapping[str, float] | None = None,
    *,
    config: RobotConfig | str | Path | None = None,
    brake_accel: float | np.ndarray | None = None,
) -> Robot:
    """Load the UR5 of ``example_robot_data`` with its limits and home pose.

    Parameters
    ----------
    margins : LimitMargins or mapping, optional
        Overrides ``config.margins`` (fractions of the URDF limits, see
        :class:`LimitMargins`), e.g. ``{"position": 0.1}``.
    config : RobotConfig or path, optional
        The robot configuration or the TOML file to read it from. Default: the
        code defaults, which equal the shipped ``models/ur5.toml``.
    brake_accel : float or array of shape (6,), optional
        Braking acceleration (rad/s², > 0) to assume instead of the one estimated
        from the model (:func:`wbc_dmp.robot.braking.achievable_braking`). The caller
        is then responsible for it being achievable.

    Returns
    -------
    Robot

    Raises
    ------
    ValueError
        On a bad margin, configuration, tool frame or ``brake_accel``, naming it.
    """
    if config is None:
        cfg = RobotConfig()
    elif isinstance(config, RobotConfig):
        cfg = config
    elif isinstance(config, (str, Path)):
        cfg = load_robot_config(config)
    else:
        raise ValueError(f"config must be a RobotConfig or a path, got {config!r}")
    if margins is not None:
        if isinstance(margins, LimitMargins):
            m = margins
        elif isinstance(margins, Mapping):
            unknown = sorted(set(margins) - {"position", "velocity", "effort"})
            if unknown:
                raise ValueError(f"margins: unknown key(s) {unknown}")
            m = replace(cfg.margins, **dict(margins))
        else:
            raise ValueError(f"margins must be a LimitMargins or a mapping, got {margins!r}")
        cfg = replace(cfg, margins=m)

    model = pin.Model(_ur5_model())  # a private copy: Robot users may not share state
    if model.nq != N_JOINTS or model.nv != N_JOINTS:
        raise ValueError(f"expected a 6-joint UR5, got nq={model.nq}, nv={model.nv}")
    if not model.existFrame(cfg.tool_frame):
        raise ValueError(f"tool_frame {cfg.tool_frame!r} is not a frame of the UR5 model")
    fid = model.getFrameId(cfg.tool_frame)

    hard = JointLimits(
        q_min=model.lowerPositionLimit,
        q_max=model.upperPositionLimit,
        v_max=model.velocityLimit,
        tau_max=model.effortLimit,
    )
    lim = hard.with_margins(cfg.margins)
    q0 = np.array(cfg.q0, dtype=float)
    if np.any(q0 <= lim.q_min) or np.any(q0 >= lim.q_max):
        raise ValueError(f"q0 {cfg.q0!r} must lie strictly inside the margined position limits")

    if brake_accel is None:
        b = np.array(_braking(tuple(lim.tau_max), cfg.braking))
    else:
        b = np.broadcast_to(np.asarray(brake_accel, dtype=float), (N_JOINTS,)).copy()
        if not np.all(np.isfinite(b)) or np.any(b <= 0):
            raise ValueError(f"brake_accel must be finite and > 0, got {brake_accel!r}")

    return Robot(
        model=model,
        tool_frame=cfg.tool_frame,
        tool_frame_id=int(fid),
        q0=_frozen(q0),
        hard_limits=hard,
        limits=lim,
        brake_accel=_frozen(b),
        config=cfg,
    )
