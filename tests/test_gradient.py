"""Exact sensitivities of the critical force against central differences of an independent
mpmath pencil solver at 50+ digits, closed forms, Euler's identities, mechanisms, passive
joints, double loads (supergradients) and the batch."""

from __future__ import annotations

import warnings

import chainstiff as cs
import mpmath as mp
import numpy as np
import pytest


def mp_lowest(L, k, dps):
    """Lowest eigenvalue of P y = lambda T y (P = Dq^T K Dq, T = Dt^T diag(L) Dt) at `dps`
    digits, from the symmetric matrix R^-T P R^-1 (T = R^T R), assembled from scratch."""
    with mp.workdps(dps):
        n, m = len(L), len(L) - 1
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
        Ri = mp.inverse(mp.cholesky(T))
        S = Ri * P * Ri.T
        S = (S + S.T) / 2
        return min(mp.eigsy(S, eigvals_only=True))


def mp_gradient(L, k, dps=60, rel=None):
    """Central differences (forward at a passive joint: the one-sided derivative at k = 0+)."""
    with mp.workdps(dps):
        rel = mp.mpf("1e-20") if rel is None else rel
        L = [mp.mpf(float(x)) for x in L]
        k = [mp.mpf(float(x)) for x in k]
        f0 = mp_lowest(L, k, dps)
        dL, dk = [], []
        for i in range(len(L)):
            h = rel * L[i]
            Lp, Lm = list(L), list(L)
            Lp[i] += h
            Lm[i] -= h
            dL.append((mp_lowest(Lp, k, dps) - mp_lowest(Lm, k, dps)) / (2 * h))
        kscale = max(k)
        for i in range(len(k)):
            kp, km = list(k), list(k)
            if k[i] == 0:
                h = rel * kscale
                kp[i] += h
                dk.append((mp_lowest(L, kp, dps) - f0) / h)
            else:
                h = rel * k[i]
                kp[i] += h
                km[i] -= h
                dk.append((mp_lowest(L, kp, dps) - mp_lowest(L, km, dps)) / (2 * h))
        return float(f0), np.array([float(v) for v in dL]), np.array([float(v) for v in dk])


def chain_family(kind, rng):
    n = int(rng.integers(2, 8))
    if kind == "random":
        L = 10.0 ** rng.uniform(-1, 1, n)
        k = 10.0 ** rng.uniform(-1, 1, n)
    elif kind == "twelve-decade":
        L = 10.0 ** rng.uniform(-3, 3, n)
        k = 10.0 ** rng.uniform(-6, 6, n)
    elif kind == "passive":
        L = 10.0 ** rng.uniform(-1, 1, n)
        k = 10.0 ** rng.uniform(-1, 1, n)
        k[int(rng.integers(n))] = 0.0
    else:
        raise ValueError(kind)
    return L, k


def rel_errors(g, ref):
    """(normwise, worst componentwise over components >= 1e-6 of the largest)."""
    scale = np.abs(ref).max()
    norm = np.abs(g - ref).max() / scale
    big = np.abs(ref) >= 1e-6 * scale
    comp = (np.abs(g - ref)[big] / np.abs(ref)[big]).max()
    return norm, comp


# Measured max errors (normwise / componentwise) are printed by -s; bounds leave margin.
@pytest.mark.parametrize(
    "kind, dps, tol_norm, tol_comp",
    [("random", 50, 1e-12, 1e-9), ("passive", 50, 1e-12, 1e-9), ("twelve-decade", 90, 1e-10, 1e-6)],
)
def test_gradient_matches_mpmath_central_differences(kind, dps, tol_norm, tol_comp):
    rng = np.random.default_rng(13)
    worst = [0.0, 0.0, 0.0, 0.0]
    for _ in range(12):
        L, k = chain_family(kind, rng)
        rel = mp.mpf("1e-20") if dps <= 50 else mp.mpf("1e-30")
        f_ref, dl_ref, dk_ref = mp_gradient(L, k, dps=dps, rel=rel)
        f, dl, dk = cs.critical_force(cs.Chain(L, k), gradient=True)
        assert f == pytest.approx(f_ref, rel=1e-12)
        el, cl = rel_errors(dl, dl_ref)
        ek, ck = rel_errors(dk, dk_ref)
        assert el < tol_norm and ek < tol_norm, (L, k, dl, dl_ref, dk, dk_ref)
        assert cl < tol_comp and ck < tol_comp, (L, k, dl, dl_ref, dk, dk_ref)
        worst = [max(a, b) for a, b in zip(worst, (el, cl, ek, ck))]
    print(f"\n{kind}: max rel. error dL {worst[0]:.1e} (componentwise {worst[1]:.1e}), "
          f"dk {worst[2]:.1e} (componentwise {worst[3]:.1e})")


def test_two_links_closed_form():
    # F = k2 (1/L1 + 1/L2) with a passive base, and k1 enters through the base spring
    f, dl, dk = cs.critical_force(cs.Chain([2.0, 0.5], [0.0, 3.0]), gradient=True)
    assert f == pytest.approx(7.5, rel=1e-14)
    assert dk[1] == pytest.approx(2.5, rel=1e-14)
    assert dl == pytest.approx([-3.0 / 4.0, -3.0 / 0.25], rel=1e-14)
    f_ref, _, dk_ref = mp_gradient([2.0, 0.5], [0.0, 3.0])
    assert dk[0] == pytest.approx(dk_ref[0], rel=1e-12)  # one-sided at the passive base


def test_euler_identities_and_signs():
    # F(s k, L) = s F and F(k, s L) = F / s  =>  k . dF/dk = F and L . dF/dL = -F
    rng = np.random.default_rng(1)
    for _ in range(50):
        n = int(rng.integers(2, 40))
        L, k = 10.0 ** rng.uniform(-2, 2, n), 10.0 ** rng.uniform(-2, 2, n)
        f, dl, dk = cs.critical_force(cs.Chain(L, k), gradient=True)
        assert np.dot(k, dk) == pytest.approx(f, rel=1e-10)
        assert np.dot(L, dl) == pytest.approx(-f, rel=1e-10)
        assert (dk >= 0).all()


def test_long_uniform_chain_euler_limit():
    # L = l/n, k = EI n / l, pinned base: F -> pi^2 EI / l^2, and for the elastic joints
    # dF/dk_i -> (2 pi^2 / (l n^2)) sin^2(pi s_i / l) (the mode's joint angle squared over
    # its slope energy), s_i the joint's position
    n, l, EI = 20000, 1.0, 1.0
    k = np.full(n, EI * n / l)
    k[0] = 0.0
    f, dl, dk = cs.critical_force(cs.Chain(np.full(n, l / n), k), gradient=True)
    s = np.arange(n) * l / n
    want = 2 * np.pi**2 / (l * n**2) * np.sin(np.pi * s / l) ** 2
    assert f == pytest.approx(np.pi**2, rel=1e-7)
    assert np.abs(dk[1:] - want[1:]).max() < 1e-6 * want.max()
    assert np.dot(k, dk) == pytest.approx(f, rel=1e-9)


def test_mechanisms():
    L = [1.0, 2.0, 0.5, 1.5]
    # two passive joints: F = 0, simple zero load; one-sided derivatives in those two only
    f, dl, dk = cs.critical_force(cs.Chain(L, [0.0, 1.0, 0.0, 1.0]), gradient=True)
    assert f == 0.0 and not np.any(dl)
    _, _, dk_ref = mp_gradient(L, [0.0, 1.0, 0.0, 1.0])
    assert dk == pytest.approx(dk_ref, rel=1e-12, abs=1e-15)
    assert dk[0] > 0 and dk[2] > 0 and dk[1] == 0 and dk[3] == 0
    # three passive joints: every one-sided partial is 0, but F is not differentiable
    with pytest.warns(cs.NonDifferentiableWarning):
        g = cs.critical_force(cs.Chain(L, [0.0, 0.0, 0.0, 1.0]), gradient=True)
    assert g.degenerate and not np.any(g.d_stiffness) and not np.any(g.d_lengths)
    _, _, dk_ref = mp_gradient(L, [0.0, 0.0, 0.0, 1.0])
    assert np.abs(dk_ref).max() < 1e-30


def _double_load_chain():
    """A 4-link chain whose two lowest loads coincide: with joint 3 passive, the tip
    segment (links 3-4) buckles as a pinned-pinned column at k4 (1/L3 + 1/L4) = 2 whatever
    the base segment does (its end reactions vanish), while the other lowest load rises with
    the base stiffness k1 through 2; bisection on k1 finds the crossing."""
    L = np.ones(4)
    lo, hi = 10.0, 100.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if cs.critical_force(cs.Chain(L, [mid, 10.0, 0.0, 1.0])) < 2.0 * (1 - 1e-13):
            lo = mid
        else:
            hi = mid
    k = np.array([hi, 10.0, 0.0, 1.0])
    loads = cs.buckling_modes(cs.Chain(L, k), method="dense").modes
    return L, k, (loads[1].load - loads[0].load) / loads[0].load


def test_double_lowest_load_flags_and_gives_a_supergradient():
    L, k, gap = _double_load_chain()
    assert gap < 1e-9
    with pytest.warns(cs.NonDifferentiableWarning):
        g = cs.critical_force(cs.Chain(L, k), gradient=True)
    assert g.degenerate and g.force == pytest.approx(2.0, rel=1e-12)
    # concavity in k: F(k') <= F(k) + g . (k' - k) for every k' >= 0 (checked by the
    # banded solver at random k' near and far)
    rng = np.random.default_rng(0)
    for scale in (1e-3, 1e-1, 1.0):
        for _ in range(50):
            kp = np.abs(k * (1 + scale * rng.standard_normal(4)))
            kp[2] = abs(scale * rng.standard_normal())
            fp = cs.critical_force(cs.Chain(L, kp))
            assert fp <= g.force + np.dot(g.d_stiffness, kp - k) + 1e-12 * g.force
    # and the one-sided derivatives along +e_1 and -e_1 differ (no derivative exists):
    # increasing k1 leaves the load at 2 (the tip segment's), decreasing it lowers it
    h = 1e-3 * k[0]
    up = cs.critical_force(cs.Chain(L, k + [h, 0, 0, 0]))
    down = cs.critical_force(cs.Chain(L, k - [h, 0, 0, 0]))
    assert (up - g.force) / h == pytest.approx(0.0, abs=1e-9)
    assert (g.force - down) / h > 1e-3


def test_simple_load_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        g = cs.critical_force(cs.Chain.uniform(5), gradient=True)
    assert not g.degenerate and len(g) == 3


def test_batch_matches_single_calls_and_flags():
    rng = np.random.default_rng(5)
    B, n = 300, 6
    L = 10.0 ** rng.uniform(-2, 2, (B, n))
    K = 10.0 ** rng.uniform(-2, 2, (B, n))
    K[::7, 0] = 0.0
    K[3, [1, 4]] = 0.0  # a mechanism row
    F, dL, dK = cs.critical_forces(L, K, gradient=True)
    assert F.shape == (B,) and dL.shape == (B, n) and dK.shape == (B, n)
    for r in range(0, B, 13):
        f, dl, dk = cs.critical_force(cs.Chain(L[r], K[r]), gradient=True)
        assert F[r] == f and np.array_equal(dL[r], dl) and np.array_equal(dK[r], dk)
    assert np.array_equal(F, cs.critical_forces(L, K))
    F1, dL1, dK1 = cs.critical_forces(L, K, gradient=True, threads=1)
    assert np.array_equal(dL1, dL) and np.array_equal(dK1, dK)


def test_batch_bad_rows():
    L = np.ones((3, 4))
    K = np.ones((3, 4))
    K[1, 2] = -1.0
    with pytest.raises(cs.InvalidInputError, match=r"row 1: stiffness\[2\]"):
        cs.critical_forces(L, K, gradient=True)
    F, dL, dK = cs.critical_forces(L, K, gradient=True, on_invalid="nan")
    assert np.isnan(F[1]) and np.isnan(dL[1]).all() and np.isnan(dK[1]).all()
    assert np.isfinite(F[[0, 2]]).all()


def test_gradient_rejects_other_methods():
    with pytest.raises(cs.InvalidInputError, match="method"):
        cs.critical_force(cs.Chain.uniform(3), method="paper", gradient=True)


@pytest.mark.filterwarnings("ignore::chainstiff.NonDifferentiableWarning")
@pytest.mark.parametrize("n", [4, 6, 20, 40, 120])
def test_batch_degenerate_flags_match_single_calls_and_the_spectrum(n):
    # the flag is a Sturm count of the row's own pencil (never of the previous row's);
    # rows with a double lowest load (a stiff tip segment's two loads) mixed in
    rng = np.random.default_rng(n)
    B = 400
    L = 10.0 ** rng.uniform(-1, 1, (B, n))
    K = 10.0 ** rng.uniform(-1, 1, (B, n))
    Ld, Kd, _ = _double_load_chain()
    if n == len(Ld):
        L[::9], K[::9] = Ld, Kd
    g = cs.critical_forces(L, K, gradient=True)
    loads = cs.buckling_loads(L, K, count=2)
    truth = loads[:, 1] <= loads[:, 0] * (1 + 1e-8)
    assert np.array_equal(g.degenerate, truth)
    for r in range(0, B, 37):
        gs = cs.critical_force(cs.Chain(L[r], K[r]), gradient=True)
        assert gs.degenerate == g.degenerate[r] and gs.force == g[0][r]
        assert np.array_equal(gs.d_stiffness, g[2][r]) and np.array_equal(gs.d_lengths, g[1][r])


def test_batch_gradient_row_offset_progress_and_threads():
    # one core call for the whole batch: errors name row_offset + row, a progress bar
    # changes nothing, and every thread count gives the same bits
    rng = np.random.default_rng(3)
    L = 10.0 ** rng.uniform(-1, 1, (70_000, 4))
    K = 10.0 ** rng.uniform(-1, 1, (70_000, 4))
    g1 = cs.critical_forces(L, K, gradient=True, threads=1)
    g2 = cs.critical_forces(L, K, gradient=True, threads=2, progress=True)
    for a, b in zip(g1, g2):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(g1[0], cs.critical_forces(L, K))
    K[65_540, 2] = -1.0
    with pytest.raises(cs.InvalidInputError, match=r"^row 65640: stiffness\[2\]"):
        cs.critical_forces(L, K, gradient=True, row_offset=100)
