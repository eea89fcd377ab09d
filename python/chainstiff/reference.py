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
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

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
    return _merge(c, found)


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


@dataclass
class _State:
    q: np.ndarray
    F: np.ndarray
    d: float  # dx of the state

    def copy(self) -> "_State":
        return _State(self.q.copy(), self.F.copy(), self.d)


def _quasi_buckling(dx: np.ndarray, stiff: np.ndarray, stable: np.ndarray, angles: np.ndarray,
                    labels: Sequence[str], axial: np.ndarray, window: float,
                    breaks: Sequence[int]) -> List[Event]:
    """Stable stretches where the stiffness falls by >= 5x within ``window`` of dx."""
    m = dx.shape[0]
    brk = set(int(b) for b in breaks)
    flag = np.zeros(m, dtype=bool)
    flag_ok = np.asarray(stable, dtype=bool) & np.isfinite(stiff)
    for b in brk:
        if 0 <= b < m:
            flag_ok[b] = False
    for i in range(m):
        si = stiff[i]
        if not (stable[i] and np.isfinite(si) and si > 0):
            continue
        j = i + 1
        while j < m and dx[j] - dx[i] <= window + 1e-12:
            if j in brk or not (stable[j] and np.isfinite(stiff[j])):
                break
            if stiff[j] <= si / 5.0:
                flag[i:j + 1] = True
            j += 1
    events: List[Event] = []
    i = 0
    while i < m:
        if not flag[i]:
            i += 1
            continue
        j = i
        while j + 1 < m and flag[j + 1] and (j + 1) not in brk:
            j += 1
        # steepest fall within [i, j]
        if j > i:
            slopes = np.diff(stiff[i:j + 1]) / np.diff(dx[i:j + 1])
            s = i + int(np.argmin(slopes)) + 1
        else:
            s = i
        # before / after: half a window either side of the steepest fall, within the stretch
        lo, hi = i, j
        while lo > 0 and flag_ok[lo - 1] and dx[s] - dx[lo - 1] <= 0.5 * window + 1e-12:
            lo -= 1
        while lo < s and dx[s] - dx[lo] > 0.5 * window + 1e-12:
            lo += 1
        while hi + 1 < m and flag_ok[hi + 1] and dx[hi + 1] - dx[s] <= 0.5 * window + 1e-12:
            hi += 1
        while hi > s and dx[hi] - dx[s] > 0.5 * window + 1e-12:
            hi -= 1
        events.append(Event(
            kind="quasi-buckling", index=int(s), dx=float(dx[s]), axial_load=float(axial[s]),
            stiffness_before=float(stiff[lo]), stiffness_after=float(stiff[hi]),
            angles_before=angles[lo], angles_after=angles[hi],
            label_before=labels[lo], label_after=labels[hi],
        ))
        i = j + 1
    return events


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


def _follow_stable(c: _Chain, dxs: np.ndarray, dy: float):
    n = c.n
    sumL = float(np.sum(c.L))
    hmax = 0.01 * sumL
    hmin = 1e-5 * sumL
    straight0 = bool(np.all(c.q0 == 0.0))
    st = _State(c.q0.copy(), np.zeros(2), 0.0)
    cur_dy = 0.0
    events: List[Event] = []
    rows = []
    mode1 = None

    def is_straight(s: _State) -> bool:
        return straight0 and float(np.max(np.abs(s.q))) <= 1e-12

    def target_of(d: float, ddy: float) -> np.ndarray:
        return _target(c, d, ddy)

    def jump(prev: _State, d: float, ddy: float) -> Optional[_State]:
        tgt = target_of(d, ddy)
        kind, w0, v = _classify(c, prev.q, prev.F)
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

    def step_to(d: float, ddy: float, index: int) -> None:
        nonlocal st, mode1, cur_dy
        while True:
            if abs(d - st.d) <= 1e-15 and abs(ddy - cur_dy) <= 1e-15:
                return
            h_full = d - st.d
            frac = 1.0
            if abs(h_full) > hmax or abs(ddy - cur_dy) > hmax:
                frac = hmax / max(abs(h_full), abs(ddy - cur_dy))
            while True:
                dn = st.d + frac * h_full
                dyn = cur_dy + frac * (ddy - cur_dy)
                tgt = target_of(dn, dyn)
                if is_straight(st):
                    # the straight chain cannot shorten: leave it along the first mode
                    if mode1 is None:
                        mode1 = buckling_modes(c, count=1).modes[0]
                    qm = mode1.angles
                    th = np.cumsum(qm)
                    mu = math.sqrt(2.0 * max(dn, 1e-300) / float(np.dot(c.L, th * th))) if dn > 0 else 0.0
                    qg = mu * qm
                    Fg = np.array([-mode1.load, mu * mode1.transverse_reaction])
                    qn, Fn, ok = _kkt_newton(c, tgt, qg, Fg)
                    new = _State(qn, Fn, dn) if ok else None
                    if new is None or _classify(c, qn, Fn)[0] != "min":
                        res = _constrained_min(c, tgt, qg if dn > 0 else qm * 1e-3)
                        new = _State(res[0], res[1], dn) if res is not None else new
                    if new is None:
                        raise ConvergenceError(f"could not leave the straight shape at dx={dn}")
                    if not is_straight(new):
                        la = _equilibrium_label(c, new.q)
                        events.append(Event(
                            kind="bifurcation", index=index, dx=float(dxs[index]),
                            axial_load=float(mode1.load), stiffness_before=float("inf"),
                            stiffness_after=_curve_stiffness(c, new.q, new.F, la),
                            angles_before=st.q, angles_after=new.q,
                            label_before="straight", label_after=la))
                    st, cur_dy = new, dyn
                    break
                # predictor from the KKT tangent
                H, J = _hessian(c, st.q, st.F)
                dt = tgt - target_of(st.d, cur_dy)
                tang = _solve(_kkt_matrix(H, J), np.concatenate([np.zeros(n), dt]))
                qp = st.q + tang[:n]
                Fp = st.F + tang[n:]
                qn, Fn, ok = _kkt_newton(c, tgt, qp, Fp, maxit=30)
                good = ok and float(np.max(np.abs(qn - qp))) <= 0.1 + 2.0 * float(np.max(np.abs(tang[:n])))
                branch_continues = good
                if good:
                    kind = _classify(c, qn, Fn)[0]
                    good = kind == "min"
                if good:
                    st, cur_dy = _State(qn, Fn, dn), dyn
                    break
                if abs(frac * h_full) > hmin or abs(frac * (ddy - cur_dy)) > hmin:
                    frac *= 0.5
                    continue
                # stability lost (fold or bifurcation) within hmin: jump to the nearby stable state
                lb = _equilibrium_label(c, st.q)
                sb = _curve_stiffness(c, st.q, st.F, lb)
                new = jump(st, dn, dyn)
                if new is None:
                    raise ConvergenceError(f"no stable equilibrium found near dx={dn}")
                la = _equilibrium_label(c, new.q)
                events.append(Event(
                    kind=_jump_event_kind(branch_continues), index=index, dx=float(dn),
                    axial_load=float(-st.F[0]), stiffness_before=sb,
                    stiffness_after=_curve_stiffness(c, new.q, new.F, la),
                    angles_before=st.q, angles_after=new.q, label_before=lb, label_after=la))
                st, cur_dy = new, dyn
                break

    for i, d in enumerate(dxs):
        step_to(float(d), float(dy), i)
        lab = _equilibrium_label(c, st.q)
        rows.append((st.q.copy(), st.F.copy(), lab, _curve_stiffness(c, st.q, st.F, lab), True))
    return rows, events


def _continues(c: _Chain, q: np.ndarray, F: np.ndarray, d0: float, d1: float, dy: float,
               q1: np.ndarray) -> Tuple[bool, bool]:
    """Continuation of ``(q, F)`` from ``d0`` to ``d1``: (whether it reaches the state ``q1``,
    whether the branch exists up to ``d1`` at all)."""
    n = c.n
    sumL = float(np.sum(c.L))
    steps = max(1, int(math.ceil(abs(d1 - d0) / (0.01 * sumL))))
    for s in range(1, steps + 1):
        d = d0 + (d1 - d0) * s / steps
        tgt = _target(c, d, dy)
        H, J = _hessian(c, q, F)
        dt = tgt - _tip(c.L, q)
        tang = _solve(_kkt_matrix(H, J), np.concatenate([np.zeros(n), dt]))
        q, F, ok = _kkt_newton(c, tgt, q + tang[:n], F + tang[n:], maxit=30)
        if not ok:
            return False, False
    return float(np.max(np.abs(q - q1))) < 1e-6, True


def _follow_global(c: _Chain, dxs: np.ndarray, dy: float):
    rows = []
    events: List[Event] = []
    prev = None
    for i, d in enumerate(dxs):
        eqs = equilibria(c, float(d), dy)
        if not eqs:
            raise ConvergenceError(f"no equilibrium found at dx={d}")
        e = eqs[0]
        stiff = float("inf") if e.label == "straight" else float(e.tip_stiffness[0, 0])
        row = (np.array(e.angles), np.array([e.fx, e.fy]), e.label, stiff, e.stable)
        if prev is not None:
            lb, la = prev[2], row[2]
            kind = None
            if lb == "straight" and la != "straight":
                kind = "bifurcation"
            elif lb != "straight":
                reached, exists = _continues(c, prev[0], prev[1], float(dxs[i - 1]), float(d), dy,
                                             row[0])
                if not reached:
                    kind = _jump_event_kind(exists)
            if kind is not None:
                load = float(critical_force(c)) if kind == "bifurcation" else float(-prev[1][0])
                events.append(Event(kind=kind, index=i, dx=float(d), axial_load=load,
                                    stiffness_before=prev[3], stiffness_after=stiff,
                                    angles_before=prev[0], angles_after=row[0],
                                    label_before=lb, label_after=la))
        rows.append(row)
        prev = row
    return rows, events


def force_deflection(chain: object, dx_values: object, follow: str = "stable", *,
                     dy: float = 0.0) -> Curve:
    """Force-deflection curve of a displacement sweep ``dx_values`` at fixed ``dy``.

    Parameters
    ----------
    chain : chain-like
    dx_values : array_like, 1-D, increasing
    follow : {"stable", "global"}
        ``"stable"``: continuation of the current equilibrium from the unloaded shape (KKT
        tangent predictor, Newton corrector); where it stops being stable the state jumps to
        the nearby stable branch (perturbation along the critical eigenvector and constrained
        energy minimisation) and an event is recorded.  ``"global"``: the lowest-energy
        equilibrium of :func:`equilibria` at each point (n <= 6).
    dy : float
        Transverse tip displacement, constant over the sweep.

    Returns
    -------
    Curve
        Per-point ``dx, dy, fx, fy, axial_load, energy, angles, stiffness`` (``d axial_load /
        d dx`` from the KKT sensitivity; ``inf`` for a straight state), ``stable``, ``labels``
        and ``events`` ("bifurcation", "buckling", "snap", "quasi-buckling").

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
    if follow == "stable":
        rows, events = _follow_stable(c, dxs, float(dy))
    else:
        rows, events = _follow_global(c, dxs, float(dy))
    m = len(rows)
    angles = np.array([r[0] for r in rows]).reshape(m, c.n)
    F = np.array([r[1] for r in rows]).reshape(m, 2)
    labels = [r[2] for r in rows]
    stiff = np.array([r[3] for r in rows], dtype=float)
    stable = np.array([r[4] for r in rows], dtype=bool)
    p0 = _tip(c.L, c.q0)
    tips = np.array([_tip(c.L, q) for q in angles])
    en = np.array([_energy(c, q) for q in angles])
    breaks = [e.index for e in events if e.kind != "quasi-buckling"]
    events = list(events) + _quasi_buckling(dxs, stiff, stable, angles, labels, -F[:, 0],
                                            0.05 * float(np.sum(c.L)), breaks)
    events.sort(key=lambda e: (e.index, e.dx))
    return Curve(
        dx=p0[0] - tips[:, 0], dy=tips[:, 1] - p0[1], fx=F[:, 0], fy=F[:, 1],
        axial_load=-F[:, 0], energy=en, angles=angles, stiffness=stiff, stable=stable,
        labels=tuple(labels), events=tuple(events), follow=follow,
    )
