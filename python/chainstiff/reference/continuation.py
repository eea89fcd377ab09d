"""Continuation of an equilibrium in the tip target: projection, constrained minimisation,
the KKT-tangent predictor and the traced path (the core's ``equilibrium/curve.rs``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from .chain import _Chain
from .kinematics import (
    _energy,
    _hessian,
    _jac_parts,
    _kkt_matrix,
    _kkt_stiffness,
    _lsq_force,
    _null_basis,
    _tip,
    _tscale,
)
from .kkt import _classify, _kkt_newton, _target


def _project(c: _Chain, q: np.ndarray, target: np.ndarray, maxit: int = 40) -> Tuple[np.ndarray, bool]:
    """Move ``q`` onto ``tip(q) = target`` by minimum-norm Gauss-Newton steps."""
    sumL = float(np.sum(c.L))
    q = np.array(q, dtype=float)
    for _ in range(maxit):
        e = _tip(c.L, q) - target
        if np.linalg.norm(e) <= 1e-13 * sumL:
            return q, True
        J = _jac_parts(c.L, q)[0]
        dq = -np.linalg.lstsq(J, e, rcond=None)[0]
        big = float(np.max(np.abs(dq)))
        if big > 0.3:
            dq *= 0.3 / big
        q = q + dq
    return q, bool(np.linalg.norm(_tip(c.L, q) - target) <= 1e-11 * sumL)


def _constrained_min(c: _Chain, target: np.ndarray, q: np.ndarray,
                     maxit: int = 400) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """Minimise the strain energy on ``tip(q) = target`` (eigenvalue-modified reduced Newton).

    Returns a stable equilibrium ``(q, F)`` or None.
    """
    q, ok = _project(c, q, target)
    if not ok:
        return None
    sumL = float(np.sum(c.L))
    for _ in range(maxit):
        J = _jac_parts(c.L, q)[0]
        F = _lsq_force(c, q, J)
        H, _ = _hessian(c, q, F)
        Z = _null_basis(J, sumL)
        if Z.shape[1] == 0:
            break
        g = Z.T @ (c.k * (q - c.q0))
        w, V = np.linalg.eigh(Z.T @ H @ Z)
        ts = _tscale(c, F) + 1e-300
        tol = 1e-9 * ts
        gnorm = float(np.linalg.norm(g))
        if gnorm <= 1e-10 * ts and w[0] > tol:
            break
        wm = np.maximum(np.abs(w), 1e-6 * ts)
        p = -V @ ((V.T @ g) / wm)
        if gnorm <= 1e-8 * ts and w[0] <= tol:
            # at a (near) stationary point with negative curvature: go down that direction
            v = V[:, 0]
            p = 0.05 * (v if np.dot(v, g) <= 0 else -v)
        dq = Z @ p
        big = float(np.max(np.abs(dq)))
        if big > 0.3:
            dq *= 0.3 / big
        E0 = _energy(c, q)
        slope = float(np.dot(c.k * (q - c.q0), dq))
        a = 1.0
        accepted = False
        for _ls in range(40):
            qt, okp = _project(c, q + a * dq, target)
            if okp:
                Et = _energy(c, qt)
                if Et <= E0 + 1e-4 * a * min(slope, 0.0) and Et < E0 or (
                        Et <= E0 and gnorm <= 1e-8 * ts):
                    accepted = True
                    break
            a *= 0.5
        if not accepted:
            break
        q = qt
    J = _jac_parts(c.L, q)[0]
    qs, Fs, conv = _kkt_newton(c, target, q, _lsq_force(c, q, J))
    if not conv:
        return None
    if _classify(c, qs, Fs)[0] != "min":
        return None
    return qs, Fs


def _curve_stiffness(c: _Chain, q: np.ndarray, F: np.ndarray, label: str) -> float:
    if label == "straight":
        return float("inf")
    H, J = _hessian(c, q, F)
    return float(_kkt_stiffness(H, J)[0, 0])


#: largest continuation substep and smallest substep before a jump (times sum L)
_HMAX = 0.01
_HMIN = 1e-5
#: step of the central differences of the fall rate of the stiffness (times sum L)
_RATE_H = 1e-4


@dataclass
class _State:
    q: np.ndarray
    F: np.ndarray
    d: float  # dx of the state

    def copy(self) -> "_State":
        return _State(self.q.copy(), self.F.copy(), self.d)


def _tangent(c: _Chain, q: np.ndarray, F: np.ndarray) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """``(dq/dtarget (n, 2), dF/dtarget (2, 2))`` from ``M [dq; dF] = [0; I]``; None when the
    KKT matrix ``M`` is (numerically) singular."""
    n = c.n
    H, J = _hessian(c, q, F)
    M = _kkt_matrix(H, J)
    s = np.linalg.svd(M, compute_uv=False)
    if not (np.all(np.isfinite(s)) and s[0] > 0) or s[-1] <= 1e-13 * s[0]:
        return None
    rhs = np.zeros((n + 2, 2))
    rhs[n:, :] = np.eye(2)
    x = np.linalg.solve(M, rhs)
    return x[:n], x[n:]


def _predict(c: _Chain, q: np.ndarray, F: np.ndarray,
             dt: np.ndarray) -> Tuple[np.ndarray, np.ndarray, float]:
    tg = _tangent(c, q, F)
    if tg is None:
        return q.copy(), F.copy(), 0.0
    dq = tg[0] @ dt
    return q + dq, F + tg[1] @ dt, float(np.max(np.abs(dq)))


def _trace_targets(c: _Chain, q: np.ndarray, F: np.ndarray, t0: np.ndarray, t1: np.ndarray,
                   hmax: Optional[float] = None,
                   hmin: Optional[float] = None) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """Continuation of the equilibrium ``(q, F)`` at the tip target ``t0`` along the straight
    path to ``t1``: tangent predictor, Newton corrector, a step accepted when the corrector
    stays near the prediction (``max |q - q_pred| <= 0.1 + 2 |dq_pred|``), steps halved down to
    ``hmin``.  None when the branch cannot be followed (it ends at a fold)."""
    sumL = float(np.sum(c.L))
    hmax = 0.01 * sumL if hmax is None else hmax
    hmin = 1e-9 * sumL if hmin is None else hmin
    q, F = np.array(q, dtype=float), np.array(F, dtype=float)
    dist = float(np.linalg.norm(t1 - t0))
    if dist == 0.0:
        return q, F
    s, h, smin = 0.0, min(hmax / dist, 1.0), hmin / dist
    while s < 1.0:
        sn = min(s + h, 1.0)
        ta, tb = t0 + (t1 - t0) * s, t0 + (t1 - t0) * sn
        qp, Fp, tmax = _predict(c, q, F, tb - ta)
        qn, Fn, ok = _kkt_newton(c, tb, qp, Fp, maxit=30)
        if ok and float(np.max(np.abs(qn - qp))) <= 0.1 + 2.0 * tmax:
            q, F, s = qn, Fn, sn
            h = min(2.0 * h, hmax / dist)
        elif h > smin:
            h *= 0.5
        else:
            return None
    return q, F


def _trace(c: _Chain, q: np.ndarray, F: np.ndarray, d0: float, d1: float,
           dy: float) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """The branch through ``(q, F)`` at deflection ``d0``, followed to ``d1`` (fixed ``dy``)."""
    return _trace_targets(c, q, F, _target(c, d0, dy), _target(c, d1, dy))
