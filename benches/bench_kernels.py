"""The batch kernel in SIMD lanes and the lean long-chain sweep: timings in one run; prints a table.

Run with the release build: ``maturin develop --release && python benches/bench_kernels.py``.
Each time is the minimum of several runs (the machine may be shared); the load average is
printed beside them. The baseline (no AVX) path is timed in a child process with
``CHAINSTIFF_SIMD=baseline``; the NumPy reference on a subset, scaled.
"""

import os
import subprocess
import sys
import time

import chainstiff as cs
import numpy as np
from chainstiff import _core

try:
    from chainstiff import reference as ref
except ImportError:
    ref = None


def best(f, repeat=5):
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


def best_cpu(f, repeat=5):
    t = []
    for _ in range(repeat):
        t0 = time.process_time()
        f()
        t.append(time.process_time() - t0)
    return min(t)


def batch_times(rows, n, repeat):
    L, K = batch(rows, n)
    pub = best(lambda: cs.critical_forces(L, K), repeat)
    one = best(lambda: _core.critical_forces(L, K), repeat)
    one1 = best(lambda: _core.critical_forces(L, K, 1), max(2, repeat // 2))
    cpu1 = best_cpu(lambda: _core.critical_forces(L, K, 1), max(2, repeat // 2))
    return pub, one, one1, cpu1


_CHILD = """
import sys, time, numpy as np, chainstiff as cs
from chainstiff import _core
rows, n = int(sys.argv[1]), int(sys.argv[2])
rng = np.random.default_rng(0)
L = 10.0 ** rng.uniform(-1, 1, (rows, n)); K = 10.0 ** rng.uniform(-1, 1, (rows, n)); K[::4, 0] = 0.0
t = []
for _ in range(int(sys.argv[3])):
    t0 = time.perf_counter(); _core.critical_forces(L, K); t.append(time.perf_counter() - t0)
print(_core.simd_level(), min(t))
"""


def baseline_time(rows, n, repeat):
    env = dict(os.environ, CHAINSTIFF_SIMD="baseline")
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, str(rows), str(n), str(repeat)],
        env=env, capture_output=True, text=True, check=True,
    ).stdout.split()
    return out[0], float(out[1])


def main():
    print(f"load average before: {os.getloadavg()}   cores: {os.cpu_count()}   "
          f"SIMD path: {_core.simd_level()}")
    rows = 10**6
    print("\n10^6 chains (public API = cs.critical_forces; one call = _core.critical_forces on the"
          " whole batch, no Python chunking), wall ms; cpu = process CPU ms of the one-thread"
          " run; targets n=4: 20, n=10: 50")
    print(f"{'n':>3} {'public':>9} {'one call':>9} {'1 thread':>9} {'cpu':>8} {'baseline':>9} "
          f"{'ref (scaled)':>13} {'ns/chain':>9} {'load':>6}")
    for n in (4, 10):
        pub, one, one1, cpu1 = batch_times(rows, n, 7)
        lvl, base = baseline_time(rows, n, 5)
        tr = float("nan")
        if ref is not None:
            sub = 20_000
            L, K = batch(sub, n)
            tr = best(lambda: ref.critical_forces(L, K), 1) * rows / sub
        print(f"{n:>3} {pub * 1e3:9.2f} {one * 1e3:9.2f} {one1 * 1e3:9.2f} {cpu1 * 1e3:8.2f}"
              f" {base * 1e3:9.2f}"
              f" ({lvl}) {tr * 1e3:9.0f} {one / rows * 1e9:9.2f} {os.getloadavg()[0]:6.2f}")

    print("\none chain of 10^6 links: cs.Chain(L, K) (validation) + cs.critical_force, ms;"
          " target 35")
    print(f"{'chain':>14} {'build':>8} {'solve':>8} {'total':>8} {'cpu':>8} {'ns/link':>8}"
          f" {'rel. err':>9} {'load':>6}")
    n = 10**6
    Lu = np.full(n, 1.0 / n)
    Ku = np.full(n, float(n))
    Ku[0] = 0.0
    rng = np.random.default_rng(1)
    Lr = 10.0 ** rng.uniform(-1, 1, n)
    Kr = 10.0 ** rng.uniform(-1, 1, n)
    exact = 4.0 * n * n * np.sin(np.pi / (2 * n)) ** 2
    for name, L, K in (("Euler column", Lu, Ku), ("random", Lr, Kr)):
        tb = best(lambda: cs.Chain(L, K), 5)
        c = cs.Chain(L, K)
        ts = best(lambda: cs.critical_force(c), 5)
        tt = best(lambda: cs.critical_force(cs.Chain(L, K)), 5)
        tc = best_cpu(lambda: cs.critical_force(cs.Chain(L, K)), 5)
        p = cs.critical_force(c)
        err = f"{abs(p - exact) / exact:9.1e}" if name == "Euler column" else f"{'-':>9}"
        print(f"{name:>14} {tb * 1e3:8.2f} {ts * 1e3:8.2f} {tt * 1e3:8.2f} {tc * 1e3:8.2f}"
              f" {tt / n * 1e9:8.2f}"
              f" {err} {os.getloadavg()[0]:6.2f}")

    print("\na single small call, cs.critical_force(cs.Chain.uniform(4)) in a loop; target 0.62 us")
    c = cs.Chain.uniform(4)
    reps = 200_000
    t = best(lambda: [cs.critical_force(c) for _ in range(reps)], 5) / reps
    tc = best_cpu(lambda: [cs.critical_force(c) for _ in range(reps)], 5) / reps
    line = f"ours: {t * 1e6:.3f} us/call wall, {tc * 1e6:.3f} us/call CPU"
    if ref is not None:
        r = 2000
        tr1 = best(lambda: [ref.critical_force(c) for _ in range(r)], 3) / r
        line += f"   reference: {tr1 * 1e6:.1f} us/call"
    print(line + f"   load {os.getloadavg()[0]:.2f}")
    print(f"\nload average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
