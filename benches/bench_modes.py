"""All buckling modes: ``buckling_modes`` (dqds + twisted factorisation) vs SciPy on the
same loads, in the same run; prints a table.

SciPy is a benchmark-only dependency (``pip install scipy``). The SciPy side solves the
equivalent symmetric problem: for a passive base, ``K'^1/2 T K'^1/2`` is a symmetric
tridiagonal (``eigh_tridiagonal``); for an elastic base, the dense ``L^-1 P L^-T``
(``eigh``). Run with the release build: ``maturin develop --release &&
python benches/bench_modes.py``.
"""

import os
import time

import chainstiff as cs
import numpy as np
from scipy.linalg import eigh, eigh_tridiagonal


def best(f, repeat=3):
    t, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        t.append(time.perf_counter() - t0)
    return min(t), out


def tridiagonal(n):
    # uniform chain, passive base, k = L = 1: K'^1/2 T K'^1/2 = tridiag(-1, 2, -1), order n-1
    return np.full(n - 1, 2.0), np.full(n - 2, -1.0)


def dense_elastic(n):
    # uniform chain, k = L = 1, elastic base: L^-1 P L^-T with T = L L^T
    m = n - 1
    T = np.diag(np.full(m, 2.0)) - np.diag(np.ones(m - 1), 1) - np.diag(np.ones(m - 1), -1)
    P = T @ T
    P[0, 0] += 1.0
    Lc = np.linalg.cholesky(T)
    Li = np.linalg.inv(Lc)
    return Li @ P @ Li.T


def main():
    print(f"load average before: {os.getloadavg()}   cores: {os.cpu_count()}")
    print("all buckling modes: chainstiff vs SciPy (same loads, same run; best of repeats)")
    print(f"{'case':<34} {'chainstiff s':>12} {'target s':>9} {'scipy s':>9} {'max rel dload':>14} {'load':>5}")
    rows = [
        ("uniform n=1000 elastic, all", 1000, None, False, 7, 0.030),
        ("uniform n=1000 passive, all", 1000, None, True, 7, 0.030),
        ("uniform n=10^4 passive, all", 10_000, None, True, 2, 3.0),
        ("uniform n=10^6 passive, lowest 10", 1_000_000, 10, True, 2, 2.0),
    ]
    for name, n, count, passive, rep, target in rows:
        c = cs.Chain.uniform(n, passive_base=passive)
        t_cs, a = best(lambda: cs.buckling_modes(c, count=count), rep)
        got = np.array([m.load for m in a.modes])
        if passive:
            d, e = tridiagonal(n)
            if count is None:
                t_sp, (w, _) = best(lambda: eigh_tridiagonal(d, e), rep)
            else:
                t_sp, (w, _) = best(
                    lambda: eigh_tridiagonal(d, e, select="i", select_range=(0, count - 1)), rep
                )
        else:
            S = dense_elastic(n)
            t_sp, (w, _) = best(lambda: eigh(S), rep)
        w = np.sort(w)[: len(got)]
        err = np.max(np.abs(got - w) / got)
        print(f"{name:<34} {t_cs:12.3f} {target:9.3f} {t_sp:9.3f} {err:14.1e} {os.getloadavg()[0]:5.2f}")
    print("(SciPy's loads are accurate to eps * largest load only: the last column is SciPy's error"
          " on the smallest loads; ours are certified to ~1e-15 relative, see tests/test_allmodes.py)")


if __name__ == "__main__":
    main()
