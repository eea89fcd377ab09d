"""Kinematics of the chain: tip (eq. 21), Jacobian (eq. 23), energy, Hessians and the KKT
matrix, and the public kinematic helpers (the core's ``kinematics.rs``).
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from .chain import _angles, _as_chain, _Chain


def _revcumsum(a: np.ndarray) -> np.ndarray:
    """``out[..., i] = sum_{j >= i} a[..., j]``."""
    return np.flip(np.cumsum(np.flip(a, axis=-1), axis=-1), axis=-1)


def _tip(L: np.ndarray, q: np.ndarray) -> np.ndarray:
    th = np.cumsum(q)
    return np.array([np.dot(L, np.cos(th)), np.dot(L, np.sin(th))])


def _nodes(L: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Positions of nodes 1..n (node n is the tip), shape (n, 2)."""
    th = np.cumsum(q)
    return np.stack([np.cumsum(L * np.cos(th)), np.cumsum(L * np.sin(th))], axis=1)


def _two_link_ik(L: np.ndarray, Q: np.ndarray, target: np.ndarray, elbow: float,
                 slack: float = 0.0) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The last two angles that put the tip at ``target`` (eq. 9), given the first ``n - 2``
    angles ``Q`` (``(..., n - 2)``, vectorised): ``(q_{n-1}, q_n, reachable)``, on the elbow
    sheet ``sign(sin q_n) = elbow``. ``q_{n-1}`` is not wrapped; ``reachable`` allows
    ``|cos q_n| <= 1 + slack``."""
    n = L.shape[0]
    m = n - 2
    if m > 0:
        th = np.cumsum(Q, axis=-1)
        px = np.sum(L[:m] * np.cos(th), axis=-1)
        py = np.sum(L[:m] * np.sin(th), axis=-1)
        thm = th[..., -1]
    else:
        px = py = thm = np.zeros(Q.shape[:-1])
    a, b = L[n - 2], L[n - 1]
    ddx, ddy = target[0] - px, target[1] - py
    c2 = (ddx * ddx + ddy * ddy - a * a - b * b) / (2.0 * a * b)
    ok = np.abs(c2) <= 1.0 + slack
    c2 = np.clip(c2, -1.0, 1.0)
    s2 = elbow * np.sqrt(1.0 - c2 * c2)
    qn = np.arctan2(s2, c2)
    th1 = np.arctan2(ddy, ddx) - np.arctan2(b * s2, a + b * c2)
    return th1 - thm, qn, ok


def _jac_parts(L: np.ndarray, q: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return J (2, n) and the tail sums Rc, Rs (``sum_{j>=i} L_j cos/sin theta_j``)."""
    th = np.cumsum(q)
    rc = _revcumsum(L * np.cos(th))
    rs = _revcumsum(L * np.sin(th))
    return np.stack([-rs, rc]), rc, rs


def _hessian(c: _Chain, q: np.ndarray, F: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Lagrangian Hessian ``H = K - fx d2x/dq2 - fy d2y/dq2`` and the Jacobian."""
    J, rc, rs = _jac_parts(c.L, q)
    idx = np.arange(c.n)
    mx = np.maximum.outer(idx, idx)
    # d2x/dqi dqj = -rc[max(i,j)], d2y/dqi dqj = -rs[max(i,j)]
    H = np.diag(c.k) + F[0] * rc[mx] + F[1] * rs[mx]
    return H, J


def _lsq_force(c: _Chain, q: np.ndarray, J: Optional[np.ndarray] = None) -> np.ndarray:
    if J is None:
        J = _jac_parts(c.L, q)[0]
    return np.linalg.lstsq(J.T, c.k * (q - c.q0), rcond=None)[0]


def _energy(c: _Chain, q: np.ndarray) -> float:
    d = q - c.q0
    return float(0.5 * np.dot(c.k, d * d))


def _null_basis(J: np.ndarray, scale: float) -> np.ndarray:
    """Orthonormal basis of the null space of J (columns), rank-revealing SVD."""
    n = J.shape[1]
    _, s, vt = np.linalg.svd(J, full_matrices=True)
    rank = int(np.sum(s > 1e-10 * max(scale, 1e-300)))
    return vt[rank:].T if rank < n else np.zeros((n, 0))


def _tscale(c: _Chain, F: np.ndarray) -> float:
    """Torque scale used by the tolerances: ``max k + |F| sum L``."""
    return float(np.max(c.k) + np.hypot(F[0], F[1]) * np.sum(c.L))


def _kkt_matrix(H: np.ndarray, J: np.ndarray) -> np.ndarray:
    n = H.shape[0]
    M = np.zeros((n + 2, n + 2))
    M[:n, :n] = H
    M[:n, n:] = -J.T
    M[n:, :n] = J
    return M


def _solve(M: np.ndarray, b: np.ndarray) -> np.ndarray:
    try:
        x = np.linalg.solve(M, b)
        if np.all(np.isfinite(x)):
            return x
    except np.linalg.LinAlgError:
        pass
    return np.linalg.lstsq(M, b, rcond=None)[0]


def _kkt_stiffness(H: np.ndarray, J: np.ndarray) -> np.ndarray:
    """``dF/dtarget``: lower-right 2x2 block of the inverse KKT matrix (NaN if degenerate)."""
    n = H.shape[0]
    M = _kkt_matrix(H, J)
    try:
        if np.linalg.cond(M) > 1e13:
            return np.full((2, 2), np.nan)
        rhs = np.zeros((n + 2, 2))
        rhs[n:, :] = np.eye(2)
        return np.linalg.solve(M, rhs)[n:, :]
    except np.linalg.LinAlgError:
        return np.full((2, 2), np.nan)


# --------------------------------------------------------------------------------------------
# public kinematic helpers
# --------------------------------------------------------------------------------------------


def tip(chain: object, q: object) -> Tuple[float, float]:
    """Tip position ``(x, y)`` for joint angles ``q`` (eq. 21).

    Parameters
    ----------
    chain : chain-like
        Object with ``lengths``, ``stiffness``, ``initial_angles`` or a tuple.
    q : array_like, shape (n,)
        Relative joint angles (radians).

    Returns
    -------
    (float, float)

    Examples
    --------
    >>> tip(([1.0, 1.0], [1.0, 1.0]), [0.0, 0.0])
    (2.0, 0.0)
    """
    c = _as_chain(chain)
    p = _tip(c.L, _angles(c, q))
    return float(p[0]), float(p[1])


def jacobian(chain: object, q: object) -> np.ndarray:
    """Kinematic Jacobian ``d(x, y)/dq`` of shape (2, n) (eq. 23).

    Examples
    --------
    >>> jacobian(([1.0, 1.0], [1.0, 1.0]), [0.0, 0.0])
    array([[-0., -0.],
           [ 2.,  1.]])
    """
    c = _as_chain(chain)
    return _jac_parts(c.L, _angles(c, q))[0]


def energy(chain: object, q: object) -> float:
    """Strain energy ``1/2 sum k (q - q0)^2``.

    Examples
    --------
    >>> energy(([1.0, 1.0], [1.0, 2.0]), [0.1, 0.1])
    0.015000000000000003
    """
    c = _as_chain(chain)
    return _energy(c, _angles(c, q))


def tip_force(chain: object, q: object) -> Tuple[float, float]:
    """Tip force ``(fx, fy)`` balancing the spring torques at ``q`` (eq. 8, our sign).

    Least-squares solution of ``k (q - q0) = J(q)^T F``; exact at an equilibrium.

    Examples
    --------
    >>> fx, fy = tip_force(([1.0, 1.0], [0.0, 1.0]), [0.1, -0.2])
    >>> round(-fx, 4)   # axial load, 2 k q / (L sin q) for the two-link chain
    2.0033
    """
    c = _as_chain(chain)
    F = _lsq_force(c, _angles(c, q))
    return float(F[0]), float(F[1])


def tip_stiffness(chain: object, angles: object, fx: float, fy: float) -> np.ndarray:
    """Tip stiffness ``dF/d(tip)`` (2x2, rows fx, fy; columns x, y) at an equilibrium.

    Differentiating the KKT system ``k (q - q0) - J^T F = 0``, ``tip(q) = target`` with
    respect to the target gives ``[[H, -J^T], [J, 0]] [dq; dF] = [0; I]``; the result is the
    lower-right block of the inverse.  NaN where the KKT matrix is singular (e.g. a straight
    chain).  ``d axial_load / d dx`` at fixed ``dy`` is ``result[0, 0]``.

    Examples
    --------
    >>> import math
    >>> a = math.pi / 6; ch = ([1.0, 1.0], [0.0, 1.0], [a, -2 * a])
    >>> K = tip_stiffness(ch, [a, -2 * a], 0.0, 0.0)
    >>> K.shape
    (2, 2)
    """
    c = _as_chain(chain)
    q = _angles(c, angles, "angles")
    H, J = _hessian(c, q, np.array([float(fx), float(fy)]))
    return _kkt_stiffness(H, J)
