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
