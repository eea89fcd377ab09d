"""Straight-chain buckling: critical force and buckling modes (theory §2 of the docs, paper section 4).

Thin wrappers over the Rust core (:mod:`chainstiff._core`); the core validates, the wrappers
only build the result objects and drive the batch in chunks.
"""

from __future__ import annotations

import warnings
from typing import Any, Optional, Sequence, Tuple, get_args

import numpy as np

from . import _arrays, _core
from ._core import Chain
from ._errors import InvalidInputError
from ._options import Method, OnInvalid
from ._results import BucklingAnalysis

__all__ = ["critical_force", "buckling_modes", "critical_forces", "buckling_loads", "AccuracyWarning"]


class AccuracyWarning(UserWarning):
    """A ``"paper"`` or ``"dense"`` result differs from the certified banded load.

    Algorithm 1 (``"paper"``) and the dense pencil (``"dense"``) are kept for reproduction;
    both lose accuracy when the joint stiffness-to-length ratios ``k/L`` spread over many
    decades (their round-off is ``eps`` times the largest load). Every result of theirs is
    checked against the banded solver, whose loads are certified by Sturm counts to ~1e-15
    relative; a difference above ``ACCURACY_RTOL`` raises this warning.

    Examples
    --------
    >>> import warnings, chainstiff as cs
    >>> with warnings.catch_warnings(record=True) as w:
    ...     warnings.simplefilter("always")
    ...     f = cs.critical_force(cs.Chain([1] * 4, [1, 1, 1, 1e16]), method="dense")
    >>> issubclass(w[0].category, cs.AccuracyWarning)
    True
    """


#: Relative difference from the certified banded load above which ``"paper"`` and
#: ``"dense"`` results raise :class:`AccuracyWarning`.
ACCURACY_RTOL = 1e-8


def _check_loads(chain: Any, method: str, got: Sequence[float], ref: Sequence[float]) -> None:
    """Warns when a load of ``method`` differs from the certified banded one."""
    worst, at = 0.0, -1
    for i, (g, r) in enumerate(zip(got, ref)):
        d = abs(g - r) / abs(r) if r != 0.0 else (0.0 if g == 0.0 else np.inf)
        if d > worst:
            worst, at = d, i
    if worst > ACCURACY_RTOL:
        which = "critical force" if at == 0 else f"load of mode {at + 1}"
        n = len(chain) if isinstance(chain, Chain) else len(chain[0])
        warnings.warn(
            f'method="{method}" gives {got[at]!r} for the {which} of this {n}-link '
            f"chain, the certified banded load is {ref[at]!r} (relative difference "
            f'{worst:.2e}); method="banded" (the default) is exact to ~1e-15',
            AccuracyWarning,
            stacklevel=3,
        )

#: The buckling solvers (``method=``).
METHODS = get_args(Method)

#: Rows per call into the core in :func:`buckling_loads` (bounds memory, lets a progress
#: bar advance between chunks); :func:`critical_forces` makes one call.
CHUNK_ROWS = 1 << 16


def critical_force(chain: Chain | Tuple[Any, ...], method: Method = "auto", gradient: bool = False) -> Any:
    """Critical (lowest) buckling load of a straight chain.

    The tip is guided along the chain's axis and loaded in compression; the result is the
    axial load ``-fx`` at which the straight shape bifurcates (force units: stiffness / length).

    Parameters
    ----------
    chain : Chain or tuple
        The chain, or ``(lengths, stiffness[, initial_angles])``; its ``initial_angles`` are
        ignored (buckling of the straight chain).
    method : {"auto", "paper", "dense", "banded"}
        ``"paper"``: the paper's Algorithm 1 (eigenvalues of ``B^-1 A``); ``"dense"``: the
        symmetric-definite pencil, all modes, O(n^3); ``"banded"``: the lowest mode in O(n);
        ``"auto"``: banded (the fastest and most accurate at every n).
    gradient : bool
        Also return the exact derivatives: ``(force, d_lengths, d_stiffness)`` (a
        :class:`~chainstiff.Gradient`), from the banded solver's certified load and mode by
        first-order eigenvalue perturbation (``method`` must be ``"auto"`` or ``"banded"``).
        Where the lowest load is double the derivative does not exist: a
        :class:`~chainstiff.NonDifferentiableWarning` is issued, ``.degenerate`` is True and
        the values are one-sided (a supergradient in the stiffnesses). See the guide's
        "Design" section.

    Returns
    -------
    float
        The critical force, ``>= 0``; ``0.0`` for a mechanism (two or more passive joints).
        With ``gradient=True`` a ``(force, d_lengths, d_stiffness)`` tuple.

    Raises
    ------
    TypeError
        If ``chain`` is not a :class:`Chain`.
    InvalidInputError
        For an unknown ``method``.
    ConvergenceError
        If an eigensolver fails (never a wrong number).
    MemoryError
        If ``"paper"`` or ``"dense"`` needs more memory than can be had (``n x n`` matrices).

    Warns
    -----
    AccuracyWarning
        If the ``"paper"`` or ``"dense"`` result differs from the certified banded load by
        more than ``1e-8`` relative.

    Examples
    --------
    >>> import chainstiff as cs
    >>> round(cs.critical_force(cs.Chain([1, 1], [0, 1])), 12)   # two links: 2k/L
    2.0
    >>> round(cs.critical_force(cs.Chain.uniform(4), method="paper"), 4)  # paper Table 3
    0.924
    >>> f, dL, dk = cs.critical_force(cs.Chain([1, 1], [0, 1]), gradient=True)
    >>> [round(float(v), 12) for v in dk]   # F = k2 (1/L1 + 1/L2)
    [1.0, 2.0]
    """
    if gradient:
        return _design_gradient(chain, method)
    f = _core.critical_force(chain, method)  # the core parses the chain and the method
    if method == "paper" or method == "dense":
        _check_loads(chain, method, [f], [_core.critical_force(chain, "banded")])
    return f


def _design_gradient(chain: Any, method: str) -> Any:
    from ._design import critical_force_gradient

    if not (isinstance(method, str) and method in ("auto", "banded")):
        raise InvalidInputError(f"method must be 'auto' or 'banded' with gradient=True, got {method!r}")
    return critical_force_gradient(chain)


def buckling_modes(
    chain: Chain | Tuple[Any, ...], method: Method = "auto", count: Optional[int] = None
) -> BucklingAnalysis:
    """Buckling loads and mode shapes of a straight chain, lowest load first.

    Parameters
    ----------
    chain : Chain or tuple
        A straight chain, or ``(lengths, stiffness[, initial_angles])``.
    method : {"auto", "paper", "dense", "banded"}
        See :func:`critical_force`. Only ``"paper"`` fills ``eigenvalues``.
    count : int, optional
        Number of modes (``1..n-1``), lowest first. Default: every mode (``n - 1``), for
        every method and every ``n``. ``"auto"`` and ``"banded"`` compute every load by dqds
        on the bidiagonal form of the pencil (O(n^2), each load certified by Sturm counts to
        ~1e-15 relative) and each shape by a twisted factorisation (O(n)); for a few modes of
        a long chain pass ``count`` (O(n) per mode).

    Returns
    -------
    BucklingAnalysis
        ``critical_force``, ``modes`` (each with ``load``, ``angles``,
        ``transverse_reaction``, ``energy_factor``, ``half_waves``, ``signs``, ``label``,
        ``stable``), ``method`` and ``eigenvalues`` (paper only: the ``n + 1`` eigenvalues
        of ``B^-1 A``, ascending).

    Raises
    ------
    MemoryError
        If the result (``count x n`` angles) or the dense matrices do not fit in memory; the
        message names ``n``, the bytes needed and ``count=``.
    ConvergenceError
        If an eigensolver fails (never a wrong number).

    Warns
    -----
    AccuracyWarning
        If a ``"paper"`` or ``"dense"`` load differs from the certified banded one by more
        than ``1e-8`` relative.

    Examples
    --------
    >>> import chainstiff as cs
    >>> a = cs.buckling_modes(cs.Chain.uniform(4), method="paper")
    >>> [m.label for m in a.modes], [m.signs for m in a.modes]
    (['U', 'ZU', 'Z'], ['+---', '+--+', '+-+-'])
    >>> [round(m.load, 4) for m in a.modes]
    [0.924, 2.3057, 3.5203]
    >>> [round(float(v), 4) for v in a.eigenvalues]
    [-1.0822, -0.4337, -0.2841, 0.0, 0.0]
    """
    a = _core.buckling_modes(chain, method, count)  # the core parses the chain and the method
    if a.method == "paper" or a.method == "dense":
        ref = _core.buckling_modes(chain, "banded", len(a.modes))
        _check_loads(chain, a.method, [m.load for m in a.modes], [m.load for m in ref.modes])
    return a


def critical_forces(
    lengths,
    stiffness,
    threads: Optional[int] = None,
    on_invalid: OnInvalid = "raise",
    progress: bool = False,
    row_offset: int = 0,
    gradient: bool = False,
) -> Any:
    """Critical forces of many straight chains at once, in parallel.

    Parameters
    ----------
    lengths, stiffness : array_like or DataFrame, shape (..., n)
        One chain per row (same rules as :class:`Chain`), broadcast against each other as in
        NumPy: a ``(n,)`` lengths row with ``(B, n)`` stiffnesses shares the geometry, and
        ``(..., n)`` stacks give ``(...)`` results. pandas DataFrames (nullable columns too:
        ``pd.NA`` counts as NaN, an invalid entry) give a Series on their index.
    threads : int, optional
        Worker threads, ``1 .. chainstiff._core.MAX_THREADS`` (256); ``None`` uses every core.
        The results do not depend on it. Pools are reused (at most 4, with at most 256
        workers in all, are kept) and rebuilt in a forked child.
    on_invalid : {"raise", "nan"}
        ``"raise"``: an :class:`InvalidInputError` naming the first bad row
        (``"row 3: stiffness[1] must be >= 0, got -1"``); ``"nan"``: NaN for that row.
        A solver failure on a valid row is always raised (:class:`ConvergenceError`).
    progress : bool
        Show a tqdm progress bar (the whole batch is still one parallel call).
    row_offset : int
        Global index of the first row, for error messages when the caller works in chunks
        (row ``b`` of this call is reported as ``row_offset + b``).
    gradient : bool
        Also return the derivatives of each row: ``(F (B,), dL (B, n), dk (B, n))`` (a
        :class:`~chainstiff.BatchGradient`; ``.degenerate`` flags rows whose lowest load is
        double), as in :func:`critical_force`. Bad rows are NaN in all three.

    Returns
    -------
    ndarray, shape (...), or Series
        The critical force of each row (the same numbers as :func:`critical_force`); a
        float for a single ``(n,)`` chain.

    Examples
    --------
    >>> import numpy as np, chainstiff as cs
    >>> L = np.ones((3, 4)); K = np.array([[1, 1, 1, 1], [0, 1, 1, 1], [0, 0, 1, 1.0]])
    >>> np.round(cs.critical_forces(L, K), 4)
    array([0.924 , 0.5858, 0.    ])
    >>> np.round(cs.critical_forces(np.ones(4), K), 4)   # shared geometry
    array([0.924 , 0.5858, 0.    ])
    >>> cs.critical_forces(L, K[:2], on_invalid="nan")
    Traceback (most recent call last):
    ...
    chainstiff.InvalidInputError: stiffness must have the shape of lengths (3, 4) or broadcast with it, got (2, 4)
    """
    row_offset = _arrays.check_row_offset(row_offset)
    rows = _arrays.as_rows(lengths, stiffness)
    L, K = rows.lengths, rows.stiffness
    if gradient:
        from ._design import critical_forces_gradient

        return critical_forces_gradient(L, K, threads, on_invalid, progress, row_offset)

    if not progress:
        out = _core.critical_forces(L, K, threads, on_invalid, row_offset=row_offset)
        return _arrays.shape_like(rows, out)
    # one core call; the bar advances from the calling thread while the workers run
    from tqdm.auto import tqdm

    bar = tqdm(total=L.shape[0], unit="chain", desc="critical_forces")
    try:
        out = _core.critical_forces(
            L, K, threads, on_invalid, row_offset=row_offset,
            progress=lambda done: bar.update(done - bar.n),
        )
    finally:
        bar.close()
    return _arrays.shape_like(rows, out)


#: Label of a first mode by its code in the core's batched loads.
_LABELS = np.array(["U", "Z", "ZU"] + [""] * 253, dtype="<U2")


def _first_modes(code, signs):
    """Label strings and sign patterns (``"+---"``; ``""`` for a row without a result) from
    the core's codes and ``(B, n)`` ASCII bytes (NUL for a row without a result)."""
    labels = _LABELS[code]
    n = signs.shape[1]
    # ASCII bytes widened to UCS-4 code points are NumPy's fixed-width str (trailing NULs,
    # a row without a result, read as the empty string)
    patterns = np.ascontiguousarray(signs, dtype=np.uint8).astype("<u4").view(f"<U{n}").ravel()
    return labels, patterns


def buckling_loads(
    lengths,
    stiffness,
    count: int = 1,
    labels: bool = False,
    threads: Optional[int] = None,
    on_invalid: OnInvalid = "raise",
    progress: bool = False,
    row_offset: int = 0,
):
    """The lowest ``count`` buckling loads of many straight chains, in parallel.

    The certified banded solver (Sturm counts bracket every load) on every row, exactly as
    ``buckling_modes(Chain(l, k), method="banded", count=count)`` would: the same numbers
    whatever the thread count. Sweeps use it for the gap between the first loads and the
    shape class of the first mode.

    Parameters
    ----------
    lengths, stiffness : array_like or DataFrame, shape (..., n)
        As in :func:`critical_forces` (broadcasting, pandas, nullable columns).
    count : int
        Loads per row, ``1 <= count <= n - 1``.
    labels : bool
        Also return the first mode's label (``"U"``, ``"Z"``, ``"ZU"``) and joint sign
        pattern (``"+---"``) of each row.
    threads, on_invalid, progress, row_offset
        As in :func:`critical_forces`. Under ``on_invalid="nan"`` a bad row has NaN loads,
        an empty label and empty signs.

    Returns
    -------
    loads : ndarray, shape (..., count), or DataFrame
        Ascending loads of each row (``0.0`` for the mechanism modes of a chain with two or
        more passive joints); for DataFrame input a DataFrame with columns ``load1..``.
    labels, signs : ndarray of str, shape (...), or Series
        Only when ``labels=True``: the tuple ``(loads, labels, signs)``.

    Examples
    --------
    >>> import numpy as np, chainstiff as cs
    >>> P = cs.buckling_loads(np.ones(4), [[1, 1, 1, 1], [0, 1, 1, 1.0]], count=3)
    >>> np.round(P, 4)
    array([[0.924 , 2.3057, 3.5203],
           [0.5858, 2.    , 3.4142]])
    >>> P, lab, sg = cs.buckling_loads(np.ones(4), np.ones(4), count=2, labels=True)
    >>> np.round(P, 4), str(lab), str(sg)
    (array([0.924 , 2.3057]), 'U', '+---')
    """
    row_offset = _arrays.check_row_offset(row_offset)
    rows = _arrays.as_rows(lengths, stiffness)
    L, K = rows.lengths, rows.stiffness
    B, n = L.shape
    count = _arrays.check_count(count, n)
    loads = np.empty((B, count))
    codes = np.empty(B, dtype=np.uint8) if labels else None
    signs = np.empty((B, n), dtype=np.uint8) if labels else None

    def chunk(start: int, stop: int) -> None:
        r = _core.buckling_loads(L[start:stop], K[start:stop], count, bool(labels), threads,
                                 on_invalid, row_offset + start)
        loads[start:stop] = r[0]
        if codes is not None and signs is not None:
            codes[start:stop] = r[1]
            signs[start:stop] = r[3]

    _arrays.run_chunks(B, CHUNK_ROWS, progress, "buckling_loads", chunk)
    out = _arrays.shape_like(rows, loads, [f"load{j + 1}" for j in range(count)])
    if codes is None or signs is None:
        return out
    lab, sg = _first_modes(codes, signs)
    return out, _arrays.shape_like(rows, lab), _arrays.shape_like(rows, sg)
