"""Rust vs NumPy-reference benchmarks for buckling; prints tables.

Run with the release build: ``maturin develop --release && python benches/bench_buckling.py``.
"""

import os
import subprocess
import sys
import time

import chainstiff as cs
import numpy as np

try:
    from chainstiff import reference as ref
except ImportError:
    ref = None


def best(f, repeat=3):
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        t.append(time.perf_counter() - t0)
    return min(t)


def batch(rows, n, seed=0):
    rng = np.random.default_rng(seed)
    L = 10.0 ** rng.uniform(-1, 1, (rows, n))
    K = 10.0 ** rng.uniform(-1, 1, (rows, n))
    K[::4, 0] = 0.0
    return L, K


def table_batch():
    print("critical_forces (all cores) vs reference.critical_forces")
    print(f"{'rows':>8} {'n':>4} {'rust s':>9} {'us/chain':>9} {'ref s':>9} {'ratio':>8}")
    for n in (4, 10, 40):
        for rows in (10**5, 10**6):
            L, K = batch(rows, n)
            t = best(lambda: cs.critical_forces(L, K), 2 if rows == 10**6 else 3)
            note = ""
            if ref is not None:
                # the reference runs on the same full batch for n <= 10 (a subset is not
                # representative: its per-row cost depends on the batch size); for n = 40 it
                # would take minutes, so it is timed on 5000 rows and scaled
                sub = rows if n <= 10 else min(rows, 5_000)
                tr = best(lambda: ref.critical_forces(L[:sub], K[:sub]), 1) * rows / sub
                note = "" if sub == rows else f" (ref timed on {sub} rows, scaled)"
                print(f"{rows:>8} {n:>4} {t:9.4f} {t / rows * 1e6:9.3f} {tr:9.3f} {tr / t:8.1f}{note}")
            else:
                print(f"{rows:>8} {n:>4} {t:9.4f} {t / rows * 1e6:9.3f}")


def table_single():
    print("\nsingle n=4 chain, critical_force in a Python loop")
    c = cs.Chain.uniform(4)
    reps = 100_000
    t = best(lambda: [cs.critical_force(c) for _ in range(reps)]) / reps
    line = f"rust: {t * 1e6:.3f} us/call"
    if ref is not None:
        r = 2000
        tr = best(lambda: [ref.critical_force(c) for _ in range(r)]) / r
        line += f"   reference: {tr * 1e6:.1f} us/call   ratio {tr / t:.0f}"
    print(line)


_CHILD = """
import math, sys, time, chainstiff as cs
def hwm():  # peak RSS of this process's own address space (kB); unlike ru_maxrss it is not
    # inherited from the parent across fork/exec
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
n = int(sys.argv[1])
c = cs.Chain.uniform(n, 1.0 / n, float(n), passive_base=True)
t0 = time.perf_counter(); p = cs.critical_force(c, "banded"); t = time.perf_counter() - t0
exact = 4.0 * n * n * math.sin(math.pi / (2 * n)) ** 2
print(t, p, abs(p - exact) / exact, n * n * (math.pi ** 2 - p) / (math.pi ** 4 / 12), hwm() / 1024)
"""


def table_large():
    print("\none chain (Euler column L = 1/n, k = n, passive base), method='banded'")
    print("(fresh subprocess per size, RAYON_NUM_THREADS=1; +MB = peak RSS minus that of an idle")
    print(" subprocess that imports chainstiff and solves n = 2)")
    print(f"{'n':>8} {'s':>8} {'ns/link':>8} {'load':>18} {'rel err':>9} {'n^2 err/(pi^4/12)':>18} {'+MB':>7}")
    env = dict(os.environ, RAYON_NUM_THREADS="1")

    def run(n):
        out = subprocess.run([sys.executable, "-c", _CHILD, str(n)], capture_output=True,
                             text=True, env=env, check=True).stdout.split()
        return list(map(float, out))

    base = min(run(2)[-1] for _ in range(3))
    for n in (10**3, 10**4, 10**5, 10**6):
        t, p, err, ratio, peak = min((run(n) for _ in range(3)), key=lambda r: r[0])
        print(f"{n:>8} {t:8.4f} {t / n * 1e9:8.1f} {p:18.15f} {err:9.1e} {ratio:18.9f} {peak - base:7.1f}")


def table_crossover():
    print("\ndense (all modes) vs banded (lowest mode / critical force only), one chain")
    print(f"{'n':>6} {'dense ms':>10} {'banded modes ms':>16} {'dense cf ms':>12} {'banded cf ms':>13}")
    for n in (2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64, 128, 256):
        L, K = batch(1, n, seed=n)
        c = cs.Chain(L[0], K[0])
        r = max(3, 2000 // n)
        td = best(lambda: [cs.buckling_modes(c, "dense") for _ in range(r)]) / r
        tb = best(lambda: [cs.buckling_modes(c, "banded", 1) for _ in range(r)]) / r
        tdc = best(lambda: [cs.critical_force(c, "dense") for _ in range(r)]) / r
        tc = best(lambda: [cs.critical_force(c, "banded") for _ in range(r)]) / r
        print(f"{n:>6} {td * 1e3:10.4f} {tb * 1e3:16.4f} {tdc * 1e3:12.4f} {tc * 1e3:13.4f}")


if __name__ == "__main__":
    table_batch()
    table_single()
    table_large()
    table_crossover()
