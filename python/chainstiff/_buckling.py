"""Straight-chain buckling: critical force and buckling modes (DESIGN §2, paper section 4).

Thin wrappers over the Rust core (:mod:`chainstiff._core`); the core validates, the wrappers
only build the result objects and drive the batch in chunks.
"""

from __future__ import annotations

import warnings
from typing import Optional, Sequence

import numpy as np

from . import _core
from ._core import Chain, InvalidInputError
from ._results import BucklingAnalysis, Mode

__all__ = ["critical_force", "buckling_modes", "critical_forces", "AccuracyWarning"]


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


def _check_loads(chain: Chain, method: str, got: Sequence[float], ref: Sequence[float]) -> None:
    """Warns when a load of ``method`` differs from the certified banded one."""
    worst, at = 0.0, -1
    for i, (g, r) in enumerate(zip(got, ref)):
        d = abs(g - r) / abs(r) if r != 0.0 else (0.0 if g == 0.0 else np.inf)
        if d > worst:
            worst, at = d, i
    if worst > ACCURACY_RTOL:
        which = "critical force" if at == 0 else f"load of mode {at + 1}"
        warnings.warn(
            f'method="{method}" gives {got[at]!r} for the {which} of this {chain.n}-link '
            f"chain, the certified banded load is {ref[at]!r} (relative difference "
            f'{worst:.2e}); method="banded" (the default) is exact to ~1e-15',
            AccuracyWarning,
            stacklevel=3,
        )

#: Rows per call into the core in :func:`critical_forces` (bounds memory, lets a progress
#: bar advance between chunks).
CHUNK_ROWS = 1 << 16


def critical_force(chain: Chain, method: str = "auto") -> float:
    """Critical (lowest) buckling load of a straight chain.

    The tip is guided along the chain's axis and loaded in compression; the result is the
    axial load ``-fx`` at which the straight shape bifurcates (force units: stiffness / length).

    Parameters
    ----------
    chain : Chain
        The chain; its ``initial_angles`` are ignored (buckling of the straight chain).
    method : {"auto", "paper", "dense", "banded"}
        ``"paper"``: the paper's Algorithm 1 (eigenvalues of ``B^-1 A``); ``"dense"``: the
        symmetric-definite pencil, all modes, O(n^3); ``"banded"``: the lowest mode in O(n);
        ``"auto"``: banded (the fastest and most accurate at every n).

    Returns
    -------
    float
        The critical force, ``>= 0``; ``0.0`` for a mechanism (two or more passive joints).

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
    """
    f = _core.critical_force(chain, method)
    if method in ("paper", "dense"):
        _check_loads(chain, method, [f], [_core.critical_force(chain, "banded")])
    return f


def _mode(d: dict) -> Mode:
    return Mode(**d)


def buckling_modes(
    chain: Chain, method: str = "auto", count: Optional[int] = None
) -> BucklingAnalysis:
    """Buckling loads and mode shapes of a straight chain, lowest load first.

    Parameters
    ----------
    chain : Chain
        A straight chain.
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
    r = _core.buckling_modes(chain, method, count)
    if method in ("paper", "dense"):
        ref = _core.buckling_modes(chain, "banded", len(r["modes"]))["modes"]
        _check_loads(chain, method, [m["load"] for m in r["modes"]], [m["load"] for m in ref])
    return BucklingAnalysis(
        critical_force=r["critical_force"],
        modes=tuple(_mode(m) for m in r["modes"]),
        method=r["method"],
        eigenvalues=r["eigenvalues"],
    )


def critical_forces(
    lengths,
    stiffness,
    threads: Optional[int] = None,
    on_invalid: str = "raise",
    progress: bool = False,
) -> np.ndarray:
    """Critical forces of many straight chains at once, in parallel.

    Parameters
    ----------
    lengths, stiffness : array_like, shape (B, n)
        One chain per row (same rules as :class:`Chain`).
    threads : int, optional
        Worker threads (``>= 1``); ``None`` uses every core. The results do not depend on it.
    on_invalid : {"raise", "nan"}
        ``"raise"``: an :class:`InvalidInputError` naming the first bad row
        (``"row 3: stiffness[1] must be >= 0, got -1"``); ``"nan"``: NaN for that row.
    progress : bool
        Show a tqdm progress bar over chunks of ``CHUNK_ROWS`` rows.

    Returns
    -------
    ndarray, shape (B,)
        The critical force of each row (the same numbers as :func:`critical_force`).

    Examples
    --------
    >>> import numpy as np, chainstiff as cs
    >>> L = np.ones((3, 4)); K = np.array([[1, 1, 1, 1], [0, 1, 1, 1], [0, 0, 1, 1.0]])
    >>> np.round(cs.critical_forces(L, K), 4)
    array([0.924 , 0.5858, 0.    ])
    """
    # The core checks on_invalid, the shapes and every row; here only what PyO3 would not
    # name clearly (the type of threads) and the conversion to contiguous float arrays.
    if threads is not None:
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
            raise InvalidInputError(f"threads must be an int >= 1 or None, got {threads!r}")
        threads = int(threads)
    try:
        L = np.ascontiguousarray(lengths, dtype=np.float64)
        K = np.ascontiguousarray(stiffness, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidInputError(f"lengths and stiffness must be arrays of numbers: {e}") from None
    if L.ndim != 2 or (L.shape[0] <= CHUNK_ROWS and not progress):
        return _core.critical_forces(L, K, threads, on_invalid)
    rows = L.shape[0]
    out = np.empty(rows)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=rows, unit="chain", desc="critical_forces")
    try:
        for start in range(0, rows, CHUNK_ROWS):
            stop = min(rows, start + CHUNK_ROWS)
            out[start:stop] = _core.critical_forces(L, K, threads, on_invalid, start, stop)
            if bar is not None:
                bar.update(stop - start)
    finally:
        if bar is not None:
            bar.close()
    return out
