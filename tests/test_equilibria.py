"""Equilibria (grid energy method + KKT Newton), force control and tip stiffness."""

from __future__ import annotations

import math

import chainstiff as cs
import numpy as np
import pytest
from _helpers import reduced_hessian_eigs, tip
from hypothesis import given, settings
from hypothesis import strategies as st


def test_three_link_straight_four_branches():
    c = cs.Chain([1, 1, 1], [0, 1, 1])
    eqs = cs.equilibria(c, 1e-3)
    assert [e.label for e in eqs] == ["U+", "U-", "Z+", "Z-"]
    for e in eqs:
        want = 1.0 if e.label.startswith("U") else 3.0  # k/L and 3k/L (eqs. 16, 20)
        assert e.axial_load == pytest.approx(want, rel=5e-3)
        assert e.stable == e.label.startswith("U")
        assert e.kind == ("min" if e.stable else "max")
        assert abs(e.fy) < 1e-9
        assert e.dx == pytest.approx(1e-3, abs=1e-12)


def test_four_link_straight_fig16():
    c = cs.Chain.uniform(4)
    eqs = cs.equilibria(c, 0.5)
    assert [e.label for e in eqs if e.stable] == ["U+", "U-"]
    unstable = {e.label.rstrip("+-") for e in eqs if not e.stable}
    assert unstable == {"Z", "ZU"}
    for e in eqs:
        assert np.all(np.isfinite(e.tip_stiffness))
        assert e.energy >= eqs[0].energy - 1e-12


def test_table1_u_shape_min_saddle_max():
    # Fig. 11: the U shape at dx = 0.4 has one minimum, one saddle and one maximum (q4 > 0 sheet)
    c = cs.Chain([1] * 4, [1] * 4, [-0.3179, 0.0558, 0.3804, 0.3524])
    eqs = cs.equilibria(c, 0.4)
    kinds = [e.kind for e in eqs]
    assert kinds[0] == "min" and eqs[0].label.startswith("U")
    assert "saddle" in kinds and "max" in kinds
    for e in eqs:
        w = reduced_hessian_eigs(c.lengths, c.stiffness, e.angles, (e.fx, e.fy))
        if e.kind == "min":
            assert np.all(w > 0)
        elif e.kind == "max":
            assert np.all(w < 0)


def test_equilibria_satisfy_kkt():
    c = cs.Chain([1.0, 0.7, 1.3, 0.9], [0.0, 2.0, 1.0, 1.5], [0.3, -0.4, 0.5, -0.2])
    p0 = tip(c.lengths, c.initial_angles)
    for e in cs.equilibria(c, 0.35, 0.1):
        p = tip(c.lengths, e.angles)
        assert np.allclose(p, p0 + [-0.35, 0.1], atol=1e-12)
        th = np.cumsum(e.angles)
        L = np.asarray(c.lengths)
        J = np.stack([-np.cumsum((L * np.sin(th))[::-1])[::-1],
                      np.cumsum((L * np.cos(th))[::-1])[::-1]])
        torque = np.asarray(c.stiffness) * (e.angles - c.initial_angles)
        assert np.allclose(torque, J.T @ [e.fx, e.fy], atol=1e-10)


def test_two_link_has_two_elbows_both_stable():
    a = math.pi / 6
    c = cs.Chain([1, 1], [0, 1], [a, -2 * a])
    eqs = cs.equilibria(c, 0.2)
    assert len(eqs) == 2 and all(e.stable for e in eqs)
    q = math.acos(math.cos(a) - 0.1) - a
    assert eqs[0].axial_load == pytest.approx(2 * q / math.sin(a + q), rel=1e-12)


def test_force_control_and_tip_stiffness():
    c = cs.Chain([1, 1, 1], [1, 1, 1], [0.3, -0.6, 0.4])
    e = cs.equilibria(c, 0.2)[0]
    f = cs.equilibrium_under_force(c, e.fx, e.fy, start=e.angles)
    assert np.allclose(f.angles, e.angles, atol=1e-9)
    K = cs.tip_stiffness(c, e.angles, e.fx, e.fy)
    assert K.shape == (2, 2)
    assert np.allclose(K, e.tip_stiffness, rtol=1e-9, atol=1e-12)
    # finite differences of the force along the equilibrium family
    h = 1e-6
    near = lambda d: min(cs.equilibria(c, d), key=lambda x: np.abs(x.angles - e.angles).max())  # noqa: E731
    dfx = (near(0.2 - h).fx - near(0.2 + h).fx) / (2 * h)  # d fx / d x (x = x0 - dx)
    assert dfx == pytest.approx(K[0, 0], rel=1e-5)
    g = cs.equilibrium_under_force(c, -0.05, 0.02)
    assert g.kind == "min" and g.stable


def test_force_control_large_force_still_converges_or_raises_typed():
    c = cs.Chain([1, 1], [1, 1])
    try:
        e = cs.equilibrium_under_force(c, -1e6, 3e5, start=[3.0, -3.0])
    except cs.ConvergenceError:
        return
    th = np.cumsum(e.angles)
    J = np.array([[-np.sin(th).sum(), -np.sin(th[1])], [np.cos(th).sum(), np.cos(th[1])]])
    assert np.allclose(e.angles, J.T @ [e.fx, e.fy], rtol=0, atol=1e-12 * 1e6 * 2 * 10)


@pytest.mark.parametrize("call, name", [
    (lambda c: cs.equilibria(c, float("nan")), "dx"),
    (lambda c: cs.equilibria(c, 0.1, dy=float("inf")), "dy"),
    (lambda c: cs.equilibria(c, 0.1, grid=2), "grid"),
    (lambda c: cs.equilibria(c, 0.1, grid=2.5), "grid"),  # type: ignore[arg-type]
    (lambda c: cs.equilibria(c, 0.1, span=-1.0), "span"),
    (lambda c: cs.equilibria(c, "a"), "dx"),  # type: ignore[arg-type]
    (lambda c: cs.equilibrium_under_force(c, float("nan"), 0.0), "fx"),
    (lambda c: cs.equilibrium_under_force(c, 0.0, 0.0, start=[1.0]), "start"),
    (lambda c: cs.equilibrium_under_force(c, 0.0, 0.0, start=[0, float("nan"), 0]), "start"),
    (lambda c: cs.tip_stiffness(c, [0.0, 0.0], 0.0, 0.0), "angles"),
    (lambda c: cs.tip_stiffness(c, [0.0, 0.0, 0.0], 0.0, float("nan")), "fy"),
    (lambda c: cs.equilibria("not a chain", 0.1), "chain"),
])
def test_bad_input_names_the_argument(call, name):
    c = cs.Chain([1, 1, 1], [0, 1, 1], [0.1, 0.2, -0.3])
    with pytest.raises(ValueError, match=name):
        call(c)


def test_unreachable_and_long_chains():
    c = cs.Chain([1, 1, 1], [0, 1, 1])
    with pytest.raises(cs.UnreachableError):
        cs.equilibria(c, -0.1)
    with pytest.raises(cs.UnreachableError):
        cs.equilibria(cs.Chain([3, 1], [1, 1]), 3.5)  # closer than the minimum reach 2
    with pytest.raises(cs.InvalidInputError, match="n <= 6"):
        cs.equilibria(cs.Chain.uniform(7), 0.1)


def _chains(nmin=3, nmax=5):
    @st.composite
    def build(draw):
        n = draw(st.integers(nmin, nmax))
        fl = st.floats(0.5, 1.5)
        L = [draw(fl) for _ in range(n)]
        k = [draw(st.floats(0.5, 2.0)) for _ in range(n)]
        if draw(st.booleans()):
            k[0] = 0.0
        q0 = [draw(st.floats(-0.7, 0.7)) for _ in range(n)]
        frac = draw(st.floats(0.02, 0.3))
        return cs.Chain(L, k, q0), frac * sum(L)
    return build()


@settings(max_examples=12)
@given(_chains(3, 5))
def test_equilibria_agree_with_reference(case):
    ref = pytest.importorskip("chainstiff.reference")
    chain, dx = case
    grid = {3: 181, 4: 61, 5: 21}[chain.n]
    mine = cs.equilibria(chain, dx, grid=grid)
    theirs = ref.equilibria(chain, dx, grid=grid)
    # the same equilibria (as sets of shapes) with the same loads
    assert len(mine) == len(theirs)
    for e in theirs:
        m = min(mine, key=lambda x: np.abs(x.angles - e.angles).max())
        assert np.abs(m.angles - e.angles).max() < 1e-7
        assert m.fx == pytest.approx(e.fx, abs=1e-8)
        assert m.fy == pytest.approx(e.fy, abs=1e-8)
        assert m.kind == e.kind and m.label == e.label
    for e in mine:
        w = reduced_hessian_eigs(chain.lengths, chain.stiffness, e.angles, (e.fx, e.fy))
        if e.stable:
            assert np.all(w > 0)


def test_straight_chain_small_dx_loads_tend_to_the_buckling_loads():
    # the bridge between the energy method and the eigenvalue method: at dx -> 0 the 2(n-1)
    # post-buckling equilibria carry the buckling loads (independent NumPy twin's modes)
    ref = cs.reference
    c = cs.Chain.uniform(4)
    want = sorted(m.load for m in ref.buckling_modes(c).modes)
    assert want == pytest.approx([0.9240275912959, 2.3056577277296, 3.5203146809745], rel=1e-10)
    eqs = cs.equilibria(c, 1e-6)
    assert len(eqs) == 6
    loads = sorted(e.axial_load for e in eqs)
    for i, w in enumerate(want):
        assert loads[2 * i] == pytest.approx(w, rel=1e-5)
        assert loads[2 * i + 1] == pytest.approx(w, rel=1e-5)
    # two mirror shapes per load
    for e in eqs:
        assert min(np.abs(f.angles + e.angles).max() for f in eqs) < 1e-9


@pytest.mark.parametrize("n, dxs", [(3, [1e-9, 1e-3]), (4, [1e-3, 1e-6]),
                                    (6, [1e-4, 0.01, 0.03])])
def test_straight_chain_equilibria_never_empty(n, dxs):
    c = cs.Chain.uniform(n)
    for dx in dxs:
        eqs = cs.equilibria(c, dx)
        assert len(eqs) >= 2 * (n - 1)
        for e in eqs:
            assert e.dx == pytest.approx(dx, abs=1e-11 * n)
    cv = cs.force_deflection(c, np.linspace(0, 0.03, 4), follow="global")
    assert cv.events[0].kind == "bifurcation" and cv.events[0].dx == 0.0


def test_bent_chain_small_dx_keeps_the_unloaded_branch():
    c = cs.Chain([1] * 4, [1] * 4, [0.01, -0.02, 0.01, 0.0])
    eqs = cs.equilibria(c, 1e-7)
    near = min(eqs, key=lambda e: np.abs(e.angles - c.initial_angles).max())
    assert np.abs(near.angles - c.initial_angles).max() < 1e-3 and near.stable


@pytest.mark.parametrize("n, dxs", [(4, [1e-6, 1e-3]), (6, [1e-4, 0.03])])
def test_reference_small_dx_equilibria_agree_and_tend_to_the_buckling_loads(n, dxs):
    # the NumPy twin seeds its equilibria from its own buckling modes too: same set as Rust
    ref = cs.reference
    c = cs.Chain.uniform(n)
    loads = sorted(m.load for m in ref.buckling_modes(c).modes)
    for dx in dxs:
        theirs = ref.equilibria(c, dx)
        mine = cs.equilibria(c, dx)
        assert len(theirs) == len(mine) >= 2 * (n - 1)
        for e in theirs:
            m = min(mine, key=lambda x: np.abs(x.angles - e.angles).max())
            assert np.abs(m.angles - e.angles).max() < 1e-7
            assert m.axial_load == pytest.approx(e.axial_load, rel=1e-9)
            assert m.label == e.label and m.kind == e.kind
        if dx <= 1e-6:
            got = sorted(e.axial_load for e in theirs)
            for i, w in enumerate(loads):
                assert got[2 * i] == pytest.approx(w, rel=1e-5)
                assert got[2 * i + 1] == pytest.approx(w, rel=1e-5)


def test_reference_equilibria_never_empty():
    # an unreachable target has no equilibrium: an error, never []
    with pytest.raises(cs.reference.ConvergenceError, match="equilibria"):
        cs.reference.equilibria(cs.Chain.uniform(4), -0.5)


def test_wound_shapes_are_not_reported():
    # a nearly straight chain pushed far: a mode seed once converged to a shape wound by
    # thousands of turns (angles ~ 1e4 rad) that the twin did not report
    c = cs.Chain([1, 1, 1], [1, 1, 1], [0, 0, 1e-7])
    mine, theirs = cs.equilibria(c, 0.75, grid=181), cs.reference.equilibria(c, 0.75, grid=181)
    assert len(mine) == len(theirs) == 4
    for e in mine:
        assert np.abs(e.angles - c.initial_angles).max() <= 2 * math.pi


_DENSE_AT_1E5 = """
import json
import numpy as np
import chainstiff as cs
n = 10**5
bent = cs.Chain(np.ones(n), np.ones(n), np.full(n, 1e-3))
calls = {
    "force_deflection(straight)": lambda: cs.force_deflection(cs.Chain.uniform(n), [0.0, 0.1]),
    "force_deflection(bent)": lambda: cs.force_deflection(bent, [0.0, 0.1]),
    "tip_stiffness": lambda: cs.tip_stiffness(bent, np.full(n, 1e-3), -0.1, 0.0),
    "equilibrium_under_force": lambda: cs.equilibrium_under_force(bent, -0.1, 0.0),
    "force_deflection_curves": lambda: cs.force_deflection_curves(
        np.ones((1, n)), np.ones((1, n)), None, [0.0, 0.1]),
}
out = {}
for name, f in calls.items():
    try:
        f()
        out[name] = ["no error", ""]
    except MemoryError as e:
        out[name] = ["MemoryError", str(e)]
    except Exception as e:
        out[name] = [type(e).__name__, str(e)]
out["alive"] = cs.critical_force(cs.Chain.uniform(4))
print(json.dumps(out))
"""


def test_dense_equilibrium_paths_at_1e5_links_raise_memory_error_in_a_live_process():
    # (n + 2)^2 doubles = 80 GB: a MemoryError naming n and the bytes, never an abort
    import json
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-c", _DENSE_AT_1E5], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, (p.returncode, p.stderr[-2000:])
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out.pop("alive") == pytest.approx(0.9240275912959031, rel=1e-12)  # paper Table 3
    for name, (kind, msg) in out.items():
        # whichever path runs (dense with checked buffers, or an O(n) one) never aborts; a
        # dense buffer that cannot be had is a MemoryError with n and the bytes
        if kind == "ConvergenceError":
            # the O(n) force-controlled Newton may find no equilibrium under a load 1e8 times the
            # critical force of this chain: reported, never a number
            assert name == "equilibrium_under_force" and "did not converge" in msg, (name, msg)
        elif kind != "no error":
            assert kind == "MemoryError", (name, kind, msg)
            assert "100000 links" in msg and "bytes" in msg, (name, msg)
