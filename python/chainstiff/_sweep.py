"""Batch paths that the public functions hand over to: force-deflection curves of rows with
per-row sweeps, a thread count, a policy for bad rows and a global row offset.

Each row is computed by the core exactly as a single :func:`chainstiff.force_deflection` call,
so the numbers equal the plain batch path and do not depend on ``threads``.
"""

from __future__ import annotations

from typing import Any, List, Optional

import numpy as np

from . import _arrays, _core
from ._core import InvalidInputError

#: Rows per call into the core when a progress bar is shown (curves cost milliseconds each).
CURVE_CHUNK_ROWS = 256


def force_deflection_rows(lengths: Any, stiffness: Any, initial_angles: Any, dx_values: Any,
                          follow: str, dy: float, grid: Optional[int], span: float,
                          quasi_ratio: float, quasi_window: float, threads: Optional[int],
                          on_invalid: str, progress: bool, row_offset: int) -> Any:
    """:func:`chainstiff.force_deflection_curves` with its batch options (see there)."""
    from ._equilibrium import _event
    from ._results import Curves

    threads = _arrays.check_threads(threads)
    row_offset = _arrays.check_row_offset(row_offset)
    if on_invalid not in ("raise", "nan"):
        raise InvalidInputError(f"on_invalid must be 'raise' or 'nan', got {on_invalid!r}")
    rows = _arrays.as_rows(lengths, stiffness)
    L, K = rows.lengths, rows.stiffness
    B, n = L.shape
    q0 = None
    if initial_angles is not None:
        q0 = np.ascontiguousarray(np.broadcast_to(_arrays._to_float(initial_angles, "initial_angles"),
                                                  rows.batch_shape + (n,)).reshape(B, n))
    dx = _arrays._to_float(dx_values, "dx_values")
    if dx.ndim not in (1, 2):
        raise InvalidInputError(f"dx_values must have shape (m,) or (B, m), got {dx.shape}")
    if dx.ndim == 2 and dx.shape[0] not in (1, B):
        raise InvalidInputError(f"dx_values must have shape (m,) or ({B}, m), got {dx.shape}")
    per_row = dx.ndim == 2 and dx.shape[0] == B and B != 1
    dx2 = np.ascontiguousarray(np.atleast_2d(dx))
    parts: List[tuple] = []

    def chunk(start: int, stop: int) -> None:
        d = dx2[start:stop] if per_row else dx2
        parts.append(_core.force_deflection_rows_at(
            L[start:stop], K[start:stop], None if q0 is None else q0[start:stop], d, follow, dy,
            grid, span, quasi_ratio, quasi_window, threads, on_invalid, row_offset + start))

    _arrays.run_chunks(B, CURVE_CHUNK_ROWS, progress, "force_deflection_curves", chunk)
    cat = [np.concatenate([p[i] for p in parts]) for i in (0, 1, 2, 3, 4, 5, 6, 7)]
    labels = [lb for p in parts for lb in p[8]]
    events = [tuple(_event(e) for e in ev) for p in parts for ev in p[9]]
    dx_, dy_, fx, fy, energy, angles, stiff, stable = cat
    return Curves(
        dx=dx_, dy=dy_, fx=fx, fy=fy, axial_load=-fx, energy=energy, angles=angles,
        stiffness=stiff, stable=stable, labels=tuple(tuple(lb) for lb in labels),
        events=tuple(events), follow=follow,
    )
