"""Equilibria under displacement control by the energy method on a grid (sections 2-3), and
equilibria under force control (the core's ``equilibrium/grid.rs`` and ``force.rs``).
"""

from __future__ import annotations

import math
from typing import List, Optional, Tuple

import numpy as np

from .._errors import ConvergenceError, InvalidInputError
from .._results import Equilibrium
from .buckling import buckling_modes
from .chain import _angles, _as_chain, _Chain
from .continuation import _trace_targets
from .kinematics import _energy, _hessian, _jac_parts, _kkt_stiffness, _solve, _tip, _tscale, _two_link_ik
from .kkt import _classify, _kkt_newton, _target, _wrap_near
from .shape import _equilibrium_label

#: grid resolution of :func:`equilibria` by chain size
_DEFAULT_GRID = {3: 361, 4: 121, 5: 41, 6: 21}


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
    out = []
    for sgn in (1.0, -1.0):
        qn1, qn, ok = _two_link_ik(c.L, Q, target, sgn)
        full = np.empty((Q.shape[0], n))
        full[:, : n - 2] = Q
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
        raise InvalidInputError(
            f"the grid search of equilibria serves n <= 6 (got n={n}); "
            "use force_deflection(follow='stable') instead"
        )
    if n == 2:
        starts = [full[0] for full in _ik_last_two(c, np.zeros((1, 0)), target)]
    else:
        g = _DEFAULT_GRID[n] if grid is None else int(grid)
        if g < 3:
            raise InvalidInputError(f"grid must be >= 3 (got {g})")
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
        raise InvalidInputError("dx and dy must be finite")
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
        raise InvalidInputError("fx and fy must be finite")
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
