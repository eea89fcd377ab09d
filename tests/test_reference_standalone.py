"""Standalone tests of the pure-NumPy reference (``chainstiff.reference``).

They load ``_errors.py``, ``_results.py`` and the ``reference`` package straight from
``python/chainstiff`` under a
private stub package, so they run without the compiled extension ``chainstiff._core`` (and
whether or not ``chainstiff/__init__.py`` imports).  Numbers are checked against the paper
(Tables 1-3, eq. 1-3, 16, 20) and closed forms.
"""

from __future__ import annotations

import importlib.util
import math
import sys
import types
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

PKG_DIR = Path(__file__).resolve().parents[1] / "python" / "chainstiff"
_STUB = "_chainstiff_reference_stub"


def _load():
    if f"{_STUB}.reference" in sys.modules:
        return sys.modules[f"{_STUB}.reference"]
    pkg = types.ModuleType(_STUB)
    pkg.__path__ = [str(PKG_DIR)]
    sys.modules[_STUB] = pkg
    for sub, path, search in (
        ("_errors", PKG_DIR / "_errors.py", None),
        ("_results", PKG_DIR / "_results.py", None),
        ("reference", PKG_DIR / "reference" / "__init__.py", [str(PKG_DIR / "reference")]),
    ):
        spec = importlib.util.spec_from_file_location(
            f"{_STUB}.{sub}", path, submodule_search_locations=search)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[f"{_STUB}.{sub}"] = mod
        spec.loader.exec_module(mod)
    return sys.modules[f"{_STUB}.reference"]


R = _load()


@dataclass
class Chain:
    lengths: np.ndarray
    stiffness: np.ndarray
    initial_angles: np.ndarray


def chain(L, k, q0=None):
    L = np.asarray(L, float)
    return Chain(L, np.asarray(k, float), np.zeros_like(L) if q0 is None else np.asarray(q0, float))


TABLE1_U = (-0.3179, 0.0558, 0.3804, 0.3524)
TABLE1_Z = (-0.2417, 0.6821, -0.7958, 0.5170)


def three_link_z_q0():
    """q0 = (phi, pi/10, -pi/10) with phi chosen so that y0 = 0 (paper Fig. 8)."""
    a1, a2 = math.pi / 10, -math.pi / 10
    f = lambda p: math.sin(p) + math.sin(p + a1) + math.sin(p + a1 + a2)  # noqa: E731
    lo, hi = -1.0, 0.5
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(lo) * f(mid) <= 0:
            hi = mid
        else:
            lo = mid
    return (0.5 * (lo + hi), a1, a2)


# --------------------------------------------------------------------------------------------
# buckling (section 4)
# --------------------------------------------------------------------------------------------


def test_table2_paper_eigenvalues_and_modes():
    a = R.buckling_modes(chain([1] * 4, [1] * 4), method="paper")
    assert a.method == "paper"
    np.testing.assert_allclose(a.eigenvalues, [-1.0822, -0.4337, -0.2841, 0.0, 0.0], atol=1e-4)
    # characteristic polynomial lambda^3 + 9/5 lambda^2 + 9/10 lambda + 2/15 (nonzero roots)
    roots = np.sort(np.roots([1.0, 9 / 5, 9 / 10, 2 / 15]).real)
    np.testing.assert_allclose(a.eigenvalues[:3], roots, rtol=1e-12)
    table = [
        ((0.5185, -0.0902, -0.6156, -0.5721), 0.1296),
        ((0.3863, -0.6009, -0.2026, 0.6628), 0.0966),
        ((0.2062, -0.5713, 0.6623, -0.4356), 0.0516),
    ]
    for m, (q, fy) in zip(a.modes, table):
        np.testing.assert_allclose(m.angles, q, atol=1e-4)
        assert m.transverse_reaction == pytest.approx(fy, abs=1e-4)  # paper's v5 is -fy
        assert np.linalg.norm(np.append(m.angles, m.transverse_reaction)) == pytest.approx(1.0)
    # loads: 0.9240, 2.3057 and 3.5203 (Table 3 prints -1/(-0.2841) = 3.5199 from the rounded lambda)
    np.testing.assert_allclose(a.loads, [0.9240, 2.3057, 3.5203], atol=1e-4)
    assert a.critical_force == pytest.approx(0.924028, abs=1e-6)
    assert a.modes[2].load == pytest.approx(3.5199, abs=5e-4)


def test_table3_shapes_energy_factor_and_stability():
    for method in ("paper", "dense", "auto"):
        a = R.buckling_modes(chain([1] * 4, [1] * 4), method=method)
        assert [m.signs for m in a.modes] == ["+---", "+--+", "+-+-"]
        assert [m.label for m in a.modes] == ["U", "ZU", "Z"]
        assert [m.half_waves for m in a.modes] == [1, 2, 3]
        assert [m.stable for m in a.modes] == [True, False, False]
        for m in a.modes:
            assert m.energy_factor == pytest.approx(m.load, rel=1e-10)
        np.testing.assert_allclose([m.energy_factor for m in a.modes], [0.9240, 2.3057, 3.5203], atol=1e-4)


def test_dense_matches_paper_modes():
    rng = np.random.default_rng(1)
    for n in (2, 3, 5, 8):
        L = rng.uniform(0.3, 2.0, n)
        k = rng.uniform(0.2, 3.0, n)
        a = R.buckling_modes(chain(L, k), method="paper")
        b = R.buckling_modes(chain(L, k), method="dense")
        assert b.eigenvalues is None and len(a.eigenvalues) == n + 1
        np.testing.assert_allclose(a.loads, b.loads, rtol=1e-9)
        for ma, mb in zip(a.modes, b.modes):
            np.testing.assert_allclose(ma.angles, mb.angles, atol=1e-8)
            assert ma.transverse_reaction == pytest.approx(mb.transverse_reaction, abs=1e-8)
            assert (ma.label, ma.signs, ma.half_waves) == (mb.label, mb.signs, mb.half_waves)
            # each mode satisfies the linearised equilibrium K q = J^T F, F = (-P, fy)
            S0 = np.cumsum(L[::-1])[::-1]
            S1 = -S0[np.maximum.outer(np.arange(n), np.arange(n))]
            r = k * mb.angles + mb.load * (S1 @ mb.angles) - S0 * mb.transverse_reaction
            assert np.max(np.abs(r)) < 1e-8 * (k.max() + mb.load * L.sum())


@pytest.mark.parametrize("L,k", [(1.0, 1.0), (0.5, 3.0), (2.0, 0.7)])
def test_closed_forms_two_and_three_link(L, k):
    # two-link, passive base (eq. 2): F_C = 2k/L
    for m in ("paper", "dense"):
        assert R.critical_force(chain([L, L], [0, k]), method=m) == pytest.approx(2 * k / L, rel=1e-12)
    # three-link, passive base (eq. 16, 20): U at k/L, Z at 3k/L
    for m in ("paper", "dense"):
        a = R.buckling_modes(chain([L] * 3, [0, k, k]), method=m)
        np.testing.assert_allclose(a.loads, [k / L, 3 * k / L], rtol=1e-12)
        assert [md.label for md in a.modes] == ["U", "Z"]
        # U shape (phi, -phi, -phi), Z shape (phi, -3 phi, 3 phi)
        u = a.modes[0].angles
        z = a.modes[1].angles
        np.testing.assert_allclose(u / u[0], [1, -1, -1], atol=1e-10)
        np.testing.assert_allclose(z / z[0], [1, -3, 3], atol=1e-10)


def test_count_and_critical_force_api():
    a = R.buckling_modes(chain([1] * 6, [1] * 6), count=2)
    assert len(a.modes) == 2 and a.modes[0].stable and not a.modes[1].stable
    full = R.buckling_modes(chain([1] * 6, [1] * 6))
    np.testing.assert_allclose(a.loads, full.loads[:2])
    assert R.critical_force(chain([1] * 6, [1] * 6)) == pytest.approx(full.critical_force, rel=1e-12)
    with pytest.raises(ValueError):
        R.buckling_modes(chain([1] * 3, [1] * 3), count=0)
    with pytest.raises(ValueError):
        R.buckling_modes(chain([1] * 3, [1] * 3), method="nope")


def test_mechanism_has_zero_critical_force():
    ch = chain([1] * 4, [0, 0, 1, 1])
    for m in ("paper", "dense"):
        a = R.buckling_modes(ch, method=m)
        assert a.critical_force == 0.0
        assert a.modes[0].load == 0.0
        np.testing.assert_allclose(a.loads[1:], R.buckling_modes(ch, method="dense").loads[1:], rtol=1e-9)
    assert R.critical_forces([[1.0] * 4], [[0, 0, 1, 1]])[0] == 0.0
    assert R.critical_force(chain([1, 1], [0, 0])) == 0.0


def test_tuple_chains_and_validation():
    assert R.critical_force(([1.0, 1.0], [0.0, 1.0])) == pytest.approx(2.0)
    assert R.critical_force(([1.0, 1.0], [0.0, 1.0], [0.3, 0.1])) == pytest.approx(2.0)
    with pytest.raises(ValueError, match=r"lengths\[1\]"):
        R.critical_force(([1.0, -1.0], [1.0, 1.0]))
    with pytest.raises(ValueError, match=r"stiffness\[0\]"):
        R.critical_force(([1.0, 1.0], [-1.0, 1.0]))
    with pytest.raises(ValueError, match=r"lengths\[0\]"):
        R.critical_force(([np.inf, 1.0], [1.0, 1.0]))
    with pytest.raises(ValueError, match="at least 2"):
        R.critical_force(([1.0], [1.0]))
    with pytest.raises(ValueError, match="stiffness"):
        R.critical_force(([1.0, 1.0], [1.0, 1.0, 1.0]))


def test_critical_forces_batch():
    rng = np.random.default_rng(7)
    L = rng.uniform(0.2, 2.0, (50, 6))
    k = rng.uniform(0.0, 3.0, (50, 6))
    got = R.critical_forces(L, k, threads=4)
    assert got.shape == (50,)
    for i in range(50):
        assert got[i] == pytest.approx(R.critical_force(chain(L[i], k[i]), method="paper"), rel=1e-8, abs=1e-12)
    with pytest.raises(ValueError, match=r"row 3: stiffness\[1\] must be >= 0"):
        k2 = k.copy()
        k2[3, 1] = -1.0
        R.critical_forces(L, k2)
    with pytest.raises(ValueError, match=r"row 2: lengths\[0\] must be > 0"):
        L2 = L.copy()
        L2[2, 0] = 0.0
        R.critical_forces(L2, k)
    k2 = k.copy()
    k2[3, 1] = np.nan
    out = R.critical_forces(L, k2, on_invalid="nan")
    assert np.isnan(out[3]) and np.all(np.isfinite(np.delete(out, 3)))
    np.testing.assert_allclose(np.delete(out, 3), np.delete(got, 3))
    with pytest.raises(ValueError):
        R.critical_forces(L, k[:, :5])
    with pytest.raises(ValueError):
        R.critical_forces(L, k, on_invalid="ignore")


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 7), st.integers(0, 10_000))
def test_property_paper_equals_dense_equals_batch(n, seed):
    rng = np.random.default_rng(seed)
    L = rng.uniform(0.1, 3.0, n)
    k = rng.uniform(0.05, 5.0, n)
    p = R.critical_force(chain(L, k), method="paper")
    d = R.critical_force(chain(L, k), method="dense")
    b = R.critical_forces(L[None, :], k[None, :])[0]
    assert p == pytest.approx(d, rel=1e-8)
    assert d == pytest.approx(b, rel=1e-12)
    # Rayleigh quotient: the critical force is the minimum energy factor
    a = R.buckling_modes(chain(L, k))
    assert a.critical_force <= min(m.energy_factor for m in a.modes) * (1 + 1e-10)


# --------------------------------------------------------------------------------------------
# kinematic helpers
# --------------------------------------------------------------------------------------------


def test_helpers():
    ch = chain([1.0, 0.5, 2.0], [1.0, 2.0, 3.0], [0.1, 0.2, -0.3])
    q = np.array([0.4, -0.7, 1.1])
    th = np.cumsum(q)
    x, y = R.tip(ch, q)
    assert x == pytest.approx(np.sum(ch.lengths * np.cos(th)))
    assert y == pytest.approx(np.sum(ch.lengths * np.sin(th)))
    J = R.jacobian(ch, q)
    h = 1e-6
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        fd = (np.array(R.tip(ch, q + e)) - np.array(R.tip(ch, q - e))) / (2 * h)
        np.testing.assert_allclose(J[:, i], fd, atol=1e-8)
    assert R.energy(ch, q) == pytest.approx(0.5 * np.sum(ch.stiffness * (q - ch.initial_angles) ** 2))
    F = np.array(R.tip_force(ch, q))
    np.testing.assert_allclose(F, np.linalg.lstsq(J.T, ch.stiffness * (q - ch.initial_angles), rcond=None)[0])


# --------------------------------------------------------------------------------------------
# equilibria (sections 2-3)
# --------------------------------------------------------------------------------------------


def test_three_link_straight_equilibria():
    ch = chain([1] * 3, [0, 1, 1])
    dx = 1e-3
    eqs = R.equilibria(ch, dx)
    labels = [e.label for e in eqs]
    assert sorted(labels) == ["U+", "U-", "Z+", "Z-"]
    assert labels[:2] == ["U+", "U-"]
    for e in eqs:
        assert e.dx == pytest.approx(dx, abs=1e-12) and abs(e.dy) < 1e-11
        assert e.stable == e.label.startswith("U")
        if e.label.startswith("U"):
            # (phi, -phi, -phi): F = k phi / (L sin phi), dx = 2 L (1 - cos phi)
            phi = math.acos(1 - dx / 2)
            assert e.axial_load == pytest.approx(phi / math.sin(phi), rel=1e-9)
            np.testing.assert_allclose(np.abs(e.angles), [phi] * 3, atol=1e-9)
            assert e.kind == "min"
        else:
            assert e.axial_load == pytest.approx(3.0, rel=1e-2)
            assert e.kind == "max"
    assert eqs[0].energy <= eqs[-1].energy


def test_four_link_straight_at_half_length():
    eqs = R.equilibria(chain([1] * 4, [1] * 4), 0.5)
    assert len(eqs) == 6  # paper Fig. 16: two stable U, four unstable Z / ZU
    assert [e.label for e in eqs[:2]] == ["U+", "U-"]
    assert all(e.stable for e in eqs[:2]) and not any(e.stable for e in eqs[2:])
    assert sorted(e.label for e in eqs[2:]) == ["Z+", "Z-", "ZU+", "ZU-"]
    kinds = {e.label: e.kind for e in eqs}
    assert kinds["ZU+"] == "saddle" and kinds["Z+"] == "max"
    for e in eqs:
        # each is an equilibrium: k q = J^T F, on the constraint
        J = R.jacobian(chain([1] * 4, [1] * 4), e.angles)
        np.testing.assert_allclose(e.angles, J.T @ [e.fx, e.fy], atol=1e-10)
        assert abs(e.dx - 0.5) < 1e-11 and abs(e.dy) < 1e-11


def test_straight_at_zero_deflection():
    eqs = R.equilibria(chain([1] * 4, [1] * 4), 0.0)
    assert len(eqs) == 1 and eqs[0].label == "straight" and eqs[0].energy == 0.0


def test_two_link_closed_form_equilibria():
    L, k, a = 1.3, 2.0, math.pi / 6
    ch = chain([L, L], [0, k], [a, -2 * a])
    for dx in (0.05, 0.3, 0.8):
        eqs = R.equilibria(ch, dx)
        e = eqs[0]
        q = math.acos(math.cos(a) - dx / (2 * L)) - a
        assert e.axial_load == pytest.approx(2 * k * q / (L * math.sin(a + q)), rel=1e-10)
        assert e.stable and e.kind == "min"
        np.testing.assert_allclose(e.angles, [a + q, -2 * a - 2 * q], atol=1e-10)


def test_table1_initial_shapes_have_offset_tip():
    for q0 in (TABLE1_U, TABLE1_Z):
        x0, y0 = R.tip(chain([1] * 4, [1] * 4, q0), q0)
        assert x0 == pytest.approx(3.8, abs=1e-4)
        assert y0 != 0.0 and abs(y0) < 2e-4
        eqs = R.equilibria(chain([1] * 4, [1] * 4, q0), 0.4)
        assert eqs[0].stable
        assert abs(eqs[0].dy) < 1e-11 and eqs[0].dx == pytest.approx(0.4, abs=1e-11)
    # the stable equilibria keep the initial shape family at 0.4 L (Fig. 11, 13)
    assert R.equilibria(chain([1] * 4, [1] * 4, TABLE1_U), 0.4)[0].label.startswith("U")


def test_tip_stiffness_matches_finite_differences():
    ch = chain([1] * 4, [1] * 4, TABLE1_Z)
    e = R.equilibria(ch, 0.3)[0]
    K = R.tip_stiffness(ch, e.angles, e.fx, e.fy)
    np.testing.assert_allclose(K, e.tip_stiffness)
    h = 1e-6

    def near(dx, dy):
        return min(R.equilibria(ch, dx, dy), key=lambda x: np.max(np.abs(x.angles - e.angles)))

    for col, (ddx, ddy) in enumerate(((h, 0.0), (0.0, h))):
        p, m = near(0.3 + ddx, ddy), near(0.3 - ddx, -ddy)
        # d tip = (-d dx, d dy)
        dt = 2 * h
        dF = np.array([p.fx - m.fx, p.fy - m.fy]) / dt
        if col == 0:
            dF = -dF
        np.testing.assert_allclose(K[:, col], dF, rtol=1e-5, atol=1e-6)


def test_equilibria_limits():
    with pytest.raises(ValueError, match="n <= 6"):
        R.equilibria(chain([1] * 7, [1] * 7), 0.1)


def test_equilibrium_under_force():
    ch = chain([1] * 4, [1] * 4, TABLE1_Z)
    e = R.equilibria(ch, 0.1)[0]
    f = R.equilibrium_under_force(ch, e.fx, e.fy, start=e.angles)
    np.testing.assert_allclose(f.angles, e.angles, atol=1e-9)
    assert f.dx == pytest.approx(0.1, abs=1e-9)
    a = math.pi / 6
    two = chain([1, 1], [1, 1], [a, -2 * a])
    g = R.equilibrium_under_force(two, -0.1, 0.0)
    J = R.jacobian(two, g.angles)
    np.testing.assert_allclose(two.stiffness * (g.angles - two.initial_angles), J.T @ [-0.1, 0.0], atol=1e-12)
    assert g.kind == "min" and g.axial_load == pytest.approx(0.1)
    assert issubclass(R.ConvergenceError, ArithmeticError)  # one hierarchy with the core's


# --------------------------------------------------------------------------------------------
# force-deflection curves (section 3; docs/theory.md §4)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("alpha", [0.0, math.pi / 6])
def test_two_link_curve_formula(alpha):
    L, k = 1.0, 1.5
    ch = chain([L, L], [0, k], [alpha, -2 * alpha])
    dxs = np.linspace(0.0, 0.6, 31)
    c = R.force_deflection(ch, dxs)
    assert len(c) == 31 and c.angles.shape == (31, 2)
    np.testing.assert_allclose(c.dx, dxs, atol=1e-12)
    for i in range(1, 31):
        q = math.acos(math.cos(alpha) - dxs[i] / (2 * L)) - alpha
        assert c.axial_load[i] == pytest.approx(2 * k * q / (L * math.sin(alpha + q)), rel=1e-9)
    np.testing.assert_allclose(c.axial_load, -c.fx)
    if alpha == 0.0:
        assert [e.kind for e in c.events] == ["bifurcation"]
        ev = c.events[0]
        assert ev.axial_load == pytest.approx(2 * k / L) and ev.index == 1
        assert ev.label_before == "straight" and c.labels[0] == "straight"
        # post-buckling slope at the bifurcation: F ~ 2k/L (1 + q^2/6), dx ~ L q^2
        assert c.stiffness[1] == pytest.approx(k / (3 * L * L), rel=0.05)
    else:
        assert c.events == ()


def test_curve_stiffness_is_the_kkt_sensitivity():
    ch = chain([1] * 4, [1] * 4, TABLE1_U)
    dxs = np.linspace(0.0, 0.8, 801)
    c = R.force_deflection(ch, dxs)
    fd = np.gradient(c.axial_load, c.dx)
    np.testing.assert_allclose(c.stiffness[5:-5], fd[5:-5], rtol=1e-3)


def test_global_curve_three_link_straight():
    c = R.force_deflection(chain([1] * 3, [0, 1, 1]), np.linspace(0.0, 0.3, 7), follow="global")
    assert c.events[0].kind == "bifurcation" and c.events[0].axial_load == pytest.approx(1.0)
    assert all(lab.startswith("U") for lab in c.labels[1:])
    with pytest.raises(ValueError):
        R.force_deflection(chain([1] * 3, [0, 1, 1]), [0.0, 0.1], follow="all")


def test_four_link_straight_stable_curve():
    c = R.force_deflection(chain([1] * 4, [1] * 4), np.linspace(0.0, 0.5, 26))
    assert c.events[0].kind == "bifurcation"
    assert c.events[0].axial_load == pytest.approx(0.924028, abs=1e-6)
    assert c.labels[-1] in ("U+", "U-") and c.stable.all()
    assert c.axial_load[-1] == pytest.approx(0.968056, abs=1e-5)  # the U equilibrium at 0.5 L


def test_table1_u_shape_has_no_events():
    c = R.force_deflection(chain([1] * 4, [1] * 4, TABLE1_U), np.linspace(0.0, 1.2, 241))
    assert c.events == ()
    assert all(lab.startswith("U") for lab in c.labels)
    # load increases while the stiffness decreases continuously (Fig. 12)
    assert np.all(np.diff(c.axial_load) > 0) and np.all(np.diff(c.stiffness) < 0)


def test_table1_z_shape_quasi_buckling():
    c = R.force_deflection(chain([1] * 4, [1] * 4, TABLE1_Z), np.linspace(0.0, 1.2, 241))
    assert [e.kind for e in c.events] == ["quasi-buckling"]
    ev = c.events[0]
    assert 0.1 < ev.dx < 0.25
    assert ev.stiffness_before > 5 * ev.stiffness_after
    assert c.stable.all()
    assert c.labels[0].startswith("Z") and c.labels[-1].startswith("U")


def test_three_link_z_configuration_loses_stability():
    q0 = three_link_z_q0()
    ch = chain([1] * 3, [0, 1, 1], q0)
    assert abs(R.tip(ch, q0)[1]) < 1e-12
    c = R.force_deflection(ch, np.linspace(0.0, 0.3, 301))
    jumps = [e for e in c.events if e.kind in ("buckling", "snap")]
    assert len(jumps) == 1
    ev = jumps[0]
    assert 0.03 < ev.dx < 0.05
    assert ev.label_before.startswith("Z")
    assert ev.stiffness_before > 10 * ev.stiffness_after
    assert c.labels[0] == "Z-" and c.labels[-1] == "U+"
    assert c.stable.all()
