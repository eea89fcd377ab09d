"""Benchmarks of force-deflection curves: Rust core vs the NumPy reference, in one run.

Run after ``maturin develop --release``:  ``python benches/bench_curves.py``. Prints a table.
"""

from __future__ import annotations

import time

import chainstiff as cs
import numpy as np
from chainstiff import reference as ref

TABLE1_Z = (-0.2417, 0.6821, -0.7958, 0.5170)


def best(fn, repeat=3):
    times = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def main() -> None:
    rows = []
    # 1. four-link global curve, 241 points, default grid (121 x 121, both elbows)
    c4 = cs.Chain([1] * 4, [1] * 4, TABLE1_Z)
    dxs = np.linspace(0.0, 1.2, 241)
    tr, a = best(lambda: cs.force_deflection(c4, dxs, "global"))
    tp, b = best(lambda: ref.force_deflection(c4, dxs, "global"), repeat=1)
    agree = float(np.max(np.abs(a.axial_load - b.axial_load)))
    rows.append(("4-link global, 241 pts", tr, tp, f"max|dF| {agree:.1e}"))
    # 2. fifty-link stable curve, 200 points
    n = 50
    c50 = cs.Chain([1.0 / n] * n, [float(n)] * n, 0.02 * np.sin(np.linspace(0, 3, n)))
    d50 = np.linspace(0.0, 0.3, 200)
    tr, a = best(lambda: cs.force_deflection(c50, d50))
    tp, b = best(lambda: ref.force_deflection(c50, d50), repeat=1)
    agree = float(np.max(np.abs(a.axial_load - b.axial_load)))
    rows.append(("50-link stable, 200 pts", tr, tp, f"max|dF| {agree:.1e}"))
    # 3. batch of 64 random 6-link stable curves, 101 points
    rng = np.random.default_rng(0)
    B, m = 64, 6
    L = rng.uniform(0.5, 1.5, (B, m))
    k = rng.uniform(0.5, 2.0, (B, m))
    q0 = rng.uniform(-0.5, 0.5, (B, m))
    db = np.linspace(0.0, 1.0, 101)
    tr, curves = best(lambda: cs.force_deflection_curves(L, k, q0, db))
    tp, _ = best(lambda: [ref.force_deflection((L[i], k[i], q0[i]), db) for i in range(B)],
                 repeat=1)
    rows.append((f"batch {B} x 6-link stable, 101 pts", tr, tp,
                 f"{sum(len(c.events) for c in curves)} events"))
    print(f"{'case':<36} {'rust [ms]':>10} {'numpy [ms]':>11} {'speed-up':>9}  note")
    for name, tr, tp, note in rows:
        print(f"{name:<36} {tr * 1e3:10.2f} {tp * 1e3:11.1f} {tp / tr:8.0f}x  {note}")


if __name__ == "__main__":
    main()
