"""Independent NumPy checks shared by the equilibria and curve tests (not the reference)."""

from __future__ import annotations

import math

import numpy as np


def tip(L, q):
    th = np.cumsum(q)
    return np.array([np.dot(L, np.cos(th)), np.dot(L, np.sin(th))])


def reduced_hessian_eigs(L, k, q, F):
    """Eigenvalues of Z^T H Z (Z: null space of J), from scratch."""
    L, k, q = map(np.asarray, (L, k, q))
    th = np.cumsum(q)
    rc = np.cumsum((L * np.cos(th))[::-1])[::-1]
    rs = np.cumsum((L * np.sin(th))[::-1])[::-1]
    J = np.stack([-rs, rc])
    idx = np.arange(len(L))
    mx = np.maximum.outer(idx, idx)
    H = np.diag(k) + F[0] * rc[mx] + F[1] * rs[mx]
    _, _, vt = np.linalg.svd(J)
    Z = vt[2:].T
    return np.linalg.eigvalsh(Z.T @ H @ Z)


def phi_on_axis(a1, a2):
    """Base angle putting the tip of the 3-link chain (phi, a1, a2), L = 1, on the x axis."""
    f = lambda p: math.sin(p) + math.sin(p + a1) + math.sin(p + a1 + a2)  # noqa: E731
    lo, hi = -math.pi / 2, math.pi / 2
    ps = np.linspace(lo, hi, 2001)
    v = [f(p) for p in ps]
    for i in range(len(ps) - 1):
        if v[i] * v[i + 1] <= 0:
            a, b = ps[i], ps[i + 1]
            for _ in range(200):
                m = 0.5 * (a + b)
                if f(a) * f(m) <= 0:
                    b = m
                else:
                    a = m
            return 0.5 * (a + b)
    raise ValueError("no root")
