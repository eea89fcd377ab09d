"""Batched loads (cs.buckling_loads) against mpmath and single calls; broadcasting, pandas
input, row offsets of the batch functions."""

import chainstiff as cs
import numpy as np
import pytest
from test_banded import mp_loads


def _rows(B=40, n=5, seed=3, decades=12.0):
    rng = np.random.default_rng(seed)
    L = 10.0 ** rng.uniform(-decades / 4, decades / 4, (B, n))
    K = 10.0 ** rng.uniform(-decades / 4, decades / 4, (B, n))
    K[::7, 0] = 0.0          # passive base
    K[3::11, 1:3] = 0.0      # mechanisms (two passive joints or more)
    K[5] = [1e-6] + [1.0] * (n - 1)  # near-mechanism
    return L, K


def test_loads_match_mpmath_over_twelve_decades():
    L, K = _rows(B=12, n=5)
    P = cs.buckling_loads(L, K, count=3)
    assert P.shape == (12, 3)
    for b in range(len(L)):
        ref = mp_loads(L[b], K[b], 3)
        for j in range(3):
            if ref[j] == 0.0:
                assert P[b, j] == 0.0
            else:
                assert P[b, j] == pytest.approx(ref[j], rel=1e-11), (b, j)


def test_two_links_closed_form():
    # n = 2: one load 2 k2 / L... (passive base: k2 (L1 + L2) / (L1 L2))
    L = np.array([[1.0, 2.0], [3.0, 0.5]])
    K = np.array([[0.0, 5.0], [0.0, 1e-9]])
    P = cs.buckling_loads(L, K, count=1)
    np.testing.assert_allclose(P[:, 0], K[:, 1] * L.sum(1) / L.prod(1), rtol=1e-13)


@pytest.mark.parametrize("threads", [1, 2, None])
def test_loads_and_labels_equal_single_banded_calls(threads):
    L, K = _rows(B=60, n=6, decades=6)
    P, lab, sg = cs.buckling_loads(L, K, count=4, labels=True, threads=threads)
    for b in range(len(L)):
        a = cs.buckling_modes(cs.Chain(L[b], K[b]), method="banded", count=4)
        np.testing.assert_array_equal(P[b], [m.load for m in a.modes])
        assert lab[b] == a.modes[0].label and sg[b] == a.modes[0].signs
    assert np.array_equal(P[:, 0], cs.critical_forces(L, K))


def test_uniform_chain_labels_and_large_n():
    n = 2000
    P, lab, sg = cs.buckling_loads(np.ones(n), np.ones(n), count=2, labels=True)
    # a long uniform chain bends like a column in its first mode: one half-wave (U), the joint
    # angles (the curvature) change sign once
    import re

    assert str(lab) == "U" and re.fullmatch(r"\++-+", str(sg))
    a = cs.buckling_modes(cs.Chain(np.ones(n), np.ones(n)), method="banded", count=2)
    np.testing.assert_array_equal(P, [m.load for m in a.modes])


def test_bad_rows_and_row_offset():
    L, K = _rows(B=20, n=4, decades=4)
    K[13, 2] = -1.0
    with pytest.raises(cs.InvalidInputError, match=r"^row 1000013: stiffness\[2\] must be >= 0"):
        cs.buckling_loads(L, K, count=2, row_offset=1_000_000)
    with pytest.raises(cs.InvalidInputError, match=r"^row 1000013: stiffness\[2\]"):
        cs.critical_forces(L, K, row_offset=1_000_000)
    P, lab, sg = cs.buckling_loads(L, K, count=2, labels=True, on_invalid="nan")
    assert np.isnan(P[13]).all() and lab[13] == "" and sg[13] == ""
    assert np.isfinite(np.delete(P, 13, axis=0)).all()
    for bad in (0, 4, 1.5, True):
        with pytest.raises(cs.InvalidInputError, match="count"):
            cs.buckling_loads(L, K, count=bad)
    with pytest.raises(cs.InvalidInputError, match="row_offset"):
        cs.critical_forces(L, K, row_offset=-1)


def test_chunks_keep_global_rows(monkeypatch):
    import chainstiff._buckling as b

    monkeypatch.setattr(b, "CHUNK_ROWS", 16)
    L, K = _rows(B=100, n=4, decades=4)
    whole = cs.buckling_loads(L, K, count=2, threads=1)
    np.testing.assert_array_equal(cs.buckling_loads(L, K, count=2, progress=True), whole)
    K[70, 1] = np.nan
    with pytest.raises(cs.InvalidInputError, match=r"^row 70: stiffness\[1\] must be finite"):
        cs.buckling_loads(L, K, count=2)


def test_broadcasting_shared_geometry_and_stacks():
    L, K = _rows(B=24, n=4, decades=4)
    shared = L[0]
    want = np.array([cs.critical_force(cs.Chain(shared, k)) for k in K])
    np.testing.assert_array_equal(cs.critical_forces(shared, K), want)
    stack_L, stack_K = L.reshape(2, 3, 4, 4), K.reshape(2, 3, 4, 4)
    F = cs.critical_forces(stack_L, stack_K)
    assert F.shape == (2, 3, 4)
    np.testing.assert_array_equal(F.ravel(), cs.critical_forces(L, K))
    P = cs.buckling_loads(stack_L, stack_K, count=3)
    assert P.shape == (2, 3, 4, 3)
    one = cs.critical_forces([1.0, 1.0], [0.0, 1.0])
    assert np.ndim(one) == 0 and one == pytest.approx(2.0, rel=1e-14)
    with pytest.raises(cs.InvalidInputError, match="broadcast"):
        cs.critical_forces(L, K[:5])


def test_pandas_frames_and_nullable_columns():
    pd = pytest.importorskip("pandas")
    L, K = _rows(B=6, n=3, decades=2)
    idx = pd.Index([f"d{i}" for i in range(6)], name="design")
    dL = pd.DataFrame(L, index=idx, columns=["L1", "L2", "L3"])
    dK = pd.DataFrame(K, index=idx, columns=["k1", "k2", "k3"]).astype("Float64")
    dK.iloc[2, 1] = pd.NA
    with pytest.raises(cs.InvalidInputError, match=r"^row 2: stiffness\[1\] must be finite"):
        cs.critical_forces(dL, dK)
    F = cs.critical_forces(dL, dK, on_invalid="nan")
    assert isinstance(F, pd.Series) and list(F.index) == list(idx)
    assert np.isnan(F["d2"])
    np.testing.assert_array_equal(F.drop("d2").to_numpy(), cs.critical_forces(np.delete(L, 2, 0), np.delete(K, 2, 0)))
    P, lab, _ = cs.buckling_loads(dL, dK, count=2, labels=True, on_invalid="nan")
    assert list(P.columns) == ["load1", "load2"] and list(P.index) == list(idx)
    assert lab["d0"] in ("U", "Z", "ZU") and lab["d2"] == ""


def test_curves_batch_options_equal_single_calls():
    L = np.ones((3, 3))
    k = np.array([[0, 1, 1], [1, 1, 1.0], [1, -1, 1]])
    q0 = np.array([[-0.3, 0.5, 0.4], [0.2, -0.4, 0.3], [0.2, -0.4, 0.3]])
    dx = np.stack([np.linspace(0, 0.3, 4), np.linspace(0, 0.6, 4), np.linspace(0, 0.3, 4)])
    with pytest.raises(cs.InvalidInputError, match=r"^row 102: stiffness\[1\] must be >= 0"):
        cs.force_deflection_curves(L, k, q0, dx, row_offset=100)
    c = cs.force_deflection_curves(L, k, q0, dx, on_invalid="nan", threads=1)
    for b in range(2):
        single = cs.force_deflection(cs.Chain(L[b], k[b], q0[b]), dx[b])
        np.testing.assert_array_equal(c.fx[b], single.fx)
        np.testing.assert_array_equal(c.dx[b], single.dx)
        assert c.labels[b] == single.labels
        assert [e.kind for e in c.events[b]] == [e.kind for e in single.events]
    assert np.isnan(c.fx[2]).all() and c.events[2] == () and set(c.labels[2]) == {""}
    # the options path and the plain path agree on a shared sweep
    plain = cs.force_deflection_curves(L[:2], k[:2], q0[:2], dx[0])
    opt = cs.force_deflection_curves(L[:2], k[:2], q0[:2], dx[0], threads=2, progress=True)
    np.testing.assert_array_equal(plain.energy, opt.energy)


@pytest.mark.parametrize("n", [3, 4, 9])
def test_elastic_base_first_modes_equal_single_calls(n, tmp_path):
    # random elastic-base rows, count=1: the batch kernel's loads, each first mode from the
    # null vector of its tridiagonal form (where inverse iteration divides by a vanishing
    # Sherman-Morrison denominator); labels, signs and angles as a single call gives them
    rng = np.random.default_rng(n)
    L = rng.uniform(0.5, 2.0, (400, n))
    K = rng.uniform(0.1, 10.0, (400, n))
    P, lab, sg = cs.buckling_loads(L, K, labels=True)
    src = tmp_path / "d.csv"
    cols = [f"L{j + 1}" for j in range(n)] + [f"k{j + 1}" for j in range(n)]
    src.write_text(",".join(cols) + "\n" + "\n".join(",".join(repr(float(v)) for v in np.r_[L[b], K[b]])
                                                    for b in range(len(L))) + "\n")
    out = tmp_path / "o.csv"
    from chainstiff.cli import main

    assert main(["sweep", str(src), "--out", str(out), "--angles", "--no-progress"]) in (0, None)
    import csv

    rows = list(csv.DictReader(out.open()))
    for b in range(len(L)):
        a = cs.buckling_modes(cs.Chain(L[b], K[b]), count=1).modes[0]
        assert P[b, 0] == a.load
        assert lab[b] == a.label and sg[b] == a.signs, b
        q = np.array([float(rows[b][f"q{j + 1}"]) for j in range(n)])
        np.testing.assert_allclose(q, a.angles, rtol=0, atol=1e-9)
