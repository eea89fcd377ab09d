"""Events on the continuous stable branch: bifurcation, buckling, snap, quasi-buckling and
limit points located between curve points (the core's ``equilibrium/events.rs``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import List, Optional, Tuple

import numpy as np

from .._results import Event
from .chain import _Chain
from .continuation import _RATE_H, _curve_stiffness, _trace
from .kinematics import _energy
from .kkt import _classify
from .shape import _equilibrium_label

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
