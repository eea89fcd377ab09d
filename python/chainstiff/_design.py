"""Design tools: exact sensitivities of the critical force and globally optimal stiffness
allocation.

Sensitivities come from the Rust core (first-order eigenvalue perturbation of the buckling
pencil on the banded solver's certified load and mode). :func:`optimize_stiffness` solves the
convex problem ``min w.k  s.t.  F_c(k) >= F_target, lo <= k <= hi`` (``F_c`` is concave and
positively homogeneous of degree 1 in ``k``) by a primal barrier method on the banded linear
matrix inequality ``P(k) - F_target T >= 0`` and certifies the result with a lower bound from
a linear program over supergradient cuts of the lowest modes (duality gap).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any, List, Optional, Tuple

import numpy as np

from . import _core
from ._core import Chain, InvalidInputError

__all__ = ["NonDifferentiableWarning", "Gradient", "BatchGradient"]

#: Rows per call into the core for batch gradients (bounds the time between Ctrl-C checks).
CHUNK_ROWS = 1 << 16


class NonDifferentiableWarning(UserWarning):
    """The lowest buckling load is (numerically) double, so the critical force has no
    derivative there; the value returned is a one-sided derivative (a supergradient in the
    stiffnesses, since the critical force is concave in them)."""


class Gradient(tuple):
    """``(force, d_lengths, d_stiffness)`` of :func:`chainstiff.critical_force` with
    ``gradient=True``; unpacks as a 3-tuple.

    Attributes
    ----------
    force : float
        The critical force.
    d_lengths, d_stiffness : ndarray, shape (n,)
        ``dF/dL`` and ``dF/dk`` (read-only).
    degenerate : bool
        True where the lowest load is double within a relative ``1e-8`` (no derivative: the
        values are one-sided, a supergradient in ``k``; a
        :class:`NonDifferentiableWarning` is issued).
    """

    degenerate: bool

    def __new__(cls, force: float, d_lengths: np.ndarray, d_stiffness: np.ndarray, degenerate: bool):
        d_lengths.setflags(write=False)
        d_stiffness.setflags(write=False)
        obj = super().__new__(cls, (float(force), d_lengths, d_stiffness))
        obj.degenerate = bool(degenerate)
        return obj

    @property
    def force(self) -> float:
        return self[0]

    @property
    def d_lengths(self) -> np.ndarray:
        return self[1]

    @property
    def d_stiffness(self) -> np.ndarray:
        return self[2]

    def __repr__(self) -> str:
        return (
            f"Gradient(force={self[0]:.10g}, d_lengths={np.array2string(self[1], precision=4)}, "
            f"d_stiffness={np.array2string(self[2], precision=4)}"
            + (", degenerate=True" if self.degenerate else "")
            + ")"
        )


class BatchGradient(tuple):
    """``(F (B,), dL (B, n), dk (B, n))`` of :func:`chainstiff.critical_forces` with
    ``gradient=True``; unpacks as a 3-tuple. ``degenerate`` is a ``(B,)`` bool array (rows
    whose lowest load is double: one-sided values, see :class:`Gradient`)."""

    degenerate: np.ndarray

    def __new__(cls, f: np.ndarray, dl: np.ndarray, dk: np.ndarray, degenerate: np.ndarray):
        obj = super().__new__(cls, (f, dl, dk))
        obj.degenerate = degenerate
        return obj


def _warn_degenerate(what: str) -> None:
    warnings.warn(
        f"{what}: the lowest buckling load is double (relative gap < 1e-8), so the critical force "
        "has no derivative there; returning a one-sided derivative (a supergradient in the stiffnesses)",
        NonDifferentiableWarning,
        stacklevel=3,
    )


def critical_force_gradient(chain: Chain) -> Gradient:
    """Critical force and its exact derivatives (see :func:`chainstiff.critical_force`)."""
    f, dl, dk, deg = _core.critical_force_gradient(chain)
    if deg:
        _warn_degenerate("critical_force")
    return Gradient(f, dl, dk, deg)


def critical_forces_gradient(
    L: np.ndarray, K: np.ndarray, threads: Optional[int], on_invalid: str, progress: bool
) -> BatchGradient:
    """Batch gradients (see :func:`chainstiff.critical_forces`), in chunks of ``CHUNK_ROWS``."""
    if L.ndim != 2 or (L.shape[0] <= CHUNK_ROWS and not progress):
        f, dl, dk, deg = _core.critical_force_gradients(L, K, threads, on_invalid)
    else:
        rows, n = L.shape
        f, dl, dk = np.empty(rows), np.empty((rows, n)), np.empty((rows, n))
        deg = np.zeros(rows, dtype=bool)
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=rows, unit="chain", desc="critical_forces")
        try:
            for start in range(0, rows, CHUNK_ROWS):
                stop = min(rows, start + CHUNK_ROWS)
                r = _core.critical_force_gradients(L, K, threads, on_invalid, start, stop)
                f[start:stop], dl[start:stop], dk[start:stop], deg[start:stop] = r
                if bar is not None:
                    bar.update(stop - start)
        finally:
            if bar is not None:
                bar.close()
    if deg.any():
        rows_ = np.flatnonzero(deg)
        _warn_degenerate(f"critical_forces rows {rows_[:5].tolist()}{' ...' if len(rows_) > 5 else ''}")
    return BatchGradient(f, dl, dk, deg)
