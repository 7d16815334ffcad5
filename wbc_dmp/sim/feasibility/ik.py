"""The remaining path in joint space: damped least squares from the measured ``q``, position task plus
the tool orientation the controller holds (:func:`joint_path`)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def joint_path(
    robot,
    q_start: np.ndarray,
    X: np.ndarray,
    R_ref: np.ndarray,
    iters: int = 30,
    tol: float = 1e-7,
    damping: float = 1e-6,
    data=None,
) -> np.ndarray:
    """Damped-least-squares IK of the tool points ``X`` (m, shape (m, 3)) with the tool orientation
    ``R_ref`` (3, 3) held, warm-started from ``q_start`` (6,) then from the previous point.

    Returns
    -------
    Q : (m, 6) rad. Raises ``ValueError`` when a point does not converge to ``tol`` (m, rad).
    """
    model, fid = robot.model, robot.tool_frame_id
    data = data or model.createData()
    q = np.array(q_start, dtype=float)
    Q = np.empty((len(X), model.nq))
    err = np.empty(6)
    lam = damping * np.eye(6)
    for i, x in enumerate(X):
        for _ in range(iters):
            pin.forwardKinematics(model, data, q)
            oMf = pin.updateFramePlacement(model, data, fid)
            err[:3] = x - oMf.translation
            err[3:] = pin.log3(R_ref @ oMf.rotation.T)
            if float(err @ err) < tol * tol:
                break
            J = pin.computeFrameJacobian(model, data, q, fid, _LWA)
            q = q + J.T @ np.linalg.solve(J @ J.T + lam, err)
        else:
            raise ValueError(f"X: IK did not converge at point {i} ({x!r}): residual {np.linalg.norm(err):.3g}")
        Q[i] = q
    return Q
