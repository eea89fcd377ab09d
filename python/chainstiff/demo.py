"""``chainstiff demo``: reproduce the paper's headline numbers and figures.

Prints each computed number beside the value the paper reports (Tables 2 and 3, the closed
forms of sections 2 and 4.1) and the events found on the curves of Figs. 2-3, 5, 7-8, 11-14
and 16, draws the full bifurcation diagrams (every branch, stable and unstable, with its
special points) of Figs. 5 and 16, and writes each figure as a PNG into an output folder.
"""

from __future__ import annotations

import functools
import math
import os
import time
from typing import Any, Callable, List, Optional, Tuple

import numpy as np

import chainstiff as cs

# Paper values (Zhao, Klimchik, Pashkevich, Chablat), uniform 4-link chain L = k = 1.
TABLE2_EIGENVALUES = [-1.0822, -0.4337, -0.2841, 0.0, 0.0]
TABLE2_VECTORS = [
    [0.5185, -0.0902, -0.6156, -0.5721, -0.1296],
    [0.3863, -0.6009, -0.2026, 0.6628, -0.0966],
    [0.2062, -0.5713, 0.6623, -0.4356, -0.0516],
]
# (signs of case #2 q1 > 0, label, stability, energy factor, axial force), lowest first.
TABLE3 = [
    ("+---", "U", "stable", 0.9240, 0.9240),
    ("+--+", "ZU", "unstable", 2.3057, 2.3057),
    ("+-+-", "Z", "unstable", 3.5203, 3.5199),
]
TABLE1_U = [-0.3179, 0.0558, 0.3804, 0.3524]
TABLE1_Z = [-0.2417, 0.6821, -0.7958, 0.5170]


def three_link_initial(alpha1: float, alpha2: float) -> List[float]:
    """``q0 = (phi, alpha1, alpha2)`` with ``phi`` putting the tip of the 3-link chain on the x
    axis (paper eq. 4 with ``y0 = 0``, ``x0 > 0``)."""
    s = 1 + np.exp(1j * alpha1) + np.exp(1j * (alpha1 + alpha2))
    return [float(-np.angle(s)), alpha1, alpha2]


def _row(name: str, ours: float, paper: Optional[float], fmt: str = ".4f") -> str:
    if paper is None:
        return f"  {name:<44} {ours:>12{fmt}}"
    ok = abs(ours - paper) <= 5e-4 * max(1.0, abs(paper)) + 1e-4
    return f"  {name:<44} {ours:>12{fmt}}   paper {paper:>9{fmt}}   {'ok' if ok else 'DIFFERS'}"


class _Figures:
    def __init__(self, out: str, enabled: bool) -> None:
        self.out = out
        self.enabled = enabled
        self.written: List[str] = []
        self.plot: Any = None
        if enabled:
            try:
                from . import plot

                self.plot = plot
                os.makedirs(out, exist_ok=True)
            except ImportError as e:
                print(f"(figures skipped: {e})")
                self.enabled = False

    def save(self, name: str, draw: Callable[[Any], Any]) -> None:
        if not self.enabled:
            return
        fig = draw(self.plot)
        path = os.path.join(self.out, name)
        fig.savefig(path, dpi=110)
        import matplotlib.pyplot as plt

        plt.close(fig)
        self.written.append(path)


def _multi(plot: Any, curves: List[Tuple[Any, str]], title: str, y: str = "axial_load") -> Any:
    fig, ax = plot.curve(curves[0][0], label=curves[0][1], y=y)
    for c, lab in curves[1:]:
        plot.curve(c, ax=ax, label=lab, y=y)
    ax.set_title(title)
    ax.legend(fontsize=8)
    return fig


def _later_shape(c: Any, e: Any) -> str:
    """Where the branch taken at event ``e`` changes its shape letters (e.g. Z -> U), if it does."""
    letters = e.label_after.rstrip("+-")
    for i in range(e.index, len(c)):
        if c.labels[i].rstrip("+-") != letters:
            return f", shape {c.labels[i]} from dx={c.dx[i]:.4f}"
    return ""


def _events(c: Any) -> str:
    if not c.events:
        return "no event"
    return "; ".join(
        f"{e.kind} at dx={e.dx:.4f}, load {e.axial_load:.4f}, stiffness {e.stiffness_before:.3g} -> "
        f"{e.stiffness_after:.3g}" + (f" ({e.label_before} -> {e.label_after}" if e.label_before else "")
        + ((_later_shape(c, e) if e.kind in ("buckling", "snap") else "") + ")" if e.label_before else "")
        for e in c.events
    )


def _energy_fig(plot: Any, ch: Any, eqs: Any, dx: float) -> Any:
    return plot.energy_map(ch, dx, equilibria=eqs)[0]


def _fx_fy(plot: Any, c: Any, title: str) -> Any:
    """The paper's Figs. 12 and 14: axial load and transverse force against the deflection."""
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
    plot.curve(c, ax=a1, label="axial load -fx")
    plot.curve(c, ax=a2, y="fy", label="fy")
    fig.suptitle(title)
    return fig


def _branch_summary(d: Any) -> str:
    return "; ".join(
        f"{b.label} {'stable' if b.stable.all() else 'unstable' if not b.stable.any() else 'stable/unstable'}"
        for b in d.branches)


def _diagrams(plot: Any, diagrams: List[Tuple[Any, str]], title: str) -> Any:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(diagrams), figsize=(6.2 * len(diagrams), 4.2), layout="constrained",
                             sharey=True)
    for ax, (d, name) in zip(np.atleast_1d(axes), diagrams):
        plot.diagram(d, ax=ax)
        ax.set_title(name, fontsize=10)
    fig.suptitle(title)
    return fig


def _diagram16(plot: Any, d: Any, eqs: Any) -> Any:
    """Fig. 16's diagram with the six equilibria of the grid at dx = 0.5 on its branches."""
    fig, ax = plot.diagram(d)
    ax.plot([e.dx for e in eqs], [e.axial_load for e in eqs], "kx", markersize=8, label="_nolegend_")
    ax.set_title("straight four-link chain (Fig. 16): every branch; x: the grid's equilibria at dx = 0.5",
                 fontsize=9)
    return fig


def run(out: str = "chainstiff-demo", plots: bool = True) -> int:
    """Runs the demo; returns 0 when every number matches the paper."""
    t0 = time.perf_counter()
    figs = _Figures(out, plots)
    mismatches = 0

    def check(name: str, ours: float, paper: Optional[float], fmt: str = ".4f") -> None:
        nonlocal mismatches
        line = _row(name, ours, paper, fmt)
        mismatches += line.endswith("DIFFERS")
        print(line)

    print("chainstiff demo: Zhao, Klimchik, Pashkevich, Chablat - non-linear stiffness of planar")
    print("serial manipulators. Every number is computed now; 'paper' is the value printed there.\n")

    # --- Section 4.2: Table 2 and Table 3 -----------------------------------------------------
    chain4 = cs.Chain.uniform(4)
    a = cs.buckling_modes(chain4, method="paper")
    print("Table 2 - eigenvalues of B^-1 A, uniform 4-link chain (L = k = 1, Algorithm 1)")
    assert a.eigenvalues is not None
    for i, (lam, ref_lam) in enumerate(zip(a.eigenvalues, TABLE2_EIGENVALUES), 1):
        check(f"lambda_{i}", float(lam), ref_lam)
    print("  eigenvectors (q1..q4, -fy as in the paper's eq. 29), up to sign:")
    for m, ref in zip(a.modes, TABLE2_VECTORS):
        v = np.append(m.angles, -m.transverse_reaction)
        v = v * np.sign(v[0]) * np.sign(ref[0])
        err = float(np.max(np.abs(v - np.asarray(ref))))
        ok = err < 2e-4
        mismatches += not ok
        print(f"    ({', '.join(f'{x:+.4f}' for x in v)})   max diff {err:.1e}   {'ok' if ok else 'DIFFERS'}")
    print("\nTable 3 - shapes after buckling (q1 > 0 case), energy factor (eq. 39) and load")
    for m, (signs, label, stab, mu, load) in zip(a.modes, TABLE3):
        ok = m.signs == signs and m.label == label and (m.stable == (stab == "stable"))
        mismatches += not ok
        print(f"  {m.signs} {m.label:<3} {'stable' if m.stable else 'unstable':<9}"
              f"   paper {signs} {label:<3} {stab:<9} {'ok' if ok else 'DIFFERS'}")
        check(f"  energy factor ({m.label})", m.energy_factor, mu)
        check(f"  axial force ({m.label})", m.load, load)
        if m.label == "Z":
            print("    (the paper's 3.5199 is -1/lambda_3 of its rounded -0.2841; exactly 3.5203)")
    check("critical force F_x^0 (eq. 36)", a.critical_force, 0.9240)

    # --- Closed forms ---------------------------------------------------------------------------
    print("\nClosed forms")
    for k, L in [(1.0, 1.0), (2.5, 0.4)]:
        two = cs.Chain([L, L], [0.0, k])
        check(f"two-link F_C = 2k/L (k={k}, L={L})", cs.critical_force(two), 2 * k / L)
        three = cs.Chain([L] * 3, [0.0, k, k])
        m3 = cs.buckling_modes(three)
        check(f"three-link U: k/L (k={k}, L={L})", m3.modes[0].load, k / L)
        check(f"three-link Z: 3k/L (k={k}, L={L})", m3.modes[1].load, 3 * k / L)
    n = 1000
    euler = cs.critical_force(cs.Chain([1.0 / n] * n, [0.0] + [float(n)] * (n - 1)))
    check(f"Euler column, {n} links (pi^2 EI / l^2)", euler, math.pi**2, fmt=".6f")
    figs.save("table3-modes.png", lambda p: p.modes(a, chain4.lengths)[0])

    # --- Section 2: two-link, Figs. 2 and 3 -----------------------------------------------------
    print("\nFigs. 2-3 - two-link chain (L = k = 1), force-deflection by the energy method")
    curves2 = []
    for alpha, fig in [(0.0, "2"), (math.pi / 6, "3")]:
        ch = cs.Chain([1.0, 1.0], [0.0, 1.0], [alpha, -2 * alpha])
        dmax = 2 * (math.cos(alpha) - math.cos(alpha + 1.2))
        c = cs.force_deflection(ch, np.linspace(0.0, dmax, 121))
        # closed form eq. 1 at the last point
        q = float(c.angles[-1][0] - alpha)
        eq1 = 2 * q / math.sin(alpha + q) if abs(alpha + q) > 1e-12 else 2.0
        check(f"Fig. {fig}: alpha={alpha:.4f} load at dx={c.dx[-1]:.3f} vs eq. 1", float(c.axial_load[-1]), eq1)
        print(f"    events: {_events(c)}")
        curves2.append((c, f"alpha = {alpha:.3f}"))
    figs.save("fig02-03-two-link.png", lambda p: _multi(p, curves2, "two-link chain (Figs. 2-3)"))

    # --- Section 2-3: three-link, Figs. 5, 7, 8 -------------------------------------------------
    print("\nFig. 5 - three-link chain, passive base (k = [0, 1, 1], L = 1), straight")
    ch3 = cs.Chain.uniform(3, passive_base=True)
    eqs = cs.equilibria(ch3, 0.05)
    for e in eqs:
        print(f"    {e.label:<8} {e.kind:<7} {'stable' if e.stable else 'unstable':<9} axial load {e.axial_load:.4f}")
    u = [e for e in eqs if e.label.startswith("U")]
    z = [e for e in eqs if e.label.startswith("Z") and not e.label.startswith("ZU")]
    if u:
        check("  U branch load near k/L at dx = 0.05", u[0].axial_load, None)
    if z:
        check("  Z branch load near 3k/L at dx = 0.05", z[0].axial_load, None)
    dx3 = np.linspace(0.0, 1.2, 121)
    c5 = cs.force_deflection(ch3, dx3)
    c5q = cs.force_deflection(cs.Chain([1.0] * 3, [0, 1, 1], three_link_initial(0.02, 0.02)), dx3)
    print(f"    straight: {_events(c5)}")
    print(f"    quasi-straight (eps, eps): {_events(c5q)}")
    figs.save("fig05-three-link-straight.png",
              lambda p: _multi(p, [(c5, "straight"), (c5q, "quasi-straight")], "three-link (Fig. 5)"))

    print("\nFig. 7 - three-link, initial U-configuration (alpha1, alpha2) = (-pi/4, -pi/3)")
    chU = cs.Chain([1.0] * 3, [0, 1, 1], three_link_initial(-math.pi / 4, -math.pi / 3))
    c7 = cs.force_deflection(chU, np.linspace(0.0, 1.0, 101))
    print(f"    stable curve: {_events(c7)} (paper: smooth, no buckling)")
    mismatches += bool(c7.events)
    print("\nFig. 8 - three-link, initial Z-configuration (alpha1, alpha2) = (pi/10, -pi/10)")
    chZ = cs.Chain([1.0] * 3, [0, 1, 1], three_link_initial(math.pi / 10, -math.pi / 10))
    c8 = cs.force_deflection(chZ, np.linspace(0.0, 1.0, 201))
    print(f"    stable curve: {_events(c8)} (paper: buckling, Z jumps to U)")
    mismatches += not any(e.kind in ("buckling", "snap") for e in c8.events)
    figs.save("fig07-three-link-U.png", lambda p: _multi(p, [(c7, "U-configuration")], "Fig. 7"))
    figs.save("fig08-three-link-Z.png", lambda p: _multi(p, [(c8, "Z-configuration")], "Fig. 8"))
    figs.save("fig08-shapes.png", lambda p: p.curve_shapes(chZ, c8)[0])

    # --- Section 3.2: four-link, Figs. 11-14 ----------------------------------------------------
    print("\nFigs. 11-14 - four-link chain (L = k = 1), Table 1 initial shapes, dy = 0")
    dx4 = np.linspace(0.0, 1.2, 241)
    out4 = {}
    for name, q0, figno in [("U", TABLE1_U, "11-12"), ("Z", TABLE1_Z, "13-14")]:
        ch = cs.Chain([1.0] * 4, [1.0] * 4, q0)
        c = cs.force_deflection(ch, dx4)
        eq = cs.equilibria(ch, 0.4)
        kinds = ", ".join(f"{e.label} {e.kind}" for e in eq)
        print(f"  {name}-shape: equilibria at dx = 0.4: {kinds}")
        print(f"    stable curve: {_events(c)}")
        out4[name] = (ch, c, eq)
        fig_energy, fig_curve = figno.split("-")
        figs.save(f"fig{fig_energy}-energy-{name}.png", functools.partial(_energy_fig, ch=ch, eqs=eq, dx=0.4))
        figs.save(f"fig{fig_curve}-curve-{name}.png",
                  functools.partial(_fx_fy, c=c, title=f"initial {name}-shape (Table 1), dy = 0"))
    mismatches += bool(out4["U"][1].events)
    mismatches += not any(e.kind == "quasi-buckling" for e in out4["Z"][1].events)

    # --- Fig. 16: straight four-link at dx = 0.5 -------------------------------------------------
    print("\nFig. 16 - straight four-link chain at dx = 0.5: equilibria")
    eq16 = cs.equilibria(chain4, 0.5)
    for e in eq16:
        print(f"    {e.label:<8} {e.kind:<7} {'stable' if e.stable else 'unstable':<9} axial load {e.axial_load:.4f}")
    n_stable_u = sum(e.stable and e.label.startswith("U") for e in eq16)
    print(f"    stable U equilibria: {n_stable_u} (paper: 2)")
    mismatches += n_stable_u != 2
    figs.save("fig16-energy-straight.png", lambda p: p.energy_map(chain4, 0.5, equilibria=eq16)[0])

    # --- Bifurcation diagrams of Figs. 5 and 16: every branch and its special points ----------
    print("\nFig. 5 - bifurcation diagram, three-link chain (k = [0, 1, 1]): straight and quasi-straight")
    d5 = cs.branches(ch3, 1.2)
    for p in d5.points:
        print(f"    {p.kind} at dx={p.dx:.4f}, load {p.load:.6f}, branches {list(p.branches)}")
    bps5 = [p.load for p in d5.points if p.kind == "bifurcation"]
    check("  U pair born at k/L (closed form)", bps5[0] if bps5 else float("nan"), 1.0)
    check("  Z pair born at 3k/L (closed form)", bps5[1] if len(bps5) > 1 else float("nan"), 3.0)
    print("    " + _branch_summary(d5))
    d5q = cs.branches(cs.Chain([1.0] * 3, [0, 1, 1], three_link_initial(0.02, 0.02)), 1.2)
    print(f"    quasi-straight (eps, eps): {len(d5q.branches)} branches, "
          f"{sum(p.kind == 'bifurcation' for p in d5q.points)} bifurcation points (the imperfection unfolds "
          f"them); {_branch_summary(d5q)}")
    mismatches += any(p.kind == "bifurcation" for p in d5q.points)
    figs.save("fig05-diagram.png", lambda p: _diagrams(p, [(d5, "straight"), (d5q, "quasi-straight (0.02, 0.02)")],
                                                         "three-link chain (Fig. 5): every branch"))

    print("\nFig. 16 - bifurcation diagram, straight four-link chain up to dx = 0.5")
    d16 = cs.branches(chain4, 0.5)
    for p, (_signs, label, _stab, mu, load) in zip(d16.points, TABLE3):
        check(f"  {label} pair born at (Table 3 load)", p.load, load if label != "Z" else mu)
    at_end = sorted(float(b.axial_load[-1]) for b in d16.branches[1:] if b.dx[-1] == 0.5)
    grid = sorted(e.axial_load for e in eq16)
    err = max((abs(a - b) for a, b in zip(at_end, grid)), default=float("nan"))
    ok = len(at_end) == len(grid) == 6 and err < 1e-8
    mismatches += not ok
    print(f"    the six branches at dx = 0.5 carry the six equilibria of the grid (max load difference "
          f"{err:.1e})   {'ok' if ok else 'DIFFERS'}")
    print("    " + _branch_summary(d16))
    figs.save("fig16-diagram.png", lambda p: _diagram16(p, d16, eq16))

    dt = time.perf_counter() - t0
    print()
    if figs.written:
        print(f"{len(figs.written)} figures written to {os.path.abspath(out)}/")
    print(f"done in {dt:.1f} s; {'all numbers match the paper' if mismatches == 0 else f'{mismatches} mismatches'}")
    return 0 if mismatches == 0 else 1
