"""Chain arguments of the reference: normalisation and validation (the core's ``chain.rs``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._errors import InvalidInputError


@dataclass(frozen=True)
class _Chain:
    L: np.ndarray
    k: np.ndarray
    q0: np.ndarray

    @property
    def n(self) -> int:
        return int(self.L.shape[0])


def _vector(name: str, value: object) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a 1-D array of floats") from exc
    if arr.ndim != 1:
        raise InvalidInputError(f"{name} must be 1-D (got shape {arr.shape})")
    return arr


def _as_chain(chain: object) -> _Chain:
    """Normalise a chain-like argument and validate it lightly (ValueError naming the index)."""
    if isinstance(chain, _Chain):
        return chain
    if isinstance(chain, (tuple, list)):
        if len(chain) not in (2, 3):
            raise InvalidInputError(
                "chain tuple must be (lengths, stiffness) or (lengths, stiffness, initial_angles)"
            )
        L, k = chain[0], chain[1]
        q0 = chain[2] if len(chain) == 3 else None
    else:
        try:
            L, k = chain.lengths, chain.stiffness  # type: ignore[attr-defined]
        except AttributeError as exc:
            raise InvalidInputError(
                "chain must have lengths/stiffness/initial_angles or be a tuple"
            ) from exc
        q0 = getattr(chain, "initial_angles", None)
    L = _vector("lengths", L)
    k = _vector("stiffness", k)
    n = L.shape[0]
    if n < 2:
        raise InvalidInputError(f"lengths: a chain needs at least 2 links (got {n})")
    if k.shape[0] != n:
        raise InvalidInputError(f"stiffness must have {n} entries like lengths (got {k.shape[0]})")
    for i in range(n):
        if not (math.isfinite(L[i]) and L[i] > 0.0):
            raise InvalidInputError(f"lengths[{i}] must be > 0 and finite (got {L[i]!r})")
        if not (math.isfinite(k[i]) and k[i] >= 0.0):
            raise InvalidInputError(f"stiffness[{i}] must be >= 0 and finite (got {k[i]!r})")
    if q0 is None:
        q0 = np.zeros(n)
    else:
        q0 = _vector("initial_angles", q0)
        if q0.shape[0] != n:
            raise InvalidInputError(
                f"initial_angles must have {n} entries like lengths (got {q0.shape[0]})"
            )
        for i in range(n):
            if not math.isfinite(q0[i]):
                raise InvalidInputError(f"initial_angles[{i}] must be finite (got {q0[i]!r})")
    return _Chain(L.copy(), k.copy(), q0.copy())


def _angles(c: _Chain, values: object, name: str = "q") -> np.ndarray:
    q = _vector(name, values)
    if q.shape[0] != c.n:
        raise InvalidInputError(f"{name} must have {c.n} entries (got {q.shape[0]})")
    if not np.all(np.isfinite(q)):
        raise InvalidInputError(f"{name}[{int(np.argmin(np.isfinite(q)))}] must be finite")
    return q
