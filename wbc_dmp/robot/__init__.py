"""The plant: the UR5 of example-robot-data, its limits, and its simulation.

Public API
----------
::

    from wbc_dmp.robot import load_ur5, Plant

    robot = load_ur5()                       # margins etc. from the code defaults (= models/ur5.toml)
    robot = load_ur5(margins={"position": 0.1}, config="models/ur5.toml")
    robot.model, robot.tool_frame_id, robot.q0          # pinocchio.Model, int, (6,) rad
    robot.hard_limits.tau_max                           # URDF limits (JointLimits: q_min, q_max, v_max, tau_max)
    robot.limits.v_max                                  # margined limits the controller respects
    robot.brake_accel                                   # (6,) rad/s², achievable within robot.limits.tau_max
    robot.tool_position(q), robot.tool_placement(q)     # (3,) m, pinocchio.SE3 (not for the hot path)

    plant = Plant(robot)                     # 1 kHz semi-implicit Euler on pinocchio.aba, q = q0, v = 0
    plant.step_to(t_end, tau)                # hold tau (zero-order hold) and integrate to t_end (s)
    plant.q, plant.v, plant.t, plant.tau     # copies: rad, rad/s, s, N·m actually applied
    plant.record                             # PlantRecord: limit violations (counts, first time), saturations, NaN commands

Signatures
----------
``load_ur5(margins=None, *, config=None, brake_accel=None) -> Robot``
``load_robot_config(path=DEFAULT_ROBOT_TOML) -> RobotConfig``
``Plant(robot, config=None, *, q=None, v=None, gravity=True)``
``Plant.reset(q, v=None, t=0.0)``, ``Plant.set_torque(tau)``, ``Plant.step(n_steps=1)``,
``Plant.step_to(t_end, tau=None) -> int``, ``Plant.energy() -> float``
``achievable_braking(model, q_min, q_max, v_max, tau_max, *, safety, n_samples, seed) -> (n,)``

The plant never raises inside the loop on bad values: a non-finite command is replaced
by a safe braking command (gravity compensation + damping) and recorded; limit crossings
are recorded, not prevented.
"""

from .braking import achievable_braking, braking_torque_bounds
from .config import (
    DEFAULT_ROBOT_TOML,
    BrakingConfig,
    LimitMargins,
    PlantConfig,
    RobotConfig,
    load_robot_config,
)
from .model import JointLimits, Robot, load_ur5
from .plant import Plant, PlantRecord

__all__ = [
    "load_ur5",
    "Robot",
    "JointLimits",
    "Plant",
    "PlantRecord",
    "RobotConfig",
    "LimitMargins",
    "BrakingConfig",
    "PlantConfig",
    "load_robot_config",
    "DEFAULT_ROBOT_TOML",
    "achievable_braking",
    "braking_torque_bounds",
]
