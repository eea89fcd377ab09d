"""Plots of chainstiff results: force-deflection curves, chain shapes, buckling modes, energy maps.

matplotlib is an optional dependency::

    pip install "chainstiff[plot]"

Every function returns ``(fig, ax)`` and accepts ``ax=`` to draw into an existing axes (for
example to put several curves on one plot).  Nothing here calls ``plt.show()``: show or save
the returned figure yourself (``fig.savefig("curve.png")``).  The functions only draw; the one
computation done here, the reduced energy of :func:`energy_map`, is plain vectorised NumPy.

Inputs are the result containers of :mod:`chainstiff` (:class:`~chainstiff.Curve`,
:class:`~chainstiff.Equilibrium`, :class:`~chainstiff.BucklingAnalysis`), which
:mod:`chainstiff.reference` returns as well.  A *chain* is a :class:`chainstiff.Chain` or any
object with ``lengths``, ``stiffness`` and ``initial_angles`` arrays, or a tuple
``(lengths, stiffness[, initial_angles])``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Iterable, List, Optional, Sequence, Tuple

import numpy as np

# the chain kinematics of the pure-NumPy reference (one copy of each formula)
from .reference.kinematics import _nodes, _tip, _two_link_ik
from .reference.shape import _lateral

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

try:  # the only eager matplotlib import: fail early with an actionable message
    import matplotlib  # noqa: F401
except ImportError as exc:  # pragma: no cover - exercised by a test that hides matplotlib
    raise ImportError(
        "chainstiff.plot needs matplotlib, which is an optional dependency; "
        "install it with:  pip install 'chainstiff[plot]'  (or: pip install matplotlib)"
    ) from exc

__all__ = [
    "curve",
    "shapes",
    "curve_shapes",
    "modes",
    "energy_map",
    "reduced_energy",
    "node_positions",
    "diagram",
]

# gid tags on the artists we create, so callers (and tests) can find them again.
GID_STABLE = "chainstiff:stable"
GID_UNSTABLE = "chainstiff:unstable"
GID_JUMP = "chainstiff:jump"
GID_EVENT = "chainstiff:event"
GID_EVENT_TEXT = "chainstiff:event-label"
GID_LINKS = "chainstiff:links"
GID_JOINTS = "chainstiff:joints"
GID_PASSIVE = "chainstiff:passive-joints"
GID_BASE = "chainstiff:base"
GID_MODE = "chainstiff:mode"
GID_ENERGY = "chainstiff:energy"
GID_EQUILIBRIUM = "chainstiff:equilibrium"
GID_EQ_TEXT = "chainstiff:equilibrium-label"

_Y_LABELS = {
    "axial_load": r"axial load $-f_x$",
    "fx": r"tip force $f_x$",
    "fy": r"transverse force $f_y$",
    "energy": r"strain energy $E$",
    "stiffness": r"tangent stiffness $d(-f_x)/d\,d_x$",
}
_X_LABEL = r"deflection $d_x$"

_EVENT_MARKERS = {
    "bifurcation": "o",
    "buckling": "v",
    "snap": "X",
    "quasi-buckling": "D",
}
_JUMP_KINDS = ("buckling", "snap")
_UNSTABLE_ALPHA = 0.55


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def _new_axes(ax: Any, figsize: Tuple[float, float]) -> Tuple[Figure, Axes, bool]:
    """Return ``(fig, ax, created)``; create a constrained-layout figure when ``ax`` is None."""
    if ax is not None:
        return ax.figure, ax, False
    import matplotlib.pyplot as plt  # lazy: selects a backend only when a figure is needed

    fig, ax = plt.subplots(figsize=figsize, layout="constrained")
    return fig, ax, True


def _chain_arrays(chain: Any) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(lengths, stiffness, initial_angles)`` of a Chain, a chain-like object or a tuple.

    A bare 1-D array is taken as the link lengths (all joints drawn as active).
    """
    if hasattr(chain, "lengths"):
        lengths = np.asarray(chain.lengths, dtype=float)
        stiffness = getattr(chain, "stiffness", None)
        q0 = getattr(chain, "initial_angles", None)
    elif isinstance(chain, (tuple, list)) and len(chain) in (2, 3) and np.ndim(chain[0]) == 1:
        lengths = np.asarray(chain[0], dtype=float)
        stiffness = chain[1]
        q0 = chain[2] if len(chain) == 3 else None
    else:
        lengths = np.asarray(chain, dtype=float)
        stiffness = None
        q0 = None
    if lengths.ndim != 1 or lengths.size < 1:
        raise ValueError(f"lengths must be a 1-D array with at least one entry, got {lengths!r}")
    n = lengths.size
    stiffness = np.ones(n) if stiffness is None else np.asarray(stiffness, dtype=float)
    q0 = np.zeros(n) if q0 is None else np.asarray(q0, dtype=float)
    if stiffness.shape != (n,):
        raise ValueError(f"stiffness must have shape ({n},), got {stiffness.shape}")
    if q0.shape != (n,):
        raise ValueError(f"initial_angles must have shape ({n},), got {q0.shape}")
    return lengths, stiffness, q0


def node_positions(lengths: Any, angles: Any) -> np.ndarray:
    """Node coordinates ``(n + 1, 2)`` of a chain with joint angles ``angles``, base at the origin.

    Row 0 is the base (joint 1), row ``i`` is joint ``i + 1`` for ``i < n``, row ``n`` the tip.
    """
    lengths = np.asarray(lengths, dtype=float)
    q = np.asarray(angles, dtype=float)
    if q.shape != lengths.shape:
        raise ValueError(f"angles must have shape {lengths.shape}, got {q.shape}")
    return np.vstack([np.zeros((1, 2)), _nodes(lengths, q)])


_MINUS = "\u2212"  # the typographic minus sign; "-" in a label reads as a hyphen


def _readable_label(label: str) -> str:
    """A shape label or sign pattern as drawn: ``"Z-"`` -> ``"Z−"``, ``"+--"`` ->
    ``"+−−"`` (a true minus sign, which a hyphen next to an arrow is not)."""
    return str(label).replace("-", _MINUS)


def _transition_label(before: str, after: str) -> str:
    """The shape change at an event as drawn: ``("Z-", "U-")`` -> ``"Z− to U−"``."""
    return f"{_readable_label(before)} to {_readable_label(after)}"


def _legend(ax: Any, **kwargs: Any) -> None:
    """(Re)build the legend with one entry per distinct label."""
    handles, labels = ax.get_legend_handles_labels()
    seen: dict = {}
    for h, lab in zip(handles, labels):
        if lab and not lab.startswith("_") and lab not in seen:
            seen[lab] = h
    if seen:
        kwargs.setdefault("fontsize", "small")
        kwargs.setdefault("framealpha", 0.85)
        ax.legend(list(seen.values()), list(seen.keys()), **kwargs)


def _runs(flags: np.ndarray, start: int, stop: int) -> List[Tuple[int, int, bool]]:
    """Maximal runs ``[a, b)`` of equal ``flags`` inside ``[start, stop)``."""
    out = []
    a = start
    for i in range(start + 1, stop + 1):
        if i == stop or flags[i] != flags[a]:
            out.append((a, i, bool(flags[a])))
            a = i
    return out


# --------------------------------------------------------------------------------------------
# force-deflection curve
# --------------------------------------------------------------------------------------------
def curve(
    c: Any,
    ax: Any = None,
    y: str = "axial_load",
    show_events: bool = True,
    label: Optional[str] = None,
    color: Any = None,
) -> Tuple[Figure, Axes]:
    """Draw a force-deflection curve.

    Parameters
    ----------
    c : Curve
        From :func:`chainstiff.force_deflection` (or the reference twin).
    ax : matplotlib Axes, optional
        Axes to draw into; a new figure is made when omitted.  Call repeatedly with the same
        ``ax`` to overlay several curves.
    y : {"axial_load", "fy", "fx", "energy", "stiffness"}
        Quantity on the vertical axis; the horizontal axis is ``c.dx``.
    show_events : bool
        Mark ``c.events`` with a marker and their kind.
    label : str, optional
        Legend label of the curve; its unstable parts are labelled ``"<label> (unstable)"``.
    color : optional
        Line colour (default: the next colour of the axes' cycle).

    Returns
    -------
    fig : matplotlib.figure.Figure
    ax : matplotlib.axes.Axes

    Notes
    -----
    Stable points are drawn solid, unstable points dashed and faded.  At ``buckling`` and
    ``snap`` events the line is broken and the jump drawn dotted.
    """
    if y not in _Y_LABELS:
        raise ValueError(f"y must be one of {sorted(_Y_LABELS)}, got {y!r}")
    fig, ax, created = _new_axes(ax, (6.4, 4.4))
    x = np.asarray(c.dx, dtype=float)
    v = np.asarray(getattr(c, y), dtype=float)
    stable = np.asarray(c.stable, dtype=bool)
    m = x.shape[0]
    if v.shape != (m,) or stable.shape != (m,):
        raise ValueError("curve arrays dx, stable and the y quantity must have the same length")
    events = tuple(getattr(c, "events", ()) or ())

    stable_label = label if label is not None else "stable"
    unstable_label = f"{label} (unstable)" if label is not None else "unstable"
    breaks = sorted({int(e.index) for e in events if e.kind in _JUMP_KINDS and 0 < e.index < m})
    bounds = [0, *breaks, m]
    used_stable = used_unstable = False

    for p0, p1 in zip(bounds[:-1], bounds[1:]):
        if p1 <= p0:
            continue
        for a, b, st in _runs(stable, p0, p1):
            if st:
                lab = "_nolegend_" if used_stable else stable_label
                used_stable = True
                style = dict(linestyle="-", linewidth=1.8, alpha=1.0, gid=GID_STABLE)
            else:
                # join the dashed part to its stable neighbours within the same piece
                a, b = max(a - 1, p0), min(b + 1, p1)
                lab = "_nolegend_" if used_unstable else unstable_label
                used_unstable = True
                style = dict(linestyle="--", linewidth=1.4, alpha=_UNSTABLE_ALPHA, gid=GID_UNSTABLE)
            (line,) = ax.plot(x[a:b], v[a:b], label=lab, color=color, **style)
            if b - a == 1:
                line.set_marker(".")
            if color is None:
                color = line.get_color()

    for i in breaks:
        ax.plot(
            x[i - 1 : i + 1], v[i - 1 : i + 1], linestyle=":", linewidth=1.2, color=color,
            alpha=0.8, gid=GID_JUMP, label="_nolegend_",
        )

    if show_events and events:
        for e in events:
            if y == "axial_load" and np.isfinite(e.axial_load):
                ye = float(e.axial_load)
            else:
                ye = float(v[min(max(int(e.index), 0), m - 1)]) if m else np.nan
            ax.plot(
                [e.dx], [ye], linestyle="none", marker=_EVENT_MARKERS.get(e.kind, "*"),
                markersize=8, markerfacecolor=color, markeredgecolor="black",
                markeredgewidth=0.8, zorder=5, gid=GID_EVENT, label="_nolegend_",
            )
            text = e.kind
            if getattr(e, "label_before", "") and getattr(e, "label_after", ""):
                text += f" ({_transition_label(e.label_before, e.label_after)})"
            ax.annotate(
                text, (e.dx, ye), xytext=(7, -13), textcoords="offset points", fontsize=8,
                color="0.15", gid=GID_EVENT_TEXT,
            )

    ax.set_xlabel(_X_LABEL)
    ax.set_ylabel(_Y_LABELS[y])
    ax.grid(True, alpha=0.3)
    if y in ("fy", "fx", "stiffness"):
        ax.axhline(0.0, color="0.6", linewidth=0.6, zorder=0)
    _legend(ax)
    return fig, ax


# --------------------------------------------------------------------------------------------
# chain shapes
# --------------------------------------------------------------------------------------------
def _draw_shape(ax: Any, lengths: np.ndarray, passive: np.ndarray, q: np.ndarray, *,
                color: Any, label: str, linestyle: str = "-", alpha: float = 1.0) -> Any:
    pts = node_positions(lengths, q)
    (line,) = ax.plot(pts[:, 0], pts[:, 1], color=color, linestyle=linestyle, linewidth=2.0,
                      alpha=alpha, label=label, gid=GID_LINKS, solid_capstyle="round")
    color = line.get_color()
    n = lengths.size
    node_passive = np.append(passive, True)  # joints 1..n at nodes 0..n-1; the tip is a pin
    act = pts[: n + 1][~node_passive]
    pas = pts[: n + 1][node_passive]
    ax.plot(act[:, 0], act[:, 1], linestyle="none", marker="o", markersize=6,
            markerfacecolor=color, markeredgecolor=color, alpha=alpha, gid=GID_JOINTS,
            label="_nolegend_", zorder=3)
    ax.plot(pas[:, 0], pas[:, 1], linestyle="none", marker="o", markersize=6,
            markerfacecolor="white", markeredgecolor=color, markeredgewidth=1.4, alpha=alpha,
            gid=GID_PASSIVE, label="_nolegend_", zorder=3)
    return color


def _draw_base(ax: Any, lengths: np.ndarray) -> None:
    """A small ground symbol under the base joint (drawn once per axes)."""
    if any(p.get_gid() == GID_BASE for p in ax.patches):
        return
    s = 0.05 * float(np.sum(lengths))
    ax.fill([0.0, -0.6 * s, 0.6 * s], [0.0, -s, -s], facecolor="0.85", edgecolor="0.35",
            linewidth=1.0, zorder=1, gid=GID_BASE, label="_nolegend_")
    ax.plot([-s, s], [-s, -s], color="0.35", linewidth=1.2, zorder=1, gid=GID_BASE,
            label="_nolegend_")


def _finish_shapes(ax: Any, lengths: np.ndarray) -> None:
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.grid(True, alpha=0.3)
    ax.margins(0.08)


def _angle_items(angles_list: Any, n: int) -> Tuple[List[np.ndarray], List[Optional[str]]]:
    """Accept one shape, a list of shapes, an (m, n) array, or Equilibrium-like objects."""
    if hasattr(angles_list, "angles") and not isinstance(angles_list, np.ndarray):
        angles_list = [angles_list]
    arr = None
    if not isinstance(angles_list, (list, tuple)):
        arr = np.asarray(angles_list, dtype=float)
        if arr.ndim == 1:
            arr = arr[None, :]
        items: Iterable[Any] = list(arr)
    else:
        items = angles_list
        if len(items) and all(
                not hasattr(a, "angles") and np.ndim(a) == 0 for a in items
            ):  # a single shape as a list
            items = [np.asarray(items, dtype=float)]
    qs, names = [], []
    for it in items:
        if hasattr(it, "angles"):
            q = np.asarray(it.angles, dtype=float)
            names.append(_readable_label(getattr(it, "label", "")) or None)
        else:
            q = np.asarray(it, dtype=float)
            names.append(None)
        if q.shape != (n,):
            raise ValueError(f"each shape needs {n} joint angles, got shape {q.shape}")
        qs.append(q)
    return qs, names


def shapes(
    chain: Any,
    angles_list: Any,
    ax: Any = None,
    labels: Optional[Sequence[Optional[str]]] = None,
) -> Tuple[Figure, Axes]:
    """Draw chain shapes: links as lines from the base at the origin, joints as dots.

    Parameters
    ----------
    chain : Chain, chain-like or tuple ``(lengths, stiffness[, initial_angles])``
        Only the lengths and which joints are passive (``k == 0``, drawn hollow) are used; the
        tip pin is hollow too.
    angles_list : array (n,), array (m, n), list of arrays, or Equilibrium objects
        Joint angles of each shape, e.g. ``[chain.initial_angles, eq.angles]``.
    labels : list of str, optional
        Legend labels, one per shape (Equilibrium objects default to their ``label``).

    Returns
    -------
    fig : matplotlib.figure.Figure
    ax : matplotlib.axes.Axes
    """
    lengths, stiffness, _ = _chain_arrays(chain)
    qs, names = _angle_items(angles_list, lengths.size)
    if labels is not None:
        labels = list(labels)
        if len(labels) != len(qs):
            raise ValueError(f"got {len(labels)} labels for {len(qs)} shapes")
        names = labels
    fig, ax, _ = _new_axes(ax, (6.4, 3.8))
    _draw_base(ax, lengths)
    passive = stiffness == 0
    for q, name in zip(qs, names):
        _draw_shape(ax, lengths, passive, q, color=None,
                    label=name if name else "_nolegend_")
    _finish_shapes(ax, lengths)
    _legend(ax)
    return fig, ax


def curve_shapes(
    chain: Any,
    c: Any,
    every: Optional[int] = None,
    ax: Any = None,
    cmap: str = "viridis",
) -> Tuple[Figure, Axes]:
    """Draw the chain shapes along a force-deflection curve, coloured by deflection.

    Parameters
    ----------
    chain : Chain, chain-like or tuple
    c : Curve
    every : int, optional
        Draw every ``every``-th point (and always the last); default: about 6 shapes.
    cmap : str
        Colormap for the deflection ``d_x``.

    Returns
    -------
    fig : matplotlib.figure.Figure
    ax : matplotlib.axes.Axes

    Notes
    -----
    Unstable points are drawn dashed.  With at most 8 shapes each gets a legend entry
    ``d_x = ...``; otherwise a colorbar shows the deflection.
    """
    import matplotlib

    lengths, stiffness, _ = _chain_arrays(chain)
    angles = np.asarray(c.angles, dtype=float)
    m = angles.shape[0]
    if m == 0:
        raise ValueError("the curve has no points")
    if angles.ndim != 2 or angles.shape[1] != lengths.size:
        raise ValueError(f"curve angles must have shape (m, {lengths.size}), got {angles.shape}")
    if every is None:
        every = max(1, int(np.ceil((m - 1) / 5))) if m > 1 else 1
    if int(every) < 1:
        raise ValueError(f"every must be a positive integer, got {every!r}")
    idx = list(range(0, m, int(every)))
    if idx[-1] != m - 1:
        idx.append(m - 1)
    dx = np.asarray(c.dx, dtype=float)
    stable = np.asarray(c.stable, dtype=bool)
    lo, hi = float(np.nanmin(dx[idx])), float(np.nanmax(dx[idx]))
    norm = matplotlib.colors.Normalize(vmin=lo, vmax=hi if hi > lo else lo + 1.0)
    cm = matplotlib.colormaps[cmap]

    fig, ax, _ = _new_axes(ax, (6.4, 4.0))
    _draw_base(ax, lengths)
    passive = stiffness == 0
    use_legend = len(idx) <= 8
    for i in idx:
        lab = f"$d_x$ = {dx[i]:.3g}" + ("" if stable[i] else " (unstable)")
        _draw_shape(ax, lengths, passive, angles[i], color=cm(norm(dx[i])),
                    label=lab if use_legend else "_nolegend_",
                    linestyle="-" if stable[i] else "--",
                    alpha=1.0 if stable[i] else _UNSTABLE_ALPHA)
    _finish_shapes(ax, lengths)
    if use_legend:
        _legend(ax, loc="best")
    else:
        sm = matplotlib.cm.ScalarMappable(norm=norm, cmap=cm)
        fig.colorbar(sm, ax=ax, label=_X_LABEL)
    return fig, ax


# --------------------------------------------------------------------------------------------
# buckling modes
# --------------------------------------------------------------------------------------------
def modes(
    analysis: Any,
    lengths: Any,
    count: Optional[int] = None,
    ax: Any = None,
    normalize: bool = True,
) -> Tuple[Figure, Axes]:
    """Draw buckling mode shapes: node lateral displacement against position along the chain.

    Uses linearised kinematics: ``theta_s = q_1 + ... + q_s`` and ``y_j = sum_{s<=j} L_s
    theta_s`` at the node positions ``s_j = L_1 + ... + L_j`` (base ``y_0 = 0``; the guided tip
    has ``y_n = 0``).

    Parameters
    ----------
    analysis : BucklingAnalysis (or a sequence of Mode)
    lengths : array (n,) or a Chain
    count : int, optional
        Draw only the first ``count`` modes (lowest loads).
    normalize : bool
        Scale each shape to unit peak displacement (the mode's own scale is arbitrary).

    Returns
    -------
    fig : matplotlib.figure.Figure
    ax : matplotlib.axes.Axes

    Notes
    -----
    The stable (lowest) mode is solid, the others dashed; each legend entry gives the mode
    number, label, joint sign pattern and load.
    """
    L = _chain_arrays(lengths)[0]
    mode_list = list(getattr(analysis, "modes", analysis))
    if count is not None:
        if int(count) < 0:
            raise ValueError(f"count must be >= 0, got {count!r}")
        mode_list = mode_list[: int(count)]
    fig, ax, _ = _new_axes(ax, (6.4, 4.0))
    s = np.concatenate([[0.0], np.cumsum(L)])
    for i, md in enumerate(mode_list):
        q = np.asarray(md.angles, dtype=float)
        if q.shape != L.shape:
            raise ValueError(f"mode {i + 1} has {q.size} angles, the chain has {L.size} links")
        yv = _lateral(L, q)
        if normalize:
            peak = np.max(np.abs(yv))
            if peak > 0:
                yv = yv / peak
        stable = bool(getattr(md, "stable", i == 0))
        lab = f"#{i + 1} {md.label} ({_readable_label(md.signs)}), load {md.load:.4g}"
        ax.plot(s, yv, marker="o", markersize=4, linewidth=1.8 if stable else 1.3,
                linestyle="-" if stable else "--", label=lab, gid=GID_MODE)
    ax.axhline(0.0, color="0.6", linewidth=0.6, zorder=0)
    ax.set_xlabel("position along the chain $s$")
    ax.set_ylabel("lateral displacement $y$" + (" (normalised)" if normalize else ""))
    ax.grid(True, alpha=0.3)
    _legend(ax)
    return fig, ax


# --------------------------------------------------------------------------------------------
# energy map (paper Figs. 9, 11, 13, 16)
# --------------------------------------------------------------------------------------------
def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def reduced_energy(
    chain: Any, dx: float, dy: float, free_angles: Any, elbow: int = +1
) -> Tuple[np.ndarray, np.ndarray]:
    """Reduced strain energy over the first ``n - 2`` joint angles (vectorised).

    The last two angles follow from two-link inverse kinematics (paper eq. 9) so that the tip
    sits at ``tip(q0) + (-dx, dy)``; ``elbow=+1`` takes ``sin q_n >= 0``, ``-1`` the other
    sheet.  Spring deflections ``q - q0`` are taken in ``(-pi, pi]``.

    Parameters
    ----------
    free_angles : array (..., n - 2)

    Returns
    -------
    (E, q) : arrays (...) and (..., n); ``E`` is NaN where the target is out of reach.
    """
    L, k, q0 = _chain_arrays(chain)
    n = L.size
    if n < 3:
        raise ValueError(f"the reduced energy needs n >= 3 links, got n = {n}")
    if elbow not in (1, -1):
        raise ValueError(f"elbow must be +1 or -1, got {elbow!r}")
    free = np.asarray(free_angles, dtype=float)
    if free.shape[-1:] != (n - 2,):
        raise ValueError(f"free_angles must end with a dimension of {n - 2}, got {free.shape}")
    target = _tip(L, q0) + np.array([-float(dx), float(dy)])
    qn1, qn, ok = _two_link_ik(L, free, target, float(elbow), slack=1e-12)
    q = np.concatenate([free, _wrap(qn1)[..., None], qn[..., None]], axis=-1)
    dq = _wrap(q - q0)
    E = 0.5 * np.sum(k * dq * dq, axis=-1)
    E = np.where(ok, E, np.nan)
    return E, q


def _eq_style(eq: Any) -> dict:
    kind = getattr(eq, "kind", "min" if eq.stable else "saddle")
    marker = {"min": "o", "saddle": "s", "max": "^"}.get(kind, "o")
    if eq.stable:
        return dict(marker=marker, markerfacecolor="black", markeredgecolor="white")
    return dict(marker=marker, markerfacecolor="white", markeredgecolor="black")


def energy_map(
    chain: Any,
    dx: float,
    dy: float = 0.0,
    equilibria: Optional[Sequence[Any]] = None,
    ax: Any = None,
    grid: int = 201,
    elbow: int = +1,
    span: Optional[float] = None,
    cmap: str = "viridis",
) -> Tuple[Figure, Axes]:
    """Strain energy on the tip constraint, the paper's energy method made visible.

    For ``n = 3``: the energy against the first joint angle ``q_1`` on both elbow branches
    (two lines; Fig. 9).  For ``n = 4``: the reduced energy ``E(q_1, q_2)`` as a filled contour
    on the elbow sheet ``elbow`` (``+1``: ``q_4 > 0``; Figs. 11, 13, 16).  The last two angles
    come from two-link inverse kinematics of the tip target ``tip(q0) + (-dx, dy)``
    (:func:`reduced_energy`); white areas are out of reach.

    Parameters
    ----------
    chain : Chain, chain-like or tuple ``(lengths, stiffness, initial_angles)``
    dx, dy : float
        Tip deflection (``dx = x0 - x`` toward the base, ``dy = y - y0``).
    equilibria : list of Equilibrium, optional
        Marked on the map: stable filled, unstable hollow (circle min, square saddle,
        triangle max), each labelled with its ``label``.  For ``n = 4`` only those on the
        drawn elbow sheet are marked.
    grid : int
        Samples per axis.
    elbow : {+1, -1}
        Elbow sheet of the ``n = 4`` map (the ``n = 3`` plot shows both).
    span : float, optional
        Half-width (rad) of the angle window around ``q0``; default ``pi/2``, widened to
        include the given equilibria.

    Raises
    ------
    ValueError
        If the chain does not have 3 or 4 links, or ``elbow`` is not ``+1``/``-1``.

    Returns
    -------
    fig : matplotlib.figure.Figure
    ax : matplotlib.axes.Axes
    """
    L, k, q0 = _chain_arrays(chain)
    n = L.size
    if n not in (3, 4):
        raise ValueError(f"energy_map draws chains with n = 3 or 4 links, got n = {n}")
    if elbow not in (1, -1):
        raise ValueError(f"elbow must be +1 or -1, got {elbow!r}")
    grid = int(grid)
    if grid < 3:
        raise ValueError(f"grid must be >= 3, got {grid}")
    eqs = list(equilibria) if equilibria is not None else []
    half = float(span) if span is not None else np.pi / 2
    nf = n - 2
    lo = q0[:nf] - half
    hi = q0[:nf] + half
    if span is None:
        for e in eqs:
            qe = np.asarray(e.angles, dtype=float)[:nf]
            lo = np.minimum(lo, qe - 0.15 * half)
            hi = np.maximum(hi, qe + 0.15 * half)
    axes_1d = [np.linspace(lo[i], hi[i], grid) for i in range(nf)]
    title = rf"$d_x$ = {dx:.3g}, $d_y$ = {dy:.3g}"

    if n == 3:
        fig, ax, _ = _new_axes(ax, (6.4, 4.2))
        q1 = axes_1d[0]
        for sheet, ls in ((1, "-"), (-1, "--")):
            E, _ = reduced_energy((L, k, q0), dx, dy, q1[:, None], elbow=sheet)
            ax.plot(q1, E, linestyle=ls, linewidth=1.6, gid=GID_ENERGY,
                    label=rf"elbow {'+' if sheet > 0 else '-'} ($q_3 {'>' if sheet > 0 else '<'} 0$)")
        for e in eqs:
            qe = np.asarray(e.angles, dtype=float)
            ax.plot([qe[0]], [e.energy], linestyle="none", markersize=8, markeredgewidth=1.3,
                    zorder=5, gid=GID_EQUILIBRIUM, label="_nolegend_", **_eq_style(e))
            ax.annotate(_readable_label(e.label), (qe[0], e.energy), xytext=(5, 6), textcoords="offset points",
                        fontsize=8, gid=GID_EQ_TEXT)
        ax.set_xlabel(r"first joint angle $q_1$ (rad)")
        ax.set_ylabel(r"strain energy $E$")
        ax.set_title(title, fontsize=10)
        ax.grid(True, alpha=0.3)
        _legend(ax)
        return fig, ax

    from matplotlib import patheffects

    fig, ax, _ = _new_axes(ax, (6.0, 5.0))
    Q1, Q2 = np.meshgrid(axes_1d[0], axes_1d[1], indexing="xy")
    E, _ = reduced_energy((L, k, q0), dx, dy, np.stack([Q1, Q2], axis=-1), elbow=elbow)
    finite = E[np.isfinite(E)]
    if finite.size == 0:
        ax.text(0.5, 0.5, "target out of reach", transform=ax.transAxes, ha="center")
    else:
        emin = float(finite.min())
        emax = float(np.percentile(finite, 97))
        if not emax > emin:
            emax = emin + 1.0
        levels = emin + (emax - emin) * np.linspace(0.0, 1.0, 26) ** 2  # finer near the minima
        cf = ax.contourf(Q1, Q2, E, levels=levels, cmap=cmap, extend="max")
        ax.contour(Q1, Q2, E, levels=levels[::3], colors="k", linewidths=0.4, alpha=0.35)
        from matplotlib import ticker

        cb = fig.colorbar(cf, ax=ax, label=r"strain energy $E$", spacing="proportional")
        cb.locator = ticker.MaxNLocator(7)
        cb.update_ticks()
    for e in eqs:
        qe = np.asarray(e.angles, dtype=float)
        if elbow * np.sin(qe[-1]) < -1e-9:
            continue  # on the other elbow sheet: not on this map
        ax.plot([qe[0]], [qe[1]], linestyle="none", markersize=9, markeredgewidth=1.4,
                zorder=5, gid=GID_EQUILIBRIUM, label="_nolegend_", **_eq_style(e))
        ax.annotate(_readable_label(e.label), (qe[0], qe[1]), xytext=(6, 6), textcoords="offset points",
                    fontsize=9, fontweight="bold", gid=GID_EQ_TEXT,
                    path_effects=[patheffects.withStroke(linewidth=2.5, foreground="white")])
    ax.set_xlabel(r"$q_1$ (rad)")
    ax.set_ylabel(r"$q_2$ (rad)")
    ax.set_title(title + rf", elbow $q_4 {'>' if elbow > 0 else '<'} 0$", fontsize=10)
    return fig, ax


def optimal_design(design: Any, ax: Any = None) -> Tuple[Any, Any]:
    """Optimal stiffness profile along the chain and its coalesced buckling modes.

    Left: the joint stiffnesses of an :class:`~chainstiff.OptimalDesign` against the joint
    position along the chain (bounds dashed where finite). Right: the node lateral
    displacements of its active modes (unit max-norm), which share the critical load.

    Parameters
    ----------
    design : OptimalDesign
        The result of :func:`chainstiff.optimize_stiffness`.
    ax : pair of matplotlib Axes, optional
        Draw into these (profile, modes); default a new figure.

    Returns
    -------
    (Figure, ndarray of Axes)
    """
    import matplotlib.pyplot as plt

    L = np.asarray(design.lengths, dtype=float)
    k = np.asarray(design.stiffness, dtype=float)
    s = np.concatenate([[0.0], np.cumsum(L)])
    if ax is None:
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    else:
        axes = np.asarray(ax)
        fig = axes.flat[0].figure
    a0, a1 = axes.flat[0], axes.flat[1]
    a0.plot(s[:-1], k, "o-", color="C0", label="optimal $k_i$")
    for b, name in ((design.lower, "lower"), (design.upper, "upper")):
        b = np.asarray(b, dtype=float)
        if np.isfinite(b).all() and b.any():
            a0.plot(s[:-1], b, "--", color="0.5", lw=0.8, label=name)
    a0.set_xlabel("joint position along the chain")
    a0.set_ylabel("joint stiffness")
    a0.set_title(f"cost {design.cost:.6g}, gap {design.duality_gap:.1e}", fontsize=10)
    _legend(a0)
    for j, m in enumerate(design.active_modes):
        y = _lateral(L, np.asarray(m.angles, dtype=float))
        y = y / (np.abs(y).max() or 1.0)
        a1.plot(s, y, "-", color=f"C{j + 1}", label=f"{m.label} mode, load {m.load:.6g}")
    a1.axhline(0, color="k", lw=0.5)
    a1.set_xlabel("position along the chain")
    a1.set_ylabel("lateral displacement (max-norm 1)")
    a1.set_title(f"{len(design.active_modes)} coalesced mode(s)", fontsize=10)
    _legend(a1)
    fig.tight_layout()
    return fig, axes


# --------------------------------------------------------------------------------------------
# bifurcation diagram
# --------------------------------------------------------------------------------------------
GID_BRANCH_STABLE = "chainstiff:branch-stable"
GID_BRANCH_UNSTABLE = "chainstiff:branch-unstable"
GID_SPECIAL = "chainstiff:special-point"
_SPECIAL_MARKERS = {"bifurcation": "o", "fold": "s", "limit-point": "D"}
_DIAGRAM_Y = ("axial_load", "fy", "energy")


def diagram(
    d: Any,
    ax: Any = None,
    y: str = "axial_load",
    show_points: bool = True,
    legend: bool = True,
) -> Tuple[Figure, Axes]:
    """Draw a bifurcation diagram: every branch, stable parts solid, unstable parts dashed,
    special points marked, as continuation tools draw them.

    Parameters
    ----------
    d : BifurcationDiagram
        From :func:`chainstiff.branches` (or the reference twin).
    ax : matplotlib Axes, optional
        Axes to draw into; a new figure is made when omitted.
    y : {"axial_load", "fy", "energy"}
        Quantity on the vertical axis; the horizontal axis is ``dx``.
    show_points : bool
        Mark the special points: bifurcation ``o``, fold ``s``, limit point ``D``.
    legend : bool
        One legend entry per shape (``U``, ``Z``, ``ZU``, ``straight``: a shape's ``+`` and
        ``-`` branches share a colour, their curves coincide in ``(dx, axial load)``), for the
        line styles and for the kinds of points.

    Returns
    -------
    fig : matplotlib.figure.Figure
    ax : matplotlib.axes.Axes

    Notes
    -----
    A segment between two points is drawn solid when both are stable (index 0). The straight
    branch of a straight chain is the vertical line at ``dx = 0``.
    """
    if y not in _DIAGRAM_Y:
        raise ValueError(f"y must be one of {list(_DIAGRAM_Y)}, got {y!r}")
    fig, ax, created = _new_axes(ax, (7.4, 4.6))
    from matplotlib.lines import Line2D

    colours: dict = {}

    def colour(label: str) -> str:
        shape = label.rstrip("+-") or label
        if shape not in colours:
            colours[shape] = "black" if shape == "straight" else f"C{len([c for c in colours if c != 'straight'])}"
        return colours[shape]

    for b in d.branches:
        x = np.asarray(b.dx, dtype=float)
        v = np.asarray(getattr(b, y), dtype=float)
        m = x.shape[0]
        if m == 0:
            continue
        c = colour(b.label)
        seg_stable = np.asarray(b.stable[:-1], dtype=bool) & np.asarray(b.stable[1:], dtype=bool)
        if m == 1:
            ax.plot(x, v, ".", color=c, gid=GID_BRANCH_STABLE if b.stable[0] else GID_BRANCH_UNSTABLE)
            continue
        for a, e, st in _runs(seg_stable, 0, m - 1):
            style = (dict(linestyle="-", linewidth=1.8, gid=GID_BRANCH_STABLE) if st else
                     dict(linestyle="--", linewidth=1.3, alpha=0.8, gid=GID_BRANCH_UNSTABLE))
            ax.plot(x[a:e + 1], v[a:e + 1], color=c, label="_nolegend_", **style)
    if show_points:
        for p in d.points:
            if y == "axial_load":
                yv = float(p.load)
            elif y == "fy":
                yv = float(p.fy)
            else:
                yv = float(p.energy)
            ax.plot([p.dx], [yv], linestyle="none", marker=_SPECIAL_MARKERS.get(p.kind, "*"), markersize=7,
                    markerfacecolor="white", markeredgecolor="black", markeredgewidth=1.1, zorder=5,
                    gid=GID_SPECIAL, label="_nolegend_")
    ax.set_xlabel(_X_LABEL)
    ax.set_ylabel(_Y_LABELS[y])
    ax.grid(True, alpha=0.3)
    if y == "fy":
        ax.axhline(0.0, color="0.6", linewidth=0.6, zorder=0)
    if legend:
        handles = [Line2D([], [], color=c, linewidth=1.8, label=_readable_label(s)) for s, c in colours.items()]
        handles += [Line2D([], [], color="0.3", linestyle="-", linewidth=1.8, label="stable"),
                    Line2D([], [], color="0.3", linestyle="--", linewidth=1.3, label="unstable")]
        kinds = sorted({p.kind for p in d.points}, key=list(_SPECIAL_MARKERS).index) if show_points else []
        handles += [Line2D([], [], linestyle="none", marker=_SPECIAL_MARKERS[k], markerfacecolor="white",
                           markeredgecolor="black", label=k.replace("-", " ")) for k in kinds]
        if handles:  # outside the axes: the branches fill the plot
            ax.legend(handles=handles, fontsize="small", framealpha=0.85, loc="upper left",
                      bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    return fig, ax
