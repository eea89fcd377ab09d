"""The KKT system of an equilibrium under displacement control: Newton on
``k (q - q0) = J^T F``, ``tip(q) = target``, and the classification by the reduced Hessian
(the core's ``equilibrium/kkt.rs``).
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from .chain import _Chain
from .kinematics import _hessian, _kkt_matrix, _lsq_force, _null_basis, _solve, _tip, _tscale


def _target(c: _Chain, dx: float, dy: float) -> np.ndarray:
    return _tip(c.L, c.q0) + np.array([-float(dx), float(dy)])


def _wrap_near(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Representative of angle ``q`` (mod 2 pi) nearest to ``ref``."""
    return ref + (q - ref + np.pi) % (2.0 * np.pi) - np.pi


def _kkt_newton(c: _Chain, target: np.ndarray, q: np.ndarray, F: Optional[np.ndarray] = None,
                maxit: int = 60, tol: float = 1e-12) -> Tuple[np.ndarray, np.ndarray, bool]:
    """Newton on ``r = [k(q-q0) - J^T F; tip(q) - target]`` in ``(q, F)``."""
    n = c.n
    q = np.array(q, dtype=float)
    F = _lsq_force(c, q) if F is None else np.array(F, dtype=float)
    sumL = float(np.sum(c.L))
    for _ in range(maxit):
        H, J = _hessian(c, q, F)
        r1 = c.k * (q - c.q0) - J.T @ F
        r2 = _tip(c.L, q) - target
        ts = _tscale(c, F) + 1e-300
        if np.linalg.norm(r1) <= tol * ts and np.linalg.norm(r2) <= tol * sumL:
            return q, F, True
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(F))):
            break
        step = _solve(_kkt_matrix(H, J), -np.concatenate([r1, r2]))
        dq = step[:n]
        big = float(np.max(np.abs(dq)))
        if big > 0.5:
            step *= 0.5 / big
        q = q + step[:n]
        F = F + step[n:]
    return q, F, False


def _classify(c: _Chain, q: np.ndarray, F: np.ndarray) -> Tuple[str, float, np.ndarray]:
    """Kind from the inertia of ``Z^T H Z``; also the lowest eigenvalue and its direction."""
    H, J = _hessian(c, q, F)
    if c.n == 2:
        return "min", float("inf"), np.zeros(c.n)
    Z = _null_basis(J, float(np.sum(c.L)))
    if Z.shape[1] == 0:
        return "min", float("inf"), np.zeros(c.n)
    w, V = np.linalg.eigh(Z.T @ H @ Z)
    tol = 1e-9 * _tscale(c, F)
    if np.all(w > tol):
        kind = "min"
    elif np.all(w < -tol):
        kind = "max"
    else:
        kind = "saddle"
    return kind, float(w[0]), Z @ V[:, 0]
