"""Sizes that cannot fit: every public function raises a Python exception and the process lives.

Each call runs in a fresh interpreter with a timeout and an address-space limit of 4 GiB
(``RLIMIT_AS``), so that a request that cannot be met fails at once and in the same way on
every machine, whatever its RAM and overcommit policy, instead of swapping or waking the OOM
killer. The child catches the exception, prints it and a marker, and exits 0; an abort
("memory allocation failed", exit status 134 / SIGABRT) or a panic is the bug these tests
guard against.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

LIMIT = 4 << 30
BIG = 10**5  # links: any n x n float64 matrix needs 80 GB
MARKER = "ALIVE"

PRELUDE = f"""
import resource, sys
resource.setrlimit(resource.RLIMIT_AS, ({LIMIT}, {LIMIT}))
import numpy as np
import chainstiff as cs
BIG = {BIG}
"""

EPILOGUE = f"""
try:
    CALL
except MemoryError as e:
    print("MemoryError:", e)
except cs.InvalidInputError as e:
    print("InvalidInputError:", e)
else:
    print("no exception")
print("{MARKER}")
"""


def run(call: str, timeout: float = 60.0, body: str = "") -> subprocess.CompletedProcess:
    """Runs ``call`` (or the script ``body``) in a fresh, memory-limited interpreter."""
    code = PRELUDE + (textwrap.dedent(body) if body else EPILOGUE.replace("CALL", call))
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=timeout)


def check(r: subprocess.CompletedProcess, n: int, bytes_needed: bool = True) -> str:
    """The child lived, caught a MemoryError/InvalidInputError, and its message names n."""
    tail = (r.stderr or "")[-600:]
    assert r.returncode == 0 and MARKER in r.stdout, (
        f"the process died (status {r.returncode}, 134 or -6 is an abort): {tail}")
    first = r.stdout.splitlines()[0]
    assert first.startswith(("MemoryError:", "InvalidInputError:")), r.stdout
    assert str(n) in first, f"the message does not name n = {n}: {first}"
    if bytes_needed:
        assert "bytes" in first, f"the message does not give the bytes needed: {first}"
    assert "PanicException" not in r.stderr
    return first


# -- chains that cannot be built -----------------------------------------------------------

@pytest.mark.parametrize("n", [10**9, 2**31, 10**10, 2**62])
def test_uniform_chain_too_large_is_memory_error(n):
    msg = check(run(f"cs.Chain.uniform({n})"), n)
    assert msg.startswith("MemoryError:")
    assert f"{24 * n} bytes" in msg  # lengths, stiffnesses and angles: 3 float64 per link


def test_library_still_usable_after_a_failed_allocation():
    r = run("", body="""
        try:
            cs.Chain.uniform(10**10)
        except MemoryError:
            pass
        print(cs.critical_force(cs.Chain.uniform(4)))
        print("ALIVE")
    """)
    assert r.returncode == 0 and MARKER in r.stdout, r.stderr[-600:]
    assert abs(float(r.stdout.splitlines()[0]) - 0.92400) < 1e-4  # paper Table 3


# -- dense paths at n = 10^5 ---------------------------------------------------------------

DENSE_ABORTS = [
    pytest.param(
        'cs.critical_force(cs.Chain.uniform(BIG), "dense")',
        id="critical_force-dense"),
    pytest.param(
        'cs.critical_force(cs.Chain.uniform(BIG), "paper")',
        id="critical_force-paper"),
    pytest.param(
        'cs.buckling_modes(cs.Chain.uniform(BIG), method="paper")',
        id="buckling_modes-paper"),
    pytest.param(
        'cs.buckling_modes(cs.Chain.uniform(BIG), method="dense")',
        id="buckling_modes-dense"),
]


@pytest.mark.parametrize("call", DENSE_ABORTS)
def test_dense_paths_at_huge_n_raise_and_the_process_lives(call):
    check(run(call), BIG)


def test_tip_stiffness_and_force_control_run_in_o_n_at_huge_n():
    # these run on the O(n) bordered kernels: no n x n matrix, so they give a result
    r = run("", body="""
        c = cs.Chain.uniform(BIG)
        K = cs.tip_stiffness(c, np.full(BIG, 1e-3), -0.1, 0.0)
        e = cs.equilibrium_under_force(c, 0.0, 1e-16)
        print(K[0, 0], K[0, 1], K[1, 0], K[1, 1], e.dy)
        print("ALIVE")
    """)
    assert r.returncode == 0 and MARKER in r.stdout, r.stderr[-600:]
    kxx, kxy, kyx, kyy, dy = map(float, r.stdout.split()[:5])
    assert all(np.isfinite([kxx, kxy, kyx, kyy])) and kxy == pytest.approx(kyx, rel=1e-9)
    # linear response of the straight chain to a tiny transverse tip force: a cantilever of
    # unit-spring joints, tip compliance sum_i k_i^-1 (sum_{j>=i} L_j)^2 = sum_m m^2
    compliance = sum(float(m) ** 2 for m in range(1, BIG + 1))
    assert dy == pytest.approx(1e-16 * compliance, rel=1e-6)


def test_curves_run_in_o_n_at_huge_n():
    # stable curves follow the O(n) bordered kernels: the straight chain bifurcates at the
    # critical force and the batch gives the single call's numbers
    r = run("", body="""
        c = cs.Chain.uniform(BIG)
        a = cs.force_deflection(c, [0.0, 0.1])
        b = cs.force_deflection_curves(np.ones((1, BIG)), np.ones((1, BIG)), None, [0.0, 0.1])
        print(a.events[0].kind, a.events[0].axial_load, cs.critical_force(c),
              a.axial_load[1], b[0].axial_load[1])
        print("ALIVE")
    """)
    assert r.returncode == 0 and MARKER in r.stdout, r.stderr[-600:]
    kind, *loads = r.stdout.split()[:5]
    p_event, p_c, p_single, p_batch = map(float, loads)
    assert kind == "bifurcation" and p_event == pytest.approx(p_c, rel=1e-12)
    assert p_single == p_batch
    # end shortening 0.1 of a column 10^5 long: the load has barely left the critical one
    assert p_c < p_single < p_c * (1 + 1e-5)


def test_all_modes_of_a_huge_chain_is_an_error_up_front():
    check(run("cs.buckling_modes(cs.Chain.uniform(BIG), count=BIG - 1)", timeout=20), BIG)


def test_paths_that_refuse_huge_n_by_design_stay_alive():
    # the grid search serves n <= 6; the batch critical force is O(n) per row
    r = run("cs.equilibria(cs.Chain.uniform(BIG), 0.1)")
    assert r.returncode == 0 and MARKER in r.stdout and "n=100000" in r.stdout, r.stdout
    r = run("", body="""
        f = cs.critical_forces(np.ones((1, BIG)), np.ones((1, BIG)))[0]
        print(f, cs.critical_force(cs.Chain.uniform(BIG)))
        print("ALIVE")
    """)
    assert r.returncode == 0 and MARKER in r.stdout, r.stderr[-600:]
    batch, single = map(float, r.stdout.split()[:2])
    # n unit links with unit joints tend to Euler's column of EI = k L = 1 and length n; the
    # base spring k_1 = 1 is stiff against EI / n, so the column is clamped-pinned:
    # P = x^2 EI / l^2 with x = 4.4934... the first positive root of tan x = x
    assert batch == single and batch == pytest.approx(4.493409457909064**2 / BIG**2, rel=1e-4)


# -- integers too large for the core -------------------------------------------------------

HUGE = 2**70
OVERFLOWS = [
    pytest.param(f"cs.Chain.uniform({HUGE})", "n",
                 id="uniform-n"),
    pytest.param(f"cs.buckling_modes(cs.Chain.uniform(4), count={HUGE})", "count",
                 id="buckling_modes-count"),
    pytest.param(f"cs.critical_forces(np.ones((2, 3)), np.ones((2, 3)), threads={HUGE})", "threads",
                 id="critical_forces-threads"),
    pytest.param(f"cs.equilibria(cs.Chain.uniform(3), 0.1, grid={HUGE})", "grid",
                 id="equilibria-grid"),
    pytest.param(f"cs.force_deflection(cs.Chain.uniform(3), [0.0, 0.1], 'global', grid={HUGE})",
                 "grid",
                 id="force_deflection-grid"),
    pytest.param(f"cs.force_deflection_curves(np.ones((1, 3)), np.ones((1, 3)), None, [0.0, 0.1], "
                 f"'global', grid={HUGE})", "grid",
                 id="force_deflection_curves-grid"),
]


@pytest.mark.parametrize(("call", "name"), OVERFLOWS)
def test_integers_too_large_for_the_core_are_invalid_input(call, name):
    r = run(call)
    assert r.returncode == 0 and MARKER in r.stdout, r.stderr[-600:]
    first = r.stdout.splitlines()[0]
    assert first.startswith("InvalidInputError:") and name in first, first


def test_absurd_thread_count_is_refused_at_once():
    r = run("cs.critical_forces(np.ones((2, 3)), np.ones((2, 3)), threads=2**40)", timeout=20)
    assert r.returncode == 0 and MARKER in r.stdout, r.stderr[-600:]
    assert r.stdout.startswith("InvalidInputError:") and "threads" in r.stdout, r.stdout


def test_cli_curve_with_too_many_points_is_a_one_line_error():
    r = run("", body="""
        from chainstiff.cli import main
        code = main(["curve", "--lengths", "1,1", "--stiffness", "1", "--dx-max", "0.1",
                     "--points", "10000000000"])
        print("EXIT", code)
        print("ALIVE")
    """)
    assert r.returncode == 0 and "EXIT 2" in r.stdout and MARKER in r.stdout, r.stderr[-600:]
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr and "10000000000" in lines[0], r.stderr
