"""Straight-chain buckling: critical force and buckling modes (DESIGN §2, paper section 4).

Thin wrappers over the Rust core (:mod:`chainstiff._core`); the core validates, the wrappers
only build the result objects and drive the batch in chunks.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from . import _core
from ._core import Chain, InvalidInputError
from ._results import BucklingAnalysis, Mode

__all__ = ["critical_force", "buckling_modes", "critical_forces"]

#: Rows per call into the core in :func:`critical_forces` (bounds memory, lets a progress
#: bar advance between chunks).
CHUNK_ROWS = 1 << 16


def critical_force(chain: Chain, method: str = "auto", gradient: bool = False) -> Any:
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
        ``"auto"``: banded (the fastest at every n).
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
    return _core.critical_force(chain, method)


def _design_gradient(chain: Chain, method: str) -> Any:
    from ._design import critical_force_gradient

    if method not in ("auto", "banded"):
        raise InvalidInputError(f"method must be 'auto' or 'banded' with gradient=True, got {method!r}")
    return critical_force_gradient(chain)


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
        Number of modes (``1..n-1``). Default: every mode for ``"paper"``/``"dense"``, the
        lowest for ``"banded"``; ``"auto"`` gives every mode (dense) up to 1000 links, the
        lowest (banded) beyond.

    Returns
    -------
    BucklingAnalysis
        ``critical_force``, ``modes`` (each with ``load``, ``angles``,
        ``transverse_reaction``, ``energy_factor``, ``half_waves``, ``signs``, ``label``,
        ``stable``), ``method`` and ``eigenvalues`` (paper only: the ``n + 1`` eigenvalues
        of ``B^-1 A``, ascending).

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
    gradient: bool = False,
) -> Any:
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
    gradient : bool
        Also return the derivatives of each row: ``(F (B,), dL (B, n), dk (B, n))`` (a
        :class:`~chainstiff.BatchGradient`; ``.degenerate`` flags rows whose lowest load is
        double), as in :func:`critical_force`. Bad rows are NaN in all three.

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
    if gradient:
        from ._design import critical_forces_gradient

        return critical_forces_gradient(L, K, threads, on_invalid, progress)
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
