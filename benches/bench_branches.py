"""Benchmarks of bifurcation diagrams (``cs.branches``): the Rust core against the dense NumPy
reference in one run, and the core alone on long chains (time per link and point).

Run after ``maturin develop --release``:  ``python benches/bench_branches.py``. Prints a table
and the load average (timings are noisy on a shared machine).
"""

from __future__ import annotations

import math
import os
import time

import chainstiff as cs
import numpy as np
from chainstiff import reference as ref
from chainstiff.demo import three_link_initial


def best(fn, repeat=3):
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def column(n: int) -> cs.Chain:
    """A pinned-base chain of n links with k = EI / h (EI = l = 1): the elastica's column."""
    return cs.Chain(np.full(n, 1.0 / n), np.r_[0.0, np.full(n - 1, float(n))])


def points(d: cs.BifurcationDiagram) -> str:
    m = [len(b) for b in d.branches[1:]] or [0]
    return f"{len(d.branches)} branches, {min(m)}-{max(m)} pts"


def agree(a: cs.BifurcationDiagram, b: cs.BifurcationDiagram) -> str:
    key = lambda p: (p.kind, round(p.dx, 6), round(p.load, 6))  # noqa: E731
    pa, pb = sorted(a.points, key=key), sorted(b.points, key=key)
    if [p.kind for p in pa] != [p.kind for p in pb]:
        return "special points differ"
    err = max((max(abs(x.dx - y.dx), abs(x.load - y.load)) for x, y in zip(pa, pb)), default=0.0)
    return f"points agree to {err:.1e}"


def main() -> None:
    rows = []
    # 1. the paper's chains, core vs reference
    z = cs.Chain([1, 1, 1], [0, 1, 1], three_link_initial(math.pi / 10, -math.pi / 10))
    for name, chain, dx_max in [("4-link straight (Fig. 16), dx <= 0.5", cs.Chain.uniform(4), 0.5),
                                ("3-link Z shape (Fig. 8), dx <= 0.6", z, 0.6)]:
        tr, a = best(lambda: cs.branches(chain, dx_max))
        tp, b = best(lambda: ref.branches(chain, dx_max), repeat=1)
        rows.append((name, tr, tp, f"{points(a)}; {agree(a, b)}"))
    # 2. a 50-link column, 3 modes, both
    c50 = column(50)
    tr, a = best(lambda: cs.branches(c50, 0.3, 3))
    tp, b = best(lambda: ref.branches(c50, 0.3, 3), repeat=1)
    rows.append(("50-link column, 3 modes, dx <= 0.3", tr, tp, f"{points(a)}; {agree(a, b)}"))
    # 3. the target: 5 modes of a 1000-link chain, ~200 points each (the reference is O(n^3)
    # per step: minutes; not run)
    c1000 = column(1000)
    tr, a = best(lambda: cs.branches(c1000, 0.3, 5))
    rows.append(("1000-link column, 5 modes, dx <= 0.3", tr, None, points(a)))
    # 4. time per link and point, the core alone
    scaling = []
    for n in (1000, 10_000, 100_000):
        t, d = best(lambda: cs.branches(column(n), 0.3, 1, resolution=100), repeat=2 if n < 100_000 else 1)
        npts = sum(len(b) for b in d.branches[1:2])  # the "-" branch is the mirror image
        scaling.append((n, t, npts, t / (n * npts) * 1e9))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average {load:.2f}")
    print(f"{'case':<40} {'rust [ms]':>10} {'numpy [ms]':>11} {'speed-up':>9}  note")
    for name, tr, tp, note in rows:
        if tp is None:
            print(f"{name:<40} {tr * 1e3:10.1f} {'-':>11} {'-':>9}  {note}")
        else:
            print(f"{name:<40} {tr * 1e3:10.1f} {tp * 1e3:11.0f} {tp / tr:8.0f}x  {note}")
    print(f"\n{'links':>8} {'mode 1 pair [ms]':>17} {'points':>7} {'ns per link and point':>22}")
    for n, t, npts, per in scaling:
        print(f"{n:>8} {t * 1e3:17.1f} {npts:>7} {per:22.1f}")


if __name__ == "__main__":
    main()
