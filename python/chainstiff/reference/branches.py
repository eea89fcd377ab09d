"""Bifurcation diagrams (the core's ``equilibrium/branches``), dense and independent.

The equilibria under displacement control are curves in ``u = (q, F, d)``:
``G(u) = [k (q - q0) - J^T F; tip(q) - tip(q0) + (d, 0)] = 0``, ``G_u = [[H, -J^T, 0], [J, 0, e_x]]``
(``H`` the Lagrangian Hessian in relative angles). They are followed by pseudo-arclength
continuation with dense linear algebra: the tangent is the null vector of ``G_u`` (SVD), the
corrector Newton on ``[G; <t, u - u_pred>_W]`` with the full ``(n + 3) x (n + 3)`` Jacobian, the
stability index the number of negative eigenvalues of ``Z^T H Z`` (``Z`` an orthonormal null
basis of ``J``). Arclength is measured in the metric of the theory page,
``|du|_W^2 = sum_j (L_j / sum L) (dtheta_j / pi)^2 + |dF|^2 / P^2 + dd^2 / D^2``.

Special points are located differently from the core: a fold by Newton on the Moore-Spence
system ``G(u) = 0``, ``M(u) phi = 0``, ``l . phi = 1`` (``M`` the KKT matrix, its derivative by
central differences); a bifurcation point by bisection of the index along the step; a limit
point by bisection of the sign of ``d load / ds``; the window's edges by bisection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, List, Optional, Tuple

import numpy as np

from .._diagram import BifurcationDiagram, Branch, SpecialPoint
from .._errors import ConvergenceError, InvalidInputError
from .._results import Mode
from .buckling import buckling_modes, critical_force
from .chain import _as_chain, _Chain
from .curve import _initial_slope, _straight_seed
from .equilibrium import equilibria
from .kinematics import _energy, _hessian, _jac_parts, _lsq_force, _null_basis, _tip, _tscale
from .kkt import _kkt_newton, _target
from .shape import _equilibrium_label

__all__ = ["branches"]

_SAME = 1e-6  # two states are one when W-closer than this
#: initial relative angles after the first below this (rad) make the chain straight here
_STRAIGHT_TOL = 1e-10


def _treated_straight(c: _Chain) -> bool:
    return bool(np.all(np.abs(c.q0[1:]) <= _STRAIGHT_TOL) and math.cos(float(c.q0[0])) > 0.0)


@dataclass
class _Rec:
    u: np.ndarray
    index: int
    stiffness: float


@dataclass
class _Found:
    kind: str
    pos: int
    null: Optional[np.ndarray]
    dir: np.ndarray


@dataclass
class _Traced:
    pts: List[_Rec]
    found: List[_Found] = field(default_factory=list)
    end: str = "stalled"
    joins: Optional[int] = None


@dataclass
class _Spec:
    kind: str
    u: np.ndarray
    branches: List[int]


class _System:
    """``G``, its Jacobian, the metric, the corrector and the tests of one chain."""

    def __init__(self, c: _Chain, pscale: float, width: float) -> None:
        self.c = c
        self.n = c.n
        self.tip0 = _tip(c.L, c.q0)
        self.sumL = float(np.sum(c.L))
        self.w = c.L / (self.sumL * math.pi ** 2)  # angles in half-turns
        self.wf = 1.0 / pscale ** 2
        self.wd = 1.0 / width ** 2
        n = self.n
        C = np.tril(np.ones((n, n)))  # theta = C q
        self.Wq = C.T @ np.diag(self.w) @ C

    # -- the metric --------------------------------------------------------------------
    def dot(self, a: np.ndarray, b: np.ndarray) -> float:
        n = self.n
        return float(a[:n] @ self.Wq @ b[:n] + self.wf * (a[n] * b[n] + a[n + 1] * b[n + 1])
                     + self.wd * a[n + 2] * b[n + 2])

    def norm(self, a: np.ndarray) -> float:
        return math.sqrt(max(self.dot(a, a), 0.0))

    def row(self, t: np.ndarray) -> np.ndarray:
        """The gradient of ``u -> <t, u>_W``."""
        n = self.n
        return np.concatenate([self.Wq @ t[:n], self.wf * t[n:n + 2], [self.wd * t[n + 2]]])

    def seg_dist(self, p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        ab = b - a
        bb = self.dot(ab, ab)
        s = min(max(self.dot(p - a, ab) / bb, 0.0), 1.0) if bb > 0 else 0.0
        return self.norm(p - a - s * ab)

    # -- the equations -----------------------------------------------------------------
    def split(self, u: np.ndarray) -> Tuple[np.ndarray, np.ndarray, float]:
        n = self.n
        return u[:n], u[n:n + 2], float(u[n + 2])

    def G(self, u: np.ndarray) -> np.ndarray:
        q, F, d = self.split(u)
        J = _jac_parts(self.c.L, q)[0]
        return np.concatenate([self.c.k * (q - self.c.q0) - J.T @ F, _tip(self.c.L, q) - self.tip0 + [d, 0.0]])

    def Gu(self, u: np.ndarray) -> np.ndarray:
        q, F, _ = self.split(u)
        H, J = _hessian(self.c, q, F)
        n = self.n
        A = np.zeros((n + 2, n + 3))
        A[:n, :n] = H
        A[:n, n:n + 2] = -J.T
        A[n:, :n] = J
        A[n, n + 2] = 1.0
        return A

    def converged(self, u: np.ndarray) -> bool:
        g = self.G(u)
        n = self.n
        ts = _tscale(self.c, u[n:n + 2]) + 1e-300
        return bool(np.all(np.isfinite(g)) and np.linalg.norm(g[:n]) <= 1e-12 * ts
                    and np.linalg.norm(g[n:]) <= 1e-12 * self.sumL)

    def correct(self, pred: np.ndarray, t: np.ndarray, maxit: int = 8) -> Optional[np.ndarray]:
        """Newton on ``G(u) = 0``, ``<t, u - pred>_W = 0`` (steps capped at 0.5 rad in theta)."""
        u = pred.copy()
        r = self.row(t)
        for it in range(maxit + 1):
            if self.converged(u):
                return self.polish(u, t, pred)
            if it == maxit or not np.all(np.isfinite(u)):
                return None
            A = np.vstack([self.Gu(u), r])
            rhs = -np.concatenate([self.G(u), [r @ (u - pred)]])
            try:
                du = np.linalg.solve(A, rhs)
            except np.linalg.LinAlgError:
                return None
            big = float(np.max(np.abs(np.cumsum(du[:self.n]))))
            if big > 0.5:
                du *= 0.5 / big
            u = u + du
        return None

    def polish(self, u: np.ndarray, t: Optional[np.ndarray] = None, pred: Optional[np.ndarray] = None) -> np.ndarray:
        """One more Newton step from a converged point, to round-off (what is left of ``G`` is
        amplified by the condition of ``M`` in the stiffness and the tests): on the hyperplane
        ``<t, u - pred>_W = 0`` when given (regular at folds), else at fixed ``d`` and kept only
        when tiny."""
        if t is not None and pred is not None:
            r = self.row(t)
            A = np.vstack([self.Gu(u), r])
            rhs = -np.concatenate([self.G(u), [r @ (u - pred)]])
        else:
            A, rhs = self.Gu(u)[:, :self.n + 2], -self.G(u)
        try:
            step = np.linalg.solve(A, rhs)
        except np.linalg.LinAlgError:
            return u
        if t is None and float(np.max(np.abs(step))) > 1e-8 * (1.0 + float(np.linalg.norm(u[self.n:self.n + 2]))):
            return u
        v = u.copy()
        v[:step.shape[0]] += step
        return v if np.all(np.isfinite(v)) and self.converged(v) else u

    def correct_at_d(self, u: np.ndarray, maxit: int = 40) -> Optional[np.ndarray]:
        n = self.n
        q, F, ok = _kkt_newton(self.c, _target(self.c, u[n + 2], 0.0), u[:n], u[n:n + 2], maxit=maxit)
        return self.polish(np.concatenate([q, F, [u[n + 2]]])) if ok else None

    def tangent(self, u: np.ndarray, prev: Optional[np.ndarray]) -> Optional[np.ndarray]:
        """The unit null vector of ``G_u`` (SVD), oriented along ``prev``."""
        try:
            _, s, vt = np.linalg.svd(self.Gu(u))
        except np.linalg.LinAlgError:
            return None
        t = vt[-1]
        nt = self.norm(t)
        if not (np.isfinite(nt) and nt > 0):
            return None
        t = t / nt
        if prev is not None and self.dot(t, prev) < 0:
            t = -t
        return t

    def index(self, u: np.ndarray) -> int:
        if self.n == 2:
            return 0
        q, F, _ = self.split(u)
        H, J = _hessian(self.c, q, F)
        Z = _null_basis(J, self.sumL)
        if Z.shape[1] == 0:
            return 0
        return int(np.sum(np.linalg.eigvalsh(Z.T @ H @ Z) < 0.0))

    def kkt_null(self, u: np.ndarray) -> np.ndarray:
        """The null direction ``(phi_q, phi_F, 0)`` of ``M = G_u[:, :n+2]`` (smallest singular
        vector)."""
        M = self.Gu(u)[:, :self.n + 2]
        _, _, vt = np.linalg.svd(M)
        return np.concatenate([vt[-1], [0.0]])

    def point(self, q: np.ndarray, F: np.ndarray, d: float) -> np.ndarray:
        return np.concatenate([np.asarray(q, float), np.asarray(F, float), [float(d)]])


def _stiffness(t: np.ndarray, n: int) -> float:
    tp, td = -t[n], t[n + 2]
    if td == 0.0:
        return float(np.sign(tp) * np.inf) if tp != 0 else float("nan")
    return float(tp / td)


def _flip(a: float, b: float) -> bool:
    return (a < 0 < b) or (a > 0 > b)


class _Tracer:
    def __init__(self, sys: _System, dmin: float, dmax: float, pmax: float, resolution: int) -> None:
        self.s = sys
        self.dmin, self.dmax, self.pmax = dmin, dmax, pmax
        self.h0 = 1.0 / resolution
        self.hmin = 1e-6 * self.h0
        self.max_points = 20 * resolution

    def at(self, u0: np.ndarray, t0: np.ndarray, s: float) -> Optional[np.ndarray]:
        return self.s.correct(u0 + s * t0, t0, 12)

    def bisect(self, u0: np.ndarray, t0: np.ndarray, a: float, b: float,
               side: Callable[[np.ndarray], Optional[bool]], tol: float) -> Optional[Tuple[float, np.ndarray]]:
        """Bisection of ``s`` in ``[a, b]`` where ``side(u(a))`` is False and ``side(u(b))`` True."""
        best = None
        for _ in range(80):
            m = 0.5 * (a + b)
            um = self.at(u0, t0, m)
            if um is None:
                return best
            sm = side(um)
            if sm is None:
                return best
            best = (m, um)
            if sm:
                b = m
            else:
                a = m
            if b - a <= tol:
                break
        return best

    def fold(self, u0: np.ndarray, t0: np.ndarray, h: float) -> Optional[np.ndarray]:
        """Bisection of the sign of ``t_d`` to ``1e-3 h``, then Newton on the Moore-Spence system."""
        s0 = np.sign(t0[-1])
        got = self.bisect(u0, t0, 0.0, h, lambda u: _td_side(self.s, u, t0, s0), 1e-3 * h)
        if got is None:
            return None
        return _moore_spence(self.s, got[1])

    def trace(self, start: List[_Rec], t_start: np.ndarray, birth: Optional[int],
              known: List[Tuple[int, np.ndarray]]) -> _Traced:
        s = self.s
        n = s.n
        first = start[0].u.copy()
        pts = list(start)
        found: List[_Found] = []
        u0, idx0, t0 = pts[-1].u.copy(), pts[-1].index, t_start
        h = self.h0
        away = False
        while True:
            if len(pts) >= self.max_points:
                return _Traced(pts, found, "max-points")
            pred = u0 + h * t0
            u1 = s.correct(pred, t0, 8)
            if u1 is None:
                if h > self.hmin:
                    h *= 0.5
                    continue
                return _Traced(pts, found, "stalled")
            chord = (u1 - u0) / max(s.norm(u1 - u0), 1e-300)
            t1 = s.tangent(u1, t0)
            t1 = chord if t1 is None else t1
            idx1 = s.index(u1)
            small = h <= 4 * self.hmin
            bad = (s.norm(u1 - pred) > 0.3 * h or s.dot(t1, t0) < 0.95
                   or float(np.max(np.abs(np.cumsum(u1[:n] - u0[:n])))) > 0.3 or abs(idx1 - idx0) > 1)
            if bad and not small:
                h *= 0.5
                continue
            hs = h
            exit_ = None
            edges = [("dx-max", lambda u: u[-1] - self.dmax), ("dx-min", lambda u: self.dmin - u[-1]),
                     ("load-max", lambda u: abs(u[n]) - self.pmax)]
            crossed = [(name, f) for name, f in edges if f(u1) > 0]
            if crossed:
                best = None
                for name, f in crossed:
                    def outside(u: np.ndarray, f: Callable[[np.ndarray], float] = f) -> Optional[bool]:
                        return bool(f(u) > 0)

                    got = self.bisect(u0, t0, 0.0, h, outside, 1e-14 * h)
                    if got is not None and (best is None or got[0] < best[0]):
                        best = (got[0], got[1], name)
                if best is None:
                    return _Traced(pts, found, "stalled")
                hs, u1, exit_ = best
                if exit_ in ("dx-max", "dx-min"):
                    v = u1.copy()
                    v[-1] = self.dmax if exit_ == "dx-max" else self.dmin
                    snapped = s.correct_at_d(v)
                    u1 = u1 if snapped is None else snapped
                t1 = s.tangent(u1, t0)
                t1 = chord if t1 is None else t1
                idx1 = s.index(u1)
            # special points on the step
            events: List[Tuple[float, str, np.ndarray, Optional[np.ndarray]]] = []
            if _flip(t0[-1], t1[-1]):
                uf = self.fold(u0, t0, hs)
                if uf is not None:
                    events.append((s.dot(uf - u0, t0), "fold", uf, None))
            elif idx1 != idx0:
                def changed(u: np.ndarray, i0: int = idx0) -> Optional[bool]:
                    return s.index(u) != i0

                got = self.bisect(u0, t0, 0.0, hs, changed, 1e-13 * hs)
                if got is not None:
                    events.append((got[0], "bifurcation", got[1], s.kkt_null(got[1])))
            if _flip(-t0[n], -t1[n]):
                sg = np.sign(-t0[n])

                def lp_side(u: np.ndarray, t_ref: np.ndarray = t0, sg: float = sg) -> Optional[bool]:
                    t = s.tangent(u, t_ref)
                    return None if t is None else bool(np.sign(-t[n]) != sg)

                got = self.bisect(u0, t0, 0.0, hs, lp_side, 1e-13 * hs)
                if got is not None:
                    events.append((got[0], "limit-point", got[1], None))
            events.sort(key=lambda e: e[0])
            joined = None
            k0, k1 = _stiffness(t0, n), _stiffness(t1, n)
            for sv, kind, ue, null in events:
                if kind == "bifurcation":
                    hit = [(i, p) for i, p in known if i != birth and s.norm(p - ue) <= _SAME]
                    if hit:
                        joined = hit[0]
                        break
                k = {"limit-point": 0.0, "fold": float(np.sign(k0) * np.inf)}.get(kind, k0 + (k1 - k0) * sv / hs)
                pts.append(_Rec(ue, min(idx0, idx1), k))
                found.append(_Found(kind, len(pts) - 1, null, chord))
            if joined is None:
                seg = s.norm(u1 - u0)
                for i, p in known:
                    if (i == birth and not away) or s.seg_dist(p, u0, u1) > 0.02 * seg + 1e-9:
                        continue
                    joined = (i, p)
                    break
            if joined is not None:
                pts.append(_Rec(joined[1].copy(), min(idx0, idx1), k0))
                return _Traced(pts, found, "joins", joined[0])
            if away and s.seg_dist(first, u0, u1) <= 0.02 * s.norm(u1 - u0) + 1e-9:
                pts.append(_Rec(first.copy(), pts[0].index, pts[0].stiffness))
                return _Traced(pts, found, "closed")
            pts.append(_Rec(u1, idx1, _stiffness(t1, n)))
            if exit_ is not None:
                return _Traced(pts, found, exit_)
            if not away and s.norm(u1 - first) > 3 * self.h0:
                away = True
            u0, t0, idx0 = u1, t1, idx1
            if not bad:
                h = min(1.5 * h, self.h0)


def _td_side(s: _System, u: np.ndarray, t0: np.ndarray, s0: float) -> Optional[bool]:
    t = s.tangent(u, t0)
    return None if t is None else bool(np.sign(t[-1]) != s0)


def _moore_spence(s: _System, u: np.ndarray) -> Optional[np.ndarray]:
    """A fold: Newton on ``G(u) = 0``, ``M(u) phi = 0``, ``l . phi = 1`` from ``u``."""
    n = s.n
    m = n + 2
    phi = s.kkt_null(u)[:m]
    l_vec = phi / float(phi @ phi)

    def Mphi(uu: np.ndarray, ph: np.ndarray) -> np.ndarray:
        return s.Gu(uu)[:, :m] @ ph

    x_u, x_p = u.copy(), phi.copy()
    for _ in range(30):
        F = np.concatenate([s.G(x_u), Mphi(x_u, x_p), [l_vec @ x_p - 1.0]])
        if s.converged(x_u) and np.linalg.norm(F[m:2 * m]) <= 1e-12 * (_tscale(s.c, x_u[n:n + 2]) + 1e-300):
            return x_u
        A = np.zeros((2 * m + 1, n + 3 + m))
        A[:m, :n + 3] = s.Gu(x_u)
        for i in range(n + 2):  # d does not enter M
            e = np.zeros(n + 3)
            eps = 1e-6 * (1.0 if i < n else 1.0 + float(np.linalg.norm(x_u[n:n + 2])))
            e[i] = eps
            A[m:2 * m, i] = (Mphi(x_u + e, x_p) - Mphi(x_u - e, x_p)) / (2 * eps)
        A[m:2 * m, n + 3:] = s.Gu(x_u)[:, :m]
        A[2 * m, n + 3:] = l_vec
        try:
            dx = np.linalg.lstsq(A, -F, rcond=None)[0]
        except np.linalg.LinAlgError:
            return None
        x_u = x_u + dx[:n + 3]
        x_p = x_p + dx[n + 3:]
        if not np.all(np.isfinite(x_u)):
            return None
    return x_u if s.converged(x_u) else None


class _Builder:
    def __init__(self, c: _Chain, dx_min: float, dx_max: float, count: Optional[int], resolution: int,
                 load_max: Optional[float]) -> None:
        n = c.n
        self.c = c
        self.straight = _treated_straight(c)
        self.count = (count if count is not None else min(n - 1, 5)) if self.straight else 0
        if self.straight:
            a = buckling_modes(c, "dense", count=self.count)
            scale = a.modes[-1].load * math.cos(float(c.q0[0])) if a.modes else 0.0
        else:
            scale = critical_force(c, "dense")
        if not (math.isfinite(scale) and scale > 0):
            scale = max(float(np.max(c.k)) * n / float(np.sum(c.L)), 1e-300)
        self.pmax = float(load_max) if load_max is not None else 10.0 * scale
        self.sys = _System(c, scale, dx_max - dx_min)
        self.tr = _Tracer(self.sys, dx_min, dx_max, self.pmax, resolution)
        self.dmin, self.dmax = dx_min, dx_max
        self.passive = [i for i in range(n) if c.k[i] == 0.0]
        self.raws: List[_Traced] = []
        self.specs: List[_Spec] = []
        self.queue: List[Tuple[int, np.ndarray, np.ndarray]] = []

    # -- bookkeeping ---------------------------------------------------------------------
    def known(self) -> List[Tuple[int, np.ndarray]]:
        return [(i, sp.u) for i, sp in enumerate(self.specs) if sp.kind == "bifurcation"]

    def add(self, tr: _Traced, birth: Optional[int]) -> int:
        bid = len(self.raws)
        for f in tr.found:
            u = tr.pts[f.pos].u
            if f.kind == "bifurcation":
                hit = [sp for sp in self.specs if sp.kind == "bifurcation" and self.sys.norm(sp.u - u) <= _SAME]
                if hit:
                    hit[0].branches.append(bid)
                    continue
                self.specs.append(_Spec(f.kind, u.copy(), [bid]))
                if f.null is not None:
                    self.queue.append((len(self.specs) - 1, f.dir, f.null))
            else:
                self.specs.append(_Spec(f.kind, u.copy(), [bid]))
        if tr.joins is not None:
            self.specs[tr.joins].branches.append(bid)
        if birth is not None:
            self.specs[birth].branches.append(bid)
        self.raws.append(tr)
        return bid

    def drain(self) -> None:
        while self.queue:
            sp, direction, null = self.queue.pop(0)
            self.switch(sp, direction, null)

    def aligned(self, u: np.ndarray, r: np.ndarray) -> np.ndarray:
        """``u`` with each passive joint's angle moved by whole turns nearest to ``r``'s."""
        out = u.copy()
        for i in self.passive:
            m = round((r[i] - out[i]) / (2 * math.pi))
            out[i] += 2 * math.pi * m
        return out

    def covered(self, u: np.ndarray) -> bool:
        s = self.sys
        for tr in self.raws:
            for p in tr.pts:
                if s.norm(p.u - self.aligned(u, p.u)) <= _SAME:
                    return True
            for a, b in zip(tr.pts[:-1], tr.pts[1:]):
                ua, ub = a.u, b.u
                if not (min(ua[-1], ub[-1]) <= u[-1] <= max(ua[-1], ub[-1])):
                    continue
                v = self.aligned(u, ua)
                if s.seg_dist(v, ua, ub) > 0.25 * s.norm(ub - ua) + 1e-7:
                    continue
                t = (v[-1] - ua[-1]) / (ub[-1] - ua[-1]) if ub[-1] != ua[-1] else 0.0
                lin = ua + t * (ub - ua)
                lin[-1] = v[-1]
                got = s.correct_at_d(lin, 30)
                if got is not None and s.norm(got - v) <= _SAME:
                    return True
        return False

    # -- straight chains ------------------------------------------------------------------
    def straight_chain(self) -> None:
        c, s = self.c, self.sys
        n = c.n
        modes = buckling_modes(c, "dense", count=min(self.count + 1, n - 1)).modes
        alpha = float(c.q0[0])
        e = np.array([math.cos(alpha), math.sin(alpha)])
        loads = [m.load for m in modes]
        traced = [i for i in range(min(self.count, len(modes))) if loads[i] * e[0] <= self.pmax]
        if traced:
            i = traced[-1]
            top = loads[i] + 0.5 * (loads[i + 1] - loads[i]) if i + 1 < len(loads) else 1.1 * loads[i]
        else:
            top = self.pmax / max(e[0], 1e-300)
        top = min(top, self.pmax / max(e[0], 1e-300))

        def state(p: float) -> np.ndarray:
            return s.point(c.q0, -p * e + 0.0, 0.0)

        pts = [_Rec(state(0.0), 0, float("inf"))]
        pts += [_Rec(state(loads[i]), i, float("inf")) for i in traced]
        pts.append(_Rec(state(top), sum(p < top for p in loads), float("inf")))
        self.raws.append(_Traced(pts, [], "last-mode"))
        bps = []
        for i in traced:
            bps.append(len(self.specs))
            self.specs.append(_Spec("bifurcation", state(loads[i]), [0]))
        for k, i in enumerate(traced):
            for side in (1.0, -1.0):
                self.mode_branch(modes[i], bps[k], side)
            self.drain()

    def mode_branch(self, mode: Mode, sp: int, side: float) -> None:
        c, s = self.c, self.sys
        n = c.n
        alpha = float(c.q0[0])
        thw = np.cumsum(mode.angles)
        rms = s.norm(np.concatenate([mode.angles, [0.0, 0.0, 0.0]]))
        S = float(np.dot(c.L, thw * thw))
        bp = self.specs[sp].u
        a = 0.5 * self.tr.h0 / max(rms, 1e-300)
        u1 = None
        for _ in range(6):
            d0 = a * a * S / (2.0 * math.cos(alpha))
            q, F = _straight_seed(c, mode, side, d0)
            q1, F1, ok = _kkt_newton(c, _target(c, d0, 0.0), q, F)
            if ok and np.max(np.abs(np.cumsum(q1 - c.q0) - side * a * thw)) <= 0.25 * a * np.max(np.abs(thw)):
                u1 = s.point(q1, F1, d0)
                break
            a *= 0.25
        if u1 is None:
            raise ConvergenceError(f"the branch of the buckling mode at load {mode.load} could not leave the "
                                   "straight shape")
        t = s.tangent(u1, u1 - bp)
        if t is None:
            t = (u1 - bp) / s.norm(u1 - bp)
        idx = s.index(u1)
        start = [_Rec(bp.copy(), idx, _initial_slope(c, mode, side)), _Rec(u1, idx, _stiffness(t, n))]
        self.add(self.tr.trace(start, t, sp, self.known()), sp)

    # -- bent chains ----------------------------------------------------------------------
    def bent_chain(self) -> None:
        c, s = self.c, self.sys
        unloaded = s.point(c.q0, np.zeros(2), 0.0)
        seeds = [unloaded]
        if c.n <= 6:
            seeds += self.grid(self.dmin)
        else:
            m = self.mirrored(unloaded)
            if m is not None:
                seeds.append(m)
            seeds += self.mode_seeds()
        for u in seeds:
            if u[-1] < self.dmin or u[-1] > self.dmax:
                carried = self.carry(u)
                if carried is None:
                    continue
                u = carried
            if not self.covered(u):
                self.seed(u)
                self.drain()

    def mode_seeds(self) -> List[np.ndarray]:
        """Newton at the window's middle from ``q0 +- a w`` for the three lowest modes of the
        straightened chain (the branches of a nearly straight chain's imperfect bifurcations)."""
        c, s = self.c, self.sys
        d = 0.5 * (self.dmin + self.dmax)
        if d <= 0:
            return []
        out = []
        for mode in buckling_modes(c, "dense", count=min(c.n - 1, 3)).modes:
            for side in (1.0, -1.0):
                q, F = _straight_seed(c, mode, side, d)
                q1, F1, ok = _kkt_newton(c, _target(c, d, 0.0), q, F, maxit=40)
                if ok and abs(F1[0]) <= self.pmax:
                    out.append(s.polish(s.point(q1, F1, d)))
        return out

    def mirrored(self, unloaded: np.ndarray) -> Optional[np.ndarray]:
        """The unloaded shape mirrored across its chord: Newton from it (least-squares force), or
        where that fails, as the unloaded equilibrium of the chain with the mirror's rest angles
        ``q_m``, the rest angles moved to ``q0`` in steps (``q_m + tau (q0 - q_m)``, the tip held at
        ``tip(q0)``, Newton from a secant predictor)."""
        s, c = self.sys, self.c
        phi = math.atan2(s.tip0[1], s.tip0[0])
        qm = np.diff(np.concatenate([[0.0], 2 * phi - np.cumsum(c.q0)]))
        direct = s.correct_at_d(s.point(qm, _lsq_force(c, qm), 0.0), 60)
        if direct is not None and s.norm(direct - unloaded) > _SAME and abs(direct[c.n]) <= self.pmax:
            return direct
        q, F = qm.copy(), np.zeros(2)
        tau, step, prev = 0.0, 0.05, None
        while tau < 1.0:
            nxt = min(tau + step, 1.0)
            ct = _Chain(c.L, c.k, qm + nxt * (c.q0 - qm))
            if prev is not None and tau > prev[2]:
                r = (nxt - tau) / (tau - prev[2])
                gq, gF = q + r * (q - prev[0]), F + r * (F - prev[1])
            else:
                gq, gF = q, F
            q1, F1, ok = _kkt_newton(ct, s.tip0, gq, gF, maxit=30)
            if ok and float(np.max(np.abs(np.cumsum(q1 - q)))) <= 0.3:
                prev = (q, F, tau)
                q, F, tau = q1, F1, nxt
                step = min(1.5 * step, 0.1)
            elif step > 1e-4:
                step *= 0.5
            else:
                return None
        m = s.correct_at_d(s.point(q, F, 0.0), 30)
        if m is None or s.norm(m - unloaded) <= _SAME or abs(m[c.n]) > self.pmax:
            return None
        return m

    def carry(self, u: np.ndarray) -> Optional[np.ndarray]:
        t = self.sys.tangent(u, None)
        if t is None:
            return None
        below = u[-1] < self.dmin
        if below != (t[-1] > 0):
            t = -t
        tr = _Tracer(self.sys, -np.inf if below else self.dmax, self.dmin if below else np.inf, self.pmax,
                     int(round(1.0 / self.tr.h0)))
        out = tr.trace([_Rec(u, self.sys.index(u), float("nan"))], t, None, [])
        return out.pts[-1].u if out.end == ("dx-max" if below else "dx-min") else None

    def grid(self, d: float) -> List[np.ndarray]:
        try:
            eqs = equilibria(self.c, d)
        except (ConvergenceError, InvalidInputError, ValueError):
            return []
        return [self.sys.point(e.angles, np.array([e.fx, e.fy]), d) for e in eqs if abs(e.fx) <= self.pmax]

    def seed(self, u: np.ndarray) -> None:
        s = self.sys
        t = s.tangent(u, None)
        if t is None:
            return
        if t[-1] < 0:
            t = -t
        rec = _Rec(u.copy(), s.index(u), _stiffness(t, s.n))
        on_min, on_max = u[-1] <= self.dmin, u[-1] >= self.dmax
        back = None if on_min else self.tr.trace([rec], -t, None, self.known())
        if back is not None and (back.end == "closed" or on_max):
            self.add(back, None)
            return
        fwd = self.tr.trace([rec], t, None, self.known())
        if back is not None:
            nb = len(back.pts)
            pts = back.pts[::-1] + fwd.pts[1:]
            found = [_Found(f.kind, nb - 1 - f.pos, f.null, f.dir) for f in back.found]
            found += [_Found(f.kind, f.pos + nb - 1, f.null, f.dir) for f in fwd.found]
            fwd = _Traced(pts, found, fwd.end, fwd.joins if fwd.joins is not None else back.joins)
        self.add(fwd, None)

    # -- switching ------------------------------------------------------------------------
    def switch(self, sp: int, direction: np.ndarray, null: np.ndarray) -> None:
        s = self.sys
        us = self.specs[sp].u
        phi = null - s.dot(null, direction) * direction
        nphi = s.norm(phi)
        if not (np.isfinite(nphi) and nphi > 1e-8):
            return
        phi = phi / nphi
        for side in (1.0, -1.0):
            eps = 0.5 * self.tr.h0
            u1 = None
            for _ in range(6):
                got = s.correct(us + side * eps * phi, phi, 12)
                if got is not None and 0.3 * eps <= s.norm(got - us) <= 3 * eps:
                    u1 = got
                    break
                eps *= 0.5
            if u1 is None or self.covered(u1):
                continue
            t = s.tangent(u1, u1 - us)
            if t is None:
                continue
            idx = s.index(u1)
            tr = self.tr.trace([_Rec(us.copy(), idx, float("nan")), _Rec(u1, idx, _stiffness(t, s.n))], t, sp,
                               self.known())
            bid = self.add(tr, sp)
            _extrapolate_first(s, self.raws[bid])

    # -- the whole diagram ----------------------------------------------------------------
    def run(self) -> BifurcationDiagram:
        n = self.c.n
        if self.straight:
            self.straight_chain()
        else:
            self.bent_chain()
        self.drain()
        if n <= 6 and (not self.straight or self.count == n - 1):
            for k in range(1, 5):
                d = self.dmin + (self.dmax - self.dmin) * k / 4.0
                for u in self.grid(d):
                    if not self.covered(u):
                        self.seed(u)
                        self.drain()
        return self.assemble()

    def assemble(self) -> BifurcationDiagram:
        c, n = self.c, self.c.n
        out = []
        for tr in self.raws:
            U = np.array([p.u for p in tr.pts]) if tr.pts else np.zeros((0, n + 3))
            labels = tuple(_equilibrium_label(c, u[:n]) for u in U)
            index = np.array([p.index for p in tr.pts], dtype=np.int64)
            out.append(Branch(
                dx=U[:, n + 2], fx=U[:, n], fy=U[:, n + 1], axial_load=-U[:, n] + 0.0,
                energy=np.array([_energy(c, u[:n]) for u in U]), angles=U[:, :n],
                stiffness=np.array([p.stiffness for p in tr.pts]), index=index, stable=index == 0,
                label=_main_label(labels), labels=labels, end=tr.end))
        pts = []
        for sp in self.specs:
            u = sp.u
            pts.append(SpecialPoint(kind=sp.kind, dx=float(u[n + 2]), load=float(-u[n]) + 0.0, fx=float(u[n]),
                                    fy=float(u[n + 1]), angles=u[:n].copy(), energy=_energy(c, u[:n]),
                                    branches=tuple(sorted(set(sp.branches)))))
        pts.sort(key=lambda p: (p.dx, p.load))
        return BifurcationDiagram(branches=tuple(out), points=tuple(pts), dx_min=self.dmin, dx_max=self.dmax,
                                  load_max=self.pmax)


def _extrapolate_first(s: _System, tr: _Traced) -> None:
    """The stiffness at a bifurcation point where a branch is born: cubic extrapolation in
    ``dx - dx*`` from the next four points (NaN when they do not give one)."""
    d0 = tr.pts[0].u[-1]
    xs = [(p.u[-1] - d0, p.stiffness) for p in tr.pts[1:5]]
    ds = [x for x, _ in xs]
    if len(xs) < 4 or 0.0 in ds or len(set(ds)) < 4 or not all(math.isfinite(k) for _, k in xs):
        tr.pts[0].stiffness = float("nan")
        return
    tr.pts[0].stiffness = float(np.polyval(np.polyfit(ds, [k for _, k in xs], 3), 0.0))


def _main_label(labels: Tuple[str, ...]) -> str:
    counts: dict = {}
    for lb in labels:
        if lb != "straight":
            counts[lb] = counts.get(lb, 0) + 1
    return max(counts, key=lambda k: counts[k]) if counts else "straight"


def branches(chain: object, dx_max: float, count: Optional[int] = None, *, dx_min: float = 0.0,
             resolution: int = 200, load_max: Optional[float] = None) -> BifurcationDiagram:
    """Dense twin of :func:`chainstiff.branches` (same arguments, rules and result classes).

    Examples
    --------
    >>> d = branches(([1.0] * 3, [0.0, 1.0, 1.0]), 0.2)
    >>> [(p.kind, round(p.load, 6)) for p in d.points]
    [('bifurcation', 1.0), ('bifurcation', 3.0)]
    """
    c = _as_chain(chain)
    n = c.n
    for name, v in (("dx_max", dx_max), ("dx_min", dx_min)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
            raise InvalidInputError(f"{name} must be a finite real number, got {v!r}")
    dx_max, dx_min = float(dx_max), float(dx_min)
    if dx_max <= dx_min:
        raise InvalidInputError(f"dx_max must be greater than dx_min={dx_min}, got {dx_max}")
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) or not 10 <= resolution <= 100000:
        raise InvalidInputError(f"resolution must be between 10 and 100000, got {resolution!r}")
    if load_max is not None and not (math.isfinite(load_max) and load_max > 0):
        raise InvalidInputError(f"load_max must be finite and > 0, got {load_max!r}")
    if int(np.sum(c.k == 0.0)) >= 2:
        raise InvalidInputError("chain is a mechanism (two or more passive joints): it has no bifurcation diagram")
    if _treated_straight(c):
        if dx_min != 0.0:
            raise InvalidInputError(f"dx_min must be 0 for a straight chain, got {dx_min}")
        if count is not None and not (1 <= count <= n - 1):
            raise InvalidInputError(f"count must be between 1 and n - 1 = {n - 1}, got {count}")
    elif count is not None:
        raise InvalidInputError("count applies to straight chains: pass count=None for a bent chain")
    sumL = float(np.sum(c.L))
    for name, d in (("dx_min", dx_min), ("dx_max", dx_max)):
        r = float(np.linalg.norm(_target(c, d, 0.0)))
        if r > sumL * (1 + 1e-12) or r < max(0.0, 2 * float(np.max(c.L)) - sumL) * (1 - 1e-12):
            raise InvalidInputError(f"{name} must keep the tip within reach, got {d}")
    return _Builder(c, dx_min, dx_max, count, int(resolution), load_max).run()
