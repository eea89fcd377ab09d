"""optimize_stiffness: feasibility (banded solver and mpmath), the certificate, SLSQP from
many random starts, the scaling laws, bounds, closed forms and bad input."""

from __future__ import annotations

import chainstiff as cs
import mpmath as mp
import numpy as np
import pytest

pytest.importorskip("scipy")
from scipy.optimize import minimize  # noqa: E402
from test_gradient import mp_lowest  # noqa: E402


def mp_critical(L, k):
    with mp.workdps(50):
        return float(mp_lowest([mp.mpf(float(v)) for v in L], [mp.mpf(float(v)) for v in k], 50))


def check_design(d, L, F, w=None, lo=None, hi=None):
    n = len(L)
    w = np.ones(n) if w is None else np.asarray(w)
    assert cs.critical_force(cs.Chain(L, d.stiffness)) >= F * (1 - 1e-9)
    assert d.critical_force >= F * (1 - 1e-9)
    assert d.cost == pytest.approx(float(np.dot(w, d.stiffness)), rel=1e-14)
    assert d.lower_bound <= d.cost and d.duality_gap < 1e-7
    if lo is not None:
        assert np.all(d.stiffness >= lo)
    if hi is not None:
        assert np.all(d.stiffness <= hi)
    assert len(d.active_modes) >= 1
    assert all(m.load == pytest.approx(d.critical_force, rel=1e-4) for m in d.active_modes)


@pytest.mark.parametrize("n", [2, 3, 5, 7])
def test_feasible_against_mpmath(n):
    rng = np.random.default_rng(n)
    L = 10.0 ** rng.uniform(-0.5, 0.5, n)
    d = cs.optimize_stiffness(L, 2.0)
    check_design(d, L, 2.0)
    assert mp_critical(L, d.stiffness) >= 2.0 * (1 - 1e-9)


def test_two_links_against_a_scan():
    # n = 2: by the scaling law the optimum is min over the ratio r of 1 / F_c(r, 1 - r)
    L = np.array([1.0, 2.0])
    d = cs.optimize_stiffness(L, 1.0)
    # brute force over the one free ratio: cost(r) = min s with F(s r, s (1 - r)) = 1
    rs = np.linspace(0, 1, 20001)
    costs = [1.0 / cs.critical_force(cs.Chain(L, [r, 1 - r])) if cs.critical_force(cs.Chain(L, [r, 1 - r])) > 0
             else np.inf for r in rs]
    assert d.cost <= min(costs) * (1 + 1e-9)
    assert d.cost >= min(costs) * (1 - 1e-6)


@pytest.mark.filterwarnings("ignore::chainstiff.NonDifferentiableWarning")
@pytest.mark.parametrize("n", [4, 6, 10])
def test_no_slsqp_start_beats_the_certified_optimum(n):
    rng = np.random.default_rng(100 + n)
    L = 10.0 ** rng.uniform(-0.3, 0.3, n)
    w = 10.0 ** rng.uniform(-0.3, 0.3, n)
    d = cs.optimize_stiffness(L, 1.0, weights=w)
    check_design(d, L, 1.0, w)

    def con(k):
        f, _, dk = cs.critical_force(cs.Chain(L, np.maximum(k, 1e-12)), gradient=True)
        return f - 1.0

    def jac(k):
        return cs.critical_force(cs.Chain(L, np.maximum(k, 1e-12)), gradient=True)[2]

    for _ in range(25):
        k0 = 10.0 ** rng.uniform(-1, 2, n)
        r = minimize(lambda k: w @ k, k0, jac=lambda k: w, method="SLSQP", bounds=[(0, None)] * n,
                     constraints=[{"type": "ineq", "fun": con, "jac": jac}], options={"maxiter": 300})
        k = np.maximum(r.x, 0)
        f = cs.critical_force(cs.Chain(L, k))
        if f >= 1.0 * (1 - 1e-9):
            assert w @ k >= d.cost * (1 - 1e-6)
    # and the certificate: no feasible design is below the lower bound (random feasible ones)
    for _ in range(200):
        k = 10.0 ** rng.uniform(-2, 2, n)
        k *= 1.0 / cs.critical_force(cs.Chain(L, k))
        assert w @ k >= d.lower_bound * (1 - 1e-12)


def test_scaling_laws():
    L = np.array([1.0, 0.7, 1.3, 0.9, 1.1])
    d = cs.optimize_stiffness(L, 1.0)
    d2 = cs.optimize_stiffness(L, 3.0)  # F_c is homogeneous of degree 1 in k
    assert d2.cost == pytest.approx(3 * d.cost, rel=1e-8)
    assert np.abs(d2.stiffness - 3 * d.stiffness).max() < 1e-7 * d2.stiffness.max()
    d3 = cs.optimize_stiffness(2.5 * L, 1.0)  # and of degree -1 in L
    assert d3.cost == pytest.approx(2.5 * d.cost, rel=1e-8)


def test_bounds_respected_and_active():
    n = 8
    L = np.ones(n)
    free = cs.optimize_stiffness(L, 1.0)
    hi = np.full(n, 0.95 * free.stiffness.max())  # binding
    assert cs.critical_force(cs.Chain(L, hi)) > 1.0  # and feasible
    lo = np.full(n, 0.01 * free.stiffness.max())  # binding at the coalescing joint
    d = cs.optimize_stiffness(L, 1.0, bounds=(lo, hi))
    check_design(d, L, 1.0, lo=lo, hi=hi)
    assert d.cost >= free.cost * (1 - 1e-9)
    assert np.isclose(d.stiffness, hi, rtol=1e-6).any() or np.isclose(d.stiffness, lo, rtol=1e-6).any()
    # fixed joints stay fixed
    lo2, hi2 = np.zeros(n), np.full(n, np.inf)
    lo2[0] = hi2[0] = 3.0
    d = cs.optimize_stiffness(L, 1.0, bounds=(lo2, hi2))
    assert d.stiffness[0] == 3.0
    check_design(d, L, 1.0)


def test_uniform_optimum_coalesces():
    d = cs.optimize_stiffness(np.ones(10), 1.0)
    check_design(d, np.ones(10), 1.0)
    assert len(d.active_modes) >= 2
    assert d.cost < 10 / cs.critical_force(cs.Chain.uniform(10))
    assert "OptimalDesign(n=10" in repr(d)


def test_bad_input():
    with pytest.raises(cs.InvalidInputError, match="target_force"):
        cs.optimize_stiffness([1, 1], -1.0)
    with pytest.raises(cs.InvalidInputError, match=r"weights\[1\]"):
        cs.optimize_stiffness([1, 1, 1], 1.0, weights=[1, 0, 1])
    with pytest.raises(cs.InvalidInputError, match="lengths"):
        cs.optimize_stiffness([1, -1], 1.0)
    with pytest.raises(cs.InvalidInputError, match="no stiffness within the bounds"):
        cs.optimize_stiffness([1, 1, 1], 1.0, bounds=(0, 0.1))
    with pytest.raises(cs.InvalidInputError, match="upper"):
        cs.optimize_stiffness([1, 1, 1], 1.0, bounds=(1, 0.5))


def test_cli_optimize_and_gradient(tmp_path, capsys):
    import json

    from chainstiff.cli import main

    assert main(["optimize", "--lengths", "1,1,1,1", "--target", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert cs.critical_force(cs.Chain([1, 1, 1, 1], out["stiffness"])) >= 2 * (1 - 1e-9)
    assert out["duality_gap"] < 1e-7
    f = tmp_path / "k.csv"
    assert main(["optimize", "--lengths", "1,1,1", "--target", "1", "--upper", "5", "--out", str(f)]) == 0
    assert "joint,stiffness" in f.read_text()
    assert main(["optimize", "--lengths", "1,1,1", "--target", "1", "--upper", "0.1"]) == 2
    assert "no stiffness within the bounds" in capsys.readouterr().err
    assert main(["critical", "--lengths", "2,0.5", "--stiffness", "0,3", "--gradient", "--json"]) == 0
    g = json.loads(capsys.readouterr().out)
    assert g["d_stiffness"][1] == pytest.approx(2.5, rel=1e-14)  # F = k2 (1/L1 + 1/L2)
    assert g["d_lengths"] == pytest.approx([-0.75, -12.0], rel=1e-14)


def test_uniform_profile_hinge_and_parabola():
    # equal links: a passive joint at ~30% of the length, the tip segment a discrete parabola
    # k = j (m + 1 - j) / 2 (F = L = 1), the base segment on the same parabola plus a small
    # linear term; 18% below uniform stiffness
    n = 100
    d = cs.optimize_stiffness(np.ones(n), 1.0)
    check_design(d, np.ones(n), 1.0)
    k = d.stiffness
    h = int(np.argmin(k[1:])) + 1
    assert h == 29 and k[h] < 1e-6 * k.max()
    tip = k[h + 1:]
    j = np.arange(1, len(tip) + 1)
    assert np.allclose(tip, j * (len(tip) + 1 - j) / 2, rtol=1e-7)
    base = k[:h][::-1]  # from the hinge towards the base
    jb = np.arange(1, h + 1)
    tilt = base - jb * (len(tip) + 1 - jb) / 2
    assert np.allclose(np.diff(tilt), tilt[0], rtol=1e-6) and 0 < tilt[0] < 1
    uniform = n / cs.critical_force(cs.Chain.uniform(n))
    assert 1 - d.cost / uniform == pytest.approx(0.1797, abs=1e-3)
    assert [m.label for m in d.active_modes] == ["U", "ZU"]


def test_longer_chain_with_weights_and_bounds_certified():
    rng = np.random.default_rng(7)
    n = 150
    L = 10.0 ** rng.uniform(-0.3, 0.3, n)
    w = 10.0 ** rng.uniform(-0.5, 0.5, n)
    free = cs.optimize_stiffness(L, 2.0, weights=w)
    check_design(free, L, 2.0, w)
    hi = np.full(n, 0.9 * free.stiffness.max())
    lo = np.full(n, 0.02 * free.stiffness.max())
    d = cs.optimize_stiffness(L, 2.0, weights=w, bounds=(lo, hi))
    check_design(d, L, 2.0, w, lo=lo, hi=hi)
    assert d.cost >= free.cost * (1 - 1e-9)


def test_certificate_spans_the_coalesced_eigenspace():
    # two coalesced modes at the optimum: the dual matrix on their span is not diagonal in the
    # computed basis, so the cuts include combinations of the pair (gap 2e-7 without them)
    d = cs.optimize_stiffness([1, 2, 1], 2.0, weights=[1, 1, 2], bounds=(0, 10))
    check_design(d, np.array([1.0, 2.0, 1.0]), 2.0, w=[1, 1, 2], lo=0, hi=10)
    assert len(d.active_modes) == 2 and d.duality_gap < 1e-9
    assert d.stiffness[1] < 1e-8 * d.stiffness.max()  # the middle joint at its lower bound
    assert d.mode_weights.sum() * d.target_force == pytest.approx(d.lower_bound, rel=1e-6)


def test_non_convergence_is_reported():
    with pytest.raises(cs.ConvergenceError, match="max_iter=20"):
        cs.optimize_stiffness(np.ones(200), 1.0, max_iter=20)


def test_random_weighted_problems_are_certified_within_tol():
    # weights and lengths over two decades, free and bounded: at the optimum two modes
    # coalesce; the certificate (cuts refined to the dual matrix's eigenvectors, multipliers
    # from an LP solved to 1e-10) bounds the cost within the requested tolerance every time
    rng = np.random.default_rng(1)
    for trial in range(16):
        n = int(rng.integers(2, 30))
        L = 10.0 ** rng.uniform(-1, 1, n)
        w = 10.0 ** rng.uniform(-1, 1, n)
        kw = {"bounds": (0.0, None)} if trial % 3 == 1 else {}
        d = cs.optimize_stiffness(L, 1.0, weights=w, tol=1e-9, **kw)
        check_design(d, L, 1.0, w)
        assert d.duality_gap <= 1e-9, (trial, n, d.duality_gap)
