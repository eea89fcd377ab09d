"""Force-deflection curves and their events: closed forms, the paper's cases, the reference."""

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


def eq1(alpha, k, L, delta):
    q = math.acos(math.cos(alpha) - delta / (2 * L)) - alpha
    return 2 * k * q / (L * math.sin(alpha + q))


def test_two_link_straight_bifurcation_then_eq1():
    k, L = 2.5, 1.0
    c = cs.Chain([L, L], [0, k])
    dxs = np.linspace(0.0, 1.2, 25)
    cv = cs.force_deflection(c, dxs)
    assert [e.kind for e in cv.events] == ["bifurcation"]
    ev = cv.events[0]
    assert ev.index == 1 and ev.axial_load == pytest.approx(2 * k / L, rel=1e-9)
    assert ev.label_before == "straight" and ev.label_after.startswith("U")
    assert cv.labels[0] == "straight" and np.isinf(cv.stiffness[0])
    for d, f in zip(cv.dx[1:], cv.axial_load[1:]):
        assert f == pytest.approx(eq1(0.0, k, L, d), rel=1e-10)
    assert np.all(cv.stable)


def test_two_link_bent_smooth_through_zero():
    a, k = math.pi / 6, 1.0
    c = cs.Chain([1, 1], [0, k], [a, -2 * a])
    dxs = np.linspace(-0.2, 1.0, 25)
    for follow in ("stable", "global"):
        cv = cs.force_deflection(c, dxs, follow)
        assert cv.events == ()
        want = [eq1(a, k, 1.0, d) for d in dxs]
        assert np.allclose(cv.axial_load, want, rtol=1e-10, atol=1e-12)
        assert np.all(np.diff(cv.axial_load) > 0)
        assert cv.axial_load[np.argmin(np.abs(dxs))] == pytest.approx(0.0, abs=1e-12)


def _three_link(a1, a2):
    return cs.Chain([1, 1, 1], [0, 1, 1], [phi_on_axis(a1, a2), a1, a2])


def test_three_link_u_configuration_smooth():
    c = _three_link(-math.pi / 4, -math.pi / 3)
    assert abs(float(np.sum(np.sin(np.cumsum(c.initial_angles))))) < 1e-12
    cv = cs.force_deflection(c, np.linspace(0, 1.2, 61))
    assert cv.events == ()
    assert all(lab.startswith("U") for lab in cv.labels)
    assert np.all(np.diff(cv.axial_load) > 0)


def test_three_link_z_configuration_buckles_to_u():
    c = _three_link(math.pi / 10, -math.pi / 10)
    dxs = np.linspace(0, 1.0, 101)
    cv = cs.force_deflection(c, dxs)
    kinds = [e.kind for e in cv.events]
    assert kinds == ["buckling"], cv.events
    ev = cv.events[0]
    assert ev.label_before.startswith("Z")
    assert ev.stiffness_after < 0.05 * ev.stiffness_before
    assert all(lab.startswith("Z") for lab in cv.labels[: ev.index])
    assert all(lab.startswith("U") for lab in cv.labels[ev.index + 5:])


def test_three_link_straight_bifurcation_at_k_over_l():
    c = cs.Chain([1, 1, 1], [0, 1, 1])
    cv = cs.force_deflection(c, np.linspace(0, 0.5, 11))
    assert [e.kind for e in cv.events] == ["bifurcation"]
    assert cv.events[0].axial_load == pytest.approx(1.0, rel=1e-9)
    assert cv.labels[1].startswith("U")


def test_four_link_table1_u_smooth():
    c = cs.Chain([1] * 4, [1] * 4, TABLE1_U)
    cv = cs.force_deflection(c, np.linspace(0, 1.2, 121))
    assert cv.events == ()
    assert np.all(np.diff(cv.axial_load) > 0)
    # the stiffness decreases continuously (Fig. 12) but never collapses 5x within 0.2
    assert np.all(np.diff(cv.stiffness) < 0)


def test_four_link_table1_z_quasi_buckling():
    c = cs.Chain([1] * 4, [1] * 4, TABLE1_Z)
    cv = cs.force_deflection(c, np.linspace(0, 1.2, 121))
    kinds = [e.kind for e in cv.events]
    assert kinds == ["quasi-buckling"], cv.events
    ev = cv.events[0]
    assert ev.stiffness_before > 5 * ev.stiffness_after
    assert 0.05 < ev.dx < 0.4
    assert np.all(cv.stable)
    # stricter thresholds remove it
    assert cs.force_deflection(c, np.linspace(0, 1.2, 121), quasi_ratio=100).events == ()


def test_global_matches_reference_on_table1():
    ref = pytest.importorskip("chainstiff.reference")
    c = cs.Chain([1] * 4, [1] * 4, TABLE1_Z)
    dxs = np.linspace(0, 1.0, 21)
    a = cs.force_deflection(c, dxs, "global", grid=61)
    eqs = [ref.equilibria(c, d, grid=61)[0] for d in dxs]
    assert np.allclose(a.axial_load, [e.axial_load for e in eqs], atol=1e-8)
    assert a.labels == tuple(e.label for e in eqs)


def test_stable_curve_of_fifty_links():
    n = 50
    c = cs.Chain([1 / n] * n, [float(n)] * n)
    cv = cs.force_deflection(c, np.linspace(0, 0.3, 31))
    assert cv.events[0].kind == "bifurcation"
    assert np.all(cv.stable) and np.all(np.isfinite(cv.axial_load))


def test_batch_equals_single_and_names_rows():
    L = np.ones((3, 4))
    k = np.ones((3, 4))
    q0 = np.array([TABLE1_U, TABLE1_Z, (0.0,) * 4])
    dxs = np.linspace(0, 0.8, 17)
    curves = cs.force_deflection_curves(L, k, q0, dxs)
    assert curves.axial_load.shape == (3, 17) and curves.angles.shape == (3, 17, 4)
    assert len(curves) == 3
    for i, cv in enumerate(curves):
        assert np.array_equal(curves.axial_load[i], cv.axial_load)
        one = cs.force_deflection(cs.Chain(L[i], k[i], q0[i]), dxs)
        assert np.array_equal(one.axial_load, cv.axial_load)
        assert np.array_equal(one.angles, cv.angles)
        assert [e.kind for e in one.events] == [e.kind for e in cv.events]
    bad = L.copy()
    bad[2, 1] = -1
    with pytest.raises(cs.InvalidInputError, match="row 2"):
        cs.force_deflection_curves(bad, k, q0, dxs)
    with pytest.raises(cs.InvalidInputError, match="stiffness"):
        cs.force_deflection_curves(L, k[:2], q0, dxs)
    with pytest.raises(cs.InvalidInputError, match="initial_angles"):
        cs.force_deflection_curves(L, k, q0[:, :2], dxs)
    with pytest.raises(cs.InvalidInputError, match="dx_values"):
        cs.force_deflection_curves(L, k, q0, [0.0, 0.2, 0.1])


@pytest.mark.parametrize("kwargs, name", [
    (dict(dx_values=[0.0, 0.1, 0.1]), "dx_values"),
    (dict(dx_values=[0.0, float("nan")]), "dx_values"),
    (dict(dx_values=[]), "dx_values"),
    (dict(dx_values=[[0.0, 0.1]]), "dx_values"),
    (dict(dx_values=[0.1], follow="best"), "follow"),
    (dict(dx_values=[0.1], follow=3), "follow"),
    (dict(dx_values=[0.1], dy=float("nan")), "dy"),
    (dict(dx_values=[0.1], quasi_ratio=0.5), "quasi_ratio"),
    (dict(dx_values=[0.1], quasi_window=-1.0), "quasi_window"),
    (dict(dx_values=[0.1], follow="global", grid=1), "grid"),
])
def test_bad_curve_arguments(kwargs, name):
    c = cs.Chain([1, 1, 1], [0, 1, 1], [0.1, 0.2, -0.3])
    with pytest.raises(ValueError, match=name):
        cs.force_deflection(c, **kwargs)


def test_unreachable_and_global_limits():
    c = cs.Chain([1, 1, 1], [0, 1, 1])
    with pytest.raises(cs.UnreachableError):
        cs.force_deflection(c, [-0.1, 0.1])
    with pytest.raises(cs.UnreachableError):
        cs.force_deflection(c, [0.0, 7.0])
    with pytest.raises(cs.InvalidInputError, match="n <= 6"):
        cs.force_deflection(cs.Chain.uniform(7), [0.1], follow="global")


@st.composite
def _random_chain(draw):
    n = draw(st.integers(3, 6))
    L = [draw(st.floats(0.5, 1.5)) for _ in range(n)]
    k = [draw(st.floats(0.5, 2.0)) for _ in range(n)]
    if draw(st.booleans()):
        k[0] = 0.0
    # an angle of 1e-50 beside 0.5 makes a chain straight to within rounding: whether it
    # bifurcates or bends smoothly is then a matter of rounding, and the two implementations
    # may take different branches from the start; such angles are drawn as exact zeros
    q0 = [draw(st.floats(-0.6, 0.6)) for _ in range(n)]
    q0 = [v if abs(v) > 1e-6 else 0.0 for v in q0]
    return cs.Chain(L, k, q0), draw(st.floats(0.1, 0.4)) * sum(L)


@settings(max_examples=20)
@given(_random_chain())
def test_stable_curves_agree_with_reference_and_are_stable(case):
    ref = pytest.importorskip("chainstiff.reference")
    chain, dmax = case
    dxs = np.linspace(0.0, dmax, 13)
    mine = cs.force_deflection(chain, dxs)
    theirs = ref.force_deflection(chain, dxs)
    # the same branch up to the first event of either; there the loads agree to 1e-8
    first = min([e.index for e in mine.events if e.kind != "quasi-buckling"]
                + [e.index for e in theirs.events if e.kind != "quasi-buckling"] + [len(dxs)])
    assert np.allclose(mine.axial_load[:first], theirs.axial_load[:first], rtol=0, atol=1e-8)
    assert np.allclose(mine.fy[:first], theirs.fy[:first], rtol=0, atol=1e-8)
    if [e.kind for e in mine.events] == [e.kind for e in theirs.events]:
        assert np.allclose(mine.axial_load, theirs.axial_load, rtol=0, atol=1e-8)
    # every point is a stable equilibrium: Z^T H Z positive definite
    for q, fx, fy in zip(mine.angles, mine.fx, mine.fy):
        assert np.all(reduced_hessian_eigs(chain.lengths, chain.stiffness, q, (fx, fy)) > 0)


@settings(max_examples=20)
@given(_random_chain())
def test_tangent_stiffness_matches_finite_difference_of_loads(case):
    chain, dmax = case
    dxs = np.linspace(0.1 * dmax, dmax, 9)
    h = 1e-5
    a = cs.force_deflection(chain, dxs - h)
    b = cs.force_deflection(chain, dxs + h)
    mid = cs.force_deflection(chain, dxs)
    first = min([e.index for c in (a, b, mid) for e in c.events if e.kind != "quasi-buckling"]
                + [len(dxs)])
    for i in range(first):
        if not np.allclose(a.angles[i], b.angles[i], atol=1e-3):
            break  # another branch (an event between dx and dx + h)
        if a.labels[i] == "straight" or b.labels[i] == "straight":
            continue  # singular KKT matrix: no tangent
        fd = (b.axial_load[i] - a.axial_load[i]) / (2 * h)
        assert fd == pytest.approx(mid.stiffness[i], rel=1e-5, abs=1e-5)


@pytest.mark.parametrize("q0", [(0.375, 0.0, 0.0), (0.0, 0.0, 0.0), (-0.8, 0.0, 0.0)])
def test_straight_chain_rotated_or_not_bifurcates_on_the_plus_side(q0):
    # once a flaky case of the test above: a straight chain rotated by 0.375 rad (singular
    # tangent system at dx = 0) went up the U+ side in Rust and down the U- side in the twin
    ref = cs.reference
    L, k = [1, 0.5, 0.90625], [1, 1, 1]
    chain = cs.Chain(L, k, q0)
    pc = ref.critical_force((L, k))  # the critical force of the chain along its own axis
    dxs = np.linspace(0.0, 0.25 * sum(L), 13)
    mine = cs.force_deflection(chain, dxs)
    theirs = ref.force_deflection(chain, dxs)
    for cv in (mine, theirs):
        assert [e.kind for e in cv.events] == ["bifurcation"]
        ev = cv.events[0]
        assert ev.dx == 0.0 and ev.index == 1
        # the tip force is P_c along the axis: axial_load = -fx = P_c cos(alpha)
        assert ev.axial_load == pytest.approx(pc * math.cos(q0[0]), rel=1e-12)
        assert ev.label_after == "U+" and all(lab == "U+" for lab in cv.labels[1:])
    assert np.allclose(mine.axial_load, theirs.axial_load, rtol=0, atol=1e-8)
    # the branch starts at that load: rotated, it moves like sqrt(dx) (an asymmetric
    # bifurcation, infinite initial slope); unrotated, linearly with the closed slope
    near = cs.force_deflection(chain, [0.0, 1e-10, 4e-10])
    d1, d2 = near.axial_load[1:] - pc * math.cos(q0[0])
    if q0[0] != 0.0:
        assert d2 / d1 == pytest.approx(2.0, rel=1e-3)
        for cv in (mine, theirs):
            assert cv.events[0].stiffness_after == math.copysign(math.inf, d1)
    else:
        assert abs(d1) < 1e-9 and math.isfinite(mine.events[0].stiffness_after)
