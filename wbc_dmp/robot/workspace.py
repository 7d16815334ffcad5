"""The UR5's reachable workspace and its tool acceleration capability, computed from the model.

:func:`reach_shell` sweeps the model's forward kinematics: per elevation around the shoulder
centre (on the base axis at the shoulder-lift height), the tool's largest distance with the elbow
bent by at least ``elbow_margin`` rad (a straight elbow is a singularity: there the task-space QP
can only chatter between the joint limits) and, by default, the tool orientation of the home pose
held (the controller's orientation task holds it). A goal beyond that radius is projected onto
the boundary. The inner region near the base is not excluded, nor the space below the mounting
plane: the model has no self-collision or environment geometry to say where.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..validation import positive

__all__ = ["ReachShell", "reach_shell", "tool_acceleration_capability"]


@dataclass(frozen=True)
class ReachShell:
    """The tool's reachable region as a radius per elevation around a centre on the base axis:
    ``x`` is reachable when ``|x - centre| <= radius(elevation of x - centre)``. The arm's first
    joint turns about the base axis, so the region is symmetric about it.

    Attributes
    ----------
    centre : tuple of 3 floats (m, base frame)
        On the base axis at the shoulder-lift joint's height.
    elevations : tuple of floats (rad, ascending)
        Elevation of ``x - centre`` above the horizontal plane, in [-pi/2, pi/2].
    radii : tuple of floats (m)
        Largest reach at each elevation with the elbow bent by ``elbow_margin`` (and the tool
        orientation held, when ``hold_orientation``).
    elbow_margin : float (rad)
    hold_orientation : bool
    """

    centre: tuple
    elevations: tuple
    radii: tuple
    elbow_margin: float
    hold_orientation: bool
    _inner2: float = field(init=False, repr=False, compare=False, default=0.0)

    def __post_init__(self):
        object.__setattr__(self, "_inner2", min(self.radii) ** 2)

    @property
    def radius(self) -> float:
        """Largest reach over all elevations (m)."""
        return max(self.radii)

    def radius_at(self, elevation: float) -> float:
        """Reach at ``elevation`` (rad), interpolated linearly (m); outside the swept elevations the
        nearest swept radius (the sweep's first and last bins)."""
        el, r = self.elevations, self.radii
        i = bisect_left(el, elevation)
        if i <= 0:
            return r[0]
        if i >= len(el):
            return r[-1]
        w = (elevation - el[i - 1]) / (el[i] - el[i - 1])
        return r[i - 1] + w * (r[i] - r[i - 1])

    def _polar(self, x):
        d = [xi - ci for xi, ci in zip(x, self.centre, strict=True)]
        n = math.hypot(*d)
        el = math.asin(max(-1.0, min(1.0, d[2] / n))) if n > 0.0 else 0.0
        return d, n, el

    def contains(self, x) -> bool:
        _, n, el = self._polar(x)
        return n <= self.radius_at(el)

    def inner_ball(self) -> tuple[tuple, float]:
        """``(centre, r²)`` of the ball inside which :meth:`project` returns every point unchanged
        (a compiled caller tests it itself and calls :meth:`project` only outside)."""
        return tuple(self.centre), self._inner2

    def project(self, x: list) -> tuple[list, bool]:
        """``(x, False)`` when reachable, else (the point at the boundary on the ray from the
        centre through x, True)."""
        c = self.centre
        if (x[0] - c[0]) ** 2 + (x[1] - c[1]) ** 2 + (x[2] - c[2]) ** 2 <= self._inner2:
            return x, False  # inside the ball every elevation reaches (the common case, per tick)
        d, n, el = self._polar(x)
        r = self.radius_at(el)
        if n <= r:
            return x, False
        k = r / n
        return [ci + k * di for di, ci in zip(d, self.centre, strict=True)], True

    def tangential(self, x: list, v: list) -> list:
        """``v`` without its outward radial component at the boundary point ``x``."""
        d, n, _ = self._polar(x)
        if n == 0.0:
            return list(v)
        u = [a / n for a in d]
        vr = sum(a * b for a, b in zip(u, v, strict=True))
        if vr <= 0.0:
            return list(v)
        return [b - vr * a for a, b in zip(u, v, strict=True)]


def _orientation_family(robot, q_ref):
    """Joint map that keeps the tool orientation of ``q_ref`` in the arm's vertical plane for
    UR-type arms (joints 2-4 parallel): ``q4 = S - q2 - q3`` with S that of q_ref. Returns
    ``f(q2, q3) -> q``, checked on the model, or None when the model is not of that type."""
    model = robot.model
    data = model.createData()
    fid = robot.tool_frame_id
    pin.framesForwardKinematics(model, data, q_ref)
    R0 = data.oMf[fid].rotation.copy()
    S = q_ref[1] + q_ref[2] + q_ref[3]

    def f(q2, q3):
        return np.array([q_ref[0], q2, q3, S - q2 - q3, q_ref[4], q_ref[5]])

    rng = np.random.default_rng(1)
    for _ in range(5):
        q = f(*(q_ref[1:3] + rng.uniform(-0.5, 0.5, 2)))
        pin.framesForwardKinematics(model, data, q)
        if np.linalg.norm(pin.log3(R0.T @ data.oMf[fid].rotation)) > 1e-9:
            return None
    return f


_SHELLS: dict = {}


def _shell_key(robot, *args) -> tuple:
    """What the shell depends on: the model, the limits the sweep keeps to, the home pose, the tool frame
    (not the Robot object: ``load_ur5()`` makes a new one per call on the same cached model)."""
    lim = robot.limits
    model = robot.model
    return (
        model.name,
        tuple(np.concatenate([m.homogeneous.ravel() for m in model.jointPlacements]).tolist()),
        tuple(np.asarray(lim.q_min, float).tolist()),
        tuple(np.asarray(lim.q_max, float).tolist()),
        tuple(np.asarray(robot.q0, float).tolist()),
        robot.tool_frame_id,
        *args,
    )


def _shell(robot, elbow_margin: float, hold_orientation: bool, n_bins: int) -> ReachShell:
    key = _shell_key(robot, elbow_margin, hold_orientation, n_bins)
    shell = _SHELLS.get(key)
    if shell is None:
        if len(_SHELLS) >= 8:
            _SHELLS.pop(next(iter(_SHELLS)))
        shell = _SHELLS[key] = _sweep(robot, elbow_margin, hold_orientation, n_bins)
    return shell


def _sweep(robot, elbow_margin: float, hold_orientation: bool, n_bins: int) -> ReachShell:
    model = robot.model
    data = model.createData()
    fid = robot.tool_frame_id
    lim = robot.limits
    q_ref = np.array(robot.q0, float)
    pin.framesForwardKinematics(model, data, np.zeros(model.nq))
    centre = np.array([0.0, 0.0, data.oMi[model.getJointId("shoulder_lift_joint")].translation[2]])
    family = _orientation_family(robot, q_ref) if hold_orientation else None
    if hold_orientation and family is None:
        raise ValueError(
            "hold_orientation: this arm's tool orientation cannot be held by the UR joint map; "
            "use hold_orientation=False"
        )
    edges = np.linspace(-math.pi / 2, math.pi / 2, n_bins + 1)
    best = np.zeros(n_bins)
    rng = np.random.default_rng(0)
    q2s = np.linspace(lim.q_min[1], lim.q_max[1], 1440)
    for q2 in q2s:
        for elbow in (elbow_margin, -elbow_margin):
            if family is not None:
                q = family(q2, elbow)
            else:
                q = q_ref.copy()
                q[1], q[2] = q2, elbow
                q[3:] = rng.uniform(lim.q_min[3:], lim.q_max[3:])
            if np.any(q < lim.q_min) or np.any(q > lim.q_max):
                continue
            pin.framesForwardKinematics(model, data, q)
            d = data.oMf[fid].translation - centre
            n = float(np.linalg.norm(d))
            el = math.asin(max(-1.0, min(1.0, d[2] / n)))
            b = min(int(np.searchsorted(edges, el, side="right")) - 1, n_bins - 1)
            best[b] = max(best[b], n)
    mids = 0.5 * (edges[1:] + edges[:-1])
    keep = best > 0.0
    if keep.sum() < 2:
        raise ValueError("elbow_margin: no reachable configuration found within the joint limits")
    return ReachShell(
        tuple(centre.tolist()),
        tuple(mids[keep].tolist()),
        tuple(best[keep].tolist()),
        float(elbow_margin),
        bool(hold_orientation),
    )


def reach_shell(robot, elbow_margin: float = 0.5, hold_orientation: bool = True, n_bins: int = 36) -> ReachShell:
    """The reachable region of ``robot`` (see :class:`ReachShell`); cached per robot.

    Parameters
    ----------
    robot : wbc_dmp.robot.Robot
    elbow_margin : float
        Least elbow bend (rad) kept at the boundary (a straight elbow is a singularity).
    hold_orientation : bool
        Keep the tool orientation of the home pose (what the controller's orientation task
        does): the tool's reach is then that of the wrist plus a fixed offset. The sweep runs in
        the arm's vertical plane and is taken as the same at every azimuth (exact when the tool
        axis is vertical, as at the UR5's home pose, where q6 undoes a turn of q1). Checked on
        the model; a ValueError when the wrist cannot hold it with the UR joint map.
    n_bins : int
        Elevation bins of the radius table.
    """
    elbow_margin = positive("elbow_margin", elbow_margin)
    if elbow_margin >= math.pi:
        raise ValueError(f"elbow_margin must be < pi, got {elbow_margin!r}")
    if isinstance(n_bins, bool) or not isinstance(n_bins, (int, np.integer)) or not 2 <= n_bins <= 3600:
        raise ValueError(f"n_bins must be an integer in [2, 3600], got {n_bins!r}")
    return _shell(robot, elbow_margin, bool(hold_orientation), int(n_bins))


def tool_acceleration_capability(robot, q=None, effort_fraction: float = 1.0, n_directions: int = 20000) -> float:
    """Largest tool acceleration (m/s²) reachable in *every* direction at rest at ``q`` within
    the margined torque limits: the radius of the largest ball centred at 0 inside
    ``{J M⁻¹ (τ - h) : |τ| <= effort_fraction τ_max}`` (sampled directions).
    """
    model = robot.model
    data = model.createData()
    q = np.asarray(robot.q0 if q is None else q, float)
    v = np.zeros(model.nv)
    pin.computeAllTerms(model, data, q, v)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, robot.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)[:3]
    A = J @ np.linalg.inv(data.M)
    c = -A @ data.nle
    tmax = positive("effort_fraction", effort_fraction) * np.asarray(robot.limits.tau_max)
    n = np.random.default_rng(0).normal(size=(int(n_directions), 3))
    n /= np.linalg.norm(n, axis=1)[:, None]
    return float(np.min(np.abs(n @ A) @ tmax - n @ c))
