"""Buckling of straight chains: paper values, closed forms, Rust vs the NumPy reference,
batch vs single calls, bad input."""

import math

import chainstiff as cs
import numpy as np
import pytest
from chainstiff import reference as ref
from hypothesis import given, settings
from hypothesis import strategies as st

METHODS = ["paper", "dense", "banded", "auto"]

TABLE2 = [
    (-1.0822, [0.5185, -0.0902, -0.6156, -0.5721, -0.1296]),
    (-0.4337, [0.3863, -0.6009, -0.2026, 0.6628, -0.0966]),
    (-0.2841, [0.2062, -0.5713, 0.6623, -0.4356, -0.0516]),
]


def rel(a, b):
    return abs(a - b) / max(abs(b), 1e-300)


def test_paper_table2_eigenvalues_and_vectors():
    a = cs.buckling_modes(cs.Chain.uniform(4), method="paper")
    np.testing.assert_allclose(a.eigenvalues, [-1.0822, -0.4337, -0.2841, 0, 0], atol=5e-5)
    assert a.eigenvalues[3] == 0.0 and a.eigenvalues[4] == 0.0
    for m, (_, v) in zip(a.modes, TABLE2):
        # the paper's last entry is -fy (eq. 29 is written for -F); up to sign
        got = np.r_[m.angles, -m.transverse_reaction]
        s = np.sign(got @ np.array(v))
        np.testing.assert_allclose(s * got, v, atol=1e-4)
        assert math.isclose(np.linalg.norm(got), 1.0, rel_tol=1e-12)
    assert a.modes[0].transverse_reaction == pytest.approx(0.1296, abs=1e-4)


@pytest.mark.parametrize("method", ["paper", "dense", "banded"])
def test_paper_table3(method):
    c = cs.Chain.uniform(4)
    a = cs.buckling_modes(c, method=method, count=3)
    # Table 3 prints 3.5199 for the Z load (= -1/-0.2841, rounded); exact is 3.5203
    want = [(0.9240, "+---", "U", True, 1), (2.3057, "+--+", "ZU", False, 2),
            (3.5203, "+-+-", "Z", False, 3)]
    for m, (load, signs, label, stable, hw) in zip(a.modes, want):
        assert m.load == pytest.approx(load, abs=1e-4)
        assert m.energy_factor == pytest.approx(m.load, rel=1e-10)
        assert (m.signs, m.label, m.stable, m.half_waves) == (signs, label, stable, hw)
    assert a.method == method
    assert (a.eigenvalues is None) == (method != "paper")


@pytest.mark.parametrize("k,L", [(1.0, 1.0), (3.0, 0.5), (0.02, 7.0), (1e4, 1e-2)])
@pytest.mark.parametrize("method", METHODS)
def test_two_and_three_link_closed_forms(k, L, method):
    assert cs.critical_force(cs.Chain([L, L], [0, k]), method) == pytest.approx(2 * k / L, rel=1e-12)
    a = cs.buckling_modes(cs.Chain.uniform(3, L, k, passive_base=True), method=method, count=2)
    assert a.modes[0].load == pytest.approx(k / L, rel=1e-12)
    assert a.modes[1].load == pytest.approx(3 * k / L, rel=1e-12)
    assert [m.label for m in a.modes] == ["U", "Z"]


def test_mechanism_is_zero():
    c = cs.Chain([1, 2, 1, 0.5], [0, 1, 0, 2])
    for m in METHODS:
        assert cs.critical_force(c, m) == 0.0
        a = cs.buckling_modes(c, method=m, count=2)
        assert a.modes[0].load == 0.0 and a.modes[1].load > 0
    assert cs.buckling_modes(c, method="paper").eigenvalues[0] == -np.inf


@st.composite
def chains(draw, max_n=40, decades=3.0):
    n = draw(st.integers(2, max_n))
    e = st.floats(-decades / 2, decades / 2)
    L = 10.0 ** np.array(draw(st.lists(e, min_size=n, max_size=n)))
    k = 10.0 ** np.array(draw(st.lists(e, min_size=n, max_size=n)))
    if draw(st.booleans()):
        k[0] = 0.0
    return L, k


@settings(max_examples=150, deadline=None)
@given(chains())
def test_rust_paper_dense_and_reference_agree(Lk):
    L, k = Lk
    c = cs.Chain(L, k)
    d = cs.buckling_modes(c, method="dense")
    p = cs.buckling_modes(c, method="paper")
    assert len(d.modes) == len(p.modes) == len(L) - 1
    for a, b in zip(p.modes, d.modes):
        assert a.load == pytest.approx(b.load, rel=1e-9)
    assert cs.critical_force(c, "banded") == pytest.approx(d.critical_force, rel=1e-9)
    if ref is not None:
        r = ref.buckling_modes(c)
        for a, b in zip(r.modes, d.modes):
            assert a.load == pytest.approx(b.load, rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(chains(), st.floats(-2, 2), st.floats(-2, 2))
def test_scaling_law(Lk, ea, eb):
    L, k = Lk
    a, b = 10.0**ea, 10.0**eb
    p = cs.critical_force(cs.Chain(L, k))
    assert cs.critical_force(cs.Chain(a * L, b * k)) == pytest.approx(b / a * p, rel=1e-9)


def _batch(rows=300, n=6, seed=0):
    rng = np.random.default_rng(seed)
    L = 10.0 ** rng.uniform(-1.5, 1.5, (rows, n))
    K = 10.0 ** rng.uniform(-1.5, 1.5, (rows, n))
    K[::3, 0] = 0.0
    return L, K


@pytest.mark.parametrize("threads", [1, 2, None])
def test_critical_forces_equal_single_calls(threads):
    L, K = _batch()
    out = cs.critical_forces(L, K, threads=threads)
    assert out.shape == (len(L),)
    single = np.array([cs.critical_force(cs.Chain(l, k)) for l, k in zip(L, K)])
    np.testing.assert_array_equal(out, single)
    if ref is not None:
        np.testing.assert_allclose(out, ref.critical_forces(L, K), rtol=1e-9)


def test_critical_forces_chunks_and_progress(monkeypatch):
    import chainstiff._buckling as b

    monkeypatch.setattr(b, "CHUNK_ROWS", 64)
    L, K = _batch(500, 4)
    np.testing.assert_array_equal(
        cs.critical_forces(L, K, progress=True), cs.critical_forces(L, K, threads=1)
    )
    K[200, 1] = -1
    with pytest.raises(cs.InvalidInputError, match=r"^row 200: stiffness\[1\] must be >= 0, got -1"):
        cs.critical_forces(L, K)


def test_on_invalid():
    L, K = _batch(50, 5)
    K[3, 1] = -1.0
    L[7, 2] = np.nan
    with pytest.raises(cs.InvalidInputError, match=r"^row 3: stiffness\[1\] must be >= 0, got -1$"):
        cs.critical_forces(L, K, on_invalid="raise")
    out = cs.critical_forces(L, K, on_invalid="nan", threads=2)
    assert np.isnan(out[3]) and np.isnan(out[7])
    assert np.isfinite(np.delete(out, [3, 7])).all()
    with pytest.raises(cs.InvalidInputError, match="on_invalid"):
        cs.critical_forces(L, K, on_invalid="ignore")
    for t in (0, -1, 1.5, "2", True):
        with pytest.raises(cs.InvalidInputError, match="threads"):
            cs.critical_forces(L, K, threads=t)


@pytest.mark.parametrize(
    "args,pattern",
    [
        (([1.0], [1.0]), r"lengths .*at least 2"),
        (([1.0, 0.0], [1.0, 1.0]), r"lengths\[1\] must be > 0"),
        (([1.0, -2.0], [1.0, 1.0]), r"lengths\[1\] must be > 0"),
        (([1.0, np.nan], [1.0, 1.0]), r"lengths\[1\] must be finite"),
        (([np.inf, 1.0], [1.0, 1.0]), r"lengths\[0\] must be finite"),
        (([1.0, 1.0], [1.0, -1.0]), r"stiffness\[1\] must be >= 0"),
        (([1.0, 1.0], [np.nan, 1.0]), r"stiffness\[0\] must be finite"),
        (([1.0, 1.0], [1.0, np.inf]), r"stiffness\[1\] must be finite"),
        (([1.0, 1.0], [1.0]), r"stiffness must have the same size"),
        (([[1.0, 1.0]], [1.0, 1.0]), r"lengths must be 1-D"),
        (([1.0, 1.0], [[1.0, 1.0]]), r"stiffness must be 1-D"),
        (([1.0, 1.0], [0.0, 0.0]), r"stiffness .*every joint passive"),
        (([1.0, 1.0], [1.0, 1.0], [0.0]), r"initial_angles must have the same size"),
        (([1.0, 1.0], [1.0, 1.0], [0.0, np.nan]), r"initial_angles\[1\] must be finite"),
    ],
)
def test_bad_chain_input(args, pattern):
    with pytest.raises(cs.InvalidInputError, match=pattern):
        cs.Chain(*args)


def test_bad_batch_input():
    L, K = _batch(4, 3)
    with pytest.raises(cs.InvalidInputError, match=r"^lengths must have at least 2 links per row"):
        cs.critical_forces(L[:, :1], K[:, :1])
    with pytest.raises(cs.InvalidInputError, match="stiffness must have the shape of lengths"):
        cs.critical_forces(L, K[:, :2])
    assert cs.critical_forces(L[0], K[0]) == cs.critical_force(cs.Chain(L[0], K[0]))  # one (n,) chain
    bad = L.copy()
    bad[2, 1] = np.inf
    with pytest.raises(cs.InvalidInputError, match=r"^row 2: lengths\[1\] must be finite"):
        cs.critical_forces(bad, K)
    Kp = K.copy()
    Kp[1] = 0.0
    with pytest.raises(cs.InvalidInputError, match=r"^row 1: stiffness .*every joint passive"):
        cs.critical_forces(L, Kp)


def test_bad_method_count_and_type():
    c = cs.Chain.uniform(4)
    for f in (cs.critical_force, cs.buckling_modes):
        with pytest.raises(cs.InvalidInputError, match="method must be one of"):
            f(c, method="qr")
        # one calling convention: a Chain or a (lengths, stiffness[, q0]) tuple of arrays; a
        # list of numbers is neither, and the error (a ValueError) says what is expected
        with pytest.raises(cs.InvalidInputError, match="chainstiff.Chain or a tuple"):
            f([1, 1, 1], method="dense")
    for bad in (0, 4, -1):
        with pytest.raises(cs.InvalidInputError, match="count"):
            cs.buckling_modes(c, count=bad)


def test_result_objects():
    a = cs.buckling_modes(cs.Chain.uniform(5, passive_base=True), method="dense")
    assert isinstance(a, cs.BucklingAnalysis) and isinstance(a.modes[0], cs.Mode)
    assert a.critical_force == a.modes[0].load
    assert list(a.loads) == sorted(a.loads)
    assert [m.stable for m in a.modes] == [True, False, False, False]
    with pytest.raises(ValueError):
        a.modes[0].angles[0] = 1.0
