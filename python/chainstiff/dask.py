"""chainstiff on Dask: the batch functions on dask arrays and dask DataFrames, chunked along
rows (``pip install "chainstiff[dask]"``).

Each block of rows is one task that calls the direct function on that block with
``row_offset`` set to the block's first global row, so the numbers are exactly those of the
direct call and an error names the global row (``row 1000005``, not ``row 5``). Blocks run in
parallel on whatever scheduler is active (threads, processes or a ``distributed`` cluster);
within a task the core may use several threads (``threads=``; default 1 per task, since the
scheduler already runs one task per worker thread).

Examples
--------
>>> import numpy as np, dask.array as da, chainstiff.dask as csd
>>> L = da.ones((6, 4), chunks=(2, 4)); K = da.ones((6, 4), chunks=(2, 4))
>>> np.round(csd.critical_forces(L, K).compute(), 4)
array([0.924, 0.924, 0.924, 0.924, 0.924, 0.924])
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

try:
    import dask
    import dask.array as da
except ImportError as e:  # pragma: no cover - exercised only without dask
    raise ImportError('chainstiff.dask needs dask: pip install "chainstiff[dask]" '
                      '(or dask[array,dataframe,distributed])') from e

from ._buckling import buckling_loads as _buckling_loads
from ._buckling import critical_forces as _critical_forces
from ._equilibrium import force_deflection_curves as _force_deflection_curves
from ._options import Follow, OnInvalid

__all__ = ["critical_forces", "buckling_loads", "force_deflection_curves"]


def _first_row(block_info: Any) -> int:
    """Global index of the block's first row (0 while dask probes the function's output)."""
    if not block_info or 0 not in block_info:
        return 0
    return int(block_info[0]["array-location"][0][0])


def _offsets(chunks: tuple) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(chunks)[:-1]]).astype(np.int64)


def _as_pair(lengths: Any, stiffness: Any) -> Any:
    """Dask arrays ``(B, n)`` chunked alike along rows, whole along links."""
    frames = [x for x in (lengths, stiffness) if hasattr(x, "to_dask_array")]
    if frames:
        lengths, stiffness = (x.to_dask_array(lengths=True) if hasattr(x, "to_dask_array") else x
                              for x in (lengths, stiffness))
    L = da.asarray(lengths)
    K = da.asarray(stiffness)
    if L.ndim == 1:
        L = da.broadcast_to(L, K.shape, chunks=(K.chunks[0], (L.shape[0],)))
    if K.ndim == 1:
        K = da.broadcast_to(K, L.shape, chunks=(L.chunks[0], (K.shape[0],)))
    if L.ndim != 2 or K.ndim != 2 or L.shape != K.shape:
        raise ValueError(f"lengths and stiffness must be (B, n) (or one of them (n,)), got "
                         f"{L.shape} and {K.shape}")
    K = K.rechunk({0: L.chunks[0], 1: -1})
    L = L.rechunk({1: -1})
    return L.astype(np.float64), K.astype(np.float64)


def critical_forces(lengths: Any, stiffness: Any, threads: Optional[int] = 1,
                    on_invalid: OnInvalid = "raise") -> Any:
    """:func:`chainstiff.critical_forces` block by block: a lazy ``(B,)`` dask array (a dask
    Series on the DataFrame's index for dask DataFrame input)."""
    index_of = stiffness if hasattr(stiffness, "to_dask_array") else None
    L, K = _as_pair(lengths, stiffness)

    def block(lb: np.ndarray, kb: np.ndarray, block_info: Any = None) -> np.ndarray:
        f = _critical_forces(lb, kb, threads=threads, on_invalid=on_invalid,
                             row_offset=_first_row(block_info))
        return f[:, None]

    # a (B, 1) result then a column view: dropping the link axis instead (drop_axis=1) makes
    # dask concatenate every input block first, a copy of all the input
    out = da.map_blocks(block, L, K, dtype=np.float64, chunks=(L.chunks[0], (1,)))[:, 0]
    if index_of is not None:
        return _to_series(out, index_of)
    return out


def _to_series(arr: Any, like: Any) -> Any:
    import dask.dataframe as dd

    s = dd.from_dask_array(arr, index=like.index)
    return s


def buckling_loads(lengths: Any, stiffness: Any, count: int = 1, threads: Optional[int] = 1,
                   on_invalid: OnInvalid = "raise") -> Any:
    """:func:`chainstiff.buckling_loads` block by block: a lazy ``(B, count)`` dask array."""
    L, K = _as_pair(lengths, stiffness)

    def block(lb: np.ndarray, kb: np.ndarray, block_info: Any = None) -> np.ndarray:
        return _buckling_loads(lb, kb, count=count, threads=threads, on_invalid=on_invalid,
                               row_offset=_first_row(block_info))

    return da.map_blocks(block, L, K, dtype=np.float64, chunks=(L.chunks[0], (count,)))


def force_deflection_curves(lengths: Any, stiffness: Any, initial_angles: Any, dx_values: Any,
                            follow: Follow = "stable", threads: Optional[int] = 1,
                            on_invalid: OnInvalid = "raise", **options: Any) -> Any:
    """:func:`chainstiff.force_deflection_curves` block by block: a list of delayed
    :class:`~chainstiff.Curves`, one per row block (``dask.compute(*blocks)`` gives them in
    order; their rows are the global rows in order)."""
    L, K = _as_pair(lengths, stiffness)
    q0 = None if initial_angles is None else da.asarray(initial_angles).rechunk({0: L.chunks[0], 1: -1})
    offs = _offsets(L.chunks[0])
    Lb, Kb = L.to_delayed().ravel(), K.to_delayed().ravel()
    qb = q0.to_delayed().ravel() if q0 is not None else [None] * len(Lb)
    dx = np.asarray(dx_values, dtype=np.float64)
    out = []
    for i, (lb, kb, q) in enumerate(zip(Lb, Kb, qb)):
        d = dx if dx.ndim == 1 else dx[offs[i]:offs[i] + L.chunks[0][i]]
        out.append(dask.delayed(_curves_block)(
            lb, kb, q, d, follow, threads=threads, on_invalid=on_invalid,
            row_offset=int(offs[i]), **options))
    return out


def _curves_block(lb: Any, kb: Any, q: Any, d: Any, follow: Follow, row_offset: int, **kw: Any) -> Any:
    """One block's curves; their frames name the global rows (``chain`` column)."""
    from ._frames import keep_index

    c = _force_deflection_curves(lb, kb, q, d, follow, row_offset=row_offset, **kw)
    if getattr(c, "_index", None) is None:
        keep_index(c, range(row_offset, row_offset + len(c)))
    return c
