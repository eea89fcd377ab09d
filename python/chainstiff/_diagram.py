"""The frozen results of :func:`chainstiff.branches`: :class:`Branch`, :class:`SpecialPoint` and
:class:`BifurcationDiagram`.

Plain containers (no numerics), shared by the Rust-backed API and :mod:`chainstiff.reference`,
with the conventions of :mod:`chainstiff._results`: frozen dataclasses, read-only arrays (also
in pickled and copied results), value equality (``==``, array- and NaN-aware), not hashable.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterator, Tuple

import numpy as np

from ._results import _frozen, _g, _html_table, _Value

__all__ = ["Branch", "SpecialPoint", "BifurcationDiagram"]

#: The kinds of special points.
KINDS = ("bifurcation", "fold", "limit-point")
#: Why a branch ends.
ENDS = ("dx-max", "dx-min", "load-max", "closed", "joins", "max-points", "stalled", "last-mode")


@dataclass(frozen=True, repr=False, eq=False)
class Branch(_Value):
    """One branch of a :class:`BifurcationDiagram`: per-point arrays (length ``m``) in the order
    of continuation.

    Attributes
    ----------
    dx : ndarray, shape (m,)
        Tip deflection ``x0 - x`` (the tip stays on ``y = y0``).
    fx, fy : ndarray, shape (m,)
        Tip force in the base frame (compression: ``fx < 0``).
    axial_load : ndarray, shape (m,)
        ``-fx``.
    energy : ndarray, shape (m,)
        Strain energy ``1/2 sum k (q - q0)^2``.
    angles : ndarray, shape (m, n)
        Joint angles ``q`` at each point.
    stiffness : ndarray, shape (m,)
        Tangent stiffness ``d axial_load / d dx`` along the branch: ``inf`` on a straight shape
        and at a fold, ``0`` at a limit point.
    index : ndarray of int, shape (m,)
        Stability index: the number of unstable directions (negative eigenvalues of the reduced
        Hessian ``Z^T H Z``); ``0`` is stable. At a special point, the smaller of the two sides.
    stable : ndarray of bool, shape (m,)
        ``index == 0``.
    label : str
        The shape of most of the branch's points (``"U+"``, ``"Z-"``, ``"ZU+"``, ``"straight"``).
    labels : tuple of str
        The shape label of each point.
    end : str
        Why the branch ends at its last point: ``"dx-max"``, ``"dx-min"`` (the window's
        edges), ``"load-max"`` (``|axial_load|`` reached ``load_max``), ``"closed"`` (back at
        its first point), ``"joins"`` (at a bifurcation point found earlier, from which the
        rest is traced), ``"last-mode"`` (a straight chain's straight branch, above its last
        traced buckling load), ``"max-points"`` or ``"stalled"`` (cut short).
    """

    dx: np.ndarray
    fx: np.ndarray
    fy: np.ndarray
    axial_load: np.ndarray
    energy: np.ndarray
    angles: np.ndarray
    stiffness: np.ndarray
    index: np.ndarray
    stable: np.ndarray
    label: str
    labels: Tuple[str, ...]
    end: str

    def __post_init__(self) -> None:
        for name in ("dx", "fx", "fy", "axial_load", "energy", "angles", "stiffness"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        object.__setattr__(self, "index", _frozen(self.index, dtype=np.int64))
        object.__setattr__(self, "stable", _frozen(self.stable, dtype=bool))
        object.__setattr__(self, "labels", tuple(self.labels))

    def __len__(self) -> int:
        return int(self.dx.shape[0])

    def _summary(self) -> str:
        m = len(self)
        if m == 0:
            return f"{self.label}, 0 points"
        idx = sorted({int(i) for i in self.index})
        stab = ("stable" if idx == [0] else "unstable" if 0 not in idx else "stable and unstable")
        return (f"{self.label}, {m} points, dx {_g(self.dx[0])} to {_g(self.dx[-1])}, axial_load "
                f"{_g(self.axial_load[0])} to {_g(self.axial_load[-1])}, index "
                f"{'/'.join(str(i) for i in idx)} ({stab}), end {self.end!r}")

    def __repr__(self) -> str:
        return f"Branch({self._summary()})"

    def to_frame(self):  # type: ignore[no-untyped-def]
        """Tidy pandas table, one row per point: ``point, dx, fx, fy, axial_load, energy,
        stiffness, index, stable, label`` and the angles ``q1 .. qn``."""
        from ._frames import require_pandas

        pd = require_pandas()
        return pd.DataFrame(_branch_columns(self))


@dataclass(frozen=True, repr=False, eq=False)
class SpecialPoint(_Value):
    """A special point of a :class:`BifurcationDiagram`, located on its branch by solving the
    augmented system (the branch equations and a test function that vanishes there).

    Attributes
    ----------
    kind : str
        ``"bifurcation"`` (two branches cross; the stability index changes by one along
        each), ``"fold"`` (the branch turns back in ``dx``; the index changes by one) or
        ``"limit-point"`` (the load is extremal along the branch: the tangent stiffness passes
        zero).
    dx : float
        Deflection of the point.
    load : float
        Axial load ``-fx`` of the point.
    fx, fy : float
        Tip force.
    angles : ndarray, shape (n,)
        Joint angles.
    energy : float
        Strain energy.
    branches : tuple of int
        Indices into :attr:`BifurcationDiagram.branches` of the branches through the point.
    """

    kind: str
    dx: float
    load: float
    fx: float
    fy: float
    angles: np.ndarray
    energy: float
    branches: Tuple[int, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "angles", _frozen(self.angles))
        object.__setattr__(self, "branches", tuple(int(b) for b in self.branches))

    def __repr__(self) -> str:
        return (f"SpecialPoint({self.kind!r} at dx={self.dx:.6g}, load={self.load:.6g}, "
                f"branches {list(self.branches)})")


@dataclass(frozen=True, repr=False, eq=False)
class BifurcationDiagram(_Value):
    """Every equilibrium branch of a chain in a deflection window, and their special points.

    ``d.branches[i]`` is a :class:`Branch`; ``d.points`` are the :class:`SpecialPoint` s (by
    deflection, then load), each naming the indices of the branches through it. ``len(d)`` is
    the number of branches; iterating yields them. ``dx_min``, ``dx_max`` and ``load_max`` are
    the window the branches were followed in.
    """

    branches: Tuple[Branch, ...]
    points: Tuple[SpecialPoint, ...]
    dx_min: float
    dx_max: float
    load_max: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "branches", tuple(self.branches))
        object.__setattr__(self, "points", tuple(self.points))

    def __len__(self) -> int:
        return len(self.branches)

    def __iter__(self) -> Iterator[Branch]:
        return iter(self.branches)

    def _counts(self) -> str:
        counts = {k: sum(p.kind == k for p in self.points) for k in KINDS}
        return ", ".join(f"{v} {k}{'s' if v != 1 else ''}" for k, v in counts.items() if v) or "no special points"

    def __repr__(self) -> str:
        lines = [f"BifurcationDiagram({len(self.branches)} branches, {self._counts()}; dx {_g(self.dx_min)} "
                 f"to {_g(self.dx_max)}, |load| <= {_g(self.load_max)})"]
        for i, b in enumerate(self.branches[:12]):
            lines.append(f"  #{i}: {b._summary()}")
        if len(self.branches) > 12:
            lines.append(f"  ... {len(self.branches) - 12} more branches")
        for p in self.points[:12]:
            lines.append(f"  {p.kind} at dx={_g(p.dx, 6)}, load={_g(p.load, 6)}, branches {list(p.branches)}")
        if len(self.points) > 12:
            lines.append(f"  ... {len(self.points) - 12} more special points")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        rows: "list[Tuple[Any, ...]]" = []
        for i, b in enumerate(self.branches[:200]):
            idx = sorted({int(j) for j in b.index})
            rows.append((i, b.label, len(b), _g(b.dx[0]) if len(b) else "", _g(b.dx[-1]) if len(b) else "",
                         "/".join(str(j) for j in idx), b.end))
        table = _html_table(f"BifurcationDiagram: {len(self.branches)} branches, {self._counts()}",
                            ("branch", "shape", "points", "dx from", "dx to", "index", "end"), rows)
        prow = [(p.kind, _g(p.dx, 8), _g(p.load, 8), ", ".join(str(b) for b in p.branches))
                for p in self.points[:200]]
        return table + _html_table("special points", ("kind", "dx", "load", "branches"), prow)

    def to_frame(self):  # type: ignore[no-untyped-def]
        """Tidy pandas table, one row per point of every branch: ``branch`` (its index),
        ``point``, ``dx, fx, fy, axial_load, energy, stiffness, index, stable, label`` and the
        angles ``q1 .. qn`` (pandas: ``pip install "chainstiff[io]"``)."""
        from ._frames import require_pandas

        pd = require_pandas()
        parts = []
        for i, b in enumerate(self.branches):
            cols = _branch_columns(b)
            parts.append(pd.DataFrame({"branch": np.full(len(b), i, dtype=np.int64), **cols}))
        if not parts:
            return pd.DataFrame({"branch": np.zeros(0, dtype=np.int64)})
        return pd.concat(parts, ignore_index=True)

    def points_frame(self):  # type: ignore[no-untyped-def]
        """Pandas table of the special points, one row each: ``kind, dx, load, fx, fy, energy,
        branches`` (the branch indices as a tuple)."""
        from ._frames import require_pandas

        pd = require_pandas()
        return pd.DataFrame({
            "kind": np.array([p.kind for p in self.points], dtype=object),
            "dx": np.array([p.dx for p in self.points], dtype=np.float64),
            "load": np.array([p.load for p in self.points], dtype=np.float64),
            "fx": np.array([p.fx for p in self.points], dtype=np.float64),
            "fy": np.array([p.fy for p in self.points], dtype=np.float64),
            "energy": np.array([p.energy for p in self.points], dtype=np.float64),
            "branches": np.array([p.branches for p in self.points] + [()], dtype=object)[:-1],
        })


def _branch_columns(b: Branch) -> dict:
    m = len(b)
    cols = {
        "point": np.arange(m, dtype=np.int64),
        "dx": b.dx, "fx": b.fx, "fy": b.fy, "axial_load": b.axial_load, "energy": b.energy,
        "stiffness": b.stiffness, "index": b.index, "stable": b.stable,
        "label": np.array(b.labels, dtype=object) if m else np.zeros(0, dtype=object),
    }
    n = b.angles.shape[1] if b.angles.ndim == 2 else 0
    for j in range(n):
        cols[f"q{j + 1}"] = b.angles[:, j]
    return cols
