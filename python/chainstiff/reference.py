"""Pure-NumPy reference implementation of the chainstiff public API.

This module is an independent twin of the Rust engine: it shares no numeric code with it and
is what property tests and benchmarks compare the engine against.  It only depends on NumPy
and on the plain result containers of :mod:`chainstiff._results`.

Conventions are those of the docs' theory page, ``docs/theory.md`` (equation numbers are the paper's, Zhao, Klimchik,
Pashkevich, Chablat, *Non-linear stiffness behavior of planar serial robotic manipulators*):

* ``q`` are relative joint angles, ``theta_j = q_1 + ... + q_j`` absolute link angles, the tip
  is ``(sum L cos theta, sum L sin theta)`` (eq. 21) and ``J`` is eq. 23.
* ``F = (fx, fy)`` is the external tip force, equilibrium ``k * (q - q0) = J^T F`` (eq. 6/22),
  compression means ``fx < 0`` and ``axial_load = -fx``.
* ``dx = x0 - x``, ``dy = y - y0`` with ``(x0, y0)`` the tip of ``q0``.

A *chain* argument is any object with ``lengths``, ``stiffness`` and ``initial_angles``
attributes, or a tuple ``(lengths, stiffness)`` / ``(lengths, stiffness, initial_angles)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import List, Optional, Tuple

import numpy as np

from ._results import BucklingAnalysis, Curve, Equilibrium, Event, Mode

__all__ = [
    "ConvergenceError",
    "buckling_modes",
    "critical_force",
    "critical_forces",
    "equilibria",
    "equilibrium_under_force",
    "force_deflection",
    "tip_stiffness",
    "tip",
    "jacobian",
    "energy",
    "tip_force",
]

#: relative threshold below which a shape entry counts as zero (signs, half-waves)
_ZERO_REL = 1e-8
#: relative size under which a buckling load is reported as exactly 0 (mechanism)
_MECH_REL = 1e-12
#: grid resolution of :func:`equilibria` by chain size
_DEFAULT_GRID = {3: 361, 4: 121, 5: 41, 6: 21}


class ConvergenceError(RuntimeError):
    """No equilibrium was found (Newton or the stable-branch search did not converge)."""


# --------------------------------------------------------------------------------------------
# input handling
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Chain:
    L: np.ndarray
    k: np.ndarray
    q0: np.ndarray

    @property
    def n(self) -> int:
        return int(self.L.shape[0])


def _vector(name: str, value: object) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a 1-D array of floats") from exc
    if arr.ndim != 1:
        raise ValueError(f"{name} must be 1-D (got shape {arr.shape})")
    return arr


def _as_chain(chain: object) -> _Chain:
    """Normalise a chain-like argument and validate it lightly (ValueError naming the index)."""
    if isinstance(chain, _Chain):
        return chain
    if isinstance(chain, (tuple, list)):
        if len(chain) not in (2, 3):
            raise ValueError(
                "chain tuple must be (lengths, stiffness) or (lengths, stiffness, initial_angles)"
            )
        L, k = chain[0], chain[1]
        q0 = chain[2] if len(chain) == 3 else None
    else:
        try:
            L, k = chain.lengths, chain.stiffness  # type: ignore[attr-defined]
        except AttributeError as exc:
            raise ValueError(
                "chain must have lengths/stiffness/initial_angles or be a tuple"
            ) from exc
        q0 = getattr(chain, "initial_angles", None)
    L = _vector("lengths", L)
    k = _vector("stiffness", k)
    n = L.shape[0]
    if n < 2:
        raise ValueError(f"lengths: a chain needs at least 2 links (got {n})")
    if k.shape[0] != n:
        raise ValueError(f"stiffness must have {n} entries like lengths (got {k.shape[0]})")
    for i in range(n):
        if not (math.isfinite(L[i]) and L[i] > 0.0):
            raise ValueError(f"lengths[{i}] must be > 0 and finite (got {L[i]!r})")
        if not (math.isfinite(k[i]) and k[i] >= 0.0):
            raise ValueError(f"stiffness[{i}] must be >= 0 and finite (got {k[i]!r})")
    if q0 is None:
        q0 = np.zeros(n)
    else:
        q0 = _vector("initial_angles", q0)
        if q0.shape[0] != n:
            raise ValueError(
                f"initial_angles must have {n} entries like lengths (got {q0.shape[0]})"
            )
        for i in range(n):
            if not math.isfinite(q0[i]):
                raise ValueError(f"initial_angles[{i}] must be finite (got {q0[i]!r})")
    return _Chain(L.copy(), k.copy(), q0.copy())


def _angles(c: _Chain, values: object, name: str = "q") -> np.ndarray:
    q = _vector(name, values)
    if q.shape[0] != c.n:
        raise ValueError(f"{name} must have {c.n} entries (got {q.shape[0]})")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{name}[{int(np.argmin(np.isfinite(q)))}] must be finite")
    return q


# --------------------------------------------------------------------------------------------
# kinematics (eq. 21, 23) and second derivatives
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# shape descriptors (shared by modes and equilibria; Rust follows the same rules)
# --------------------------------------------------------------------------------------------


def _half_waves(y: np.ndarray) -> int:
    y = np.asarray(y, dtype=float)
    if y.size == 0:
        return 1
    m = float(np.max(np.abs(y)))
    if m == 0.0:
        return 1
    s = np.sign(y[np.abs(y) > _ZERO_REL * m])
    return 1 + int(np.count_nonzero(s[1:] != s[:-1]))


def _signs(q: np.ndarray) -> str:
    q = np.asarray(q, dtype=float)
    m = float(np.max(np.abs(q))) if q.size else 0.0
    out = []
    for v in q:
        if m == 0.0 or abs(v) <= _ZERO_REL * m:
            out.append("0")
        else:
            out.append("+" if v > 0 else "-")
    return "".join(out)


def _letters(half_waves: int, signs: str) -> str:
    if half_waves == 1:
        return "U"
    if "0" not in signs and all(a != b for a, b in zip(signs, signs[1:])):
        return "Z"
    return "ZU"


def _mode_node_y(L: np.ndarray, q: np.ndarray) -> np.ndarray:
    th = np.cumsum(q)
    return np.cumsum(L * th)[:-1]


def _equilibrium_label(c: _Chain, q: np.ndarray) -> str:
    p = _nodes(c.L, q)
    pn = p[-1]
    r = float(np.hypot(pn[0], pn[1]))
    sumL = float(np.sum(c.L))
    if r <= 1e-14 * sumL:
        u = np.array([1.0, 0.0])
    else:
        u = pn / r
    d = u[0] * p[:-1, 1] - u[1] * p[:-1, 0]
    m = float(np.max(np.abs(d)))
    if m <= 1e-9 * sumL:
        return "straight"
    hw = _half_waves(d)
    letters = _letters(hw, _signs(q))
    first = d[np.abs(d) > _ZERO_REL * m][0]
    return letters + ("+" if first > 0 else "-")


# --------------------------------------------------------------------------------------------
# buckling of the straight chain (section 4)
# --------------------------------------------------------------------------------------------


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
    raise ValueError(f"method must be 'auto', 'paper', 'dense' or 'banded' (got {method!r})")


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
            raise ValueError(f"count must be >= 1 (got {count})")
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
        raise ValueError(f"on_invalid must be 'raise' or 'nan' (got {on_invalid!r})")
    L = np.atleast_2d(np.asarray(lengths, dtype=float))
    k = np.atleast_2d(np.asarray(stiffness, dtype=float))
    if L.ndim != 2 or k.ndim != 2:
        raise ValueError("lengths and stiffness must be (B, n) arrays")
    if L.shape != k.shape:
        raise ValueError(f"stiffness shape {k.shape} must equal lengths shape {L.shape}")
    B, n = L.shape
    if n < 2:
        raise ValueError(f"lengths: a chain needs at least 2 links (got n={n})")
    out = np.full(B, np.nan)
    if B == 0:
        return out
    good = np.all(np.isfinite(L) & (L > 0), axis=1) & np.all(np.isfinite(k) & (k >= 0), axis=1)
    if not np.all(good):
        if on_invalid == "raise":
            r = int(np.argmin(good))
            raise ValueError(f"row {r}: {_row_problem(L[r], k[r])}")
    if np.any(good):
        P, T, _, _ = _pencils(L[good], k[good])
        S, C = _reduced(P, T)
        w, V = np.linalg.eigh(S)
        # lowest shape y = C^-T z, then its Rayleigh quotient (accurate where eigvalsh is not)
        y = np.linalg.solve(np.swapaxes(C, 1, 2), V[:, :, :1])
        w0 = _clip_loads(w)[:, 0]
        out[good] = np.where(w0 > 0, _rayleigh_loads(L[good], k[good], y)[:, 0], 0.0)
    return out


# --------------------------------------------------------------------------------------------
# equilibria under displacement control (paper sections 2-3; theory §3)
# --------------------------------------------------------------------------------------------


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


def _make_equilibrium(c: _Chain, q: np.ndarray, F: np.ndarray,
                      kind: Optional[str] = None) -> Equilibrium:
    H, J = _hessian(c, q, F)
    if kind is None:
        kind = _classify(c, q, F)[0]
    p = _tip(c.L, q)
    p0 = _tip(c.L, c.q0)
    return Equilibrium(
        angles=q,
        fx=float(F[0]),
        fy=float(F[1]),
        axial_load=float(-F[0]),
        energy=_energy(c, q),
        kind=kind,
        stable=(kind == "min"),
        label=_equilibrium_label(c, q),
        dx=float(p0[0] - p[0]),
        dy=float(p[1] - p0[1]),
        tip_stiffness=_kkt_stiffness(H, J),
    )


def _ik_last_two(c: _Chain, Q: np.ndarray, target: np.ndarray) -> List[np.ndarray]:
    """Complete first n-2 angles ``Q`` (N, n-2) by two-link inverse kinematics (eq. 9).

    Returns the full angle arrays (N, n) for both elbow branches; NaN rows are unreachable.
    """
    n = c.n
    m = n - 2
    N = Q.shape[0]
    if m > 0:
        th = np.cumsum(Q, axis=1)
        px = np.sum(c.L[:m] * np.cos(th), axis=1)
        py = np.sum(c.L[:m] * np.sin(th), axis=1)
        thm = th[:, -1]
    else:
        px = py = thm = np.zeros(N)
    a, b = c.L[n - 2], c.L[n - 1]
    ddx = target[0] - px
    ddy = target[1] - py
    c2 = (ddx * ddx + ddy * ddy - a * a - b * b) / (2.0 * a * b)
    ok = np.abs(c2) <= 1.0
    c2 = np.clip(c2, -1.0, 1.0)
    out = []
    for sgn in (1.0, -1.0):
        s2 = sgn * np.sqrt(1.0 - c2 * c2)
        qn = np.arctan2(s2, c2)
        th1 = np.arctan2(ddy, ddx) - np.arctan2(b * s2, a + b * c2)
        qn1 = th1 - thm
        full = np.empty((N, n))
        full[:, :m] = Q
        full[:, n - 2] = _wrap_near(qn1, c.q0[n - 2])
        full[:, n - 1] = _wrap_near(qn, c.q0[n - 1])
        full[~ok] = np.nan
        out.append(full)
    return out


def _nan_gradient(E: np.ndarray, axis: int, h: float) -> np.ndarray:
    """Central differences along ``axis``, one-sided where a neighbour is NaN (unreachable)."""
    Ep = np.pad(np.moveaxis(E, axis, 0), [(1, 1)] + [(0, 0)] * (E.ndim - 1),
                constant_values=np.nan)
    fwd = (Ep[2:] - Ep[1:-1]) / h
    bwd = (Ep[1:-1] - Ep[:-2]) / h
    cen = 0.5 * (fwd + bwd)
    g = np.where(np.isfinite(cen), cen, np.where(np.isfinite(fwd), fwd, bwd))
    return np.moveaxis(g, 0, axis)


def _grid_candidates(c: _Chain, target: np.ndarray, grid: int, span: float) -> List[np.ndarray]:
    """Grid points near stationary points of the reduced energy on both elbow sheets."""
    n = c.n
    m = n - 2
    axes = [c.q0[i] + np.linspace(-span, span, grid) for i in range(m)]
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)  # (G,)*m + (m,)
    shape = mesh.shape[:-1]
    Q = mesh.reshape(-1, m)
    cands: List[np.ndarray] = []
    for full in _ik_last_two(c, Q, target):
        d = full - c.q0
        E = (0.5 * np.sum(c.k * d * d, axis=1)).reshape(shape)  # vectorised over the grid
        fullg = full.reshape(shape + (n,))
        grads = [_nan_gradient(E, ax, float(axes[ax][1] - axes[ax][0])) for ax in range(m)]
        gn = sum(g * g for g in grads)
        finite = np.isfinite(gn)
        # cells (2^m corners) where every gradient component takes both signs
        ok = np.ones(tuple(grid - 1 for _ in range(m)), dtype=bool)
        best = np.full(ok.shape, np.inf)
        best_idx = np.zeros(ok.shape + (m,), dtype=int)
        shifts = np.array(np.meshgrid(*([[0, 1]] * m), indexing="ij")).reshape(m, -1).T
        for dcomp in range(m):
            g = grads[dcomp]
            gmin = np.full(ok.shape, np.inf)
            gmax = np.full(ok.shape, -np.inf)
            for s in shifts:
                sl = tuple(slice(int(si), int(si) + grid - 1) for si in s)
                gmin = np.minimum(gmin, g[sl])
                gmax = np.maximum(gmax, g[sl])
            ok &= (gmin <= 0.0) & (gmax >= 0.0)
        base = np.stack(np.meshgrid(*[np.arange(grid - 1)] * m, indexing="ij"), axis=-1)
        for s in shifts:
            sl = tuple(slice(int(si), int(si) + grid - 1) for si in s)
            v = np.where(finite[sl], gn[sl], np.nan)
            ok &= np.isfinite(v)
            better = np.nan_to_num(v, nan=np.inf) < best
            best = np.where(better, v, best)
            best_idx = np.where(better[..., None], base + s, best_idx)
        for idx in best_idx[ok]:
            cands.append(fullg[tuple(idx)])
        # strict local extrema of the sampled energy against the axis neighbours; unreachable
        # neighbours are ignored so minima next to the reachability boundary are kept
        Ep = np.pad(E, 1, constant_values=np.nan)
        Ei = E
        is_min = np.isfinite(Ei)
        is_max = np.isfinite(Ei)
        any_nb = np.zeros(E.shape, dtype=bool)
        for ax in range(m):
            for off in (-1, 1):
                sl = tuple(slice(1 + off, grid + 1 + off) if a == ax else slice(1, grid + 1)
                           for a in range(m))
                En = Ep[sl]
                fin = np.isfinite(En)
                any_nb |= fin
                is_min &= ~fin | (Ei < En)
                is_max &= ~fin | (Ei > En)
        is_min &= any_nb
        is_max &= any_nb
        for idx in np.argwhere(is_min | is_max):
            cands.append(fullg[tuple(idx)])
    return cands


def _merge(c: _Chain, found: List[Tuple[np.ndarray, np.ndarray]]) -> List[Tuple[np.ndarray, np.ndarray]]:
    out: List[Tuple[np.ndarray, np.ndarray]] = []
    for q, F in found:
        if any(np.max(np.abs(q - q2)) < 1e-7 for q2, _ in out):
            continue
        out.append((q, F))
    return out


def _solve_equilibria(c: _Chain, target: np.ndarray, grid: Optional[int],
                      span: float) -> List[Tuple[np.ndarray, np.ndarray]]:
    n = c.n
    if n > 6:
        raise ValueError(
            f"the grid search of equilibria serves n <= 6 (got n={n}); "
            "use force_deflection(follow='stable') instead"
        )
    if n == 2:
        starts = [full[0] for full in _ik_last_two(c, np.zeros((1, 0)), target)]
    else:
        g = _DEFAULT_GRID[n] if grid is None else int(grid)
        if g < 3:
            raise ValueError(f"grid must be >= 3 (got {g})")
        starts = _grid_candidates(c, target, g, float(span))
        if np.linalg.norm(_tip(c.L, c.q0) - target) <= 1e-14 * np.sum(c.L):
            starts.append(c.q0.copy())
    if starts:
        starts = list(np.unique(np.array(starts), axis=0))  # cells and extrema overlap
    found = []
    for q in starts:
        if not np.all(np.isfinite(q)):
            continue
        qs, Fs, ok = _kkt_newton(c, target, q)
        if ok:
            found.append((qs, Fs))
    if n > 2:
        # shapes wound by whole turns (a seed far from its mode) are not kept: every joint
        # within 2 pi of q0, like the grid's range q0 +- pi
        found.extend((q, F) for q, F in _mode_seeded(c, target)
                     if float(np.max(np.abs(q - c.q0))) <= 2.0 * math.pi)
    return _merge(c, found)


def _mode_seeded(c: _Chain, target: np.ndarray) -> List[Tuple[np.ndarray, np.ndarray]]:
    """Equilibria near the buckling modes, which a grid cannot resolve at small deflections.

    Near the straight shape every equilibrium is a buckling mode ``w`` of load ``P`` at a small
    amplitude ``a``: the chain shortens by ``a^2 sum_s L_s theta_s^2 / 2``, so ``a`` follows
    from ``dx`` and Newton starts at ``q0 +- a w`` with ``F = (-P, +- a fy)``.  For a straight
    chain each of the ``2(n-1)`` branches is also followed by continuation from a deflection
    small enough for the seed to be accurate (``1e-4 sum L``); for a bent chain the branch of
    the unloaded shape is followed from ``dx = 0``.
    """
    sumL = float(np.sum(c.L))
    dx = float(_tip(c.L, c.q0)[0] - target[0])
    straight = bool(np.all(c.q0 == 0.0))
    out: List[Tuple[np.ndarray, np.ndarray]] = []
    if not straight:
        res = _trace_targets(c, c.q0, np.zeros(2), _target(c, 0.0, 0.0), target,
                             hmin=1e-7 * sumL)
        if res is not None:
            out.append(res)
    try:
        modes = buckling_modes(c).modes
    except (ValueError, np.linalg.LinAlgError):
        return out
    small = min(dx, 1e-4 * sumL)
    for mode in modes:
        w = np.asarray(mode.angles)
        th = np.cumsum(w)
        S = max(float(np.dot(c.L, th * th)), 1e-300)
        for sg in (1.0, -1.0):
            a = sg * math.sqrt(2.0 * max(dx, 0.0) / S)
            qs, Fs, ok = _kkt_newton(c, target, c.q0 + a * w,
                                     np.array([-mode.load, a * mode.transverse_reaction]))
            if ok:
                out.append((qs, Fs))
            if straight and 0.0 < small < dx:
                a = sg * math.sqrt(2.0 * small / S)
                ts = _target(c, small, 0.0)
                q1, F1, ok = _kkt_newton(c, ts, a * w,
                                         np.array([-mode.load, a * mode.transverse_reaction]))
                if ok:
                    res = _trace_targets(c, q1, F1, ts, target, hmin=1e-7 * sumL)
                    if res is not None:
                        out.append(res)
    return out


def equilibria(chain: object, dx: float, dy: float = 0.0, *, grid: Optional[int] = None,
               span: float = math.pi) -> List[Equilibrium]:
    """All equilibria found at the tip displacement ``(dx, dy)`` (theory §3).

    The energy method: the first ``n - 2`` angles are scanned over
    ``q0_i + linspace(-span, span, grid)``, the last two follow from two-link inverse
    kinematics (eq. 9) on both elbow branches; grid points near stationary points of the
    reduced energy (minima, maxima, saddles) are polished by Newton on the KKT system.

    Parameters
    ----------
    chain : chain-like
    dx, dy : float
        Target tip ``tip(q0) + (-dx, dy)``.
    grid : int, optional
        Points per scanned angle (default 361, 121, 41, 21 for n = 3, 4, 5, 6).
    span : float
        Half-width of the scanned range around ``q0``.

    Returns
    -------
    list of Equilibrium
        Lowest energy first.

    Raises
    ------
    ValueError
        For ``n > 6`` (use ``force_deflection(follow="stable")``).
    ConvergenceError
        No equilibrium found (e.g. an unreachable target), or fewer than the ``2(n - 1)``
        post-buckling equilibria of a straight chain: never an empty list.

    Examples
    --------
    >>> eqs = equilibria(([1.0] * 3, [0.0, 1.0, 1.0]), 0.01)
    >>> sorted(e.label for e in eqs)
    ['U+', 'U-', 'Z+', 'Z-']
    >>> [e.stable for e in eqs]
    [True, True, False, False]
    """
    c = _as_chain(chain)
    if not (math.isfinite(dx) and math.isfinite(dy)):
        raise ValueError("dx and dy must be finite")
    target = _target(c, dx, dy)
    eqs = [_make_equilibrium(c, q, F) for q, F in _solve_equilibria(c, target, grid, span)]
    # never silently empty: every reachable target has an energy minimum, and a straight chain
    # pushed along its axis has its 2(n - 1) post-buckling equilibria
    want = 2 * (c.n - 1) if (np.all(c.q0 == 0.0) and dx > 0 and dy == 0 and c.n > 2) else 1
    if len(eqs) < want:
        raise ConvergenceError(
            f"found {len(eqs)} of the at least {want} equilibria at dx={dx}, dy={dy}: the grid "
            "cannot resolve this case; try a finer grid")
    # energy ascending; symmetric twins (equal energy up to roundoff) ordered "+" before "-",
    # then by larger first angle
    escale = max(float(np.max(c.k)) * 1e-9, 1e-300)
    eqs.sort(key=lambda e: e.energy)
    groups: List[List[Equilibrium]] = []
    for e in eqs:
        if groups and e.energy - groups[-1][0].energy <= escale:
            groups[-1].append(e)
        else:
            groups.append([e])
    eqs = [e for g in groups
           for e in sorted(g, key=lambda e: (e.label.endswith("-"), -float(e.angles[0])))]
    return eqs


def equilibrium_under_force(chain: object, fx: float, fy: float,
                            start: Optional[object] = None) -> Equilibrium:
    """Equilibrium under a given tip force (force control, tip free).

    Solves ``k (q - q0) = J(q)^T F`` by damped Newton (line search on the residual); the
    Hessian of the potential ``E - F . tip`` is ``H``.  ``kind`` is ``"min"`` if ``H`` is
    positive definite, ``"max"`` if negative definite, else ``"saddle"``.

    Raises
    ------
    ConvergenceError
        No equilibrium within 100 iterations.

    Examples
    --------
    >>> e = equilibrium_under_force(([1.0, 1.0], [1.0, 1.0], [0.3, -0.6]), -0.1, 0.0)
    >>> e.kind, round(e.axial_load, 3)
    ('min', 0.1)
    """
    c = _as_chain(chain)
    F = np.array([float(fx), float(fy)])
    if not np.all(np.isfinite(F)):
        raise ValueError("fx and fy must be finite")
    q = c.q0.copy() if start is None else _angles(c, start, "start").copy()
    ts = _tscale(c, F) + 1e-300

    def resid(qq: np.ndarray) -> np.ndarray:
        J = _jac_parts(c.L, qq)[0]
        return c.k * (qq - c.q0) - J.T @ F

    r = resid(q)
    converged = False
    for _ in range(100):
        if np.linalg.norm(r) <= 1e-12 * ts:
            converged = True
            break
        H, _ = _hessian(c, q, F)
        dq = _solve(H, -r)
        big = float(np.max(np.abs(dq)))
        if big > 1.0:
            dq *= 1.0 / big
        a = 1.0
        nr = np.linalg.norm(r)
        for _ls in range(30):
            qt = q + a * dq
            rt = resid(qt)
            if np.linalg.norm(rt) < (1.0 - 1e-4 * a) * nr:
                break
            a *= 0.5
        else:
            # no decrease: accept a small step anyway to escape flat spots
            qt = q + a * dq
            rt = resid(qt)
        q, r = qt, rt
    if not converged:
        if np.linalg.norm(r) <= 1e-12 * ts:
            converged = True
        else:
            raise ConvergenceError(
                f"no force-controlled equilibrium found for F=({fx}, {fy}) within 100 iterations"
            )
    H, _ = _hessian(c, q, F)
    w = np.linalg.eigvalsh(H)
    tol = 1e-9 * ts
    kind = "min" if np.all(w > tol) else ("max" if np.all(w < -tol) else "saddle")
    return _make_equilibrium(c, q, F, kind=kind)


# --------------------------------------------------------------------------------------------
# force-deflection curves (theory §4-5)
# --------------------------------------------------------------------------------------------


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


# -- straight chains (q0[1:] == 0, rotated by alpha = q0[0] or not) ----------------------------


def _is_straight_chain(c: _Chain) -> bool:
    """Every relative angle after the first is zero, and a push along -x shortens the chain."""
    return bool(np.all(c.q0[1:] == 0.0) and math.cos(float(c.q0[0])) > 0.0)


def _straight_seed(c: _Chain, mode: Mode, side: float, d: float) -> Tuple[np.ndarray, np.ndarray]:
    """The post-buckling state on side ``side`` of ``mode`` at deflection ``d``, to leading
    order: the tip moves ``d cos(alpha)`` along the chain axis, which costs the amplitude
    ``a = sqrt(2 d cos(alpha) / sum_s L_s theta_s^2)``; the tip force is ``P`` along the axis
    (towards the base) plus the mode's transverse reaction."""
    alpha = float(c.q0[0])
    th = np.cumsum(mode.angles)
    a = side * math.sqrt(2.0 * max(d * math.cos(alpha), 0.0) / max(float(np.dot(c.L, th * th)), 1e-300))
    rot = np.array([[math.cos(alpha), -math.sin(alpha)], [math.sin(alpha), math.cos(alpha)]])
    return c.q0 + a * np.asarray(mode.angles), rot @ np.array([-mode.load, a * mode.transverse_reaction])


def _initial_slope(c: _Chain, mode: Mode, side: float) -> float:
    """``d axial_load / d dx`` of the post-buckling branch as dx -> 0+.

    Unrotated: the load is a smooth function of dx; the slope is the cubic through the KKT
    stiffness at ``dx = h, 2h, 3h, 4h`` (``h = 5e-4 sum L``) evaluated at 0,
    ``4 k(h) - 6 k(2h) + 4 k(3h) - k(4h)``.  Rotated: the load moves like ``sqrt(dx)`` (the
    oblique push breaks the symmetry of the bifurcation) and the slope is infinite, with the
    sign of ``P(h) - P_c cos(alpha)``.
    """
    sumL = float(np.sum(c.L))
    h = 5e-4 * sumL
    q, F = _straight_seed(c, mode, side, h)
    q, F, ok = _kkt_newton(c, _target(c, h, 0.0), q, F)
    if not ok:
        return float("nan")
    states = [(q, F)]
    for j in (2, 3, 4):
        nxt = _trace(c, states[-1][0], states[-1][1], (j - 1) * h, j * h, 0.0)
        if nxt is None:
            return float("nan")
        states.append(nxt)
    if c.q0[0] != 0.0:
        dp = -states[0][1][0] - mode.load * math.cos(float(c.q0[0]))
        return float(np.sign(dp) * np.inf) if dp != 0 else float("nan")
    k = [_curve_stiffness(c, qq, FF, "") for qq, FF in states]
    return float(4.0 * k[0] - 6.0 * k[1] + 4.0 * k[2] - k[3])


def _bifurcation_event(c: _Chain, mode: Mode, side: float, index: int,
                       q_after: np.ndarray) -> Event:
    """At dx = 0 with ``axial_load = P_c cos(alpha)`` (the critical force along the axis)."""
    return Event(
        kind="bifurcation", index=int(index), dx=0.0,
        axial_load=float(mode.load * math.cos(float(c.q0[0]))),
        stiffness_before=float("inf"), stiffness_after=_initial_slope(c, mode, side),
        angles_before=c.q0.copy(), angles_after=np.array(q_after),
        label_before="straight", label_after=_equilibrium_label(c, q_after))


# -- events on the continuous stable branch ---------------------------------------------------


@dataclass
class _Node:
    d: float
    q: np.ndarray
    F: np.ndarray
    k: float
    label: str


def _node(c: _Chain, d: float, q: np.ndarray, F: np.ndarray) -> _Node:
    lab = _equilibrium_label(c, q)
    return _Node(float(d), np.array(q), np.array(F), _curve_stiffness(c, q, F, lab), lab)


def _event_at(kind: str, at: _Node, before: _Node, after: _Node) -> Event:
    return Event(kind=kind, index=0, dx=float(at.d), axial_load=float(-at.F[0]),
                 stiffness_before=float(before.k), stiffness_after=float(after.k),
                 angles_before=before.q, angles_after=after.q,
                 label_before=before.label, label_after=after.label)


def _segment_events(c: _Chain, pts: List[_Node], dy: float, ratio: float,
                    window: float) -> List[Event]:
    """Limit points and knees of one stable branch sampled at ``pts`` (increasing ``d``).

    The branch between samples is the continuation from the nearest sample, kept only where it
    is a strict minimum; evaluations are clamped to the sampled range ``[lo, hi]``.
    """
    sumL = float(np.sum(c.L))
    h, tol, w = _RATE_H * sumL, 1e-10 * sumL, window
    lo, hi = pts[0].d, pts[-1].d
    ds = np.array([p.d for p in pts])
    cache: dict = {}

    def at(d: float) -> Optional[_Node]:
        d = min(max(d, lo), hi)
        if d in cache:
            return cache[d]
        p = pts[int(np.argmin(np.abs(ds - d)))]
        res = _trace(c, p.q, p.F, p.d, d, dy)
        out = None
        if res is not None and _classify(c, res[0], res[1])[0] == "min":
            out = _node(c, d, res[0], res[1])
        cache[d] = out
        return out

    def k_of(d: float) -> float:
        p = at(d)
        return float("nan") if p is None else p.k

    events: List[Event] = []
    # limit points: k_t changes sign from + to -; bisection on the sign of k_t
    for a, b in zip(pts, pts[1:]):
        if np.isfinite(a.k) and np.isfinite(b.k) and a.k > 0.0 >= b.k:
            x0, x1 = a.d, b.d
            while x1 - x0 > tol:
                xm = 0.5 * (x0 + x1)
                km = k_of(xm)
                if km > 0.0:
                    x0 = xm
                else:
                    x1 = xm
            d = 0.5 * (x0 + x1)
            p, pb, pa = at(d), at(d - 0.5 * w), at(d + 0.5 * w)
            if p is not None and pb is not None and pa is not None:
                events.append(_event_at("limit-point", p, pb, pa))

    # knees: interior local maxima of the fall rate s = -dk_t/d(dx)
    def rate(d: float) -> float:
        a, b = max(d - h, lo), min(d + h, hi)
        if b - a < h:
            return float("nan")
        return -(k_of(b) - k_of(a)) / (b - a)

    s = [rate(p.d) for p in pts]
    m = len(pts)
    knees: List[float] = []
    golden = 0.5 * (math.sqrt(5.0) - 1.0)
    for i in range(m):
        si = s[i]
        sl = s[i - 1] if i > 0 else -np.inf
        sr = s[i + 1] if i + 1 < m else -np.inf
        if not (np.isfinite(si) and si > 0.0) or np.isnan(sl) or np.isnan(sr):
            continue
        if not (si >= sl and si > sr):
            continue
        # the sampled candidate already shows at least half the collapse
        kb, ka = k_of(pts[i].d - 0.5 * w), k_of(pts[i].d + 0.5 * w)
        if np.isnan(kb) or np.isnan(ka) or kb < 0.5 * ratio * ka:
            continue

        def neg_rate(x: float) -> float:
            v = rate(x)
            return -v if np.isfinite(v) else np.inf

        # maximum of the rate between the neighbouring samples (golden-section search)
        lo_g, hi_g = pts[max(i - 1, 0)].d, pts[min(i + 1, m - 1)].d
        x1, x2 = hi_g - golden * (hi_g - lo_g), lo_g + golden * (hi_g - lo_g)
        f1, f2 = neg_rate(x1), neg_rate(x2)
        while hi_g - lo_g > tol:
            if f1 <= f2:
                hi_g, x2, f2 = x2, x1, f1
                x1 = hi_g - golden * (hi_g - lo_g)
                f1 = neg_rate(x1)
            else:
                lo_g, x1, f1 = x1, x2, f2
                x2 = lo_g + golden * (hi_g - lo_g)
                f2 = neg_rate(x2)
        dstar = 0.5 * (lo_g + hi_g)
        if dstar - lo <= 2.0 * h or hi - dstar <= 2.0 * h:
            continue  # a fall fastest at the branch's end is no knee
        if any(abs(kd - dstar) <= 1e3 * tol for kd in knees):
            continue
        p, pb, pa = at(dstar), at(dstar - 0.5 * w), at(dstar + 0.5 * w)
        if p is None or pb is None or pa is None:
            continue
        if p.k > 0.0 and pa.k > 0.0 and pb.k >= ratio * pa.k:
            knees.append(dstar)
            events.append(_event_at("quasi-buckling", p, pb, pa))
    return events


def _branch_events(c: _Chain, nodes: List[Tuple[int, _Node]], dxs: np.ndarray, dy: float,
                   ratio: float, window: float) -> List[Event]:
    """Events of every followed stable segment ``(segment, node)``; ``index`` is the first
    sample at or after the event."""
    sumL = float(np.sum(c.L))
    out: List[Event] = []
    for seg in sorted(set(s for s, _ in nodes)):
        pts = sorted((p for s, p in nodes if s == seg and p.label != "straight"
                      and np.isfinite(p.k)), key=lambda p: p.d)
        uniq: List[_Node] = []
        for p in pts:
            if not uniq or p.d - uniq[-1].d > 1e-15 * sumL:
                uniq.append(p)
        if len(uniq) >= 2:
            out.extend(_segment_events(c, uniq, dy, ratio, window * sumL))
    placed = []
    for e in out:
        later = np.nonzero(dxs >= e.dx - 1e-12 * sumL)[0]
        placed.append(replace(e, index=int(later[0]) if later.size else len(dxs) - 1))
    return placed


def _pick_lowest(c: _Chain, results: List[Tuple[np.ndarray, np.ndarray]]) -> Tuple[np.ndarray, np.ndarray]:
    """Lowest-energy state; ties (symmetric twins) go to the larger first angle."""
    energies = np.array([_energy(c, q) for q, _ in results])
    tie = energies <= energies.min() + 1e-9 * max(float(np.max(c.k)), 1e-300)
    cand = [r for r, t in zip(results, tie) if t]
    return max(cand, key=lambda r: float(r[0][0]))


def _jump_event_kind(branch_continues: bool) -> str:
    """Kind of a loss of stability: ``"buckling"`` when the followed branch goes on past the
    critical point as an unstable equilibrium (a bifurcation: another branch takes over),
    ``"snap"`` when it ends there (a fold in the deflection: snap-through)."""
    return "buckling" if branch_continues else "snap"


def _follow_stable(c: _Chain, dxs: np.ndarray, dy: float, ratio: float, window: float):
    n = c.n
    sumL = float(np.sum(c.L))
    hmax = _HMAX * sumL
    hmin = _HMIN * sumL
    straight0 = _is_straight_chain(c)
    st = _State(c.q0.copy(), np.zeros(2), 0.0)
    cur_dy = 0.0
    events: List[Event] = []
    rows = []
    nodes: List[Tuple[int, _Node]] = []
    seg = 0
    mode1: Optional[Mode] = None

    def is_straight(s: _State) -> bool:
        return straight0 and float(np.max(np.abs(s.q - c.q0))) <= 1e-12

    def jump(prev: _State, d: float, ddy: float) -> Optional[_State]:
        tgt = _target(c, d, ddy)
        _kind, _w0, v = _classify(c, prev.q, prev.F)
        results = []
        starts = []
        if np.any(v != 0):
            for sg in (1.0, -1.0):
                starts.append(prev.q + sg * 0.02 * v)
        starts.append(prev.q)
        for q in starts:
            res = _constrained_min(c, tgt, q)
            if res is not None:
                results.append(res)
        if not results and n <= 6:
            for q, F in _solve_equilibria(c, tgt, None, math.pi):
                if _classify(c, q, F)[0] == "min":
                    results.append((q, F))
        if not results:
            return None
        return _State(*_pick_lowest(c, results), d)

    def last_stable(good: _State, bad: float, ddy: float) -> _State:
        """Bisection for the last deflection in ``[good.d, bad]`` at which the followed branch
        (continued from ``good``) is still a strict minimum, to 1e-12 sum L."""
        for _ in range(80):
            if bad - good.d <= 1e-12 * sumL:
                break
            mid = 0.5 * (good.d + bad)
            res = _trace(c, good.q, good.F, good.d, mid, ddy)
            if res is not None and _classify(c, res[0], res[1])[0] == "min":
                good = _State(res[0], res[1], mid)
            else:
                bad = mid
        return good

    def step_to(d: float, ddy: float, index: int) -> None:
        nonlocal st, mode1, cur_dy, seg
        while True:
            if abs(d - st.d) <= 1e-15 and abs(ddy - cur_dy) <= 1e-15:
                return
            h_full = d - st.d
            hy = ddy - cur_dy
            frac = 1.0
            if abs(h_full) > hmax or abs(hy) > hmax:
                frac = hmax / max(abs(h_full), abs(hy))
            while True:
                dn = st.d + frac * h_full
                dyn = cur_dy + frac * hy
                tgt = _target(c, dn, dyn)
                if is_straight(st):
                    # a straight chain cannot shorten: it leaves along its lowest mode, on
                    # the + side unless that side gives no stable state
                    if mode1 is None:
                        mode1 = buckling_modes(c, count=1).modes[0]
                    new, side = None, 1.0
                    for sg in (1.0, -1.0):
                        qg, Fg = _straight_seed(c, mode1, sg, dn)
                        qn, Fn, ok = _kkt_newton(c, tgt, qg, Fg)
                        cand = (qn, Fn) if ok and _classify(c, qn, Fn)[0] == "min" else None
                        if cand is None and dn > 0:
                            cand = _constrained_min(c, tgt, qg)
                        if cand is not None:
                            new, side = _State(cand[0], cand[1], dn), sg
                            break
                    if new is None:
                        raise ConvergenceError(f"could not leave the straight shape at dx={dn}")
                    if not is_straight(new):
                        events.append(_bifurcation_event(c, mode1, side, index, new.q))
                        seg += 1
                    st, cur_dy = new, dyn
                    break
                qp, Fp, tmax = _predict(c, st.q, st.F, tgt - _target(c, st.d, cur_dy))
                qn, Fn, ok = _kkt_newton(c, tgt, qp, Fp, maxit=30)
                branch_continues = ok and float(np.max(np.abs(qn - qp))) <= 0.1 + 2.0 * tmax
                if branch_continues and _classify(c, qn, Fn)[0] == "min":
                    st, cur_dy = _State(qn, Fn, dn), dyn
                    break
                if abs(frac * h_full) > hmin or abs(frac * hy) > hmin:
                    frac *= 0.5
                    continue
                # stability lost within hmin: locate the end of the stable branch, then jump
                if hy == 0.0:
                    st = last_stable(st, dn, dyn)
                dstar = st.d
                dj = min(dstar + hmin, d) if hy == 0.0 else dn
                if dj <= dstar:
                    dj = dstar + hmin
                lb = _equilibrium_label(c, st.q)
                sb = _curve_stiffness(c, st.q, st.F, lb)
                new = jump(st, dj, dyn)
                if new is None:
                    raise ConvergenceError(f"no stable equilibrium found near dx={dj}")
                nodes.append((seg, _node(c, st.d, st.q, st.F)))
                seg += 1
                la = _equilibrium_label(c, new.q)
                events.append(Event(
                    kind=_jump_event_kind(branch_continues), index=index, dx=float(dstar),
                    axial_load=float(-st.F[0]), stiffness_before=sb,
                    stiffness_after=_curve_stiffness(c, new.q, new.F, la),
                    angles_before=st.q, angles_after=new.q, label_before=lb, label_after=la))
                st, cur_dy = new, dyn
                nodes.append((seg, _node(c, st.d, st.q, st.F)))
                break

    for i, d in enumerate(dxs):
        step_to(float(d), float(dy), i)
        nodes.append((seg, _node(c, st.d, st.q, st.F)))
        lab = _equilibrium_label(c, st.q)
        rows.append((st.q.copy(), st.F.copy(), lab, _curve_stiffness(c, st.q, st.F, lab), True))
    return rows, events + _branch_events(c, nodes, dxs, dy, ratio, window)


def _switch_event(c: _Chain, prev: tuple, row: tuple, d0: float, d1: float, dy: float,
                  index: int) -> Optional[Event]:
    """Where the global minimum moves from the branch of ``prev`` (at ``d0``) to that of
    ``row`` (at ``d1``): the zero of ``E_new(d) - E_old(d)``, both branches continued from
    their samples (a new branch that does not exist yet counts as higher, an old one that has
    ended as lower), by bisection to 1e-12 sum L.  None when the samples bracket no switch."""
    sumL = float(np.sum(c.L))

    def old(d: float):
        return _trace(c, prev[0], prev[1], d0, d, dy)

    def new(d: float):
        return _trace(c, row[0], row[1], d1, d, dy)

    def lower_old(d: float) -> bool:
        a = old(d)
        if a is None:
            return False
        b = new(d)
        return b is None or _energy(c, b[0]) > _energy(c, a[0])

    if not lower_old(d0) or lower_old(d1):
        return None
    a, b = d0, d1
    while b - a > 1e-12 * sumL:
        m = 0.5 * (a + b)
        if lower_old(m):
            a = m
        else:
            b = m
    before = old(a)
    after = new(b)
    if after is None:
        after = new(a)
    if before is None or after is None:
        return None
    lb, la = _equilibrium_label(c, before[0]), _equilibrium_label(c, after[0])
    return Event(kind=_jump_event_kind(old(b) is not None), index=index, dx=0.5 * (a + b),
                 axial_load=float(-before[1][0]),
                 stiffness_before=_curve_stiffness(c, before[0], before[1], lb),
                 stiffness_after=_curve_stiffness(c, after[0], after[1], la),
                 angles_before=before[0], angles_after=after[0], label_before=lb, label_after=la)


def _follow_global(c: _Chain, dxs: np.ndarray, dy: float, ratio: float, window: float):
    rows = []
    for d in dxs:
        e = equilibria(c, float(d), dy)[0]
        stiff = float("inf") if e.label == "straight" else float(e.tip_stiffness[0, 0])
        rows.append((np.array(e.angles), np.array([e.fx, e.fy]), e.label, stiff, e.stable))
    events: List[Event] = []
    for i in range(1, len(rows)):
        prev, row = rows[i - 1], rows[i]
        if prev[2] == "straight" and row[2] != "straight":
            if _is_straight_chain(c):
                mode = buckling_modes(c, count=1).modes[0]
                side = -1.0 if row[2].endswith("-") else 1.0
                events.append(_bifurcation_event(c, mode, side, i, row[0]))
            continue
        if prev[2] == "straight":
            continue
        d0, d1 = float(dxs[i - 1]), float(dxs[i])
        reached = _trace(c, prev[0], prev[1], d0, d1, dy)
        if reached is not None and float(np.max(np.abs(reached[0] - row[0]))) < 1e-6:
            continue
        ev = _switch_event(c, prev, row, d0, d1, dy, i)
        if ev is None:
            ev = Event(kind=_jump_event_kind(reached is not None), index=i, dx=d1,
                       axial_load=float(-prev[1][0]), stiffness_before=prev[3],
                       stiffness_after=row[3], angles_before=prev[0], angles_after=row[0],
                       label_before=prev[2], label_after=row[2])
        events.append(ev)
    nodes: List[Tuple[int, _Node]] = []
    seg = 0
    at_event = set(e.index for e in events)
    for i, r in enumerate(rows):
        if i in at_event:
            seg += 1
        if r[4]:
            nodes.append((seg, _node(c, float(dxs[i]), r[0], r[1])))
        else:
            seg += 1
    return rows, events + _branch_events(c, nodes, dxs, dy, ratio, window)


def force_deflection(chain: object, dx_values: object, follow: str = "stable", *,
                     dy: float = 0.0, quasi_ratio: float = 5.0,
                     quasi_window: float = 0.05) -> Curve:
    """Force-deflection curve of a displacement sweep ``dx_values`` at fixed ``dy``.

    Parameters
    ----------
    chain : chain-like
    dx_values : array_like, 1-D, increasing
    follow : {"stable", "global"}
        ``"stable"``: continuation of the current equilibrium from the unloaded shape (KKT
        tangent predictor, Newton corrector); where it stops being stable the state jumps to
        the nearby stable branch (perturbation along the critical eigenvector and constrained
        energy minimisation) and an event is recorded, located on the continuous branch
        (bisection for the end of the stable branch).  A straight chain (``q0[1:] == 0``)
        bifurcates at dx = 0 on the ``+`` side of its lowest mode.  ``"global"``: the
        lowest-energy equilibrium of :func:`equilibria` at each point (n <= 6); a branch switch
        is located where the energies of the two branches cross.
    dy : float
        Transverse tip displacement, constant over the sweep.
    quasi_ratio, quasi_window : float
        The knee criterion (an interior maximum ``dx*`` of the fall rate of the stiffness with
        ``k_t(dx* - W/2) >= quasi_ratio k_t(dx* + W/2) > 0``, ``W = quasi_window sum L``).

    Returns
    -------
    Curve
        Per-point ``dx, dy, fx, fy, axial_load, energy, angles, stiffness`` (``d axial_load /
        d dx`` from the KKT sensitivity; ``inf`` for a straight state), ``stable``, ``labels``
        and ``events`` ("bifurcation", "buckling", "snap", "limit-point", "quasi-buckling"),
        each located between the samples.

    Examples
    --------
    >>> import numpy as np
    >>> c = force_deflection(([1.0, 1.0], [0.0, 1.0]), np.linspace(0.0, 0.5, 11))
    >>> [e.kind for e in c.events], round(c.events[0].axial_load, 6)
    (['bifurcation'], 2.0)
    """
    c = _as_chain(chain)
    if follow not in ("stable", "global"):
        raise ValueError(f"follow must be 'stable' or 'global' (got {follow!r})")
    dxs = _vector("dx_values", dx_values)
    if dxs.size == 0:
        raise ValueError("dx_values must not be empty")
    if not np.all(np.isfinite(dxs)):
        raise ValueError(f"dx_values[{int(np.argmin(np.isfinite(dxs)))}] must be finite")
    if np.any(np.diff(dxs) <= 0):
        raise ValueError(f"dx_values must be increasing (index {int(np.argmax(np.diff(dxs) <= 0)) + 1})")
    if not math.isfinite(dy):
        raise ValueError("dy must be finite")
    if not (math.isfinite(quasi_ratio) and quasi_ratio > 1.0):
        raise ValueError(f"quasi_ratio must be > 1 (got {quasi_ratio})")
    if not (math.isfinite(quasi_window) and quasi_window > 0.0):
        raise ValueError(f"quasi_window must be > 0 (got {quasi_window})")
    if follow == "stable":
        rows, events = _follow_stable(c, dxs, float(dy), float(quasi_ratio), float(quasi_window))
    else:
        rows, events = _follow_global(c, dxs, float(dy), float(quasi_ratio), float(quasi_window))
    m = len(rows)
    angles = np.array([r[0] for r in rows]).reshape(m, c.n)
    F = np.array([r[1] for r in rows]).reshape(m, 2)
    labels = [r[2] for r in rows]
    stiff = np.array([r[3] for r in rows], dtype=float)
    stable = np.array([r[4] for r in rows], dtype=bool)
    p0 = _tip(c.L, c.q0)
    tips = np.array([_tip(c.L, q) for q in angles])
    en = np.array([_energy(c, q) for q in angles])
    events = sorted(events, key=lambda e: (e.index, e.dx))
    return Curve(
        dx=p0[0] - tips[:, 0], dy=tips[:, 1] - p0[1], fx=F[:, 0], fy=F[:, 1],
        axial_load=-F[:, 0], energy=en, angles=angles, stiffness=stiff, stable=stable,
        labels=tuple(labels), events=tuple(events), follow=follow,
    )
