r"""The paper's Lyapunov matrix for (20) (section III-C), checked against :func:`control.lyap`.

``A = (1/tau_s) [[0, 1], [-K, -D]]`` (:func:`system_matrix`), the printed ``P`` (:func:`paper_P`) and
:func:`check_lyapunov`: is ``P A + A^T P = -I / tau_s`` exact, is ``P`` the Lyapunov solution, is it
positive definite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import control as ct

from ._common import _is_pos_def


def paper_P(K: float, D: float) -> np.ndarray:
    r"""The constant Lyapunov matrix printed in section III-C.

    Parameters
    ----------
    K, D : float
        Stiffness and damping of (7) [-]. Must be non-zero (the formula divides by both).

    Returns
    -------
    P : ndarray, shape (2, 2)
        ``1/2 [[K/D + 1/D + D/K, 1/K], [1/K, 1/D + 1/(K D)]]`` for the state ``[e, v]``
        (e in m, v in m); V = z^T P z is then in m^2.  It solves ``P A0 + A0^T P = -I`` with
        ``A0 = [[0, 1], [-K, -D]]`` for any non-zero K, D (positive definite iff K, D > 0).
    """
    K = float(K)
    D = float(D)
    if K == 0.0 or D == 0.0:
        raise ValueError("paper_P needs K != 0 and D != 0 (it divides by both)")
    return 0.5 * np.array([[K / D + 1.0 / D + D / K, 1.0 / K], [1.0 / K, 1.0 / D + 1.0 / (K * D)]])


def system_matrix(K: float, D: float, tau_s: float) -> np.ndarray:
    r"""The matrix of eq (20), ``A = (1/tau_s) [[0, 1], [-K, -D]]``.

    Parameters
    ----------
    K, D : float
        Gains of (7) [-].
    tau_s : float
        Temporal scaling [s]; must be non-zero.

    Returns
    -------
    A : ndarray, shape (2, 2)
        In 1/s, acting on the state ``[e, v]``.
    """
    if tau_s == 0.0:
        raise ValueError("tau_s must be non-zero")
    return np.array([[0.0, 1.0], [-float(K), -float(D)]]) / float(tau_s)


@dataclass
class LyapunovCheck:
    """Result of :func:`check_lyapunov`.

    Attributes
    ----------
    holds : bool
        True iff the paper's P is positive definite, solves ``P A + A^T P = -Q`` to ``rtol``,
        and A is Hurwitz (i.e. the paper's stability proof goes through for these numbers).
    K, D, tau_s : float
        Inputs ([-], [-], [s]).
    A : ndarray, shape (2, 2)
        Eq (20) [1/s].
    A_eigs : ndarray, shape (2,)
        Eigenvalues of A [1/s] (complex).
    Q : ndarray, shape (2, 2)
        Target ``I / tau_s`` [1/s].
    P_paper : ndarray, shape (2, 2)
        :func:`paper_P`.
    P_lyap : ndarray, shape (2, 2)
        ``control.lyap(A.T, Q)``: the unique solution of ``P A + A^T P + Q = 0`` (A Hurwitz).
    residual : ndarray, shape (2, 2)
        ``P_paper A + A^T P_paper + Q``.
    rel_residual : float
        ``||residual||_F / ||Q||_F``.
    rel_diff_P : float
        ``||P_paper - P_lyap||_F / ||P_lyap||_F``.
    paper_P_solves : bool
        ``rel_residual <= rtol``.
    P_paper_eigs : ndarray, shape (2,)
        Eigenvalues of the paper's P (positive definite iff all > 0).
    P_paper_pos_def, P_lyap_pos_def : bool
    Q_paper : ndarray, shape (2, 2)
        The Q the paper's P actually produces, ``-(P_paper A + A^T P_paper)``.
    Q_paper_eigs : ndarray, shape (2,)
        Its eigenvalues; all > 0 means ``V = z^T P z`` is a strict Lyapunov function anyway.
    Q_paper_pos_def : bool
    decay_rate : float
        Guaranteed exponential decay rate of V [1/s]: ``lambda_min(Q_paper)/lambda_max(P_paper)``
        (``V(t) <= V(0) exp(-decay_rate t)``); nan when P is not positive definite.
    reason : str
        Empty when ``holds``; otherwise what failed.
    """

    holds: bool
    K: float
    D: float
    tau_s: float
    A: np.ndarray
    A_eigs: np.ndarray
    Q: np.ndarray
    P_paper: np.ndarray
    P_lyap: np.ndarray
    residual: np.ndarray
    rel_residual: float
    rel_diff_P: float
    paper_P_solves: bool
    P_paper_eigs: np.ndarray
    P_paper_pos_def: bool
    P_lyap_pos_def: bool
    Q_paper: np.ndarray
    Q_paper_eigs: np.ndarray
    Q_paper_pos_def: bool
    decay_rate: float
    reason: str = ""


def check_lyapunov(K: float, D: float, tau_s: float, rtol: float = 1e-9) -> LyapunovCheck:
    r"""Check the paper's Lyapunov argument of section III-C for given gains.

    Compares the printed ``P`` (:func:`paper_P`) with ``control.lyap(A.T, Q)``, ``Q = I/tau_s``,
    ``A`` from (20).  python-control's ``lyap(A, Q)`` solves ``A X + X A^T + Q = 0``; passing
    ``A.T`` gives ``A^T X + X A + Q = 0``, the equation of the paper.

    Parameters
    ----------
    K, D : float
        Gains of (7) [-] (the paper uses K = 1000 or 800, D = 2 sqrt(K)).
    tau_s : float
        Temporal scaling at the fixed point s = 0 [s].
    rtol : float
        Tolerance on ``||P A + A^T P + Q||_F / ||Q||_F``.

    Returns
    -------
    LyapunovCheck
        See its attributes.  ``holds`` is False (with a ``reason``) for unstable gains (K <= 0 or
        D <= 0, where P is indefinite and A is not Hurwitz) and for ``tau_s <= 0`` (then the
        paper's P gives ``Q = I/tau_s`` negative definite).
    """
    K = float(K)
    D = float(D)
    tau_s = float(tau_s)
    A = system_matrix(K, D, tau_s)
    A_eigs = np.linalg.eigvals(A)
    Q = np.eye(2) / tau_s
    P = paper_P(K, D)
    try:
        X = np.asarray(ct.lyap(A.T, Q), dtype=float)
    except Exception as exc:  # singular Lyapunov operator (eigenvalues summing to zero)
        X = np.full((2, 2), np.nan)
        lyap_err = f"control.lyap failed: {exc}"
    else:
        lyap_err = ""
    residual = P @ A + A.T @ P + Q
    rel_res = float(np.linalg.norm(residual) / np.linalg.norm(Q))
    rel_diff = float(np.linalg.norm(P - X) / np.linalg.norm(X)) if np.all(np.isfinite(X)) else np.nan
    P_pd, P_eigs = _is_pos_def(P)
    X_pd = _is_pos_def(X)[0] if np.all(np.isfinite(X)) else False
    Qp = -(P @ A + A.T @ P)
    Qp = 0.5 * (Qp + Qp.T)
    Qp_pd, Qp_eigs = _is_pos_def(Qp)
    hurwitz = bool(np.all(A_eigs.real < 0))
    rate = float(Qp_eigs.min() / P_eigs.max()) if P_pd else float("nan")
    reasons = []
    solves = rel_res <= rtol
    if not solves:
        reasons.append(
            f"paper's P does not solve P A + A^T P = -I/tau_s: relative residual {rel_res:.3g} "
            f"(rel. difference to control.lyap {rel_diff:.3g})"
        )
    if not P_pd:
        reasons.append(f"paper's P is not positive definite (eigenvalues {P_eigs})")
    if not Qp_pd:
        reasons.append(f"-(P A + A^T P) is not positive definite (eigenvalues {Qp_eigs}): V is no Lyapunov function")
    if not hurwitz:
        reasons.append(f"A is not Hurwitz (eigenvalues {A_eigs})")
    if lyap_err:
        reasons.append(lyap_err)
    return LyapunovCheck(
        holds=solves and P_pd and Qp_pd and hurwitz,
        K=K,
        D=D,
        tau_s=tau_s,
        A=A,
        A_eigs=A_eigs,
        Q=Q,
        P_paper=P,
        P_lyap=X,
        residual=residual,
        rel_residual=rel_res,
        rel_diff_P=rel_diff,
        paper_P_solves=solves,
        P_paper_eigs=P_eigs,
        P_paper_pos_def=P_pd,
        P_lyap_pos_def=X_pd,
        Q_paper=Qp,
        Q_paper_eigs=Qp_eigs,
        Q_paper_pos_def=Qp_pd,
        decay_rate=rate,
        reason="; ".join(reasons),
    )
