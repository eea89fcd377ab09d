"""Tidy (long-form) pandas tables of force-deflection curves and their events.

One row per curve point (``chain, point, dx, fx, fy, axial_load, energy, stiffness, stable,
label``) or per event (``chain, kind, point, dx, axial_load, stiffness_before,
stiffness_after, label_before, label_after``), the shape that ``groupby``, plotting
libraries and Parquet files expect. The values are the result's arrays, unchanged.

``chain`` is the row of the batch: the caller's index when the curves were computed from
DataFrame rows (a MultiIndex gives one column per level), else ``0 .. B-1``. pandas is an
optional dependency (``pip install "chainstiff[io]"``).
"""

from __future__ import annotations

from typing import Any, Iterable, List, Optional, Sequence

import numpy as np

__all__ = ["curve_frame", "curves_frame", "curve_events_frame", "curves_events_frame"]

#: Per-point columns, in order (after ``chain`` for a batch).
POINT_COLUMNS = ("point", "dx", "fx", "fy", "axial_load", "energy", "stiffness", "stable", "label")
#: Per-event columns, in order (after ``chain`` for a batch).
EVENT_COLUMNS = ("kind", "point", "dx", "axial_load", "stiffness_before", "stiffness_after",
                 "label_before", "label_after")

_PANDAS_HINT = 'tidy tables need pandas: pip install "chainstiff[io]" (or pandas)'


def require_pandas() -> Any:
    """pandas, or an ImportError that says how to install it."""
    try:
        import pandas
    except ImportError:
        raise ImportError(f"pandas is missing; {_PANDAS_HINT}") from None
    return pandas


def _strings(values: Iterable[str]) -> np.ndarray:
    return np.array(list(values), dtype=object)


def _point_columns(dx: np.ndarray, fx: np.ndarray, fy: np.ndarray, axial_load: np.ndarray,
                   energy: np.ndarray, stiffness: np.ndarray, stable: np.ndarray,
                   labels: Sequence[str], m: int, count: int) -> dict:
    return {
        "point": np.tile(np.arange(m, dtype=np.int64), count),
        "dx": np.asarray(dx, dtype=np.float64).ravel(),
        "fx": np.asarray(fx, dtype=np.float64).ravel(),
        "fy": np.asarray(fy, dtype=np.float64).ravel(),
        "axial_load": np.asarray(axial_load, dtype=np.float64).ravel(),
        "energy": np.asarray(energy, dtype=np.float64).ravel(),
        "stiffness": np.asarray(stiffness, dtype=np.float64).ravel(),
        "stable": np.asarray(stable, dtype=bool).ravel(),
        "label": _strings(labels),
    }


def _event_columns(events: Sequence[Any]) -> dict:
    return {
        "kind": _strings(e.kind for e in events),
        "point": np.array([e.index for e in events], dtype=np.int64),
        "dx": np.array([e.dx for e in events], dtype=np.float64),
        "axial_load": np.array([e.axial_load for e in events], dtype=np.float64),
        "stiffness_before": np.array([e.stiffness_before for e in events], dtype=np.float64),
        "stiffness_after": np.array([e.stiffness_after for e in events], dtype=np.float64),
        "label_before": _strings(e.label_before for e in events),
        "label_after": _strings(e.label_after for e in events),
    }


def _chain_columns(pd: Any, index: Any, count: int, repeats: np.ndarray) -> Any:
    """The ``chain`` column(s): the caller's index (or ``0 .. count-1``), each entry repeated."""
    if index is None:
        index = pd.RangeIndex(count, name="chain")
    elif len(index) != count:
        raise ValueError(f"index has {len(index)} entries for {count} curves")
    rep = index.repeat(repeats)
    if isinstance(rep, pd.MultiIndex):
        names = [nm if nm is not None else f"chain_{i}" for i, nm in enumerate(rep.names)]
        return rep.set_names(names).to_frame(index=False)
    return pd.DataFrame({"chain": rep.to_numpy()})


def _frame(pd: Any, columns: dict, chain: Any = None) -> Any:
    body = pd.DataFrame(columns)
    if chain is None:
        return body
    body.index = chain.index
    return pd.concat([chain, body], axis=1)


def curve_frame(curve: Any) -> Any:
    """One row per point of a :class:`~chainstiff.Curve` (see the module notes)."""
    pd = require_pandas()
    m = len(curve)
    return _frame(pd, _point_columns(curve.dx, curve.fx, curve.fy, curve.axial_load, curve.energy,
                                     curve.stiffness, curve.stable, curve.labels, m, 1))


def curves_frame(curves: Any, index: Any = None) -> Any:
    """One row per point of each curve of a :class:`~chainstiff.Curves`, chain by chain."""
    pd = require_pandas()
    B = len(curves)
    m = int(curves.fx.shape[1]) if curves.fx.ndim == 2 else 0
    labels: List[str] = [lb for row in curves.labels for lb in row]
    cols = _point_columns(curves.dx, curves.fx, curves.fy, curves.axial_load, curves.energy,
                          curves.stiffness, curves.stable, labels, m, B)
    chain = _chain_columns(pd, _index_of(curves, index), B, np.full(B, m, dtype=np.int64))
    return _frame(pd, cols, chain)


def curve_events_frame(curve: Any) -> Any:
    """One row per event of a :class:`~chainstiff.Curve`."""
    pd = require_pandas()
    return _frame(pd, _event_columns(curve.events))


def curves_events_frame(curves: Any, index: Any = None) -> Any:
    """One row per event of each curve of a :class:`~chainstiff.Curves`, chain by chain."""
    pd = require_pandas()
    counts = np.array([len(ev) for ev in curves.events], dtype=np.int64)
    flat = [e for ev in curves.events for e in ev]
    chain = _chain_columns(pd, _index_of(curves, index), len(curves), counts)
    return _frame(pd, _event_columns(flat), chain)


def _index_of(curves: Any, index: Optional[Any]) -> Any:
    """``index`` if given, else the index of the DataFrame rows the curves came from."""
    if index is not None:
        pd = require_pandas()
        return index if isinstance(index, pd.Index) else pd.Index(index)
    kept = getattr(curves, "_index", None)
    if kept is not None and not isinstance(kept, require_pandas().Index):
        kept = require_pandas().Index(kept)  # global row numbers of a block (chainstiff.dask)
    return kept


def keep_index(curves: Any, index: Any) -> Any:
    """Records the caller's row index on a :class:`~chainstiff.Curves` (for its frames)."""
    if index is not None:
        object.__setattr__(curves, "_index", index)
    return curves
