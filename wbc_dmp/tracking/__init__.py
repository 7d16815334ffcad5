"""Tracker samples -> the goal a DMP step uses: gate, estimator, (22), workspace projection, governor.

One concept per module: :mod:`.gate` (which samples count: bad ones, jumps, re-acquisition),
:mod:`.estimator` (Kalman / low-pass), :mod:`.prediction` ((22), whose gain lives with the DMP),
:mod:`.workspace` (projection onto the reachable region), :mod:`.governor` (the rate-limited goal),
:mod:`.config` (the parameters) and :mod:`.frontend` (:class:`TrackerFrontEnd`, which composes them).
The package depends on :mod:`wbc_dmp.dmp`, never the other way round.
"""

from .config import FrontEndConfig
from .frontend import FrontEndEvents, TrackerFrontEnd
from .gate import GoalFaults, read_sample
from .governor import goal_acceleration_gain
from .prediction import PREDICTION_HORIZON, prediction_gain

__all__ = [
    "PREDICTION_HORIZON",
    "FrontEndConfig",
    "FrontEndEvents",
    "GoalFaults",
    "TrackerFrontEnd",
    "goal_acceleration_gain",
    "prediction_gain",
    "read_sample",
]
