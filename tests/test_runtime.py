"""The library in the runtimes users put it in: fork, Ctrl-C, many threads, pickling and copying,
odd input types, integers and sizes too large for the core, strict JSON.

Whatever can hang, crash or abort runs in a subprocess with a timeout, so that a regression
fails a test instead of killing the suite.
"""

from __future__ import annotations

import copy
import json
import pickle
import signal
import subprocess
import sys
import textwrap
from decimal import Decimal
from fractions import Fraction
from typing import Any, Dict, List

import chainstiff as cs
import numpy as np
import pytest
from chainstiff import _core, cli

TIMEOUT = 120
linux_only = pytest.mark.skipif(sys.platform != "linux", reason="fork and /proc are Linux")


def _run(code: str, timeout: float = TIMEOUT) -> subprocess.CompletedProcess:
    """Runs `code` in a fresh interpreter; fails the test on a timeout (a hang)."""
    try:
        return subprocess.run(
            [sys.executable, "-c", textwrap.dedent(code)],
            capture_output=True, text=True, timeout=timeout,
        )
    except subprocess.TimeoutExpired as e:  # pragma: no cover - the bug this guards against
        pytest.fail(f"subprocess hung for {timeout} s: {e.stdout!r} {e.stderr!r}")


def _last_json(p: subprocess.CompletedProcess) -> Dict[str, Any]:
    assert p.returncode == 0, f"exit {p.returncode}\nstdout: {p.stdout}\nstderr: {p.stderr}"
    return json.loads(p.stdout.strip().splitlines()[-1])


# ----------------------------------------------------------------------------------------
# fork
# ----------------------------------------------------------------------------------------

@linux_only
def test_forked_child_after_a_parallel_call_gets_the_same_numbers() -> None:
    # The reproduction: one parallel call in the parent, then the same call in a forked
    # child used to wait forever for the parent's (absent) pool threads.
    p = _run(
        """
        import json, os, numpy as np, chainstiff as cs
        rng = np.random.default_rng(1)
        L = rng.uniform(0.5, 2.0, (1000, 4)); K = rng.uniform(0.0, 3.0, (1000, 4))
        K[:, 1] += 0.1
        a = cs.critical_forces(L, K)
        q0 = rng.uniform(-0.4, 0.4, (6, 3)); dx = np.linspace(0, 0.6, 7)
        c = cs.force_deflection_curves(L[:6, :3], K[:6, :3] + 0.5, q0, dx)
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:
            os.close(r)
            b = cs.critical_forces(L, K, threads=2)
            d = cs.force_deflection_curves(L[:6, :3], K[:6, :3] + 0.5, q0, dx)
            ok = bool(np.array_equal(a, b) and np.array_equal(c.fx, d.fx, equal_nan=True))
            os.write(w, json.dumps({"same": ok}).encode())
            os._exit(0)
        os.close(w)
        _, status = os.waitpid(pid, 0)
        child = json.loads(os.read(r, 1000).decode())
        # and the parent still works after the fork
        again = bool(np.array_equal(cs.critical_forces(L, K), a))
        print(json.dumps({"status": status, "child": child, "parent_again": again}))
        """,
        timeout=60,
    )
    out = _last_json(p)
    assert out == {"status": 0, "child": {"same": True}, "parent_again": True}


@linux_only
def test_multiprocessing_fork_context_after_parallel_calls() -> None:
    p = _run(
        """
        import json, multiprocessing as mp, numpy as np, chainstiff as cs
        L = np.ones((2000, 5)); K = np.linspace(1, 2, 10000).reshape(2000, 5)

        def work(i):
            return float(cs.critical_forces(L[i::4], K[i::4]).sum())

        if __name__ == "__main__":
            parent = [work(i) for i in range(4)]
            with mp.get_context("fork").Pool(2) as pool:
                child = pool.map(work, range(4))
            print(json.dumps({"parent": parent, "child": child}))
        """,
        timeout=60,
    )
    out = _last_json(p)
    assert out["child"] == out["parent"]
    # an independent check of the numbers themselves: the NumPy reference on one row
    ref = cs.reference.critical_force((np.ones(5), np.linspace(1, 2, 10000)[:5]))
    assert cs.critical_forces(np.ones((1, 5)), np.linspace(1, 2, 10000)[None, :5])[0] == pytest.approx(
        ref, rel=1e-10)


# ----------------------------------------------------------------------------------------
# Ctrl-C
# ----------------------------------------------------------------------------------------

_SIGINT = """
import json, os, signal, sys, threading, time
import numpy as np
import chainstiff as cs
{setup}
fired = []
def fire():
    time.sleep(0.5)
    fired.append(time.perf_counter())
    os.kill(os.getpid(), signal.SIGINT)
threading.Thread(target=fire, daemon=True).start()
t0 = time.perf_counter()
try:
    {call}
    out = {{"interrupted": False, "seconds": time.perf_counter() - t0}}
except KeyboardInterrupt:
    out = {{"interrupted": True, "latency": time.perf_counter() - fired[0]}}
# the library is usable afterwards
out["after"] = cs.critical_force(cs.Chain.uniform(4))
out["after_batch"] = float(cs.critical_forces(np.ones((600, 4)), np.ones((600, 4)))[0])
print(json.dumps(out))
"""

_LONG_CALLS = {
    "force_deflection_curves(40000 chains)": (
        "rng = np.random.default_rng(0); B = 40000\n"
        "L = np.ones((B, 6)); K = np.ones((B, 6)); q0 = rng.uniform(-0.5, 0.5, (B, 6))\n"
        "dx = np.linspace(0, 2.0, 121)",
        "cs.force_deflection_curves(L, K, q0, dx)",
    ),
    "force_deflection(n=10**5)": (
        "rng = np.random.default_rng(0); n = 10**5\n"
        "c = cs.Chain(np.ones(n), np.ones(n), rng.uniform(-0.01, 0.01, n))",
        "cs.force_deflection(c, np.linspace(0, 0.5 * n, 201))",
    ),
    "force_deflection(6 links, follow='global')": (
        "c = cs.Chain([1] * 6, [1] * 6, [0.2, -0.3, 0.25, -0.1, 0.3, -0.2])",
        "cs.force_deflection(c, np.linspace(0, 2.0, 2001), follow='global')",
    ),
    "critical_force(uniform(5000), 'dense')": (
        "c = cs.Chain.uniform(5000)",
        "cs.critical_force(c, 'dense')",
    ),
    "buckling_modes(uniform(10**5), count=1000)": (
        "c = cs.Chain.uniform(10**5)",
        "cs.buckling_modes(c, count=1000)",
    ),
    "buckling_modes(uniform(8000)), every mode": (
        "c = cs.Chain.uniform(8000)",
        "cs.buckling_modes(c)",
    ),
    "critical_forces(20 x 500000 x 50)": (
        "L = np.ones((500_000, 50))",
        "for _ in range(20): cs.critical_forces(L, L)",
    ),
}


@linux_only
@pytest.mark.parametrize("name", list(_LONG_CALLS))
def test_ctrl_c_stops_a_long_call_promptly_and_leaves_the_process_usable(name: str) -> None:
    setup, call = _LONG_CALLS[name]
    p = _run(_SIGINT.format(setup=setup, call=call))
    out = _last_json(p)
    assert out["interrupted"], f"{name} finished before the signal: {out}"
    # Typically 0.02-0.12 s; generous here because the machine running the tests is shared.
    assert out["latency"] < 2.0, out
    assert out["after"] == pytest.approx(0.9240275912959031, rel=1e-12)  # paper Table 3
    assert out["after_batch"] == pytest.approx(0.9240275912959031, rel=1e-12)
    assert "PanicException" not in p.stderr
    print(f"interrupt latency of {name}: {out['latency']:.3f} s")


@linux_only
def test_signals_during_import_and_first_array_calls_are_keyboard_interrupts_not_panics() -> None:
    # A signal whose handler raises KeyboardInterrupt, at a different moment of the import and
    # the first array-returning calls of each fresh process: the outcome is a finished run or
    # a KeyboardInterrupt, never a PanicException (NumPy's C API is loaded at import, where a
    # failure is a clean ImportError, not lazily inside a call).
    code = """
        import json, os, signal, sys
        def handler(signum, frame):
            raise KeyboardInterrupt
        signal.signal(signal.SIGALRM, handler)
        out = "finished"
        try:
            try:
                signal.setitimer(signal.ITIMER_REAL, float(sys.argv[1]))
                import numpy as np
                import chainstiff as cs
                c = cs.Chain.uniform(5)
                c.lengths
                cs.critical_forces(np.ones((2, 3)), np.ones((2, 3)))
                cs.buckling_modes(c)
                cs.force_deflection(cs.Chain([1, 1, 1], [1, 1, 1], [0.2, -0.3, 0.1]), [0, 0.1])
            finally:
                signal.setitimer(signal.ITIMER_REAL, 0)
        except BaseException as e:
            out = type(e).__name__
        print(json.dumps(out))
    """
    outcomes = set()
    for delay in np.linspace(0.005, 0.5, 12):
        p = subprocess.run([sys.executable, "-c", textwrap.dedent(code), str(delay)],
                           capture_output=True, text=True, timeout=60)
        assert "PanicException" not in p.stderr and "panicked" not in p.stderr, p.stderr
        # (after a KeyboardInterrupt inside an import CPython may still exit with -SIGINT)
        assert p.returncode in (0, -signal.SIGINT), (p.returncode, p.stderr)
        outcomes.add(json.loads(p.stdout.strip().splitlines()[-1]))
    assert outcomes <= {"finished", "KeyboardInterrupt", "ImportError"}, outcomes


# ----------------------------------------------------------------------------------------
# threads
# ----------------------------------------------------------------------------------------

@linux_only
def test_many_distinct_thread_counts_leave_a_bounded_number_of_threads() -> None:
    p = _run(
        """
        import json, os, time, numpy as np, chainstiff as cs
        def threads():
            with open("/proc/self/status") as fh:
                return int(next(l for l in fh if l.startswith("Threads:")).split()[1])
        L = np.ones((700, 4)); K = np.ones((700, 4))
        ref = cs.critical_forces(L, K, threads=1)
        same = True
        values = list(range(1, 41)) + [64, 100, 128, 200, 256]
        for t in values:
            same &= bool(np.array_equal(cs.critical_forces(L, K, threads=t), ref))
        for _ in range(100):  # evicted pools' workers exit asynchronously
            if threads() <= 1 + 256 + 4:
                break
            time.sleep(0.05)
        print(json.dumps({"threads": threads(), "same": same, "ref": float(ref[0])}))
        """,
        timeout=90,
    )
    out = _last_json(p)
    assert out["same"]
    assert out["ref"] == pytest.approx(0.9240275912959031, rel=1e-12)
    # the cached pools hold at most MAX_THREADS (256) workers in all; before the fix each
    # distinct value kept its pool for the life of the process (here 1 + ... + 40 + 748)
    assert out["threads"] <= 1 + _core.MAX_THREADS + 4, out
    print("threads after the threads test:", out["threads"])


@pytest.mark.parametrize("threads", [0, -1, _core.MAX_THREADS + 1, 3000, 2**70])
def test_threads_out_of_range_is_invalid_input(threads: int) -> None:
    L = np.ones((3, 4))
    with pytest.raises(cs.InvalidInputError, match="threads"):
        cs.critical_forces(L, L, threads=threads)


def test_threads_at_the_maximum_works() -> None:
    L = np.ones((3, 4))
    got = cs.critical_forces(L, L, threads=_core.MAX_THREADS)
    assert got == pytest.approx([0.9240275912959031] * 3, rel=1e-12)


# ----------------------------------------------------------------------------------------
# values, hashing, pickling
# ----------------------------------------------------------------------------------------

def test_chain_hash_agrees_with_eq_for_signed_zeros() -> None:
    a, b = cs.Chain([1, 1], [0.0, 1]), cs.Chain([1, 1], [-0.0, 1])
    assert a == b and hash(a) == hash(b)
    c, d = cs.Chain([1, 1], [1, 1], [0.0, 0.2]), cs.Chain([1, 1], [1, 1], [-0.0, 0.2])
    assert c == d and hash(c) == hash(d)
    assert len({a, b, c, d}) == 2
    assert cs.Chain([1, 1], [1, 1]) != cs.Chain([1, 1], [1, 2])


def _results() -> List[Any]:
    chain3 = cs.Chain([1, 1, 1], [0, 1, 1], [0.3, -0.5, 0.2])
    L = np.ones((3, 3))
    K = np.array([[0, 1, 1], [1, 1, 1.0], [1, 2, 1.0]])
    q0 = np.array([[-0.3, 0.5, 0.4], [0.2, -0.4, 0.3], [0.1, 0.2, -0.3]])
    curves = cs.force_deflection_curves(L, K, q0, np.linspace(0, 0.3, 4))
    straight = cs.force_deflection(cs.Chain.uniform(3), np.linspace(0, 1, 11))
    paper = cs.buckling_modes(cs.Chain.uniform(4), method="paper")
    eq_straight = cs.equilibria(cs.Chain.uniform(3), 0.1)[0]
    return [
        curves, curves[0], straight, straight.events[0], paper, paper.modes[1],
        cs.buckling_modes(cs.Chain.uniform(5)),
        eq_straight, cs.equilibrium_under_force(chain3, -0.1, 0.05),
    ]


@pytest.mark.parametrize("how", ["pickle", "deepcopy", "copy"])
def test_copies_of_results_are_equal_and_their_arrays_stay_read_only(how: str) -> None:
    dup = {"pickle": lambda o: pickle.loads(pickle.dumps(o)), "deepcopy": copy.deepcopy,
           "copy": copy.copy}[how]
    kinds = set()
    for obj in _results():
        cp = dup(obj)
        kinds.add(type(obj).__name__)
        assert cp == obj and not (cp != obj)
        arrays = [v for v in vars(cp).values() if isinstance(v, np.ndarray)]
        arrays += [a for m in getattr(cp, "modes", ()) for a in (m.angles,)]
        arrays += [a for ev in getattr(cp, "events", ()) if not isinstance(ev, tuple)
                   for a in (ev.angles_before, ev.angles_after)]
        assert arrays or type(obj).__name__ == "BucklingAnalysis"
        for a in arrays:
            assert not a.flags.writeable, type(obj).__name__
            with pytest.raises(ValueError):
                a.flat[0] = 1.0
    assert kinds == {"Curves", "Curve", "Event", "BucklingAnalysis", "Mode", "Equilibrium"}


def test_results_compare_by_value() -> None:
    r1, r2 = _results(), _results()
    for a, b in zip(r1, r2):
        assert a == b  # recomputed: the same numbers, another object
    # NaN-aware: the tip stiffness of a straight equilibrium (if degenerate) is NaN in both
    e = r1[7]
    assert e == copy.deepcopy(e)
    # a differing field makes them unequal
    m = r1[5]
    assert m != cs.Mode(m.load * (1 + 1e-15) + 1e-300, m.angles, m.transverse_reaction,
                        m.energy_factor, m.half_waves, m.signs, m.label, m.stable) or m.load == 0
    assert r1[4] != r1[6] and r1[0] != r1[1] and r1[0] != "Curves"
    with pytest.raises(TypeError):
        hash(r1[5])


def test_curves_slicing_returns_curves() -> None:
    curves = _results()[0]
    tail = curves[1:]
    assert isinstance(tail, cs.Curves) and len(tail) == 2
    assert tail[0] == curves[1] and tail[-1] == curves[2]
    assert np.array_equal(tail.fx, curves.fx[1:])
    assert [c.events for c in curves[::2]] == [curves[0].events, curves[2].events]
    assert curves[np.int64(1)] == curves[1]
    with pytest.raises(TypeError, match="integers .* or slices"):
        curves[[0, 1]]  # type: ignore[call-overload]
    with pytest.raises(IndexError):
        curves[3]


# ----------------------------------------------------------------------------------------
# input types, reprs
# ----------------------------------------------------------------------------------------

_BAD: Dict[str, Any] = {
    "complex": np.array([1 + 1j, 1.0]),
    "complex zero imaginary": np.array([1.0, 1.0], dtype=complex),
    "datetime64": np.array(["2020-01-01", "2020-01-02"], dtype="datetime64[D]"),
    "timedelta64": np.array([1, 2], dtype="timedelta64[s]"),
    "strings": ["1", "2"],
    "bools": [True, True],
    "objects": np.array([1.0, None], dtype=object),
    "decimals": [Decimal(1), Decimal(2)],
}


@pytest.mark.parametrize("kind", list(_BAD))
def test_non_real_inputs_are_rejected_naming_the_argument(kind: str) -> None:
    bad = _BAD[kind]
    with pytest.raises(cs.InvalidInputError, match="lengths"):
        cs.Chain(bad, [1, 1])
    with pytest.raises(cs.InvalidInputError, match="initial_angles"):
        cs.Chain([1, 1], [1, 1], bad)
    with pytest.raises(cs.InvalidInputError, match="stiffness"):
        cs.critical_forces(np.ones((1, 2)), np.asarray(bad).reshape(1, 2))
    with pytest.raises(cs.InvalidInputError, match="dx_values"):
        cs.force_deflection(cs.Chain.uniform(2), bad)
    with pytest.raises(cs.InvalidInputError, match="lengths"):
        cs.force_deflection_curves(np.asarray(bad).reshape(1, 2), np.ones((1, 2)), None, [0, 0.1])


def test_complex_scalars_are_rejected() -> None:
    with pytest.raises(cs.InvalidInputError, match="dx"):
        cs.equilibria(cs.Chain.uniform(3), np.complex128(0.1 + 0.1j))  # type: ignore[arg-type]
    with pytest.raises(cs.InvalidInputError, match="fx"):
        cs.equilibrium_under_force(cs.Chain.uniform(3), 1j, 0.0)  # type: ignore[arg-type]


def test_exact_real_numbers_are_accepted() -> None:
    lengths: Any = [Fraction(1, 2), np.float32(1.5)]
    c = cs.Chain(lengths, np.array([1, 2], dtype=np.int8))
    assert c.lengths.tolist() == [0.5, 1.5] and c.stiffness.tolist() == [1.0, 2.0]
    # checked against the independent NumPy reference
    ref = cs.reference.critical_force(([0.5, 1.5], [1.0, 2.0]))
    assert cs.critical_force(c) == pytest.approx(ref, rel=1e-12)


@pytest.mark.parametrize("value", [1e-7, 1.234567e-12, 3.3e-5, 123456789.0, 0.1, 2.5])
def test_chain_repr_keeps_significant_digits(value: float) -> None:
    r = repr(cs.Chain([value, 1.0], [1.0, value]))
    inner = r[r.index("lengths=[") + 9:]
    printed = float(inner[:inner.index(",")])
    assert printed == pytest.approx(value, rel=1e-5), r
    assert "lengths=[0," not in r


def test_result_reprs_keep_small_values() -> None:
    e = cs.Event("snap", 1, 1e-7, 2e-8, 1.0, 0.5, np.array([1e-7, 1.0]), np.array([0.0, 2e-9]))
    assert "1e-07" in repr(e) and "2e-08" in repr(e)
    eq = cs.Equilibrium(np.array([1e-7, 0.5]), -1e-8, 0.0, 1e-8, 1e-9, "min", True, "U+", 1e-7, 0.0)
    assert "1.0000e-07" in repr(eq) or "1e-07" in repr(eq), repr(eq)


# ----------------------------------------------------------------------------------------
# integers and sizes too large for the core
# ----------------------------------------------------------------------------------------

@pytest.mark.parametrize(
    "call",
    [
        lambda: cs.Chain.uniform(2**70),
        lambda: cs.Chain.uniform(-(2**70)),
        lambda: cs.buckling_modes(cs.Chain.uniform(4), count=2**70),
        lambda: cs.critical_forces(np.ones((3, 4)), np.ones((3, 4)), threads=2**70),
        lambda: _core.critical_forces(np.ones((3, 4)), np.ones((3, 4)), None, "raise", 2**70),
        lambda: _core.critical_forces(np.ones((3, 4)), np.ones((3, 4)), None, "raise", 0, 2**70),
        lambda: _core.critical_forces(np.ones((3, 4)), np.ones((3, 4)), None, "raise", -1),
        lambda: cs.equilibria(cs.Chain.uniform(3), 0.1, grid=2**70),
        lambda: cs.force_deflection(cs.Chain.uniform(3), [0, 0.1], follow="global", grid=2**70),
        lambda: cs.Chain.uniform(4.0),  # type: ignore[arg-type]
        lambda: cs.Chain.uniform(True),
    ],
)
def test_integers_the_core_cannot_take_are_invalid_input(call: Any) -> None:
    with pytest.raises(cs.InvalidInputError):
        call()


def test_sizes_that_cannot_fit_are_errors_in_a_live_process() -> None:
    p = _run(
        """
        import json, chainstiff as cs
        out = {}
        for name, f in [
            ("uniform(10**10)", lambda: cs.Chain.uniform(10**10)),
            ("uniform(2**62)", lambda: cs.Chain.uniform(2**62)),
            ("uniform(2**63 - 1)", lambda: cs.Chain.uniform(2**63 - 1)),
            ("modes(10**5, 99999)", lambda: cs.buckling_modes(cs.Chain.uniform(10**5), count=99999)),
        ]:
            try:
                f()
                out[name] = ["no error", ""]
            except (MemoryError, cs.InvalidInputError) as e:
                out[name] = [type(e).__name__, str(e)]
        out["alive"] = cs.critical_force(cs.Chain.uniform(4))
        print(json.dumps(out))
        """,
        timeout=60,
    )
    out = _last_json(p)
    assert out.pop("alive") == pytest.approx(0.9240275912959031, rel=1e-12)
    for name, (kind, msg) in out.items():
        assert kind == "MemoryError", (name, kind, msg)
        assert "links" in msg and "bytes" in msg, msg
    assert "10000000000 links" in out["uniform(10**10)"][1]
    assert "240000000000 bytes" in out["uniform(10**10)"][1]  # 3 arrays x 8 bytes x n
    assert "count=" in out["modes(10**5, 99999)"][1]


# ----------------------------------------------------------------------------------------
# strict JSON from the command line
# ----------------------------------------------------------------------------------------

def _strict(text: str) -> Any:
    def refuse(c: str) -> Any:
        raise ValueError(f"non-standard JSON constant {c}")
    return json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize(
    "argv",
    [
        ["critical", "--lengths", "1,1,1,1", "--stiffness", "1", "--json"],
        ["critical", "--lengths", "1,1,1", "--stiffness", "0,0,1", "--json"],  # mechanism
        ["modes", "--lengths", "1,1,1,1", "--stiffness", "1", "--method", "paper", "--json"],
        ["modes", "--lengths", "1,1,1", "--stiffness", "0,0,1", "--json"],
        ["curve", "--lengths", "1,1,1", "--stiffness", "1", "--dx-max", "0.5", "--points", "6",
         "--json"],
        ["curve", "--lengths", "1,1,1", "--stiffness", "1", "--dx-max", "0.5", "--points", "6",
         "--format", "json"],
    ],
)
def test_cli_json_is_strict(argv: List[str], capsys: pytest.CaptureFixture) -> None:
    assert cli.main(argv) == 0
    data = _strict(capsys.readouterr().out)
    assert isinstance(data, dict)
    if argv[0] == "curve":
        # the straight state's tangent stiffness is infinite: null in strict JSON
        assert data["points"][0]["stiffness"] is None
        assert data["points"][0]["dx"] == 0.0
        assert data["events"][0]["kind"] == "bifurcation"
        # the bifurcation load of the uniform 3-link chain, checked against the reference
        ref = cs.reference.critical_force(([1.0] * 3, [1.0] * 3))
        assert data["events"][0]["axial_load"] == pytest.approx(ref, rel=1e-8)
    if argv[0] == "critical" and "0,0,1" not in argv:
        assert data["critical_force"] == pytest.approx(0.9240275912959031, rel=1e-12)


def test_cli_json_writes_non_finite_numbers_as_null() -> None:
    text = cli._dumps({"a": float("inf"), "b": [np.float64("nan"), 1.5], "c": np.array([-np.inf, 2])})
    assert _strict(text) == {"a": None, "b": [None, 1.5], "c": [None, 2.0]}
    group: Any = cli.build_parser()._subparsers
    sub = group._group_actions[0].choices["curve"]
    assert "null" in sub.format_help()

