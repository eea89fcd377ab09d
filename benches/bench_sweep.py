"""Sweep benchmarks: `chainstiff sweep` on CSV and Parquet against pyarrow read +
`critical_forces` + write of the same file, and chainstiff.dask (threaded scheduler) against
the direct call. Prints a table; peak RSS of the CLI run is measured in a child process.

    python benches/bench_sweep.py [rows]        (default 10**6; 10**7 for the memory check)
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def best(f, repeat=2):
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        t.append(time.perf_counter() - t0)
    return min(t)


def peak_rss_mb(argv):
    """Wall time and peak RSS (MB) of a child process."""
    code = ("import resource, runpy, sys, time; sys.argv = %r; t = time.perf_counter()\n"
            "try:\n    runpy.run_module('chainstiff', run_name='__main__')\n"
            "except SystemExit:\n    pass\n"
            "print(time.perf_counter() - t, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)"
            % (["chainstiff"] + argv,))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    t, rss = out.stdout.split()[-2:]
    return float(t), float(rss)


def main() -> None:
    import chainstiff as cs
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    rows = int(float(sys.argv[1])) if len(sys.argv) > 1 else 10**6
    rng = np.random.default_rng(0)
    L = rng.uniform(0.5, 2.0, (rows, 4))
    K = rng.uniform(0.1, 10.0, (rows, 4))
    d = tempfile.mkdtemp()
    cols = {**{f"L{j + 1}": L[:, j] for j in range(4)}, **{f"k{j + 1}": K[:, j] for j in range(4)}}
    table = pa.table(cols)
    csv_in, pq_in = os.path.join(d, "d.csv"), os.path.join(d, "d.parquet")
    pcsv.write_csv(table, csv_in)
    pq.write_table(table, pq_in)

    def baseline(path):
        t = pcsv.read_csv(path) if path.endswith(".csv") else pq.read_table(path)
        a = np.column_stack([t.column(c).to_numpy() for c in t.column_names])
        F = cs.critical_forces(a[:, :4], a[:, 4:])
        out = t.append_column("critical_force", pa.array(F))
        (pcsv.write_csv if path.endswith(".csv") else pq.write_table)(out, os.path.join(d, "base.out"))

    print(f"sweep of {rows:,} four-link designs (seconds; peak RSS of the CLI process)")
    print(f"{'case':<44} {'time':>8} {'baseline':>9} {'ratio':>6} {'RSS MB':>7}")
    for name, src, out, extra in [
        ("CSV -> CSV, loads + first-mode label/signs", csv_in, "o.csv", []),
        ("CSV -> CSV, loads only (--no-modes)", csv_in, "o.csv", ["--no-modes"]),
        ("Parquet -> Parquet, loads + label/signs", pq_in, "o.parquet", []),
        ("Parquet -> Parquet, loads only", pq_in, "o.parquet", ["--no-modes"]),
    ]:
        base = best(lambda: baseline(src), 1)
        t, rss = peak_rss_mb(["sweep", src, "--out", os.path.join(d, out), "--no-progress"] + extra)
        print(f"{name:<44} {t:8.2f} {base:9.2f} {t / base:6.2f} {rss:7.0f}")

    import chainstiff.dask as csd
    import dask
    import dask.array as da

    direct = best(lambda: cs.critical_forces(L, K))
    chunk = max(rows // 16, 1)
    with dask.config.set(scheduler="threads"):
        Ld, Kd = da.from_array(L, chunks=(chunk, 4)), da.from_array(K, chunks=(chunk, 4))
        td = best(lambda: csd.critical_forces(Ld, Kd).compute())
    print(f"{'critical_forces direct vs chainstiff.dask (threads)':<44} {td:8.2f} {direct:9.2f} {td / direct:6.2f}")


if __name__ == "__main__":
    main()
