"""Force-deflection curves: the straight chain's bifurcation, the ``stable`` and ``global``
followers (the core's ``equilibrium/curve.rs``).
"""

from __future__ import annotations

import math
from typing import List, Optional, Tuple

import numpy as np

from .._errors import ConvergenceError, InvalidInputError
from .._results import Curve, Event, Mode
from .buckling import buckling_modes
from .chain import _as_chain, _Chain, _vector
from .continuation import _HMAX, _HMIN, _constrained_min, _curve_stiffness, _predict, _State, _trace
from .equilibrium import _solve_equilibria, equilibria
from .events import _branch_events, _jump_event_kind, _Node, _node, _pick_lowest
from .kinematics import _energy, _tip
from .kkt import _classify, _kkt_newton, _target
from .shape import _equilibrium_label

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
        raise InvalidInputError(f"follow must be 'stable' or 'global' (got {follow!r})")
    dxs = _vector("dx_values", dx_values)
    if dxs.size == 0:
        raise InvalidInputError("dx_values must not be empty")
    if not np.all(np.isfinite(dxs)):
        raise InvalidInputError(f"dx_values[{int(np.argmin(np.isfinite(dxs)))}] must be finite")
    if np.any(np.diff(dxs) <= 0):
        raise InvalidInputError(f"dx_values must be increasing (index {int(np.argmax(np.diff(dxs) <= 0)) + 1})")
    if not math.isfinite(dy):
        raise InvalidInputError("dy must be finite")
    if not (math.isfinite(quasi_ratio) and quasi_ratio > 1.0):
        raise InvalidInputError(f"quasi_ratio must be > 1 (got {quasi_ratio})")
    if not (math.isfinite(quasi_window) and quasi_window > 0.0):
        raise InvalidInputError(f"quasi_window must be > 0 (got {quasi_window})")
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
