"""Hostile input never crashes, panics, hangs or returns a silent NaN: every public call either
returns finite numbers or raises one of the library's documented exceptions."""

from __future__ import annotations

import math

import chainstiff as cs
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

ALLOWED = (cs.InvalidInputError, cs.UnreachableError, cs.ConvergenceError)

values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, -1.0, 1.0, 5e-324]),
    st.floats(1e-3, 1e3),
)


def call(f, *args, **kw):
    """Runs f; returns its value, or None when it raised an allowed exception."""
    try:
        return f(*args, **kw)
    except ALLOWED:
        return None


@settings(max_examples=300, deadline=None)
@given(st.lists(values, min_size=0, max_size=6), st.lists(values, min_size=0, max_size=6),
       st.sampled_from(["auto", "paper", "dense", "banded"]))
def test_buckling_on_hostile_input(L, k, method):
    chain = call(cs.Chain, L, k)
    if chain is None:
        return
    f = call(cs.critical_force, chain, method)
    if f is not None:
        assert math.isfinite(f) and f >= 0.0
    a = call(cs.buckling_modes, chain, method)
    if a is not None:
        for m in a.modes:
            assert math.isfinite(m.load) and np.all(np.isfinite(m.angles))
    out = call(cs.critical_forces, np.array([L]), np.array([k]), on_invalid="nan")
    auto = call(cs.critical_force, chain)
    if out is not None and auto is not None:
        assert out[0] == auto


@settings(max_examples=150, deadline=None)
@given(st.integers(2, 4), st.lists(st.floats(-3, 3), min_size=4, max_size=4), values, values)
def test_equilibria_on_hostile_input(n, q0, dx, dy):
    chain = cs.Chain([1.0] * n, [1.0] * n, q0[:n])
    eqs = call(cs.equilibria, chain, dx, dy)
    for e in eqs or []:
        assert np.all(np.isfinite(e.angles)) and math.isfinite(e.fx) and math.isfinite(e.fy)
    e = call(cs.equilibrium_under_force, chain, dx, dy)
    if e is not None:
        assert np.all(np.isfinite(e.angles))


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 5), st.lists(st.floats(-3, 3), min_size=5, max_size=5),
       st.lists(values, min_size=0, max_size=4))
def test_curves_on_hostile_input(n, q0, dxs):
    chain = cs.Chain([1.0] * n, [1.0] * n, q0[:n])
    for follow in ("stable", "global"):
        c = call(cs.force_deflection, chain, dxs, follow)
        if c is not None:
            assert np.all(np.isfinite(c.axial_load)) and np.all(np.isfinite(c.angles))


def test_wrong_types_are_clear_errors():
    with pytest.raises(TypeError, match="Chain"):
        cs.critical_force("not a chain")
    with pytest.raises(cs.InvalidInputError, match="lengths"):
        cs.Chain("abc", [1, 1])
    with pytest.raises(cs.InvalidInputError, match="lengths must be 1-D"):
        cs.Chain([[1, 1], [1, 1]], [1, 1])
    with pytest.raises(cs.InvalidInputError, match="method"):
        cs.critical_force(cs.Chain.uniform(3), method="fastest")
    with pytest.raises(TypeError, match="method"):
        cs.critical_force(cs.Chain.uniform(3), method=3)  # type: ignore[arg-type]


def test_uniform_chain_of_impossible_size_is_a_memory_error_naming_n_and_bytes():
    # 2**62 links overflow the byte count; 2**58 links (2 EiB) exceed any address space
    for n in (2**62, 2**58):
        with pytest.raises(MemoryError, match=rf"chain of {n} links needs .*\({24 * n} bytes\)"):
            cs.Chain.uniform(n)
    with pytest.raises(cs.InvalidInputError, match="n must be >= 2"):
        cs.Chain.uniform(1)
    assert cs.critical_force(cs.Chain.uniform(2, 2.0, 3.0, passive_base=True)) == pytest.approx(3.0)


def _documented_or_fail(f, *args):
    try:
        return f(*args)
    except ALLOWED:
        return None
    except BaseException as e:  # noqa: B036 - PanicException derives from BaseException
        pytest.fail(f"{type(e).__name__}: {e}")


def test_curve_of_long_links_does_not_panic():
    L = 9.905038096658763e77
    _documented_or_fail(cs.force_deflection, cs.Chain([L] * 3, [1.0] * 3), [0.0918 * L])
    _documented_or_fail(cs.force_deflection, cs.Chain([1, 1, 1.48e91, 1], [1] * 4), [0.0, 0.01])


def test_curve_reaches_each_deflection_at_any_length_scale():
    for s in (1e-20, 1.0):
        c = cs.Chain([s] * 3, [1.0] * 3, [0.3, -0.6, 0.3])
        dxs = np.array([0.0, 0.1, 0.2, 0.3]) * s
        curve = cs.force_deflection(c, dxs)
        np.testing.assert_allclose(curve.dx, dxs, rtol=0, atol=1e-9 * 3 * s)
        # the same shape at every scale: angles depend on dx / L only, loads scale as k / L
        ref = cs.force_deflection(cs.Chain([1.0] * 3, [1.0] * 3, [0.3, -0.6, 0.3]), dxs / s)
        np.testing.assert_allclose(curve.angles, ref.angles, atol=1e-8)
        # the scaling law, and the independent NumPy twin on the unit chain
        np.testing.assert_allclose(curve.axial_load * s, ref.axial_load, rtol=1e-8, atol=1e-12)
        twin = cs.reference.force_deflection(cs.Chain([1.0] * 3, [1.0] * 3, [0.3, -0.6, 0.3]),
                                             dxs / s)
        np.testing.assert_allclose(curve.axial_load * s, twin.axial_load, rtol=1e-6, atol=1e-9)
        assert np.all(np.abs(ref.axial_load[1:]) > 0.1)  # a loaded chain, not the rest state
