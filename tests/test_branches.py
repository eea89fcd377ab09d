"""Bifurcation diagrams (``cs.branches``): against the paper (Table 3's loads), the grid search
of equilibria, the stable curve's buckling event, the NumPy reference twin, and as a result
object (validation, repr, frames, pickling, Ctrl-C, the GIL)."""

from __future__ import annotations

import copy
import doctest
import math
import pickle
import subprocess
import sys
import textwrap
import threading
import time

import chainstiff as cs
import numpy as np
import pytest
from chainstiff.demo import TABLE1_Z, three_link_initial
from hypothesis import given, settings
from hypothesis import strategies as st

TABLE3 = [0.9240, 2.3057, 3.5203]


def z_chain() -> cs.Chain:
    return cs.Chain([1, 1, 1], [0, 1, 1], three_link_initial(math.pi / 10, -math.pi / 10))


@pytest.fixture(scope="module")
def four() -> cs.BifurcationDiagram:
    return cs.branches(cs.Chain.uniform(4), 1.5)


@pytest.fixture(scope="module")
def zdiag() -> cs.BifurcationDiagram:
    return cs.branches(z_chain(), 0.3)


def _target(c: cs.Chain, d: float) -> np.ndarray:
    th = np.cumsum(c.initial_angles)
    return np.array([np.sum(c.lengths * np.cos(th)) - d, np.sum(c.lengths * np.sin(th))])


def crossings(c: cs.Chain, d: cs.BifurcationDiagram, dx: float) -> list:
    """Each crossing of ``dx`` by a branch, polished by the reference's KKT Newton (independent
    of the core): ``(angles, F, index)``."""
    from chainstiff.reference.chain import _as_chain
    from chainstiff.reference.kkt import _kkt_newton

    rc = _as_chain(c)
    out = []
    for b in d.branches:
        for i in range(len(b) - 1):
            d0, d1 = b.dx[i], b.dx[i + 1]
            if d0 == d1 or (d0 - dx) * (d1 - dx) > 0 or (d1 == dx and i + 2 < len(b)):
                continue
            s = (dx - d0) / (d1 - d0)
            q = b.angles[i] + s * (b.angles[i + 1] - b.angles[i])
            F = np.array([b.fx[i] + s * (b.fx[i + 1] - b.fx[i]), b.fy[i] + s * (b.fy[i + 1] - b.fy[i])])
            q, F, ok = _kkt_newton(rc, _target(c, dx), q, F)
            assert ok, f"a crossing at dx={dx} is not an equilibrium"
            out.append((q, F, int(b.index[i] if s < 0.5 else b.index[i + 1])))
    return out


def _same(c: cs.Chain, q1, f1, q2, f2) -> bool:
    dq = np.asarray(q1) - np.asarray(q2)
    passive = np.asarray(c.stiffness) == 0
    dq[passive] = (dq[passive] + np.pi) % (2 * np.pi) - np.pi
    return bool(np.max(np.abs(dq)) < 1e-6 and np.linalg.norm(np.asarray(f1) - f2) < 1e-6 * (1 + np.linalg.norm(f1)))


def assert_agrees_with_grid(c: cs.Chain, d: cs.BifurcationDiagram, dx: float) -> None:
    """Every crossing within the grid's domain is an equilibrium ``cs.equilibria`` finds, of the
    kind its index says; every equilibrium it finds (load in the window) is a crossing."""
    eqs = cs.equilibria(c, dx)
    xs = crossings(c, d, dx)
    free = c.n - 2
    active = np.asarray(c.stiffness) != 0
    for q, F, idx in xs:
        if np.any(np.abs(q - c.initial_angles)[active] >= np.pi - 1e-2):
            continue  # a spring wound past pi: outside the grid's domain
        match = [e for e in eqs if _same(c, q, F, e.angles, [e.fx, e.fy])]
        assert match, f"dx={dx}: branch state {q} is not found by the grid"
        want = {"min": idx == 0, "max": idx == free, "saddle": 0 < idx < free}[match[0].kind]
        assert want, f"dx={dx}: index {idx}, grid kind {match[0].kind}"
    for e in eqs:
        if abs(e.fx) <= d.load_max:
            assert any(_same(c, q, F, e.angles, [e.fx, e.fy]) for q, F, _ in xs), (
                f"dx={dx}: the grid's {e.label} {e.kind} at load {e.axial_load} is not on the diagram")


# ------------------------------------------------------------------------------------------
# the paper's chains
# ------------------------------------------------------------------------------------------
def test_four_link_pairs_leave_at_table3_loads(four):
    modes = cs.buckling_modes(cs.Chain.uniform(4))
    assert [p.kind for p in four.points] == ["bifurcation"] * 3
    for i, p in enumerate(four.points):
        assert p.dx == 0.0
        assert p.load == pytest.approx(TABLE3[i], abs=5e-5)
        assert p.load == pytest.approx(modes.modes[i].load, rel=1e-12)
        assert p.branches == (0, 2 * i + 1, 2 * i + 2)
        np.testing.assert_array_equal(p.angles, 0.0)
    assert [b.label for b in four.branches] == ["straight", "U+", "U-", "ZU+", "ZU-", "Z+", "Z-"]
    for i, b in enumerate(four.branches[1:]):
        assert b.dx[0] == 0.0 and b.dx[-1] == 1.5 and b.end == "dx-max"
        assert b.axial_load[0] == pytest.approx(TABLE3[i // 2], abs=5e-5)
        assert set(b.index.tolist()) == {i // 2}
        assert b.stable.all() == (i // 2 == 0)
    straight = four.branches[0]
    assert straight.index.tolist() == [0, 0, 1, 2, 3]
    assert np.all(np.isinf(straight.stiffness))


@pytest.mark.parametrize("dx", [0.05, 0.5, 1.0, 1.5])
def test_four_link_branches_pass_through_the_six_equilibria_of_the_grid(four, dx):
    assert len(crossings(cs.Chain.uniform(4), four, dx)) == 6
    assert_agrees_with_grid(cs.Chain.uniform(4), four, dx)


def test_mirror_branches_are_mirror_images(four):
    for plus, minus in zip(four.branches[1::2], four.branches[2::2]):
        np.testing.assert_array_equal(minus.angles, -plus.angles)
        np.testing.assert_array_equal(minus.fy, -plus.fy)
        np.testing.assert_array_equal(minus.axial_load, plus.axial_load)


def test_z_chain_breaks_symmetry_where_the_stable_curve_buckles(zdiag):
    (bp,) = [p for p in zdiag.points if p.kind == "bifurcation"]
    curve = cs.force_deflection(z_chain(), np.linspace(0, 0.1, 11))
    (ev,) = [e for e in curve.events if e.kind == "buckling"]
    assert bp.dx == pytest.approx(ev.dx, abs=1e-8)
    assert bp.load == pytest.approx(ev.axial_load, abs=1e-8)
    assert bp.dx == pytest.approx(0.04, abs=1e-3)
    sym, a, b = (zdiag.branches[i] for i in bp.branches)
    assert sym.index[0] == 0 and sym.index[-1] == 1
    assert sorted([a.label, b.label]) == ["U+", "U-"]
    assert a.stable[1:].all() and b.stable[1:].all()
    assert a.dx[0] == b.dx[0] == bp.dx


@pytest.mark.parametrize("dx", [0.02, 0.1, 0.3])
def test_z_chain_agrees_with_the_grid(zdiag, dx):
    assert_agrees_with_grid(z_chain(), zdiag, dx)


def test_table1_z_shape_has_a_fold_and_limit_points():
    c = cs.Chain([1] * 4, [1] * 4, TABLE1_Z)
    d = cs.branches(c, 1.2)
    kinds = {p.kind for p in d.points}
    assert {"fold", "limit-point"} <= kinds
    ref = cs.reference
    for p in d.points:
        b = d.branches[p.branches[0]]
        i = int(np.flatnonzero(b.dx == p.dx)[0])
        if p.kind == "fold":
            assert (b.dx[i - 1] - p.dx) * (b.dx[i + 1] - p.dx) > 0
            assert abs(int(b.index[i - 1]) - int(b.index[i + 1])) == 1
        if p.kind == "limit-point":
            k = ref.tip_stiffness(c, p.angles, p.fx, p.fy)[0, 0]
            assert abs(k) < 1e-8
    for dx in (0.1, 0.6, 1.2):
        assert_agrees_with_grid(c, d, dx)


# ------------------------------------------------------------------------------------------
# the result objects
# ------------------------------------------------------------------------------------------
def test_docstring_example_runs():
    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in finder.find(cs.branches, "branches", globs={}):
        runner.run(test)
    assert runner.failures == 0 and runner.tries >= 6


def test_results_are_frozen_read_only_and_pickle_by_value(zdiag):
    b = zdiag.branches[0]
    for arr in (b.dx, b.fx, b.angles, b.index, b.stable, zdiag.points[0].angles):
        assert not arr.flags.writeable
    with pytest.raises(ValueError):
        b.dx[0] = 1.0
    with pytest.raises(AttributeError):
        b.label = "x"  # type: ignore[misc]
    for other in (pickle.loads(pickle.dumps(zdiag)), copy.deepcopy(zdiag)):
        assert other == zdiag
        assert not other.branches[0].dx.flags.writeable
    assert zdiag != cs.branches(z_chain(), 0.2)
    with pytest.raises(TypeError):
        hash(zdiag)


def test_repr_frames_and_iteration(zdiag):
    text = repr(zdiag)
    assert text.startswith("BifurcationDiagram(4 branches, 1 bifurcation")
    assert "bifurcation at dx=0.0407353, load=1.01225, branches [0, 1, 2]" in text
    assert repr(zdiag.points[0]).startswith("SpecialPoint('bifurcation' at dx=0.0407")
    assert "<table>" in zdiag._repr_html_()
    assert len(zdiag) == 4 and list(zdiag) == list(zdiag.branches)
    pytest.importorskip("pandas")
    f = zdiag.to_frame()
    assert len(f) == sum(len(b) for b in zdiag.branches)
    assert list(f.columns[:11]) == ["branch", "point", "dx", "fx", "fy", "axial_load", "energy", "stiffness",
                                    "index", "stable", "label"]
    assert list(f.columns[11:]) == ["q1", "q2", "q3"]
    np.testing.assert_array_equal(f[f.branch == 1].dx.to_numpy(), zdiag.branches[1].dx)
    pf = zdiag.points_frame()
    assert list(pf.kind) == [p.kind for p in zdiag.points]
    assert pf.branches.iloc[0] == (0, 1, 2)
    assert len(zdiag.branches[1].to_frame()) == len(zdiag.branches[1])


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(dx_max="1"), "dx_max"),
        (dict(dx_max=float("nan")), "dx_max"),
        (dict(dx_max=True), "dx_max"),
        (dict(dx_max=1j), "dx_max"),
        (dict(dx_max=np.complex128(1)), "dx_max"),
        (dict(dx_max=0.0), "dx_max"),
        (dict(dx_max=9.0), "dx_max"),
        (dict(dx_max=1.0, count=0), "count"),
        (dict(dx_max=1.0, count=4), "count"),
        (dict(dx_max=1.0, count=1.5), "count"),
        (dict(dx_max=1.0, count=-2), "count"),
        (dict(dx_max=1.0, dx_min=0.2), "dx_min"),
        (dict(dx_max=1.0, dx_min="a"), "dx_min"),
        (dict(dx_max=1.0, resolution=5), "resolution"),
        (dict(dx_max=1.0, resolution=-5), "resolution"),
        (dict(dx_max=1.0, resolution=2.5), "resolution"),
        (dict(dx_max=1.0, load_max=0.0), "load_max"),
        (dict(dx_max=1.0, load_max=float("inf")), "load_max"),
    ],
)
def test_bad_arguments_are_named(kwargs, name):
    with pytest.raises(cs.InvalidInputError, match=rf"^{name}\b"):
        cs.branches(cs.Chain.uniform(4), **kwargs)


def test_a_chain_straight_to_round_off_is_straight():
    nearly = cs.branches(cs.Chain([1, 1.25, 0.75], [2, 1, 1], [0, 0, 3e-29]), 0.3)
    exact = cs.branches(cs.Chain([1, 1.25, 0.75], [2, 1, 1]), 0.3)
    assert [p.kind for p in nearly.points] == ["bifurcation"] * 2
    for a, b in zip(nearly.points, exact.points):
        assert a.load == pytest.approx(b.load, rel=1e-12)
    assert [b.label for b in nearly.branches] == [b.label for b in exact.branches]


def test_bad_chains_are_refused():
    with pytest.raises(cs.InvalidInputError, match="count applies to straight chains"):
        cs.branches(z_chain(), 0.5, 2)
    with pytest.raises(cs.InvalidInputError, match="mechanism"):
        cs.branches(cs.Chain([1, 1, 1], [0, 0, 1]), 0.5)
    with pytest.raises(cs.InvalidInputError, match="chain must be"):
        cs.branches("chain", 0.5)  # type: ignore[arg-type]
    d = cs.branches(([1, 1, 1], [0, 1, 1]), 0.2)  # a tuple is a chain
    assert [p.kind for p in d.points] == ["bifurcation", "bifurcation"]


def test_gil_is_released_during_a_long_diagram():
    chain = cs.Chain.uniform(400, 1 / 400, 400.0, passive_base=True)
    ticks = []
    done = threading.Event()

    def tick():
        while not done.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    t = threading.Thread(target=tick)
    t.start()
    t0 = time.perf_counter()
    try:
        cs.branches(chain, 0.4, 5, resolution=400)
    finally:
        done.set()
        t.join()
    t1 = time.perf_counter()
    during = [x for x in ticks if t0 < x < t1]
    # the other thread ran all along (a held GIL would leave it a tick per switch interval)
    assert len(during) > 0.2 * (t1 - t0) / 0.001 * 0.5


_SIGINT = """
import json, os, signal, threading, time
import chainstiff as cs
c = cs.Chain.uniform(3000, 1 / 3000, 3000.0, passive_base=True)
fired = []
def fire():
    time.sleep(0.5)
    fired.append(time.perf_counter())
    os.kill(os.getpid(), signal.SIGINT)
threading.Thread(target=fire, daemon=True).start()
try:
    cs.branches(c, 0.8, 40, resolution=2000)
    out = {"interrupted": False}
except KeyboardInterrupt:
    out = {"interrupted": True, "latency": time.perf_counter() - fired[0]}
out["after"] = [p.load for p in cs.branches(cs.Chain.uniform(4), 0.1).points]
print(json.dumps(out))
"""


@pytest.mark.skipif(sys.platform != "linux", reason="signals to self")
def test_ctrl_c_stops_a_long_diagram_and_leaves_the_process_usable():
    import json

    p = subprocess.run([sys.executable, "-c", textwrap.dedent(_SIGINT)], capture_output=True, text=True,
                       timeout=120)
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["interrupted"], out
    assert out["latency"] < 2.0, out
    assert out["after"] == pytest.approx([0.9240275912959031, 2.305657727692, 3.520314681], rel=1e-9)
    assert "PanicException" not in p.stderr


# ------------------------------------------------------------------------------------------
# the NumPy reference twin
# ------------------------------------------------------------------------------------------
def assert_same_diagram(c: cs.Chain, d: cs.BifurcationDiagram, r: cs.BifurcationDiagram, dxs) -> None:
    """The same branches (labels, ends), the same special points (kind; dx and load to 1e-8),
    and at each of ``dxs`` the same equilibria with the same stability index."""
    assert sorted(b.label for b in d.branches) == sorted(b.label for b in r.branches)
    assert sorted(b.end for b in d.branches) == sorted(b.end for b in r.branches)
    key = lambda p: (p.kind, round(p.dx, 6), round(p.load, 6))  # noqa: E731
    pd, pr = sorted(d.points, key=key), sorted(r.points, key=key)
    assert [p.kind for p in pd] == [p.kind for p in pr]
    for a, b in zip(pd, pr):
        assert a.dx == pytest.approx(b.dx, abs=1e-8)
        assert a.load == pytest.approx(b.load, abs=1e-8 * max(1.0, abs(a.load)))
        assert len(a.branches) == len(b.branches)
    for dx in dxs:
        xa, xb = crossings(c, d, dx), crossings(c, r, dx)
        assert len(xa) == len(xb), f"dx={dx}"
        for q, F, idx in xa:
            m = [j for q2, F2, j in xb if _same(c, q, F, q2, F2)]
            assert m == [idx], f"dx={dx}: state {q} index {idx}, the reference's {m}"


def test_reference_twin_on_the_papers_chains(four, zdiag):
    r4 = cs.reference.branches(cs.Chain.uniform(4), 1.5)
    assert_same_diagram(cs.Chain.uniform(4), four, r4, [0.3, 1.2])
    # the reference traces the "-" branches itself (the core mirrors the "+" ones) and takes
    # the birth stiffness from its own Richardson extrapolation
    for a, b in zip(four.branches, r4.branches):
        assert a.stiffness[0] == pytest.approx(b.stiffness[0], rel=1e-8)
    rz = cs.reference.branches(z_chain(), 0.3)
    assert_same_diagram(z_chain(), zdiag, rz, [0.02, 0.2])


@st.composite
def small_chains(draw):
    n = draw(st.integers(3, 4))
    L = draw(st.lists(st.floats(0.6, 1.4), min_size=n, max_size=n))
    k = draw(st.lists(st.floats(0.5, 2.0), min_size=n, max_size=n))
    if draw(st.booleans()) and draw(st.booleans()):
        k[0] = 0.0
    if draw(st.integers(0, 3)) == 0:
        q0 = [0.0] * n
    else:  # well bent: an imperfection near round-off is not a well-posed comparison
        mags = draw(st.lists(st.floats(0.05, 0.4), min_size=n, max_size=n))
        signs = draw(st.lists(st.sampled_from([-1.0, 1.0]), min_size=n, max_size=n))
        q0 = [m * s for m, s in zip(mags, signs)]
    frac = draw(st.floats(0.1, 0.35))
    return cs.Chain(L, k, q0), frac * sum(L)


@settings(max_examples=8)
@given(small_chains())
def test_core_and_reference_draw_the_same_diagram(case):
    c, dx_max = case
    d = cs.branches(c, dx_max, resolution=60)
    r = cs.reference.branches(c, dx_max, resolution=60)
    assert_same_diagram(c, d, r, [0.37 * dx_max, 0.83 * dx_max])
    for p in d.points:  # located: singular, or stationary in the load
        H, Z = _hessian_of(c, p)
        if p.kind == "limit-point":
            assert abs(cs.reference.tip_stiffness(c, p.angles, p.fx, p.fy)[0, 0]) < 1e-9
        else:
            assert np.min(np.abs(np.linalg.eigvalsh(Z.T @ H @ Z))) < 1e-10


def _hessian_of(c: cs.Chain, p: cs.SpecialPoint):
    """The reduced Hessian's pieces at a special point: ``(H, Z)``."""
    from chainstiff.reference.chain import _as_chain
    from chainstiff.reference.kinematics import _hessian, _null_basis

    H, J = _hessian(_as_chain(c), p.angles, np.array([p.fx, p.fy]))
    return H, _null_basis(J, float(np.sum(c.lengths)))


# ------------------------------------------------------------------------------------------
# plot and command line
# ------------------------------------------------------------------------------------------
def test_plot_draws_stable_solid_unstable_dashed_and_the_points(zdiag):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from chainstiff import plot as csp

    fig, ax = csp.diagram(zdiag)
    lines = ax.get_lines()
    solid = [ln for ln in lines if ln.get_gid() == csp.GID_BRANCH_STABLE]
    dashed = [ln for ln in lines if ln.get_gid() == csp.GID_BRANCH_UNSTABLE]
    marks = [ln for ln in lines if ln.get_gid() == csp.GID_SPECIAL]
    assert solid and dashed and all(ln.get_linestyle() == "--" for ln in dashed)
    assert all(ln.get_linestyle() == "-" for ln in solid)
    (bp,) = marks
    assert bp.get_marker() == "o"
    assert tuple(bp.get_xydata()[0]) == pytest.approx((zdiag.points[0].dx, zdiag.points[0].load))
    # the stable parts are exactly the runs of stable points
    sym = zdiag.branches[0]
    k = int(np.flatnonzero(~sym.stable)[0])
    assert any(np.array_equal(ln.get_xdata(), sym.dx[:k]) for ln in solid)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[:2] == ["Z", "U"] and "bifurcation" in labels
    with pytest.raises(ValueError, match="y must be one of"):
        csp.diagram(zdiag, y="q1")
    fig2, ax2 = csp.diagram(zdiag, y="fy", show_points=False, legend=False)
    assert ax2.get_legend() is None
    plt.close("all")


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "chainstiff", "branches", *args], capture_output=True, text=True,
                          timeout=120)


def test_cli_writes_csv_and_json(tmp_path):
    import csv
    import json

    p = _cli("--lengths", "1,1,1,1", "--stiffness", "1", "--dx-max", "0.5", "--resolution", "40")
    assert p.returncode == 0, p.stderr
    rows = list(csv.DictReader(p.stdout.splitlines()))
    assert list(rows[0])[:11] == ["branch", "point", "dx", "fx", "fy", "axial_load", "energy", "stiffness",
                                  "index", "stable", "label"]
    assert {int(r["branch"]) for r in rows} == set(range(7))
    assert p.stderr.count("special point: SpecialPoint('bifurcation'") == 3
    out = tmp_path / "d.json"
    p = _cli("--lengths", "1,1,1", "--stiffness", "0,1,1", "--initial-angles=-0.1043,0.3142,-0.3142",
             "--dx-max", "0.2", "--resolution", "40", "--json", "--out", str(out))
    assert p.returncode == 0, p.stderr
    d = json.loads(out.read_text())
    assert [b["label"] for b in d["branches"]][0] == "Z-"
    (bp,) = [q for q in d["points"] if q["kind"] == "bifurcation"]
    assert bp["dx"] == pytest.approx(0.0407, abs=1e-3) and bp["branches"] == [0, 1, 2]
    assert d["branches"][0]["points"][0]["stiffness"] is not None


def test_cli_errors_are_one_line(tmp_path):
    p = _cli("--lengths", "1,1,1", "--stiffness", "0,1,1", "--dx-max", "0.3", "--count", "5")
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [
        "chainstiff branches: error: count must be between 1 and n - 1 = 2 (the number of buckling modes), got 5"]
    pytest.importorskip("matplotlib")
    png = tmp_path / "d.png"
    p = _cli("--lengths", "1,1,1,1", "--stiffness", "1", "--dx-max", "0.5", "--resolution", "20", "--plot", str(png))
    assert p.returncode == 0 and png.read_bytes()[:4] == b"\x89PNG"


def test_a_diagram_too_large_to_hold_is_a_memory_error():
    with pytest.raises(MemoryError, match="the branches of the bifurcation diagram for a chain of 1000000 links"):
        cs.branches(cs.Chain.uniform(10**6, 1e-6, 1e6, passive_base=True), 0.3, 5, resolution=100000)


def test_a_long_imperfect_column_gets_both_sides_of_its_bifurcations():
    """n > 6, bent: the unloaded shape, its chord mirror and the equilibria near the lowest modes
    start the branches; the other side of the imperfect first bifurcation (a stable U- state at
    dx = 0.3 that the unloaded shape does not reach) is on the diagram, as in the reference."""
    n = 12
    col = cs.Chain(np.full(n, 1 / n), np.r_[0.0, np.full(n - 1, float(n))])
    w = cs.buckling_modes(col, count=2).modes
    c = cs.Chain(col.lengths, col.stiffness, 0.02 * w[0].angles + 0.01 * w[1].angles)
    d = cs.branches(c, 0.3, resolution=40)
    r = cs.reference.branches(c, 0.3, resolution=40)
    assert_same_diagram(c, d, r, [0.1, 0.25])
    at_end = [(b.labels[-1], bool(b.stable[-1])) for b in d.branches if b.dx[-1] == 0.3]
    assert ("U+", True) in at_end and ("U-", True) in at_end
    assert d.branches[0].labels[0] == "U+" and d.branches[0].stable.all()
