"""Sweep benchmarks: `chainstiff sweep` on CSV and Parquet against pyarrow read +
`critical_forces` + write of the same file, chainstiff.dask (threaded scheduler) against the
direct call, and the peak RSS of the CLI at a large row count (streaming). Prints a table
with the load average beside it (a shared machine: minima of repeats, ratios from the same
run).

    python benches/bench_sweep.py [--rows 1e6] [--memory-rows 1e7] [--dask-rows 1e7] [--repeat 2]
"""

from __future__ import annotations

import argparse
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


def cli_run(argv):
    """Wall time (inside the process, imports included) and peak RSS (MB) of a CLI run.

    The peak is the process's VmHWM: ``ru_maxrss`` would count the bench process it was
    forked from, which Linux keeps across exec."""
    code = ("import runpy, sys, time; sys.argv = %r; t = time.perf_counter()\n"
            "try:\n    runpy.run_module('chainstiff', run_name='__main__')\n"
            "except SystemExit:\n    pass\n"
            "hwm = [ln for ln in open('/proc/self/status') if ln.startswith('VmHWM')][0].split()[1]\n"
            "print(time.perf_counter() - t, int(hwm) / 1024)"
            % (["chainstiff"] + argv,))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    t, rss = out.stdout.split()[-2:]
    return float(t), float(rss)


def cli_best(argv, repeat):
    runs = [cli_run(argv) for _ in range(repeat)]
    return min(r[0] for r in runs), max(r[1] for r in runs)


def designs(rows, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.5, 2.0, (rows, 4)), rng.uniform(0.1, 10.0, (rows, 4))


def write_inputs(L, K, d, tag):
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    cols = {**{f"L{j + 1}": L[:, j] for j in range(4)}, **{f"k{j + 1}": K[:, j] for j in range(4)}}
    table = pa.table(cols)
    csv_in, pq_in = os.path.join(d, f"{tag}.csv"), os.path.join(d, f"{tag}.parquet")
    pcsv.write_csv(table, csv_in)
    pq.write_table(table, pq_in, row_group_size=1 << 18)
    return csv_in, pq_in


def load():
    return "load avg %.1f %.1f %.1f" % os.getloadavg()


def main() -> None:
    import chainstiff as cs
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=float, default=1e6)
    ap.add_argument("--memory-rows", type=float, default=1e7, help="0: skip the streaming check")
    ap.add_argument("--dask-rows", type=float, default=1e7, help="0: skip Dask")
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    rows, rep = int(a.rows), a.repeat
    d = tempfile.mkdtemp(prefix="bench_sweep.")
    L, K = designs(rows)
    csv_in, pq_in = write_inputs(L, K, d, "d")

    def baseline(path, labels):
        t = pcsv.read_csv(path) if path.endswith(".csv") else pq.read_table(path)
        x = np.column_stack([t.column(c).to_numpy() for c in t.column_names])
        if labels:
            F, lab, sg = cs.buckling_loads(x[:, :4], x[:, 4:], labels=True)
            out = t.append_column("critical_force", pa.array(F[:, 0]))
            out = out.append_column("label", pa.array(lab)).append_column("signs", pa.array(sg))
        else:
            out = t.append_column("critical_force", pa.array(cs.critical_forces(x[:, :4], x[:, 4:])))
        (pcsv.write_csv if path.endswith(".csv") else pq.write_table)(out, os.path.join(d, "base.out"))

    print(f"sweep of {rows:,} four-link designs: seconds (min of {rep}), peak RSS of the CLI process; {load()}")
    print("baseline: pyarrow read + critical_forces + pyarrow write; 'labels' adds buckling_loads(labels=True)")
    print(f"{'case':<46} {'time':>7} {'baseline':>9} {'ratio':>6} {'RSS MB':>7}")
    for name, src, out, extra in [
        ("CSV -> CSV, loads + first-mode label/signs", csv_in, "o.csv", []),
        ("CSV -> CSV, loads only (--no-modes)", csv_in, "o.csv", ["--no-modes"]),
        ("Parquet -> Parquet, loads + label/signs", pq_in, "o.parquet", []),
        ("Parquet -> Parquet, loads only", pq_in, "o.parquet", ["--no-modes"]),
    ]:
        base = best(lambda: baseline(src, False), rep)
        t, rss = cli_best(["sweep", src, "--out", os.path.join(d, out), "--no-progress"] + extra, rep)
        print(f"{name:<46} {t:7.2f} {base:9.2f} {t / base:6.2f} {rss:7.0f}")
    base_l = best(lambda: baseline(csv_in, True), rep)
    base_c = best(lambda: baseline(csv_in, False), rep)
    print(f"{'(baseline CSV with labels vs without)':<46} {base_l:7.2f} {base_c:9.2f} {base_l / base_c:6.2f}")
    Lm = np.ascontiguousarray(L)
    t_cf = best(lambda: cs.critical_forces(Lm, K), rep)
    t_lab = best(lambda: cs.buckling_loads(Lm, K, labels=True), rep)
    print(f"{'buckling_loads(labels=True) vs critical_forces':<46} {t_lab:7.2f} {t_cf:9.2f} {t_lab / t_cf:6.2f}")
    print(load())

    mrows = int(a.memory_rows)
    if mrows:
        del L, K
        Lb, Kb = designs(mrows, seed=1)
        big_csv, big_pq = write_inputs(Lb, Kb, d, "big")
        del Lb, Kb
        print(f"\nstreaming: peak RSS of `chainstiff sweep` on {mrows:,} rows (one run each); {load()}")
        for name, src, out in [("CSV -> CSV, loads + label/signs", big_csv, "big.csv"),
                               ("Parquet -> Parquet, loads + label/signs", big_pq, "big.parquet")]:
            t, rss = cli_run(["sweep", src, "--out", os.path.join(d, out), "--no-progress"])
            print(f"{name:<46} {t:7.2f} s {rss:7.0f} MB")
        for f in (big_csv, big_pq):
            os.unlink(f)

    drows = int(a.dask_rows)
    if drows:
        import chainstiff.dask as csd
        import dask
        import dask.array as da

        Ld, Kd = designs(drows, seed=2)
        direct = best(lambda: cs.critical_forces(Ld, Kd), rep)
        chunk = max(drows // 16, 1)
        with dask.config.set(scheduler="threads"):
            La, Ka = da.from_array(Ld, chunks=(chunk, 4)), da.from_array(Kd, chunks=(chunk, 4))
            td = best(lambda: csd.critical_forces(La, Ka).compute(), rep)
        print(f"\nchainstiff.dask (threaded scheduler, 16 chunks) vs the direct call, {drows:,} rows; {load()}")
        print(f"{'critical_forces: dask / direct':<46} {td:7.2f} {direct:9.2f} {td / direct:6.2f}")


if __name__ == "__main__":
    main()
