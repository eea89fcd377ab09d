"""Buckling of the straight chain (section 4): the pencil ``(K', T)``, its loads and modes by
dense symmetric eigensolvers, the paper's eq. 34 path and batch critical forces (the core's
``buckling``).
"""

from __future__ import annotations

import math
from typing import List, Optional, Tuple

import numpy as np

from .._errors import InvalidInputError
from .._results import BucklingAnalysis, Mode
from .chain import _as_chain, _Chain
from .kinematics import _revcumsum
from .shape import _MECH_REL, _ZERO_REL, _half_waves, _letters, _mode_node_y, _signs


def _pencils(L: np.ndarray, k: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Batched pencil ``P y = lambda T y`` in node lateral displacements (theory §2.2).

    ``L``, ``k`` are (B, n).  Returns ``P``, ``T`` (B, n-1, n-1) and ``Dt``, ``Dq`` (B, n, n-1)
    with ``theta = Dt y`` and ``q = Dq y``.
    """
    B, n = L.shape
    m = n - 1
    idx = np.arange(m)
    Dt = np.zeros((B, n, m))
    Dt[:, idx, idx] = 1.0 / L[:, :m]
    Dt[:, idx + 1, idx] = -1.0 / L[:, 1:]
    Dq = Dt.copy()
    Dq[:, 1:, :] -= Dt[:, :-1, :]
    P = np.matmul(np.swapaxes(Dq * k[:, :, None], 1, 2), Dq)
    T = np.matmul(np.swapaxes(Dt * L[:, :, None], 1, 2), Dt)
    return P, T, Dt, Dq


def _reduced(P: np.ndarray, T: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """``C^-1 P C^-T`` with ``T = C C^T`` (batched); returns it and ``C``."""
    C = np.linalg.cholesky(T)
    X = np.linalg.solve(C, P)
    S = np.linalg.solve(C, np.swapaxes(X, 1, 2))
    S = 0.5 * (S + np.swapaxes(S, 1, 2))
    return S, C


def _rayleigh_loads(L: np.ndarray, k: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Rayleigh quotients ``sum k q^2 / sum L theta^2`` of the shapes ``Y`` (B, n-1, r) in node
    displacements, with ``theta`` and ``q`` taken as differences of ``y`` (no matrix product):
    accurate to the square of the shapes' error, where the eigenvalues of ``eigh`` are only
    accurate to ``eps * cond``."""
    B, m, r = Y.shape
    y = np.zeros((B, m + 2, r))
    y[:, 1:-1, :] = Y
    theta = np.diff(y, axis=1) / L[:, :, None]
    q = np.concatenate([theta[:, :1, :], np.diff(theta, axis=1)], axis=1)
    return np.sum(k[:, :, None] * q * q, axis=1) / np.sum(L[:, :, None] * theta * theta, axis=1)


def _clip_loads(w: np.ndarray) -> np.ndarray:
    """Set loads of roundoff size (and tiny negatives) to exactly 0 (mechanisms)."""
    w = np.array(w, dtype=float, copy=True)
    scale = np.max(np.abs(w), axis=-1, keepdims=True)
    w[np.abs(w) <= _MECH_REL * scale] = 0.0
    return np.maximum(w, 0.0)


def _mode_from_q(c: _Chain, q: np.ndarray, fy: float, load: float, stable: bool) -> Mode:
    v = np.concatenate([q, [fy]])
    nv = float(np.linalg.norm(v))
    if nv > 0:
        v = v / nv
    qa = v[:-1]
    mq = float(np.max(np.abs(qa)))
    nz = np.nonzero(np.abs(qa) > _ZERO_REL * mq)[0]
    if nz.size and qa[nz[0]] < 0:
        v = -v
    q, fy = v[:-1], float(v[-1])
    th = np.cumsum(q)
    den = float(np.dot(c.L, th * th))
    ef = float(np.dot(c.k, q * q)) / den if den > 0 else float("nan")
    signs = _signs(q)
    hw = _half_waves(_mode_node_y(c.L, q))
    return Mode(
        load=float(load),
        angles=q,
        transverse_reaction=fy,
        energy_factor=ef,
        half_waves=hw,
        signs=signs,
        label=_letters(hw, signs),
        stable=stable,
    )


def _paper_matrices(c: _Chain) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    n = c.n
    S0 = _revcumsum(c.L)
    idx = np.arange(n)
    S1 = -S0[np.maximum.outer(idx, idx)]
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = S1
    Bm = np.zeros((n + 1, n + 1))
    Bm[:n, :n] = np.diag(c.k)
    Bm[:n, n] = S0
    Bm[n, :n] = S0
    return A, Bm, S0, S1


def _modes_paper(c: _Chain) -> Tuple[np.ndarray, List[Tuple[float, np.ndarray, float]]]:
    """Algorithm 1: eigen-decomposition of ``B^-1 A`` (with a shift when B is singular)."""
    n = c.n
    A, Bm, _, _ = _paper_matrices(c)
    shift = 0.0
    if np.linalg.cond(Bm) > 1e12:
        # Mechanism: B is singular.  For s < 0 (tension) K + s S1 is SPD, so B + s A is a
        # non-singular saddle-point matrix.  Eigenvalues mu of (B + sA)^-1 A give P = s - 1/mu.
        kscale = float(np.max(c.k)) if np.max(c.k) > 0 else 1.0
        shift = -kscale / float(np.mean(c.L))
    Ms = np.linalg.solve(Bm + shift * A, A)
    mu, V = np.linalg.eig(Ms)
    mu = mu.real
    V = V.real
    order_mag = np.argsort(np.abs(mu))  # two (near) zeros: infinite loads
    keep = np.sort(order_mag[2:])
    zeros = order_mag[:2]
    loads = shift - 1.0 / mu[keep]
    loads = _clip_loads(loads[None, :])[0]
    # eigenvalues of B^-1 A: lambda = -1/P (-inf for zero loads), the two zeros exactly 0
    lam = np.empty(n + 1)
    with np.errstate(divide="ignore"):
        lam[keep] = np.where(loads > 0, -1.0 / np.where(loads > 0, loads, 1.0), -np.inf)
    if shift == 0.0:
        lam[keep] = mu[keep]
    lam[zeros] = 0.0
    out = []
    for j, P in zip(keep, loads):
        v = V[:, j]
        out.append((float(P), v[:n].copy(), float(-v[n])))  # paper's last entry is -fy
    out.sort(key=lambda t: t[0])
    return np.sort(lam), out


def _modes_dense(c: _Chain) -> List[Tuple[float, np.ndarray, float]]:
    P, T, _, Dq = _pencils(c.L[None, :], c.k[None, :])
    S, C = _reduced(P, T)
    w, Vs = np.linalg.eigh(S[0])
    Y = np.linalg.solve(C[0].T, Vs)  # y = C^-T z
    w = np.where(_clip_loads(w[None, :])[0] > 0, _rayleigh_loads(c.L[None], c.k[None], Y[None])[0], 0.0)
    S0 = _revcumsum(c.L)
    idx = np.arange(c.n)
    S1 = -S0[np.maximum.outer(idx, idx)]
    out = []
    for i in range(w.shape[0]):
        q = Dq[0] @ Y[:, i]
        # linearised equilibrium K q = J^T F with F = (-P, fy): K q + P S1 q = S0 fy
        rhs = c.k * q + w[i] * (S1 @ q)
        fy = float(np.dot(S0, rhs) / np.dot(S0, S0))
        out.append((float(w[i]), q, fy))
    return out


def _resolve_method(method: str) -> str:
    if method in ("auto", "dense", "banded"):
        return "dense" if method == "auto" else method
    if method == "paper":
        return "paper"
    raise InvalidInputError(f"method must be 'auto', 'paper', 'dense' or 'banded' (got {method!r})")


def buckling_modes(chain: object, method: str = "auto", count: Optional[int] = None) -> BucklingAnalysis:
    """Buckling loads and mode shapes of the straight chain (paper section 4; theory §2).

    The chain is taken straight along +x (``initial_angles`` are ignored), its tip guided on
    the x axis with ``fy`` the guide reaction.

    Parameters
    ----------
    chain : chain-like
        Object with ``lengths``, ``stiffness`` (and ``initial_angles``) or a tuple.
    method : {"auto", "dense", "banded", "paper"}
        ``"paper"``: Algorithm 1, eigenvalues of ``B^-1 A`` (eq. 33-36); ``eigenvalues`` holds
        all ``n + 1`` of them.  ``"dense"``/``"auto"``: the symmetric-definite pencil
        ``P y = lambda T y`` in node lateral displacements.  ``"banded"`` is accepted for
        parity with the Rust API and computed like ``"dense"``.
    count : int, optional
        Return only the ``count`` lowest modes.

    Returns
    -------
    BucklingAnalysis
        ``critical_force`` (lowest load, 0.0 for a mechanism) and modes, lowest load first.

    Examples
    --------
    >>> a = buckling_modes(([1.0] * 4, [1.0] * 4), method="paper")
    >>> [round(m.load, 4) for m in a.modes]
    [0.924, 2.3057, 3.5203]
    >>> a.modes[0].label, a.modes[0].signs
    ('U', '+---')
    """
    c = _as_chain(chain)
    m = _resolve_method(method)
    if count is not None:
        count = int(count)
        if count < 1:
            raise InvalidInputError(f"count must be >= 1 (got {count})")
    eig = None
    if m == "paper":
        eig, raw = _modes_paper(c)
    else:
        raw = _modes_dense(c)
    if count is not None:
        raw = raw[:count]
    modes = [_mode_from_q(c, q, fy, P, stable=(i == 0)) for i, (P, q, fy) in enumerate(raw)]
    crit = modes[0].load if modes else float("nan")
    return BucklingAnalysis(critical_force=float(crit), modes=tuple(modes), method=m, eigenvalues=eig)


def critical_force(chain: object, method: str = "auto") -> float:
    """Critical (lowest buckling) axial load of the straight chain; 0.0 for a mechanism.

    Examples
    --------
    >>> round(critical_force(([1.0, 1.0], [0.0, 1.0])), 12)   # two-link: 2 k / L
    2.0
    >>> round(critical_force(([1.0] * 3, [0.0, 1.0, 1.0]), method="paper"), 12)
    1.0
    """
    c = _as_chain(chain)
    m = _resolve_method(method)
    if m == "paper":
        return float(_modes_paper(c)[1][0][0])
    return float(critical_forces(c.L[None, :], c.k[None, :])[0])


def _row_problem(L: np.ndarray, k: np.ndarray) -> Optional[str]:
    for name, arr, strict in (("lengths", L, True), ("stiffness", k, False)):
        for i, v in enumerate(arr):
            if not math.isfinite(v):
                return f"{name}[{i}] must be finite"
            if strict and not v > 0.0:
                return f"{name}[{i}] must be > 0"
            if not strict and not v >= 0.0:
                return f"{name}[{i}] must be >= 0"
    return None


def critical_forces(lengths: object, stiffness: object, threads: Optional[int] = None,
                    on_invalid: str = "raise") -> np.ndarray:
    """Critical forces of a batch of straight chains, vectorised over rows.

    Builds the ``(B, n-1, n-1)`` pencils and uses stacked ``numpy.linalg`` calls (Cholesky,
    triangular-by-solve reduction, ``eigh``) and refines the lowest load by the Rayleigh
    quotient of its shape.

    Parameters
    ----------
    lengths, stiffness : array_like, shape (B, n)
        One chain per row (a 1-D input is one row).
    threads : int, optional
        Ignored (accepted for signature parity with the Rust engine).
    on_invalid : {"raise", "nan"}
        ``"raise"``: ValueError naming the first bad row and the reason;
        ``"nan"``: NaN for bad rows.

    Returns
    -------
    ndarray, shape (B,)

    Examples
    --------
    >>> critical_forces([[1.0, 1.0], [2.0, 2.0]], [[0.0, 1.0], [0.0, 1.0]]).round(12)
    array([2., 1.])
    """
    if on_invalid not in ("raise", "nan"):
        raise InvalidInputError(f"on_invalid must be 'raise' or 'nan' (got {on_invalid!r})")
    L = np.atleast_2d(np.asarray(lengths, dtype=float))
    k = np.atleast_2d(np.asarray(stiffness, dtype=float))
    if L.ndim != 2 or k.ndim != 2:
        raise InvalidInputError("lengths and stiffness must be (B, n) arrays")
    if L.shape != k.shape:
        raise InvalidInputError(f"stiffness shape {k.shape} must equal lengths shape {L.shape}")
    B, n = L.shape
    if n < 2:
        raise InvalidInputError(f"lengths: a chain needs at least 2 links (got n={n})")
    out = np.full(B, np.nan)
    if B == 0:
        return out
    good = np.all(np.isfinite(L) & (L > 0), axis=1) & np.all(np.isfinite(k) & (k >= 0), axis=1)
    if not np.all(good):
        if on_invalid == "raise":
            r = int(np.argmin(good))
            raise InvalidInputError(f"row {r}: {_row_problem(L[r], k[r])}")
    if np.any(good):
        P, T, _, _ = _pencils(L[good], k[good])
        S, C = _reduced(P, T)
        w, V = np.linalg.eigh(S)
        # lowest shape y = C^-T z, then its Rayleigh quotient (accurate where eigvalsh is not)
        y = np.linalg.solve(np.swapaxes(C, 1, 2), V[:, :, :1])
        w0 = _clip_loads(w)[:, 0]
        out[good] = np.where(w0 > 0, _rayleigh_loads(L[good], k[good], y)[:, 0], 0.0)
    return out
