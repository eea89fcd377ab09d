"""Rendering tests for :mod:`chainstiff.plot` (Agg backend, PNG files in tmp_path).

Inputs are hand-built result containers with analytic values (the three-link U branch
``q = (phi, -phi, -phi)``, ``-fx = k phi / (L sin phi)``, paper eq. 15; the four-link buckling
pencil of the theory page, section 2) and, where it already works, :mod:`chainstiff.reference`.
"""

from __future__ import annotations

import importlib
import struct
import sys

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg", force=True)

import chainstiff.plot as cp  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
from chainstiff._results import (  # noqa: E402
    BucklingAnalysis,
    Curve,
    Equilibrium,
    Event,
    Mode,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
Q0_U4 = np.array([-0.3179, 0.0558, 0.3804, 0.3524])  # paper Table 1, case #1 (U-shape)


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def save_png(fig, path, min_px=(200, 150)):
    fig.savefig(path, dpi=80)
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert data[12:16] == b"IHDR"
    w, h = struct.unpack(">II", data[16:24])
    assert w >= min_px[0] and h >= min_px[1]
    assert w <= 4000 and h <= 4000
    assert 2_000 < len(data) < 3_000_000
    return w, h


def lines_with(ax, gid):
    return [ln for ln in ax.lines if ln.get_gid() == gid]


# ---------------------------------------------------------------------------------------------
# inputs
# ---------------------------------------------------------------------------------------------
CHAIN3 = ([1.0, 1.0, 1.0], [0.0, 1.0, 1.0], [0.0, 0.0, 0.0])  # passive base, straight


def u_branch(phi):
    phi = np.asarray(phi, dtype=float)
    dx = 2.0 * (1.0 - np.cos(phi))
    with np.errstate(invalid="ignore", divide="ignore"):
        load = np.where(phi != 0, phi / np.sin(phi), 1.0)
    angles = np.stack([phi, -phi, -phi], axis=1)
    return dx, load, angles


def make_curve(unstable=slice(0, 0), events=True, follow="stable"):
    """Three-link straight chain: straight part at dx = 0 up to F_C = 1, then the U+ branch."""
    dx_u, load_u, ang_u = u_branch(np.linspace(0.0, 1.0, 31))
    pre = np.linspace(0.0, 1.0, 5, endpoint=False)
    dx = np.concatenate([np.zeros(5), dx_u])
    load = np.concatenate([pre, load_u])
    ang = np.concatenate([np.zeros((5, 3)), ang_u])
    m = dx.size
    stable = np.ones(m, dtype=bool)
    stable[unstable] = False
    ev = []
    if events:
        ev = [
            Event("bifurcation", 5, 0.0, 1.0, np.inf, 0.25, np.zeros(3), ang[5], "straight", "U+"),
            Event("snap", 25, dx[25], load[25], 0.5, 0.2, ang[24], ang[25], "Z-", "U+"),
        ]
    return Curve(
        dx=dx, dy=np.zeros(m), fx=-load, fy=np.zeros(m), axial_load=load,
        energy=ang[:, 1] ** 2, angles=ang, stiffness=np.gradient(load), stable=stable,
        labels=["straight"] * 5 + ["U+"] * dx_u.size, events=ev, follow=follow,
    )


def pencil_analysis(n=4):
    """Buckling modes of the uniform chain (L = k = 1) from the banded pencil (docs/theory.md §2.3)."""
    L = np.ones(n)
    k = np.ones(n)
    Dt = np.zeros((n, n - 1))
    for j in range(n):
        if j < n - 1:
            Dt[j, j] = 1.0 / L[j]
        if j > 0:
            Dt[j, j - 1] = -1.0 / L[j]
    Dq = Dt - np.vstack([np.zeros((1, n - 1)), Dt[:-1]])
    P = Dq.T @ np.diag(k) @ Dq
    T = Dt.T @ np.diag(L) @ Dt
    w, V = np.linalg.eig(np.linalg.solve(T, P))
    order = np.argsort(w.real)
    modes = []
    for i in order:
        q = Dq @ V[:, i].real
        q = q / np.linalg.norm(q) * np.sign(q[0])
        signs = "".join("+" if v > 0 else "-" for v in q)
        alternating = all(signs[j] != signs[j + 1] for j in range(n - 1))
        label = "U" if i == order[0] else ("Z" if alternating else "ZU")
        modes.append(Mode(w[i].real, q, 0.0, w[i].real, 1, signs, label, len(modes) == 0))
    return BucklingAnalysis(modes[0].load, modes, "banded"), L


def equilibria3(phi=0.6):
    dx, load, ang = u_branch([phi])
    e = float(ang[0, 1] ** 2)
    return float(dx[0]), [
        Equilibrium(ang[0], -load[0], 0.0, load[0], e, "min", True, "U+", dx[0], 0.0),
        Equilibrium(-ang[0], -load[0], 0.0, load[0], e, "min", True, "U-", dx[0], 0.0),
    ]


# ---------------------------------------------------------------------------------------------
# import without matplotlib
# ---------------------------------------------------------------------------------------------
def test_import_without_matplotlib_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.delitem(sys.modules, "chainstiff.plot", raising=False)
    with pytest.raises(ImportError, match=r"chainstiff\[plot\]"):
        importlib.import_module("chainstiff.plot")


# ---------------------------------------------------------------------------------------------
# curve
# ---------------------------------------------------------------------------------------------
def test_curve_stable_only(tmp_path):
    c = make_curve(events=False)
    fig, ax = cp.curve(c)
    assert len(lines_with(ax, cp.GID_STABLE)) == 1
    assert not lines_with(ax, cp.GID_UNSTABLE)
    assert not lines_with(ax, cp.GID_EVENT)
    assert ax.get_xlabel() and "axial load" in ax.get_ylabel()
    line = lines_with(ax, cp.GID_STABLE)[0]
    np.testing.assert_allclose(line.get_xdata(), c.dx)
    np.testing.assert_allclose(line.get_ydata(), c.axial_load)
    save_png(fig, tmp_path / "curve.png")


def test_curve_unstable_segments_and_events(tmp_path):
    c = make_curve(unstable=slice(12, 18))
    fig, ax = cp.curve(c, label="3-link")
    stable = lines_with(ax, cp.GID_STABLE)
    unstable = lines_with(ax, cp.GID_UNSTABLE)
    assert len(unstable) == 1
    assert len(stable) == 3  # before the unstable part, after it, and after the snap break
    assert all(ln.get_linestyle() == "-" for ln in stable)
    assert unstable[0].get_linestyle() != stable[0].get_linestyle()
    assert unstable[0].get_alpha() < 1.0
    # the dashed part joins its stable neighbours
    assert len(unstable[0].get_xdata()) == 6 + 2
    # one marker and one text per event; the snap is drawn as a dotted jump
    ev = lines_with(ax, cp.GID_EVENT)
    assert len(ev) == 2
    assert {ln.get_marker() for ln in ev} == {cp._EVENT_MARKERS["bifurcation"],
                                              cp._EVENT_MARKERS["snap"]}
    texts = [t.get_text() for t in ax.texts if t.get_gid() == cp.GID_EVENT_TEXT]
    assert any(t.startswith("bifurcation") for t in texts)
    assert any(t.startswith("snap") for t in texts)
    assert len(lines_with(ax, cp.GID_JUMP)) == 1
    # the legend tells stable from unstable
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == ["3-link", "3-link (unstable)"]
    save_png(fig, tmp_path / "curve_events.png")


def test_event_and_shape_labels_are_readable():
    """Shape changes are drawn as "Z\u2212 to U+" (a true minus sign and words), never as the
    hyphen-arrow run "Z-\u2192U+"; sign patterns in the mode legend use minus signs too."""
    fig, ax = cp.curve(make_curve())
    texts = [t.get_text() for t in ax.texts if t.get_gid() == cp.GID_EVENT_TEXT]
    assert "snap (Z\u2212 to U+)" in texts
    assert "bifurcation (straight to U+)" in texts
    assert not any("\u2192" in t or "-" in t.split("(")[-1] for t in texts)
    assert cp._transition_label("ZU-", "U-") == "ZU\u2212 to U\u2212"
    a, L = pencil_analysis(4)
    fig, ax = cp.modes(a, L)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("(+\u2212\u2212\u2212)" in s for s in legend), legend
    # the labels render: the minus sign is in matplotlib's default font
    fig.canvas.draw()


def test_curve_hide_events_and_fy(tmp_path):
    fig, ax = cp.curve(make_curve(), y="fy", show_events=False)
    assert not lines_with(ax, cp.GID_EVENT)
    assert "f_y" in ax.get_ylabel()
    save_png(fig, tmp_path / "curve_fy.png")
    with pytest.raises(ValueError, match="y must be one of"):
        cp.curve(make_curve(), y="nope")


def test_several_curves_on_one_axes(tmp_path):
    fig, ax = cp.curve(make_curve(events=False), label="a")
    fig2, ax2 = cp.curve(make_curve(unstable=slice(20, 25), events=False), ax=ax, label="b")
    assert fig2 is fig and ax2 is ax
    stable = lines_with(ax, cp.GID_STABLE)
    assert len({ln.get_color() for ln in stable}) == 2  # one colour per curve
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == ["a", "b", "b (unstable)"]
    save_png(fig, tmp_path / "two_curves.png")


def test_curve_with_nan_and_single_point():
    c = make_curve(unstable=slice(10, 11), events=False)
    fig, ax = cp.curve(c)
    assert lines_with(ax, cp.GID_UNSTABLE)


# ---------------------------------------------------------------------------------------------
# shapes
# ---------------------------------------------------------------------------------------------
def test_node_positions():
    pts = cp.node_positions([1.0, 2.0], [np.pi / 2, -np.pi / 2])
    np.testing.assert_allclose(pts, [[0, 0], [0, 1], [2, 1]], atol=1e-12)


def test_shapes(tmp_path):
    _, eqs = equilibria3()
    fig, ax = cp.shapes(CHAIN3, [np.zeros(3), eqs[0], eqs[1]], labels=["initial", None, "U-"])
    links = lines_with(ax, cp.GID_LINKS)
    assert len(links) == 3
    np.testing.assert_allclose(links[0].get_xdata(), [0, 1, 2, 3])
    # passive base and the tip pin are hollow, joints 2 and 3 filled
    passive = lines_with(ax, cp.GID_PASSIVE)
    active = lines_with(ax, cp.GID_JOINTS)
    assert len(passive) == len(active) == 3
    assert all(len(p.get_xdata()) == 2 for p in passive)
    assert all(len(a.get_xdata()) == 2 for a in active)
    assert all(p.get_markerfacecolor() in ("white", "w", (1.0, 1.0, 1.0, 1.0)) for p in passive)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == ["initial", "U-"]
    save_png(fig, tmp_path / "shapes.png")


def test_shapes_single_and_equilibrium_labels(tmp_path):
    _, eqs = equilibria3()
    fig, ax = cp.shapes(CHAIN3, eqs)
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["U+", "U\u2212"]
    fig, ax = cp.shapes(CHAIN3, np.zeros(3))
    assert len(lines_with(ax, cp.GID_LINKS)) == 1
    with pytest.raises(ValueError):
        cp.shapes(CHAIN3, [np.zeros(4)])
    with pytest.raises(ValueError):
        cp.shapes(CHAIN3, [np.zeros(3)], labels=["a", "b"])


def test_curve_shapes(tmp_path):
    c = make_curve()
    fig, ax = cp.curve_shapes(CHAIN3, c, every=10)
    expected = len(range(0, len(c), 10)) + (0 if (len(c) - 1) % 10 == 0 else 1)
    assert len(lines_with(ax, cp.GID_LINKS)) == expected
    save_png(fig, tmp_path / "curve_shapes.png")
    fig, ax = cp.curve_shapes(CHAIN3, c, every=1)  # many shapes: a colorbar instead
    assert len(lines_with(ax, cp.GID_LINKS)) == len(c)
    assert len(fig.axes) == 2
    save_png(fig, tmp_path / "curve_shapes_all.png")
    fig, ax = cp.curve_shapes(CHAIN3, c)
    assert 2 <= len(lines_with(ax, cp.GID_LINKS)) <= 8


# ---------------------------------------------------------------------------------------------
# modes
# ---------------------------------------------------------------------------------------------
def test_modes(tmp_path):
    a, L = pencil_analysis(4)
    np.testing.assert_allclose(a.loads, [0.9240, 2.3057, 3.5203], atol=2e-4)  # paper Table 3
    fig, ax = cp.modes(a, L)
    ml = lines_with(ax, cp.GID_MODE)
    assert len(ml) == 3
    assert ml[0].get_linestyle() == "-" and ml[1].get_linestyle() == "--"
    for line in ml:
        y = np.asarray(line.get_ydata())
        assert y[0] == 0 and abs(y[-1]) < 1e-9  # guided tip: y_n = 0
        assert np.max(np.abs(y)) == pytest.approx(1.0)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "U" in legend[0] and "0.924" in legend[0]
    save_png(fig, tmp_path / "modes.png")
    fig, ax = cp.modes(a, ([1, 1, 1, 1], [1, 1, 1, 1]), count=1)
    assert len(lines_with(ax, cp.GID_MODE)) == 1


# ---------------------------------------------------------------------------------------------
# energy map
# ---------------------------------------------------------------------------------------------
def test_reduced_energy_matches_direct_energy():
    rng = np.random.default_rng(1)
    L = np.array([1.0, 0.8, 1.2, 0.9])
    k = np.array([0.5, 1.0, 2.0, 1.5])
    chain = (L, k, Q0_U4)
    x0, y0 = cp._tip(L, Q0_U4)
    for _ in range(20):
        q = Q0_U4 + rng.uniform(-0.6, 0.6, 4)
        x, yt = cp._tip(L, q)
        E, qr = cp.reduced_energy(chain, x0 - x, yt - y0, q[:2], elbow=1 if np.sin(q[3]) > 0 else -1)
        np.testing.assert_allclose(qr, q, atol=1e-9)
        assert E == pytest.approx(0.5 * np.sum(k * (q - Q0_U4) ** 2), rel=1e-9)


def test_energy_map_three_links(tmp_path):
    dx, eqs = equilibria3(0.6)
    fig, ax = cp.energy_map(CHAIN3, dx, equilibria=eqs)
    branches = lines_with(ax, cp.GID_ENERGY)
    assert len(branches) == 2
    # the exact U equilibria are minima of the drawn energy
    for line in branches:
        x = np.asarray(line.get_xdata())
        e = np.asarray(line.get_ydata())
        assert np.nanmin(e) == pytest.approx(0.36, abs=2e-3)
        assert abs(abs(x[np.nanargmin(e)]) - 0.6) < 0.02
    marks = lines_with(ax, cp.GID_EQUILIBRIUM)
    assert len(marks) == 2
    assert all(m.get_markerfacecolor() == "black" for m in marks)
    assert {t.get_text() for t in ax.texts if t.get_gid() == cp.GID_EQ_TEXT} == {"U+", "U\u2212"}
    save_png(fig, tmp_path / "energy3.png")


def test_energy_map_four_links(tmp_path):
    chain = (np.ones(4), np.ones(4), Q0_U4)
    g = np.linspace(-1.5, 1.5, 301)
    G = np.stack(np.meshgrid(g, g, indexing="xy"), axis=-1)
    E, q = cp.reduced_energy(chain, 0.4, 0.0, G, elbow=1)
    i = np.nanargmin(E)
    qmin = q.reshape(-1, 4)[i]
    eqs = [
        Equilibrium(qmin, -1.0, 0.0, 1.0, float(E.ravel()[i]), "min", True, "U", 0.4, 0.0),
        Equilibrium(qmin + [0.4, 0.3, 0.0, 0.0], -1.0, 0.0, 1.0, 1.0, "saddle", False, "Z", 0.4, 0.0),
        Equilibrium(-qmin, -1.0, 0.0, 1.0, 1.0, "max", False, "other-sheet", 0.4, 0.0),
    ]
    fig, ax = cp.energy_map(chain, 0.4, equilibria=eqs, grid=81)
    assert ax.collections, "expected a filled contour"
    assert len(fig.axes) == 2  # map + colorbar
    marks = lines_with(ax, cp.GID_EQUILIBRIUM)
    assert len(marks) == 2  # the third one is on the other elbow sheet
    faces = [m.get_markerfacecolor() for m in marks]
    assert faces == ["black", "white"]  # stable filled, unstable hollow
    assert ax.get_xlabel().startswith("$q_1$") and ax.get_ylabel().startswith("$q_2$")
    save_png(fig, tmp_path / "energy4.png")
    fig, ax = cp.energy_map(chain, 0.4, grid=41, elbow=-1)
    save_png(fig, tmp_path / "energy4_other.png")


def test_energy_map_rejects_other_n():
    for n in (2, 5):
        with pytest.raises(ValueError, match="n = 3 or 4"):
            cp.energy_map((np.ones(n), np.ones(n)), 0.1)
    with pytest.raises(ValueError, match="elbow"):
        cp.energy_map(CHAIN3, 0.1, elbow=0)


def test_draw_into_given_axes(tmp_path):
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.5), layout="constrained")
    c = make_curve()
    assert cp.curve(c, ax=axes[0])[1] is axes[0]
    assert cp.shapes(CHAIN3, c.angles[::10], ax=axes[1])[1] is axes[1]
    assert cp.energy_map(CHAIN3, 0.3, ax=axes[2], grid=51)[0] is fig
    save_png(fig, tmp_path / "grid.png", min_px=(600, 150))


# ---------------------------------------------------------------------------------------------
# with the NumPy reference, where it is implemented
# ---------------------------------------------------------------------------------------------
def _reference(name):
    try:
        ref = importlib.import_module("chainstiff.reference")
    except ImportError as exc:
        pytest.skip(f"chainstiff.reference not available: {exc}")
    fn = getattr(ref, name, None)
    if fn is None:
        pytest.skip(f"chainstiff.reference.{name} not implemented yet")
    return fn


def _call(fn, *args, **kwargs):
    try:
        return fn(*args, **kwargs)
    except NotImplementedError as exc:
        pytest.skip(f"not implemented yet: {exc}")


def test_reference_modes(tmp_path):
    fn = _reference("buckling_modes")
    a = _call(fn, (np.ones(4), np.ones(4)))
    fig, ax = cp.modes(a, np.ones(4))
    assert len(lines_with(ax, cp.GID_MODE)) == len(a.modes)
    save_png(fig, tmp_path / "ref_modes.png")


def test_reference_curve_and_shapes(tmp_path):
    fn = _reference("force_deflection")
    a1, a2 = np.pi / 10, -np.pi / 10  # paper Fig. 8: the Z-configuration snaps to U
    chain = (np.ones(3), np.array([0.0, 1.0, 1.0]), np.array([0.0, a1, a2]))
    c = _call(fn, chain, np.linspace(0.0, 1.0, 41), follow="stable")
    fig, ax = cp.curve(c)
    assert lines_with(ax, cp.GID_STABLE)
    assert len(lines_with(ax, cp.GID_EVENT)) == len(c.events)
    save_png(fig, tmp_path / "ref_curve.png")
    fig, ax = cp.curve_shapes(chain, c)
    save_png(fig, tmp_path / "ref_curve_shapes.png")


def test_reference_energy_map(tmp_path):
    fn = _reference("equilibria")
    chain = (np.ones(4), np.ones(4), Q0_U4)
    eqs = _call(fn, chain, 0.4)
    fig, ax = cp.energy_map(chain, 0.4, equilibria=eqs, grid=81)
    on_sheet = [e for e in eqs if np.sin(e.angles[-1]) >= -1e-9]
    assert len(lines_with(ax, cp.GID_EQUILIBRIUM)) == len(on_sheet)
    # the reduced energy at each equilibrium on the sheet equals its energy
    for e in on_sheet:
        E, _ = cp.reduced_energy(chain, 0.4, 0.0, e.angles[:2], elbow=1)
        assert float(E) == pytest.approx(e.energy, rel=1e-6, abs=1e-9)
    save_png(fig, tmp_path / "ref_energy4.png")
