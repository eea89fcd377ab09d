"""Array handling shared by the batch functions: pandas input, NumPy broadcasting of
``(..., n)`` stacks, argument checks, and results shaped (and indexed) like the input.

The batch kernels of the core take C-contiguous ``(B, n)`` float arrays; everything here turns
what users hold (lists, ``(n,)`` shared geometry with ``(B, n)`` stiffnesses, ``(..., n)``
stacks, DataFrames with nullable columns) into that, and the ``(B, ...)`` results back into
the caller's shape: ``(...)`` for a stack, a Series / DataFrame with the input's index.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any, Optional, Tuple

import numpy as np

from ._errors import InvalidInputError

__all__ = [
    "Rows", "as_rows", "check_threads", "check_row_offset", "shape_like", "is_pandas"]


def is_pandas(obj: Any) -> bool:
    """A pandas DataFrame or Series (without importing pandas)."""
    mod = type(obj).__module__
    return (mod == "pandas" or mod.startswith("pandas.")) and hasattr(obj, "index") and hasattr(obj, "to_numpy")


#: dtype kinds that are not real numbers: bool, complex, timedelta, datetime, bytes, str, void.
_NOT_REAL = "bcmMSUV"


def _to_float(obj: Any, name: str) -> np.ndarray:
    """``obj`` as a float64 array; pandas missing values (``pd.NA``, ``None``, ``NaN``) become NaN
    (invalid input, which the core names, or NaN rows under ``on_invalid="nan"``)."""
    try:
        if is_pandas(obj):
            return np.asarray(obj.to_numpy(dtype=np.float64, na_value=np.nan), dtype=np.float64)
        arr = np.asarray(obj)
        if arr.dtype.kind in _NOT_REAL:
            # complex parts would be dropped, dates and bools read as numbers: refuse them
            raise InvalidInputError(f"{name} must be an array of real numbers, got dtype {arr.dtype}")
        if arr.dtype.kind == "O":
            # as the core does: real numbers only (Fraction yes; Decimal, None, str, bool no)
            for i, v in enumerate(arr.flat):
                if isinstance(v, (bool, np.bool_)) or not isinstance(v, (numbers.Real, np.floating, np.integer)):
                    at = ", ".join(str(int(j)) for j in np.unravel_index(i, arr.shape))
                    raise InvalidInputError(f"{name}[{at}] must be a real number, got {type(v).__name__}")
        return np.asarray(arr, dtype=np.float64)
    except (TypeError, ValueError) as e:
        if isinstance(e, InvalidInputError):
            raise
        raise InvalidInputError(f"{name} must be an array of numbers: {e}") from None


def _shape_text(shape: Tuple[int, ...]) -> str:
    return "(" + ", ".join(str(d) for d in shape) + ("," if len(shape) == 1 else "") + ")"


@dataclass(frozen=True)
class Rows:
    """Inputs as C-contiguous ``(B, n)`` float64 rows plus what restores the caller's shape."""

    lengths: np.ndarray
    stiffness: np.ndarray
    batch_shape: Tuple[int, ...]
    index: Any  # pandas Index of the input, or None


def as_rows(lengths: Any, stiffness: Any) -> Rows:
    """Broadcasts ``lengths`` and ``stiffness`` (``(..., n)`` each, NumPy rules) to ``(B, n)`` rows.

    A DataFrame (or Series for a single chain) keeps its index for the result; two pandas
    inputs must have the same index.
    """
    index = None
    for obj in (lengths, stiffness):
        if is_pandas(obj) and getattr(obj, "ndim", 1) == 2:
            if index is not None and not index.equals(obj.index):
                raise InvalidInputError("lengths and stiffness are DataFrames with different indexes")
            index = obj.index
    L = _to_float(lengths, "lengths")
    K = _to_float(stiffness, "stiffness")
    if L.ndim == 0 or K.ndim == 0:
        which = "lengths" if L.ndim == 0 else "stiffness"
        raise InvalidInputError(f"{which} must have at least 1 dimension (..., n), got a scalar")
    try:
        shape = np.broadcast_shapes(L.shape, K.shape)
    except ValueError:
        raise InvalidInputError(
            f"stiffness must have the shape of lengths {_shape_text(L.shape)} or broadcast with it, "
            f"got {_shape_text(K.shape)}"
        ) from None
    batch_shape = tuple(shape[:-1])
    n = shape[-1]
    rows = int(np.prod(batch_shape, dtype=np.int64)) if batch_shape else 1
    if L.shape != shape:
        L = np.broadcast_to(L, shape)
    if K.shape != shape:
        K = np.broadcast_to(K, shape)
    L2 = np.ascontiguousarray(L.reshape(rows, n), dtype=np.float64)
    K2 = np.ascontiguousarray(K.reshape(rows, n), dtype=np.float64)
    return Rows(L2, K2, batch_shape, index)


def check_threads(threads: Any) -> Optional[int]:
    """``None`` or an int ``>= 1`` (``bool`` is not a thread count)."""
    if threads is None:
        return None
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise InvalidInputError(f"threads must be an int >= 1 or None, got {threads!r}")
    return int(threads)


def check_row_offset(row_offset: Any) -> int:
    """An int ``>= 0``: the global index of the first row (named in errors)."""
    if isinstance(row_offset, bool) or not isinstance(row_offset, (int, np.integer)) or row_offset < 0:
        raise InvalidInputError(f"row_offset must be an int >= 0, got {row_offset!r}")
    return int(row_offset)


def check_count(count: Any, n: int) -> int:
    """The number of loads per row, ``1 <= count <= n - 1``."""
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)):
        raise InvalidInputError(f"count must be an int, got {count!r}")
    if n >= 2 and not 1 <= count <= n - 1:
        raise InvalidInputError(f"count must be between 1 and n - 1 = {n - 1}, got {count}")
    return int(count)


def shape_like(rows: Rows, values: np.ndarray, columns: Optional[list] = None) -> Any:
    """``(B, ...)`` results in the caller's shape: ``batch_shape + values.shape[1:]``; a pandas
    Series (1-D values) or DataFrame (2-D, ``columns``) on the input's index."""
    if rows.index is not None:
        import pandas as pd

        if values.ndim == 1:
            return pd.Series(values, index=rows.index)
        return pd.DataFrame(values, index=rows.index, columns=columns)
    out = values.reshape(rows.batch_shape + values.shape[1:])
    return out[()] if out.ndim == 0 else out


def run_chunks(rows: int, chunk: int, progress: bool, desc: str, fn: Any) -> None:
    """Calls ``fn(start, stop)`` on consecutive row ranges of at most ``chunk`` rows (one call
    when there is no progress bar and ``rows <= chunk``), advancing a tqdm bar if asked."""
    if not progress and rows <= chunk:
        fn(0, rows)
        return
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=rows, unit="chain", desc=desc)
    try:
        for start in range(0, rows, chunk):
            stop = min(rows, start + chunk)
            fn(start, stop)
            if bar is not None:
                bar.update(stop - start)
    finally:
        if bar is not None:
            bar.close()
