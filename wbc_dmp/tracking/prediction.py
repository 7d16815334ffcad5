"""(22): the goal predicted from the estimate, and the velocity handed to (21) with it.

``x̂ = p + k v`` with (22)'s gain ``k(t, T̂)``, whose formula lives with the DMP
(:func:`wbc_dmp.dmp.goal.prediction_gain`: the DMP's own ``goal_estimate="eq22"`` uses the same, and
the DMP never imports the tracker); its readings and the bound on its horizon are stated there.
"""

from __future__ import annotations

from ..dmp.goal import PREDICTION_HORIZON, PREDICTION_READINGS, prediction_gain

__all__ = ["PREDICTION_HORIZON", "PREDICTION_READINGS", "predict", "prediction_gain"]


def predict(p: list, v: list, a: list, k: float, kdot: float, feedback: str) -> tuple[list, list]:
    """The goal (22) and its velocity (m, m/s; d floats each) from the estimate ``p, v, a`` and
    (22)'s gain ``k`` (s) and its total time derivative ``kdot`` (1).

    ``feedback="goal_used"``: the velocity is the goal's own, ``d/dt (p + k v) = (1 + k̇) v + k a``;
    ``"measured"``: the estimated target velocity ``v``, as printed in (21); ``"none"``: the goal is the
    position estimate, at rest (k unused)."""
    if feedback == "none":
        return list(p), [0.0] * len(p)
    gh = [pi + k * vi for pi, vi in zip(p, v, strict=True)]
    if feedback == "goal_used":
        return gh, [(1.0 + kdot) * vi + k * ai for vi, ai in zip(v, a, strict=True)]
    return gh, list(v)
