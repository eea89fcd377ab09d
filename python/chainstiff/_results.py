"""Small frozen result objects shared by the Rust-backed API and :mod:`chainstiff.reference`.

They are plain containers (no numerics), so sharing them does not couple the two
implementations.  Arrays stored in them are made read-only (also in pickled and copied
results), and results compare by value (``==``, array-aware and NaN-aware); being mutable-free
containers of arrays, they are not hashable.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass, field, fields
from typing import Any, Iterator, Optional, Sequence, Tuple, Union, overload

import numpy as np

__all__ = ["Mode", "BucklingAnalysis", "Equilibrium", "Event", "Curve", "Curves"]


def _same(a: Any, b: Any) -> bool:
    """Value equality of two field values: arrays by shape and entries, NaN equal to NaN (a
    degenerate tip stiffness is NaN in every copy); tuples entry by entry."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape:
            return False
        if a.dtype.kind in "fc" or b.dtype.kind in "fc":
            return bool(np.array_equal(a, b, equal_nan=True))
        return bool(np.array_equal(a, b))
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return True
    return bool(a == b)


class _Value:
    """Value semantics of the frozen result classes.

    - ``==`` compares every field by value (arrays entry by entry, NaN equal to NaN), so a
      copy or an unpickled result equals its original. Results are not hashable (they hold
      arrays, like NumPy arrays themselves).
    - Pickling and copying rebuild the object through its constructor, so the arrays of the
      copy are read-only like the original's.
    """

    __slots__ = ()

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        return all(_same(getattr(self, f.name), getattr(other, f.name)) for f in fields(self))  # type: ignore[arg-type]

    def __ne__(self, other: object) -> bool:
        eq = self.__eq__(other)
        return eq if eq is NotImplemented else not eq

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self) -> Tuple[Any, ...]:
        args = tuple(getattr(self, f.name) for f in fields(self))  # type: ignore[arg-type]
        names = {f.name for f in fields(self)}  # type: ignore[arg-type]
        extra = {k: v for k, v in getattr(self, "__dict__", {}).items() if k not in names}
        return (type(self), args, extra) if extra else (type(self), args)

    def __setstate__(self, state: "dict[str, Any]") -> None:
        # what a result carries besides its fields (the caller's index of a batch)
        for k, v in state.items():
            object.__setattr__(self, k, v)


def _frozen(a: object, dtype: type = float) -> np.ndarray:
    if (
        type(a) is np.ndarray
        and a.dtype == dtype
        and not a.flags.writeable
        and (a.flags.owndata or type(a.base).__name__ == "PySliceContainer")
    ):
        return a  # already read-only, and no other array shares its memory (fresh from the core)
    arr: np.ndarray = np.array(a, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


_CURVE_ARRAYS = ("dx", "dy", "fx", "fy", "axial_load", "energy", "angles", "stiffness")


def _freeze_curve_arrays(obj: "Curve | Curves") -> None:
    """Read-only copies of the per-point arrays of a Curve or Curves (frozen dataclasses)."""
    for name in _CURVE_ARRAYS:
        object.__setattr__(obj, name, _frozen(getattr(obj, name)))
    object.__setattr__(obj, "stable", _frozen(obj.stable, dtype=bool))


def _g(v: float, digits: int = 4) -> str:
    """A float with ``digits`` significant digits; ``-0`` prints as ``0``."""
    return f"{v + 0.0:.{digits}g}"


def _html_table(caption: str, header: Tuple[str, ...], rows: "list[Tuple[Any, ...]]") -> str:
    """A small HTML table for Jupyter's rich display (escaped text cells)."""
    import html

    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows
    )
    return (
        f"<table><caption style='text-align:left'><b>{html.escape(caption)}</b></caption>"
        f"<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
    )


def _events_rows(events: "Tuple[Event, ...]", chain: Optional[int] = None) -> "list[Tuple[Any, ...]]":
    rows = []
    for e in events:
        row: Tuple[Any, ...] = (e.kind, _g(e.dx, 6), _g(e.axial_load, 6), _g(e.stiffness_before),
                                _g(e.stiffness_after), f"{e.label_before} → {e.label_after}".strip(" →"))
        rows.append(row if chain is None else (chain, *row))
    return rows


_EVENT_HEADER = ("kind", "dx", "axial load", "stiffness before", "stiffness after", "shape")


def _fmt(a: np.ndarray, digits: int = 4) -> str:
    # No suppress_small: tiny entries (lengths of 1e-7) print in scientific notation, not as 0.
    return np.array2string(np.asarray(a), precision=digits, separator=", ")


@dataclass(frozen=True, repr=False, eq=False)
class Mode(_Value):
    """One buckling mode of a straight chain .

    Attributes
    ----------
    load : float
        Axial (compressive) load at which this mode is an equilibrium, force units.
    angles : ndarray, shape (n,)
        Joint angles of the mode; ``(angles, transverse_reaction)`` has unit norm and the
        first non-zero angle is positive.
    transverse_reaction : float
        ``fy`` of the tip force for this shape (same scaling as ``angles``).
    energy_factor : float
        Eq. 39, ``sum k q^2 / sum L_s (sum_{j<=s} q_j)^2``; equals ``load``.
    half_waves : int
        1 + number of sign changes of the node lateral displacements.
    signs : str
        Joint-angle sign pattern, e.g. ``"+---"``.
    label : str
        ``"U"`` (one half-wave), ``"Z"`` (alternating joint signs) or ``"ZU"``.
    stable : bool
        True only for the lowest mode.
    """

    load: float
    angles: np.ndarray
    transverse_reaction: float
    energy_factor: float
    half_waves: int
    signs: str
    label: str
    stable: bool

    def __post_init__(self) -> None:
        object.__setattr__(self, "angles", _frozen(self.angles))

    def __repr__(self) -> str:
        return (
            f"Mode(load={self.load:.6g}, label={self.label!r}, signs={self.signs!r}, "
            f"half_waves={self.half_waves}, stable={self.stable}, "
            f"angles={_fmt(self.angles)}, transverse_reaction={self.transverse_reaction:.4g})"
        )


@dataclass(frozen=True, repr=False, eq=False)
class BucklingAnalysis(_Value):
    """Buckling analysis of a straight chain: the critical force and the modes, lowest load first.

    ``eigenvalues`` holds the ``n + 1`` eigenvalues of ``B^-1 A`` (eq. 34) for
    ``method="paper"`` and is ``None`` otherwise.
    """

    critical_force: float
    modes: Tuple[Mode, ...]
    method: str
    eigenvalues: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "modes", tuple(self.modes))
        if self.eigenvalues is not None:
            object.__setattr__(self, "eigenvalues", _frozen(self.eigenvalues))

    @property
    def loads(self) -> np.ndarray:
        """Buckling loads of all returned modes, ascending."""
        return _frozen([m.load for m in self.modes])

    def __len__(self) -> int:
        return len(self.modes)

    def _repr_html_(self) -> str:
        rows: "list[Tuple[Any, ...]]" = [
            (i + 1, _g(m.load, 10), m.label, m.signs, m.half_waves, "stable" if m.stable else "unstable")
            for i, m in enumerate(self.modes[:50])
        ]
        if len(self.modes) > 50:
            rows.append(("…", f"{len(self.modes) - 50} more", "", "", "", ""))
        return _html_table(
            f"BucklingAnalysis: critical force {_g(self.critical_force, 10)} (method {self.method!r}, "
            f"{len(self.modes)} modes)",
            ("mode", "load", "label", "signs", "half-waves", "stability"), rows)

    def __repr__(self) -> str:
        lines = [
            f"BucklingAnalysis(critical_force={self.critical_force:.6g}, method={self.method!r}, "
            f"{len(self.modes)} modes)"
        ]
        for i, m in enumerate(self.modes[:8]):
            lines.append(
                f"  #{i + 1}: load={m.load:.6g} {m.label:<2} {m.signs} "
                f"{'stable' if m.stable else 'unstable'}"
            )
        if len(self.modes) > 8:
            lines.append(f"  ... {len(self.modes) - 8} more")
        return "\n".join(lines)


@dataclass(frozen=True, repr=False, eq=False)
class Equilibrium(_Value):
    """An equilibrium of a loaded chain .

    Attributes
    ----------
    angles : ndarray, shape (n,)
        Joint angles ``q`` (radians).
    fx, fy : float
        External tip force in the base frame (compression: ``fx < 0``).
    axial_load : float
        ``-fx`` (positive in compression).
    energy : float
        Strain energy ``1/2 sum k (q - q0)^2``.
    kind : str
        ``"min"``, ``"saddle"`` or ``"max"`` of the energy on the constraint (displacement
        control), or of the potential energy (force control).
    stable : bool
        ``kind == "min"``.
    label : str
        Shape label with its side: ``"U+"``, ``"Z-"``, ``"ZU+"``, or ``"straight"``.
    dx, dy : float
        Tip deflection ``x0 - x`` and ``y - y0``.
    tip_stiffness : ndarray, shape (2, 2)
        ``d F / d tip`` at this equilibrium (from the KKT sensitivities); NaN where the
        equilibrium is degenerate.
    """

    angles: np.ndarray
    fx: float
    fy: float
    axial_load: float
    energy: float
    kind: str
    stable: bool
    label: str
    dx: float
    dy: float
    tip_stiffness: np.ndarray = field(default_factory=lambda: np.full((2, 2), np.nan))

    def __post_init__(self) -> None:
        object.__setattr__(self, "angles", _frozen(self.angles))
        object.__setattr__(self, "tip_stiffness", _frozen(self.tip_stiffness))

    def __repr__(self) -> str:
        return (
            f"Equilibrium(label={self.label!r}, kind={self.kind!r}, stable={self.stable}, "
            f"axial_load={self.axial_load:.6g}, fy={self.fy:.4g}, energy={self.energy:.6g}, "
            f"dx={self.dx:.4g}, dy={self.dy:.4g}, angles={_fmt(self.angles)})"
        )


@dataclass(frozen=True, repr=False, eq=False)
class Event(_Value):
    """An event on a force-deflection curve .

    ``kind`` is ``"bifurcation"``, ``"buckling"``, ``"snap"``, ``"quasi-buckling"`` or
    ``"limit-point"`` (see the theory page for each criterion);
    ``index`` is the curve point at which the event is recorded (the first point after it).
    """

    kind: str
    index: int
    dx: float
    axial_load: float
    stiffness_before: float
    stiffness_after: float
    angles_before: np.ndarray
    angles_after: np.ndarray
    label_before: str = ""
    label_after: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "angles_before", _frozen(self.angles_before))
        object.__setattr__(self, "angles_after", _frozen(self.angles_after))

    def __repr__(self) -> str:
        shape = f", {self.label_before}->{self.label_after}" if self.label_before else ""
        return (
            f"Event({self.kind!r} at dx={self.dx:.5g}, axial_load={self.axial_load:.5g}, "
            f"stiffness {self.stiffness_before:.4g} -> {self.stiffness_after:.4g}{shape})"
        )


@dataclass(frozen=True, repr=False, eq=False)
class Curve(_Value):
    """A force-deflection curve: per-point arrays (length m) and the events found on it."""

    dx: np.ndarray
    dy: np.ndarray
    fx: np.ndarray
    fy: np.ndarray
    axial_load: np.ndarray
    energy: np.ndarray
    angles: np.ndarray
    stiffness: np.ndarray
    stable: np.ndarray
    labels: Tuple[str, ...]
    events: Tuple[Event, ...]
    follow: str

    def __post_init__(self) -> None:
        _freeze_curve_arrays(self)
        object.__setattr__(self, "labels", tuple(self.labels))
        object.__setattr__(self, "events", tuple(self.events))

    def __len__(self) -> int:
        return int(self.dx.shape[0])

    def _repr_html_(self) -> str:
        m = len(self)
        if m == 0:
            return _html_table(f"Curve (follow {self.follow!r}): no points", _EVENT_HEADER, [])
        caption = (f"Curve (follow {self.follow!r}): {m} points, dx {_g(self.dx[0])} to {_g(self.dx[-1])}, "
                   f"axial load {_g(np.nanmin(self.axial_load))} to {_g(np.nanmax(self.axial_load))}, "
                   f"{len(self.events)} events")
        return _html_table(caption, _EVENT_HEADER, _events_rows(self.events))

    def __repr__(self) -> str:
        m = len(self)
        if m == 0:
            return f"Curve(follow={self.follow!r}, 0 points)"
        ev = ", ".join(f"{e.kind}@{_g(e.dx)}" for e in self.events) or "none"
        return (
            f"Curve(follow={self.follow!r}, {m} points, dx {_g(self.dx[0])} to {_g(self.dx[-1])}, "
            f"axial_load {_g(np.nanmin(self.axial_load))} to {_g(np.nanmax(self.axial_load))}, "
            f"events: {ev})"
        )

    def to_frame(self):  # type: ignore[no-untyped-def]
        """Tidy pandas table, one row per point (pandas: ``pip install "chainstiff[io]"``)."""
        from ._frames import curve_frame
        return curve_frame(self)

    def events_frame(self):  # type: ignore[no-untyped-def]
        """Pandas table of the events, one row each: kind, point, dx, axial_load, stiffnesses, labels."""
        from ._frames import curve_events_frame
        return curve_events_frame(self)


@dataclass(frozen=True, repr=False, eq=False)
class Curves(_Value):
    """Force-deflection curves of ``B`` chains on one sweep: ``(B, m)`` arrays (``angles`` is
    ``(B, m, n)``), per-chain ``labels`` and ``events``. ``curves[b]`` is chain ``b``'s
    :class:`Curve`, ``curves[i:j]`` the :class:`Curves` of chains ``i..j``; iterating yields
    the curves in order."""

    dx: np.ndarray
    dy: np.ndarray
    fx: np.ndarray
    fy: np.ndarray
    axial_load: np.ndarray
    energy: np.ndarray
    angles: np.ndarray
    stiffness: np.ndarray
    stable: np.ndarray
    labels: Tuple[Tuple[str, ...], ...]
    events: Tuple[Tuple[Event, ...], ...]
    follow: str

    def __post_init__(self) -> None:
        _freeze_curve_arrays(self)
        object.__setattr__(self, "labels", tuple(tuple(lb) for lb in self.labels))
        object.__setattr__(self, "events", tuple(tuple(ev) for ev in self.events))

    def __len__(self) -> int:
        return int(self.fx.shape[0])

    @overload
    def __getitem__(self, b: int) -> Curve: ...
    @overload
    def __getitem__(self, b: slice) -> "Curves": ...
    def __getitem__(self, b: Union[int, slice]) -> "Curve | Curves":
        """``curves[b]``: chain ``b``'s :class:`Curve`; ``curves[i:j:k]``: a :class:`Curves` of
        those chains. Other indices (lists, arrays, tuples) are a ``TypeError``."""
        if isinstance(b, slice):
            return Curves(
                dx=self.dx[b], dy=self.dy[b], fx=self.fx[b], fy=self.fy[b],
                axial_load=self.axial_load[b], energy=self.energy[b], angles=self.angles[b],
                stiffness=self.stiffness[b], stable=self.stable[b], labels=self.labels[b],
                events=self.events[b], follow=self.follow,
            )
        if isinstance(b, (bool, np.bool_)) or not hasattr(b, "__index__"):
            raise TypeError(
                "Curves indices must be integers (one chain's Curve) or slices (a Curves), "
                f"got {type(b).__name__}"
            )
        b = operator.index(b)
        if not -len(self) <= b < len(self):
            raise IndexError(f"curve index {b} out of range for {len(self)} curves")
        return Curve(
            dx=self.dx[b], dy=self.dy[b], fx=self.fx[b], fy=self.fy[b],
            axial_load=self.axial_load[b], energy=self.energy[b], angles=self.angles[b],
            stiffness=self.stiffness[b], stable=self.stable[b], labels=self.labels[b],
            events=self.events[b], follow=self.follow,
        )

    def __iter__(self) -> Iterator[Curve]:
        return (self[b] for b in range(len(self)))

    @classmethod
    def concatenate(cls, parts: "Sequence[Curves]") -> "Curves":
        """The chains of ``parts`` (curves of one sweep and policy) in order, as one
        :class:`Curves`."""
        arrays = {name: np.concatenate([getattr(p, name) for p in parts])
                  for name in (*_CURVE_ARRAYS, "stable")}
        return cls(**arrays, labels=tuple(lb for p in parts for lb in p.labels),
                   events=tuple(ev for p in parts for ev in p.events), follow=parts[0].follow)

    def _event_counts(self) -> str:
        counts: "dict[str, int]" = {}
        for ev in self.events:
            for e in ev:
                counts[e.kind] = counts.get(e.kind, 0) + 1
        return ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) or "no events"

    def _repr_html_(self) -> str:
        m = self.fx.shape[1] if self.fx.ndim == 2 else 0
        rows = [r for b, ev in enumerate(self.events[:200]) for r in _events_rows(ev, b)]
        caption = (f"Curves (follow {self.follow!r}): {len(self)} chains x {m} points; "
                   f"events: {self._event_counts()}")
        return _html_table(caption, ("chain", *_EVENT_HEADER), rows[:500])

    def __repr__(self) -> str:
        m = self.fx.shape[1] if self.fx.ndim == 2 else 0
        finite = bool(np.isfinite(self.axial_load).any())
        lo = _g(float(np.nanmin(self.axial_load))) if finite else "-"
        hi = _g(float(np.nanmax(self.axial_load))) if finite else "-"
        return (f"Curves(follow={self.follow!r}, {len(self)} chains x {m} points, axial_load {lo} to {hi}, "
                f"events: {self._event_counts()})")

    def to_frame(self, index=None):  # type: ignore[no-untyped-def]
        """Tidy pandas table, one row per chain and point; ``chain`` is the input's index."""
        from ._frames import curves_frame
        return curves_frame(self, index)

    def events_frame(self, index=None):  # type: ignore[no-untyped-def]
        """Pandas table of every chain's events, one row each, with the ``chain`` column."""
        from ._frames import curves_events_frame
        return curves_events_frame(self, index)
