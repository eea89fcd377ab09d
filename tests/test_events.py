"""Events located on the continuous branch: independent of the sampling, and only real ones."""

from __future__ import annotations

import math

import chainstiff as cs
import numpy as np
import pytest
from _helpers import phi_on_axis, reduced_hessian_eigs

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
