"""The banded solver (bidiagonal Sturm counts + Laguerre, O(n) per load) against an mpmath
reference at 50 digits, closed forms, the dense solver where that is accurate, and Euler."""

import math

import chainstiff as cs
import mpmath as mp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st


def mp_loads(L, k, count):
    """The lowest `count` loads of P y = lambda T y at 50 digits (eigsy of L^-1 P L^-T)."""
    with mp.workdps(50):
        n, m = len(L), len(L) - 1
        L = [mp.mpf(float(x)) for x in L]
        k = [mp.mpf(float(x)) for x in k]
        th = mp.zeros(n, m)
        for j in range(n):
            if j < m:
                th[j, j] = 1 / L[j]
            if j >= 1:
                th[j, j - 1] = -1 / L[j]
        q = th.copy()
        for i in range(1, n):
            for c in range(m):
                q[i, c] = th[i, c] - th[i - 1, c]
        P = q.T * mp.diag(k) * q
        T = th.T * mp.diag(L) * th
        Li = mp.inverse(mp.cholesky(T))
        S = Li * P * Li.T
        S = (S + S.T) / 2
        ev = sorted(mp.eigsy(S, eigvals_only=True))
        return [max(float(e), 0.0) for e in ev[:count]]


KINDS = ("random", "uniform", "near-mechanism", "mechanism", "passive-interior")


@st.composite
def chains(draw, max_n=60, decades=6.0, kinds=KINDS):
    n = draw(st.integers(2, max_n))
    kind = draw(st.sampled_from(kinds))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    h = decades / 2
    if kind == "uniform":
        L = np.full(n, 10.0 ** rng.uniform(-h, h))
        k = np.full(n, 10.0 ** rng.uniform(-h, h))
    else:
        L = 10.0 ** rng.uniform(-h, h, n)
        k = 10.0 ** rng.uniform(-h, h, n)
    if kind == "near-mechanism":
        k[rng.integers(n)] = 1e-9 * k.max()
    if kind == "mechanism" and n >= 3:
        k[rng.choice(n, 2, replace=False)] = 0.0
    if kind == "passive-interior" and n >= 3:
        k[rng.integers(1, n)] = 0.0
    if draw(st.booleans()):
        k[0] = 0.0
    if not k.any():
        k[-1] = 1.0  # at least one elastic joint (Chain's rule)
    return L, k


@settings(max_examples=80, deadline=None)
@given(chains())
def test_banded_matches_mpmath_six_decades(Lk):
    L, k = Lk
    c = cs.Chain(L, k)
    cnt = min(3, len(L) - 1)
    exact = mp_loads(L, k, cnt)
    b = cs.buckling_modes(c, method="banded", count=cnt)
    for m, e in zip(b.modes, exact):
        if e == 0.0 or e < 1e-30 * max(exact):  # a mechanism mode
            assert m.load == 0.0
        else:
            assert m.load == pytest.approx(e, rel=1e-12, abs=0)
            assert m.energy_factor == pytest.approx(e, rel=1e-12, abs=0)
    assert cs.critical_force(c, "banded") == b.critical_force


@settings(max_examples=40, deadline=None)
# no near-mechanisms here: a 1e-9 stiffness makes the assembled pencil too ill-conditioned for
# dense (it is off by ~1e-9 relatively at n ~ 300); the mpmath test covers them
@given(chains(max_n=500, decades=2.0, kinds=("random", "uniform", "mechanism", "passive-interior")))
def test_banded_matches_dense_where_dense_is_accurate(Lk):
    L, k = Lk
    c = cs.Chain(L, k)
    d = cs.buckling_modes(c, method="dense")
    cnt = min(3, len(L) - 1)
    b = cs.buckling_modes(c, method="banded", count=cnt)
    # a mechanism's pencil is singular: dense keeps its positive loads to ~1e-9 only (a
    # 461-link mechanism's second load: 4e-10; banded agrees with 50 digits to 1e-16)
    rel = 1e-8 if (np.asarray(k) == 0).sum() >= 2 else 1e-10
    for x, y in zip(b.modes, d.modes[:cnt]):
        if y.load == 0.0:
            assert x.load == 0.0
        else:
            assert x.load == pytest.approx(y.load, rel=rel, abs=0)



@pytest.mark.parametrize("n", [2, 3, 10, 100, 1000])
def test_uniform_modes_closed_form(n):
    c = cs.Chain.uniform(n, 0.5, 2.0, passive_base=True)
    cnt = min(n - 1, 5)
    b = cs.buckling_modes(c, method="banded", count=cnt)
    exact = [4 * 2.0 / 0.5 * math.sin(j * math.pi / (2 * n)) ** 2 for j in range(1, cnt + 1)]
    np.testing.assert_allclose(b.loads, exact, rtol=1e-13, atol=0)
    assert [m.half_waves for m in b.modes] == list(range(1, cnt + 1))
    assert [m.stable for m in b.modes] == [True] + [False] * (cnt - 1)


def test_mechanism():
    for k in ([0, 0, 1, 1], [1, 0, 1, 0, 2], [0, 1, 0, 0, 1, 1]):
        c = cs.Chain(np.ones(len(k)), k)
        assert cs.critical_force(c, "banded") == 0.0
        a = cs.buckling_modes(c, method="banded", count=len(k) - 1)
        exact = mp_loads(np.ones(len(k)), k, len(k) - 1)
        zeros = k.count(0) - 1
        assert (a.loads[:zeros] == 0).all() and (a.loads[zeros:] > 0).all()
        np.testing.assert_allclose(a.loads[zeros:], exact[zeros:], rtol=1e-13, atol=0)


@pytest.mark.parametrize("n", [10, 100, 1000, 10_000, 100_000])
def test_euler_column(n):
    # L = 1/n, k = n (EI = l = 1), passive base: exact (4k/L) sin^2(pi/(2n)); the error vs
    # pi^2 shrinks like 1/n^2 with n^2 err -> pi^4/12
    c = cs.Chain.uniform(n, 1.0 / n, float(n), passive_base=True)
    p = cs.critical_force(c, "banded")
    exact = 4.0 * n * n * math.sin(math.pi / (2 * n)) ** 2
    assert p == pytest.approx(exact, rel=1e-12, abs=0)
    ratio = n * n * (math.pi**2 - p) / (math.pi**4 / 12)
    assert ratio == pytest.approx(1.0, abs=0.5 / n**2 + 12e-15 * n**2)


@pytest.mark.parametrize("n", [10**3, 10**5])
def test_long_chain_mode_shapes(n):
    # Euler column, pinned base: mode j is sin(j pi x / l) at the nodes, and the reported
    # energy factor is the Rayleigh quotient of the returned shape (equal to the load).
    c = cs.Chain.uniform(n, 1.0 / n, float(n), passive_base=True)
    a = cs.buckling_modes(c, method="banded", count=2)
    x = np.arange(1, n) / n
    for j, m in enumerate(a.modes, start=1):
        theta = np.cumsum(m.angles)
        y = np.cumsum(theta / n)[:-1]
        y *= np.sign(y[0]) / np.max(np.abs(y))
        exact = np.sin(j * np.pi * x)
        exact /= np.max(np.abs(exact))
        assert np.max(np.abs(y - exact)) < 1e-6
        assert m.half_waves == j
        assert m.energy_factor == pytest.approx(m.load, rel=1e-9)
    assert [m.label for m in a.modes] == ["U", "ZU"]


def test_near_mechanism_load_is_relatively_accurate():
    # one passive joint and stiffnesses over eleven decades: the lowest load is 37 decades
    # below the largest, and still a load (not a mechanism's zero), to the last digits
    L = [1.16363428e-06, 5.39524538e+03, 8.05536156e-06, 5.55134088e-01, 3.00554514e-06,
         3.33048086e+03, 1.95597944e-06]
    k = [3.61835458e+05, 1.52605327e-02, 5.79258181e-02, 5.30427924e+03, 5.88047338e+00,
         1.34945339e-06, 0.0]
    exact = mp_loads(L, k, 6)
    b = cs.buckling_modes(cs.Chain(L, k))
    assert 0.0 < exact[0] < 1e-30 * exact[-1]
    for m, e in zip(b.modes, exact):
        assert m.load == pytest.approx(e, rel=1e-13)


def test_long_clamped_column_mode():
    # elastic (clamped-like) base: k_1 = k makes joint 1 a spring to the ground; the limit is
    # the clamped-pinned column, (4.4934...)^2 EI / l^2 = 20.1907 EI / l^2
    n = 20_000
    c = cs.Chain.uniform(n, 1.0 / n, float(n))
    m = cs.buckling_modes(c, method="banded", count=1).modes[0]
    assert m.load == pytest.approx(20.19073, rel=1e-4)
    assert m.label == "U" and m.half_waves == 1
    assert m.energy_factor == pytest.approx(m.load, rel=1e-9)


@settings(max_examples=40, deadline=None)
@given(chains(max_n=30, decades=12.0))
def test_every_banded_load_matches_mpmath_twelve_decades(Lk):
    # count=None: every load from dqds on the bidiagonal, each certified by Sturm counts
    L, k = Lk
    c = cs.Chain(L, k)
    exact = mp_loads(L, k, len(L) - 1)
    b = cs.buckling_modes(c)
    assert len(b.modes) == len(L) - 1
    for m, e in zip(b.modes, exact):
        if e == 0.0:
            assert m.load == 0.0  # a mechanism mode
        else:
            # relative accuracy down to the smallest loads (a near-mechanism's 2.4e-19 beside
            # 3e11 included: 50 digits resolve it); below 1e-30 of the largest, absolute
            assert m.load == pytest.approx(e, rel=1e-12, abs=1e-30 * max(exact))
    assert b.critical_force == cs.critical_force(c)
