"""Arbitrary arguments to every public function and every CLI command: a result or one of the
library's documented exceptions, never a panic, a SystemError, an OverflowError or a crash.

Documented exceptions: ``InvalidInputError`` and ``UnreachableError`` (``ValueError``s),
``ConvergenceError`` (an ``ArithmeticError``), ``TypeError`` for an argument of the wrong type
and ``MemoryError`` for a size that cannot be allocated. ``pyo3_runtime.PanicException``
derives from ``BaseException``, so the checks below catch ``BaseException`` and let only
``KeyboardInterrupt`` through. The CLI exits 0, or 2 with a one-line error and no traceback.

Sizes stay small so that every example is fast; sizes that cannot fit are in
``test_memory.py`` (in a subprocess).
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import tempfile

import chainstiff as cs
import numpy as np
import pytest
from chainstiff.cli import main
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

DOCUMENTED = (cs.InvalidInputError, cs.UnreachableError, cs.ConvergenceError, TypeError,
              MemoryError)

#: CHAINSTIFF_FUZZ_SCALE=10 runs ten times as many (random, not derandomized) examples
SCALE = int(os.environ.get("CHAINSTIFF_FUZZ_SCALE", "1"))
FUZZ = settings(max_examples=120 * SCALE, deadline=None, derandomize=SCALE == 1,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def outcome(f, *args, **kw):
    """Calls f; its value, or None after a documented exception. Anything else fails, with the
    exception's type in the message (a PanicException is a BaseException)."""
    try:
        return f(*args, **kw)
    except DOCUMENTED:
        return None
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # noqa: B036 - a PanicException must be reported, not escape
        pytest.fail(f"{getattr(f, '__name__', f)}{args!r:.300} {kw!r:.200} raised "
                    f"{type(e).__module__}.{type(e).__name__}: {e}")


# -- strategies ------------------------------------------------------------------------------

specials = st.sampled_from([math.nan, math.inf, -math.inf, -0.0, 0.0, 5e-324, 1e-300, 1e300,
                            -1.0, 1e-101, 1e101, 2.2250738585072014e-308, 1.7976931348623157e308])
floats = st.one_of(st.floats(1e-2, 1e2), specials, st.floats(allow_nan=True, allow_infinity=True))
small_ints = st.integers(-3, 12)
#: integers that fit the core's 64-bit arguments (2**70 and friends: test_huge_integers...)
ints64 = st.one_of(small_ints, st.sampled_from([-2**63, 2**31, 2**62, 2**63 - 1]))


def arrays(max_len: int = 6):
    """Array-likes of every kind a user might pass where a 1-D float array is expected."""
    flat = st.lists(floats, max_size=max_len)
    return st.one_of(
        flat,
        flat.map(tuple),
        flat.map(lambda v: np.array(v, dtype=float)),
        st.lists(st.lists(floats, max_size=3), max_size=3),  # nested (ragged or 2-D)
        st.lists(small_ints, max_size=max_len).map(lambda v: np.array(v, dtype=np.int64)),
        st.lists(st.integers(), max_size=3),  # arbitrary-size ints
        st.sampled_from([
            [], (), np.array([]), np.zeros((0, 3)), np.ones((2, 2)), np.ones((2, 2, 2)),
            np.array(3.0), "abc", "1,2", b"12", None, 1.0, 2, True, {"a": 1}, {1, 2},
            np.array([1 + 1j, 1.0]), np.array(["1", "2"]), np.array([1.0, None], dtype=object),
            np.array(["2020-01-01", "2020-01-02"], dtype="datetime64[D]"),
            np.ones(3, dtype=np.float32), np.ones(3, dtype=bool), object(), [[1, 1], [1]],
            np.ones(6)[::2], np.asfortranarray(np.ones((3, 3))),
        ]),
    )


junk = st.one_of(floats, ints64, st.text(max_size=8), st.none(), st.booleans(),
                 st.sampled_from([[], [1.0], (1, 2), {"x": 1}, b"x", object(), np.ones(2),
                                  np.float64(1.0), np.int64(3), 1 + 2j]))


@st.composite
def chains(draw, max_n: int = 5):
    """Mostly valid chains (any magnitude, passive joints, bent shapes), sometimes junk."""
    n = draw(st.integers(2, max_n))
    unit = draw(st.one_of(st.just(1.0), st.floats(1e-50, 1e50)))
    L = [unit * draw(st.floats(0.5, 2.0)) for _ in range(n)]
    k = draw(st.lists(st.one_of(st.floats(1e-2, 1e2), st.just(0.0)), min_size=n, max_size=n))
    q0 = draw(st.one_of(st.none(), st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n)))
    chain = outcome(cs.Chain, L, k, q0)
    return chain if chain is not None else cs.Chain.uniform(n)


chain_or_junk = st.one_of(chains(), junk, st.tuples(arrays(), arrays()))
methods = st.one_of(st.sampled_from(["auto", "paper", "dense", "banded"]), junk)
follows = st.one_of(st.sampled_from(["stable", "global"]), junk)


# -- the library ---------------------------------------------------------------------------

@FUZZ
@given(arrays(), arrays(), st.one_of(st.none(), arrays()))
def test_chain_constructor(L, k, q0):
    c = outcome(cs.Chain, L, k, q0)
    if c is not None:
        assert c.n >= 2 and np.all(c.lengths > 0) and np.all(np.isfinite(c.initial_angles))
        assert c == cs.Chain(c.lengths, c.stiffness, c.initial_angles)
        repr(c), hash(c), len(c)


@FUZZ
@given(st.one_of(st.integers(-3, 10**4), st.sampled_from([2**45, 2**62, 2**63 - 1]), junk),
       floats, floats, st.one_of(st.booleans(), junk))
def test_chain_uniform(n, length, stiffness, passive):
    if isinstance(n, int) and 10**4 < n < 2**45:
        n = 2**45  # in between, the arrays may fit one by one: test_memory.py, in a subprocess
    c = outcome(cs.Chain.uniform, n, length, stiffness, passive)
    if c is not None:
        assert c.n == n and c.is_straight


@FUZZ
@given(chain_or_junk, methods, st.one_of(st.none(), ints64, junk))
def test_buckling(chain, method, count):
    f = outcome(cs.critical_force, chain, method)
    if f is not None:
        assert isinstance(f, float) and math.isfinite(f) and f >= 0.0
    a = outcome(cs.buckling_modes, chain, method, count)
    if a is not None:
        assert math.isfinite(a.critical_force) and len(a.modes) >= 1
        for m in a.modes:
            assert math.isfinite(m.load) and np.all(np.isfinite(m.angles))


@FUZZ
@given(arrays(8), arrays(8), st.one_of(st.none(), st.integers(-2, 4), junk),
       st.one_of(st.sampled_from(["raise", "nan"]), junk), st.booleans())
def test_critical_forces(L, k, threads, on_invalid, progress):
    out = outcome(cs.critical_forces, L, k, threads, on_invalid, progress)
    if out is not None:
        # one force per row: a 1-D lengths/stiffness pair is a single chain
        assert np.ndim(out) == max(np.ndim(L), np.ndim(k)) - 1
        assert np.all(np.isnan(out) | (out >= 0.0))
        if on_invalid == "raise":
            assert np.all(np.isfinite(out))


@FUZZ
@given(chain_or_junk, floats, floats, st.one_of(st.none(), st.integers(-2, 15), junk), floats)
def test_equilibria(chain, dx, dy, grid, span):
    if isinstance(chain, cs.Chain) and isinstance(dx, float) and math.isfinite(dx):
        dx = dx % (1.5 * chain.total_length)  # mostly reachable targets
    eqs = outcome(cs.equilibria, chain, dx, dy, grid=grid, span=span)
    for e in eqs or []:
        assert np.all(np.isfinite(e.angles)) and math.isfinite(e.fx) and math.isfinite(e.energy)


@FUZZ
@given(chain_or_junk, floats, floats, st.one_of(st.none(), arrays()))
def test_equilibrium_under_force(chain, fx, fy, start):
    e = outcome(cs.equilibrium_under_force, chain, fx, fy, start)
    if e is not None:
        assert np.all(np.isfinite(e.angles)) and e.kind in ("min", "saddle", "max")


@FUZZ
@given(chain_or_junk, arrays(), floats, floats)
def test_tip_stiffness(chain, angles, fx, fy):
    K = outcome(cs.tip_stiffness, chain, angles, fx, fy)
    if K is not None:
        assert K.shape == (2, 2)


sweeps = st.one_of(
    st.tuples(st.floats(0.0, 0.2), st.floats(0.01, 0.2), st.integers(1, 4)).map(
        lambda t: [t[0] + t[1] * i for i in range(t[2])]),
    arrays(4),
)
options = st.fixed_dictionaries({}, optional={
    "dy": st.one_of(st.floats(-0.2, 0.2), floats, junk),
    "grid": st.one_of(st.none(), st.integers(-1, 9), junk),
    "span": st.one_of(floats, junk),
    "quasi_ratio": st.one_of(floats, junk),
    "quasi_window": st.one_of(floats, junk),
})


@settings(FUZZ, max_examples=80 * SCALE)
@given(st.one_of(chains(4), junk), sweeps, follows, options)
def test_force_deflection(chain, dxs, follow, opts):
    if isinstance(chain, cs.Chain) and isinstance(dxs, list):
        dxs = [v * chain.total_length if isinstance(v, float) else v for v in dxs]
    c = outcome(cs.force_deflection, chain, dxs, follow, **opts)
    if c is not None:
        assert len(c) == len(np.atleast_1d(np.asarray(dxs, dtype=float)))
        assert np.all(np.isfinite(c.axial_load)) and np.all(np.isfinite(c.angles))


@settings(FUZZ, max_examples=60 * SCALE)
@given(st.one_of(st.integers(0, 3).map(lambda b: np.ones((b, 3))), arrays()),
       st.one_of(st.integers(0, 3).map(lambda b: np.ones((b, 3))), arrays()),
       st.one_of(st.none(), st.integers(0, 3).map(lambda b: np.full((b, 3), 0.2)), arrays()),
       sweeps, follows, options)
def test_force_deflection_curves(L, k, q0, dxs, follow, opts):
    c = outcome(cs.force_deflection_curves, L, k, q0, dxs, follow, **opts)
    if c is not None:
        assert c.axial_load.shape[0] == len(c)
        for b in range(len(c)):
            assert len(c[b]) == c.axial_load.shape[1]


# -- integers too large for the core -------------------------------------------------------

HUGE = [2**64, 2**70, -2**70]


_HUGE_CALLS = [
    ("uniform-n", lambda v: cs.Chain.uniform(v), HUGE),
    ("count", lambda v: cs.buckling_modes(cs.Chain.uniform(3), count=v), HUGE),
    # negative thread counts are refused in Python (_buckling.critical_forces) already
    ("threads", lambda v: cs.critical_forces(np.ones((2, 3)), np.ones((2, 3)), threads=v),
     HUGE[:2]),
    ("grid", lambda v: cs.equilibria(cs.Chain.uniform(3), 0.1, grid=v), HUGE),
    ("loads-count", lambda v: cs.buckling_loads(np.ones((2, 3)), np.ones((2, 3)), count=v), HUGE),
    ("loads-threads", lambda v: cs.buckling_loads(np.ones((2, 3)), np.ones((2, 3)), threads=v),
     HUGE[:2]),
    ("gradient-threads", lambda v: cs.critical_forces(np.ones((2, 3)), np.ones((2, 3)), threads=v,
                                                      gradient=True), HUGE[:2]),
    ("curves-grid", lambda v: cs.force_deflection_curves(np.ones((2, 3)), np.ones((2, 3)), None,
                                                         [0.0, 0.1], "global", grid=v), HUGE),
]


@pytest.mark.parametrize(("call", "v"), [
    pytest.param(call, v, id=f"{name}-{v}")
    for name, call, values in _HUGE_CALLS for v in values
])
def test_huge_integers_are_invalid_input(call, v):
    with pytest.raises(cs.InvalidInputError):
        call(v)


@pytest.mark.parametrize("call", [
    lambda: cs.equilibria(cs.Chain.uniform(3), 2**1024),
    lambda: cs.equilibrium_under_force(cs.Chain.uniform(3), -(2**1024), 0.0),
    lambda: cs.tip_stiffness(cs.Chain.uniform(3), [0.1, -0.2, 0.1], 2**1024, 0.0),
    lambda: cs.force_deflection(cs.Chain.uniform(3), [0.0, 0.1], dy=2**1024),
], ids=["equilibria-dx", "under_force-fx", "tip_stiffness-fx", "force_deflection-dy"])
def test_integers_beyond_float_range_are_invalid_input(call):
    with pytest.raises(cs.InvalidInputError):
        call()


# -- the command line ----------------------------------------------------------------------

def cli(argv):
    """Runs the CLI in-process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as e:  # argparse: usage errors and --help
            code = e.code if isinstance(e.code, int) else 2
        except KeyboardInterrupt:
            raise
        except BaseException as e:  # noqa: B036
            pytest.fail(f"chainstiff {argv!r} raised {type(e).__name__}: {e}")
    return code, out.getvalue(), err.getvalue()


def check_cli(argv, row_errors=False):
    """0, or 2 with a one-line error; with ``row_errors`` (sweep) also 1 with a summary line."""
    code, out, err = cli(argv)
    assert code in ((0, 1, 2) if row_errors else (0, 2)), (argv, code, err)
    assert "Traceback" not in err, (argv, err)
    if code == 1:
        assert re.search(r"\d+ designs computed, \d+ bad rows", err), (argv, err)
    if code == 2:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        # the library's own errors are one line; argparse's are its usage then one line
        errors = [ln for ln in lines if not ln.startswith(("usage:", " "))]
        assert len(errors) == 1 and "error" in errors[0], (argv, err)
    return code, out, err


number_lists = st.one_of(
    st.lists(st.sampled_from(["1", "2", "0", "-1", "0.5", "nan", "inf", "-inf", "1e309", "1e-320",
                              "1e300", "abc", "", " ", "1;1", "0x1p3", "1_0", "٣"]),
             min_size=0, max_size=5).map(",".join),
    st.text(max_size=10),
)
int_text = st.one_of(st.integers(-3, 6).map(str), st.sampled_from(["2**70", "1180591620717411303424",
                                                                   "-9223372036854775809", "x", "",
                                                                   "3.5", "1e3"]))
float_text = st.one_of(st.floats(-1, 3).map(repr), st.sampled_from(["nan", "inf", "-inf", "1e309",
                                                                    "x", "", "-0"]))


@st.composite
def cli_args(draw):
    cmd = draw(st.sampled_from(["critical", "modes", "curve"]))
    argv = [cmd]
    if draw(st.booleans()) or True:
        argv += ["--lengths", draw(st.one_of(st.just("1,1,1"), number_lists))]
    if draw(st.integers(0, 9)):
        argv += ["--stiffness", draw(st.one_of(st.just("1"), st.just("0,1,1"), number_lists))]
    if cmd in ("critical", "modes") and draw(st.booleans()):
        argv += ["--method", draw(st.sampled_from(["auto", "paper", "dense", "banded", "qr", ""]))]
    if cmd == "modes" and draw(st.booleans()):
        argv += ["--count", draw(int_text)]
    if cmd == "curve":
        if draw(st.integers(0, 9)):
            argv += ["--dx-max", draw(float_text)]
        if draw(st.booleans()):
            argv += ["--dx-min", draw(float_text)]
        if draw(st.booleans()):
            # --points beyond a few thousand is slow, beyond 10**9 a MemoryError: test_memory.py
            argv += ["--points", draw(st.sampled_from(["-1", "0", "1", "2", "3", "x", "2**70",
                                                       "1180591620717411303424"]))]
        if draw(st.booleans()):
            argv += ["--initial-angles", draw(number_lists)]
        if draw(st.booleans()):
            argv += ["--follow", draw(st.sampled_from(["stable", "global", "x"]))]
        if draw(st.booleans()):
            argv += ["--format", draw(st.sampled_from(["csv", "json", "xml"]))]
    if draw(st.booleans()):
        argv.append("--json")
    if draw(st.integers(0, 20)) == 0:
        argv.append(draw(st.sampled_from(["--bogus", "extra", "-h"])))
    return argv


@settings(FUZZ, max_examples=150 * SCALE)
@given(cli_args())
def test_cli_commands(argv):
    check_cli(argv)


csv_cells = st.one_of(st.sampled_from(["1", "0", "-1", "nan", "inf", "", "x", "1;1", "1e309",
                                       "2**70", '"1,1"', "1.5"]), st.text(max_size=6))


@st.composite
def design_files(draw):
    header = draw(st.one_of(
        st.just("L1,L2,L3,k1,k2,k3"), st.just("lengths,stiffness"), st.just("L1,k1"),
        st.just(""), st.just("a,b"), st.text(max_size=12)))
    ncol = max(1, header.count(",") + 1)
    rows = draw(st.lists(st.lists(csv_cells, min_size=0, max_size=ncol + 1).map(",".join),
                         max_size=4))
    return "\n".join([header, *rows]) + draw(st.sampled_from(["", "\n", "\r\n"]))


@settings(FUZZ, max_examples=100 * SCALE)
@given(design_files(), st.sampled_from([[], ["--method", "paper"], ["--method", "banded"]]))
def test_cli_sweep(text, extra):
    fd, path = tempfile.mkstemp(suffix=".csv")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        code, out, err = check_cli(["sweep", path, "--no-progress", *extra], row_errors=True)
        if code == 0:
            assert "critical_force" in out.splitlines()[0].split(",")
    finally:
        os.unlink(path)


def test_cli_sweep_of_a_missing_or_binary_file(tmp_path):
    check_cli(["sweep", str(tmp_path / "missing.csv")])
    p = tmp_path / "binary.csv"
    p.write_bytes(b"\xff\xfe\x00L1,k1\n\x00\x81,1\n")
    check_cli(["sweep", str(p), "--no-progress"], row_errors=True)


def test_cli_sweep_with_a_huge_cell(tmp_path):
    p = tmp_path / "huge.csv"
    p.write_text("lengths,stiffness\n" + "1;" * 70000 + "1,1\n", encoding="utf-8")
    check_cli(["sweep", str(p), "--no-progress"], row_errors=True)
