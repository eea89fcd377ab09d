"""Events located on the continuous branch: independent of the sampling, and only real ones."""

from __future__ import annotations

import math

import chainstiff as cs
import numpy as np
import pytest
from _helpers import phi_on_axis, reduced_hessian_eigs
from hypothesis import given, settings
from hypothesis import strategies as st

TABLE1_U = (-0.3179, 0.0558, 0.3804, 0.3524)
TABLE1_Z = (-0.2417, 0.6821, -0.7958, 0.5170)


def _both(chain, dmax, follow="stable"):
    return [cs.force_deflection(chain, np.linspace(0.0, dmax, m), follow) for m in (121, 1201)]


def _same_events(a, b, tol=1e-6):
    assert [e.kind for e in a.events] == [e.kind for e in b.events]
    for x, y in zip(a.events, b.events):
        assert x.dx == pytest.approx(y.dx, abs=tol)
        assert x.axial_load == pytest.approx(y.axial_load, abs=tol)


def test_table1_z_one_quasi_buckling_independent_of_sampling():
    c = cs.Chain([1] * 4, [1] * 4, TABLE1_Z)
    a, b = _both(c, 1.2)
    assert [e.kind for e in a.events] == ["quasi-buckling"]
    _same_events(a, b)
    ev = a.events[0]
    assert ev.dx == pytest.approx(0.16251, abs=2e-5)
    assert ev.stiffness_before >= 5 * ev.stiffness_after > 0
    # the knee is the steepest fall of the stiffness: a fine sweep's difference quotients of
    # the KKT stiffness peak there
    d = np.linspace(ev.dx - 0.02, ev.dx + 0.02, 401)
    fine = cs.force_deflection(c, np.concatenate([[0.0], d]))
    rate = -np.diff(fine.stiffness[1:]) / np.diff(d)
    assert 0.5 * (d[np.argmax(rate)] + d[np.argmax(rate) + 1]) == pytest.approx(ev.dx, abs=2e-4)


def test_table1_u_has_no_event():
    c = cs.Chain([1] * 4, [1] * 4, TABLE1_U)
    for cv in _both(c, 1.2):
        assert cv.events == ()


def test_three_link_z_buckles_where_the_reduced_hessian_is_singular():
    c = cs.Chain([1, 1, 1], [0, 1, 1], [phi_on_axis(math.pi / 10, -math.pi / 10),
                                        math.pi / 10, -math.pi / 10])
    a, b = _both(c, 1.0)
    assert [e.kind for e in a.events] == ["buckling"]
    _same_events(a, b, tol=1e-8)
    ev = a.events[0]
    assert ev.dx == pytest.approx(0.0407353, abs=1e-6)
    # the NumPy twin's own bisection finds the same point
    r = cs.reference.force_deflection(c, np.linspace(0.0, 1.0, 31)).events
    assert [e.kind for e in r] == ["buckling"] and r[0].dx == pytest.approx(ev.dx, abs=1e-8)
    assert r[0].label_after == ev.label_after
    # at the located point the lowest eigenvalue of Z^T H Z is zero (it was 1 at dx = 0)
    fx = -ev.axial_load
    e = min(cs.equilibria(c, ev.dx), key=lambda e: np.abs(e.angles - ev.angles_before).max())
    assert np.abs(e.angles - ev.angles_before).max() < 1e-6 and e.fx == pytest.approx(fx)
    w = reduced_hessian_eigs(c.lengths, c.stiffness, e.angles, (e.fx, e.fy))
    w0 = reduced_hessian_eigs(c.lengths, c.stiffness, c.initial_angles, (0.0, 0.0))
    assert abs(w.min()) < 1e-6 * w0.min()


@pytest.mark.parametrize("n", [2, 3, 4, 7])
def test_straight_bifurcation_at_zero_and_the_critical_force(n):
    c = cs.Chain.uniform(n) if n > 2 else cs.Chain([1, 1], [0, 1])
    for cv in _both(c, 0.3 * n):
        ev = cv.events[0]
        assert ev.kind == "bifurcation" and ev.dx == 0.0 and ev.index == 1
        assert ev.axial_load == cs.reference.critical_force(c) or ev.axial_load == pytest.approx(
            cs.reference.critical_force(c), rel=1e-12)


def _random_chains(count, seed=0):
    rng = np.random.default_rng(seed)
    L = rng.uniform(0.5, 1.5, (count, 6))
    k = rng.uniform(0.5, 2.0, (count, 6))
    q0 = rng.uniform(-0.5, 0.5, (count, 6))
    return L, k, q0, 0.4 * float(L.sum(1).min())


def test_random_chains_events_do_not_depend_on_the_sampling():
    L, k, q0, dmax = _random_chains(60)
    a = cs.force_deflection_curves(L, k, q0, np.linspace(0, dmax, 121))
    b = cs.force_deflection_curves(L, k, q0, np.linspace(0, dmax, 1201))
    limit = differ = 0
    for x, y in zip(a, b):
        if [e.kind for e in x.events] != [e.kind for e in y.events]:
            # a knee narrower than the coarse sample spacing near the branch's start is seen
            # by the fine sweep only (a known limit of sampled detection)
            differ += 1
            assert [e.kind for e in y.events if e.kind != "quasi-buckling"] == [
                e.kind for e in x.events if e.kind != "quasi-buckling"]
            continue
        _same_events(x, y)
        limit += sum(e.kind == "limit-point" for e in x.events)
    assert differ <= 1
    assert limit >= 15  # many of these chains reach a force maximum


def test_limit_point_is_the_force_maximum():
    L, k, q0, dmax = _random_chains(60)
    curves = cs.force_deflection_curves(L, k, q0, np.linspace(0, dmax, 121))
    checked = 0
    for i, cv in enumerate(curves):
        for ev in cv.events:
            if ev.kind != "limit-point":
                continue
            c = cs.Chain(L[i], k[i], q0[i])
            d = ev.dx + np.array([-1e-3, 0.0, 1e-3])
            near = cs.force_deflection(c, np.concatenate([np.linspace(0, ev.dx - 2e-3, 50), d]))
            f = near.axial_load[-3:]
            assert f[1] > f[0] and f[1] > f[2]  # a local maximum of the force
            assert abs(near.stiffness[-2]) < 1e-6 * max(1.0, abs(near.stiffness[0]))
            checked += 1
        if checked >= 5:
            break
    assert checked >= 5


def test_random_chains_quasi_buckling_is_a_knee_not_a_limit_point():
    L, k, q0, dmax = _random_chains(120)
    curves = cs.force_deflection_curves(L, k, q0, np.linspace(0, dmax, 121))
    for cv in curves:
        assert all(e.index > 0 for e in cv.events if e.kind != "bifurcation")
        for e in cv.events:
            if e.kind == "quasi-buckling":
                assert e.stiffness_before >= 5 * e.stiffness_after > 0
                assert 0 < e.dx < dmax
        q = [e for e in cv.events if e.kind == "quasi-buckling"]
        for a_, b_ in zip(q, q[1:]):
            assert b_.dx - a_.dx > 0.05 * 0.5  # distinct knees


# ----------------------------------------------------------------------------------------
# follow="global": the branch switch located where the energies cross
# ----------------------------------------------------------------------------------------


def test_global_switch_is_located_between_samples_on_table1_z():
    c = cs.Chain([1] * 4, [1] * 4, TABLE1_Z)
    a, b = _both(c, 1.2, "global")
    assert [e.kind for e in a.events] == ["quasi-buckling", "buckling"]
    _same_events(a, b)
    assert a.events[1].dx == pytest.approx(b.events[1].dx, abs=1e-10)
    ev = a.events[1]
    # not at a sample (0.78 with 121 points, 0.774 with 1201)
    assert ev.dx == pytest.approx(0.7734582835, abs=1e-9)
    assert ev.label_before[0] == ev.label_after[0] == "U" and ev.label_before != ev.label_after
    # at the switch both branches are equilibria at the same tip with the same energy
    e_before = cs.reference.energy(c, ev.angles_before)
    e_after = cs.reference.energy(c, ev.angles_after)
    assert e_before == pytest.approx(e_after, rel=1e-9)
    for q in (ev.angles_before, ev.angles_after):
        x, y = cs.reference.tip(c, q)
        x0, y0 = cs.reference.tip(c, c.initial_angles)
        assert x0 - x == pytest.approx(ev.dx, abs=1e-11) and y == pytest.approx(y0, abs=1e-11)
    # the NumPy twin (its own bisection on the energy difference) agrees
    r = cs.reference.force_deflection(c, np.linspace(0.0, 1.2, 25), "global")
    assert [e.kind for e in r.events] == ["quasi-buckling", "buckling"]
    for x, y in zip(r.events, a.events):
        assert x.dx == pytest.approx(y.dx, abs=1e-6)
        assert x.axial_load == pytest.approx(y.axial_load, abs=1e-6)


# ----------------------------------------------------------------------------------------
# the bifurcation's stiffness: the initial post-buckling slope
# ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("k, L", [(1.0, 1.0), (2.5, 1.0), (1e3, 0.01), (1e-6, 50.0)])
def test_two_link_bifurcation_slope_is_the_closed_form(k, L):
    # eq. 1-3 at alpha = 0: F = 2kq / (L sin q), Delta = 2L (1 - cos q), so
    # F = F_C (1 + Delta / (6L) + ...) and dF/dDelta -> F_C / (6L) = k / (3 L^2)
    import mpmath

    mpmath.mp.dps = 40
    q, km, Lm = mpmath.mpf("1e-12"), mpmath.mpf(k), mpmath.mpf(L)
    fd = (2 * km * q / (Lm * mpmath.sin(q)) - 2 * km / Lm) / (2 * Lm * (1 - mpmath.cos(q)))
    want = k / (3 * L * L)
    assert float(fd) == pytest.approx(want, rel=1e-9)
    c = cs.Chain([L, L], [0, k])
    for impl, m in ((cs, 121), (cs, 1201), (cs.reference, 21)):
        ev = impl.force_deflection(c, np.linspace(0.0, 0.5 * L, m)).events[0]
        assert ev.kind == "bifurcation" and ev.axial_load == pytest.approx(2 * k / L, rel=1e-12)
        assert ev.stiffness_after == pytest.approx(want, rel=1e-8)


@pytest.mark.parametrize("n", [3, 4, 6])
def test_bifurcation_slope_does_not_depend_on_the_sampling(n):
    c = cs.Chain.uniform(n)
    a, b = _both(c, 0.3)
    ref = cs.reference.force_deflection(c, np.linspace(0.0, 0.3, 7)).events[0]
    for cv in (a, b):
        assert cv.events[0].stiffness_after == pytest.approx(ref.stiffness_after, rel=1e-7)
    # and it is the slope of the curve itself near dx = 0
    d = np.array([0.0, 1e-6, 2e-6])
    cv = cs.force_deflection(c, d)
    assert (cv.axial_load[2] - cv.axial_load[1]) / 1e-6 == pytest.approx(ref.stiffness_after,
                                                                          rel=1e-4)


# ----------------------------------------------------------------------------------------
# Rust against the independent NumPy twin on random bent chains
# ----------------------------------------------------------------------------------------


@st.composite
def _bent_chain(draw):
    n = draw(st.integers(3, 6))
    L = [draw(st.floats(0.5, 1.5)) for _ in range(n)]
    k = [draw(st.floats(0.5, 2.0)) for _ in range(n)]
    if draw(st.booleans()):
        k[0] = 0.0
    q0 = [draw(st.floats(-0.6, 0.6)) for _ in range(n)]
    if max(abs(v) for v in q0[1:]) < 0.05:
        q0[1] = 0.3  # bent: a straight shape is tested separately
    return cs.Chain(L, k, q0), draw(st.floats(0.15, 0.45)) * sum(L)


def _events_agree(mine, theirs, same_index=True):
    assert [e.kind for e in mine.events] == [e.kind for e in theirs.events]
    for x, y in zip(mine.events, theirs.events):
        assert x.dx == pytest.approx(y.dx, abs=1e-6)
        assert x.axial_load == pytest.approx(y.axial_load, abs=1e-6)
        assert x.label_after == y.label_after
        assert x.index == y.index or not same_index


@settings(max_examples=30, deadline=None)
@given(_bent_chain())
def test_events_agree_with_the_reference_on_random_bent_chains(case):
    chain, dmax = case
    dxs = np.linspace(0.0, dmax, 31)
    mine = cs.force_deflection(chain, dxs)
    theirs = cs.reference.force_deflection(chain, dxs)
    assert np.allclose(mine.axial_load, theirs.axial_load, rtol=0, atol=1e-8)
    if [e.kind for e in mine.events] == [e.kind for e in theirs.events]:
        _events_agree(mine, theirs)
    else:
        # The reference's golden-section search over two sample spacings can miss a knee much
        # narrower than them (it assumes one maximum in the bracket); the core brackets the
        # maximum by the sign of the rate's slope and does not. The reference's own fine sweep
        # then finds the core's events (a fine sample lands next to the knee).
        fine = cs.reference.force_deflection(chain, np.linspace(0.0, dmax, 301))
        _events_agree(mine, fine, same_index=False)


def test_a_knee_narrower_than_the_sampling_is_found_where_a_fine_sweep_finds_it():
    # a CI example: the stiffness collapses from 2.6 to 0.2 within 0.01 at dx = 0.0730, far
    # inside a sample spacing of 0.07; the knee does not depend on the sampling
    chain = cs.Chain([0.5, 0.6713781088641824, 0.9933619212432182, 0.5, 1.4999999999999998, 0.5],
                     [0.0, 0.5, 1.2946416909069909, 0.6037754360820042, 1.0476558617432505,
                      1.258877764647289],
                     [0.0, 0.38701823037201166, 0.34967000837265616, -0.36421058022490477,
                      4.682334973072751e-158, 6.103515625e-05])
    coarse = cs.force_deflection(chain, np.linspace(0.0, 2.0991330135483297, 31))
    fine = cs.force_deflection(chain, np.linspace(0.0, 0.2, 401))
    ref = cs.reference.force_deflection(chain, np.linspace(0.0, 2.0991330135483297, 301))
    for c in (coarse, fine, ref):
        assert c.events[0].kind == "quasi-buckling"
    assert coarse.events[0].dx == pytest.approx(fine.events[0].dx, abs=1e-9)
    assert coarse.events[0].dx == pytest.approx(ref.events[0].dx, abs=1e-6)
    assert coarse.events[0].dx == pytest.approx(0.0730232, abs=1e-6)
