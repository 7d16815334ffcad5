"""Closed-loop simulation: targets, the target sensor, the closed loop, faults and experiments.

Public API (imported on first use, so ``import wbc_dmp.sim`` itself loads nothing heavy)
-----------------------------------------------------------------------------------------
ClosedLoop, RunLog
    The closed loop (tracker sensor -> front-end -> DMP -> PID + QP -> plant) and what one run logged.
StaticTarget, HandTarget, RecordedTarget, TrackerSensor
    Targets (a fixed point, a seeded hand-moved object, a recorded path) and the 60 Hz tracker sampling one.
Fault, FaultPlan
    Injected faults (``wbc-dmp run --fault``).
make_loop, run_experiment
    The experiments' loop (E-1..E-4, stress) and one run of it.

A closed loop in a few lines::

    from wbc_dmp.control import TsidController
    from wbc_dmp.robot import load_ur5
    from wbc_dmp.sim import ClosedLoop, StaticTarget, TrackerSensor
    from wbc_dmp.sim.experiments import controller_config, experiment_dmp

    robot = load_ur5()
    loop = ClosedLoop(robot, experiment_dmp(), TsidController(robot, controller_config(125.0)),
                      TrackerSensor(StaticTarget([0.35, -0.10, 0.15])))
    log = loop.run(12.0, t_end=15.0)  # a 12 s deadline (or a callable t -> T_hat)
    print(log.dmp_final_time, log.tracking_error().max())
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: public name -> the submodule defining it
_PUBLIC = {
    "ClosedLoop": "runner",
    "RunLog": "runner",
    "StaticTarget": "target",
    "HandTarget": "target",
    "RecordedTarget": "target",
    "TrackerSensor": "target",
    "Fault": "faults",
    "FaultPlan": "faults",
    "make_loop": "experiments",
    "run_experiment": "experiments",
}

__all__ = [
    "ClosedLoop",
    "Fault",
    "FaultPlan",
    "HandTarget",
    "RecordedTarget",
    "RunLog",
    "StaticTarget",
    "TrackerSensor",
    "make_loop",
    "run_experiment",
]

if TYPE_CHECKING:  # pragma: no cover
    from .experiments import make_loop, run_experiment
    from .faults import Fault, FaultPlan
    from .runner import ClosedLoop, RunLog
    from .target import HandTarget, RecordedTarget, StaticTarget, TrackerSensor


def __getattr__(name: str) -> Any:
    mod = _PUBLIC.get(name)
    if mod is None:  # not public: let ``from wbc_dmp.sim import submodule`` import the submodule
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{mod}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
