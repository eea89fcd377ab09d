"""Design benchmarks: (1) gradients of 10^6 four-link designs vs the forces alone (the
target is at most 2x), with a central-difference gradient (2n + 1 force calls per row) as
the peer; (2) optimize_stiffness for uniform lengths at n = 10, 100, 1000 (time, Newton
steps, certified gap), with SLSQP from a uniform start as the peer at n = 10 and 100.

usage: python benches/bench_design.py [rows] [n values, comma-separated]
"""

from __future__ import annotations

import os
import sys
import time
import warnings

import chainstiff as cs
import numpy as np


def best_of(f, reps=3):
    t = []
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        t.append(time.perf_counter() - t0)
    return min(t)


def gradients(rows: int) -> None:
    rng = np.random.default_rng(0)
    L = 10.0 ** rng.uniform(-1, 1, (rows, 4))
    K = 10.0 ** rng.uniform(-1, 1, (rows, 4))
    warnings.simplefilter("ignore", cs.NonDifferentiableWarning)
    tf = best_of(lambda: cs.critical_forces(L, K))
    tg = best_of(lambda: cs.critical_forces(L, K, gradient=True))

    def fd():
        h = 1e-6
        for i in range(4):
            for M in (L, K):
                P = M.copy()
                P[:, i] *= 1 + h
                cs.critical_forces(L if M is K else P, P if M is K else K)
                P[:, i] *= (1 - h) / (1 + h)
                cs.critical_forces(L if M is K else P, P if M is K else K)

    tfd = best_of(fd, reps=1) + tf
    print(f"\n{rows} four-link designs (load average {os.getloadavg()[0]:.2f})")
    print(f"{'':28} {'time (s)':>9} {'x forces':>9}")
    print(f"{'forces alone':28} {tf:9.3f} {1.0:9.2f}")
    print(f"{'forces + exact gradient':28} {tg:9.3f} {tg / tf:9.2f}")
    print(f"{'central differences (16+1)':28} {tfd:9.3f} {tfd / tf:9.2f}")


def optimisation(ns) -> None:
    from scipy.optimize import minimize

    print(f"\noptimize_stiffness, equal links, target 1 (load average {os.getloadavg()[0]:.2f})")
    print(f"{'n':>5} {'time (s)':>9} {'Newton':>7} {'gap':>9} {'cost':>14} {'active':>6} "
          f"{'SLSQP time':>10} {'SLSQP cost':>14} {'calls':>6}")
    for n in ns:
        L = np.ones(n)
        t0 = time.perf_counter()
        d = cs.optimize_stiffness(L, 1.0)
        t = time.perf_counter() - t0
        st, sc, calls = float("nan"), float("nan"), 0
        if n <= 100:
            cnt = [0]

            def con(k):
                cnt[0] += 1
                return cs.critical_force(cs.Chain(L, np.maximum(k, 1e-12))) - 1.0

            def jac(k):
                return cs.critical_force(cs.Chain(L, np.maximum(k, 1e-12)), gradient=True)[2]

            k0 = np.full(n, 1.5 / cs.critical_force(cs.Chain.uniform(n)))
            t0 = time.perf_counter()
            r = minimize(lambda k: k.sum(), k0, jac=lambda k: np.ones(n), method="SLSQP",
                         bounds=[(0, None)] * n, constraints=[{"type": "ineq", "fun": con, "jac": jac}],
                         options={"maxiter": 500})
            st, calls = time.perf_counter() - t0, cnt[0]
            k = np.maximum(r.x, 0)
            sc = k.sum() / min(1.0, cs.critical_force(cs.Chain(L, k)))  # scaled feasible
        print(f"{n:>5} {t:9.2f} {d.iterations:>7} {d.duality_gap:9.1e} {d.cost:14.8f} {len(d.active_modes):>6} "
              f"{st:10.2f} {sc:14.8f} {calls:>6}")


if __name__ == "__main__":
    rows = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
    ns = [int(v) for v in sys.argv[2].split(",")] if len(sys.argv) > 2 else [10, 100, 1000]
    warnings.simplefilter("ignore", cs.NonDifferentiableWarning)
    gradients(rows)
    optimisation(ns)
