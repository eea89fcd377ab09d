"""Shape descriptors shared by modes and equilibria: sign patterns, half-waves and labels
(the core's ``shape.rs``).
"""

from __future__ import annotations

import numpy as np

from .chain import _Chain
from .kinematics import _nodes

#: relative threshold below which a shape entry counts as zero (signs, half-waves)
_ZERO_REL = 1e-8
#: relative size under which a buckling load is reported as exactly 0 (mechanism)
_MECH_REL = 1e-12
#: a tip closer to the base than this times sum(L) has no chord: lateral offsets from the x axis
_TIP_AT_BASE = 1e-12
#: a shape within this times sum(L) of its chord is "straight"
_STRAIGHT_REL = 1e-9


def _half_waves(y: np.ndarray) -> int:
    y = np.asarray(y, dtype=float)
    if y.size == 0:
        return 1
    m = float(np.max(np.abs(y)))
    if m == 0.0:
        return 1
    s = np.sign(y[np.abs(y) > _ZERO_REL * m])
    return 1 + int(np.count_nonzero(s[1:] != s[:-1]))


def _signs(q: np.ndarray) -> str:
    q = np.asarray(q, dtype=float)
    m = float(np.max(np.abs(q))) if q.size else 0.0
    out = []
    for v in q:
        if m == 0.0 or abs(v) <= _ZERO_REL * m:
            out.append("0")
        else:
            out.append("+" if v > 0 else "-")
    return "".join(out)


def _letters(half_waves: int, signs: str) -> str:
    if half_waves == 1:
        return "U"
    if "0" not in signs and all(a != b for a, b in zip(signs, signs[1:])):
        return "Z"
    return "ZU"


def _lateral(L: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Lateral displacements of nodes 0..n (base to tip) of the linearised shape ``q``:
    ``y_i = sum_{s<=i} L_s theta_s``, ``theta = cumsum(q)``."""
    return np.concatenate([[0.0], np.cumsum(L * np.cumsum(q))])


def _mode_node_y(L: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Lateral displacements of the interior nodes 1..n-1 (the half-wave count's input)."""
    return _lateral(L, q)[1:-1]


def _equilibrium_label(c: _Chain, q: np.ndarray) -> str:
    p = _nodes(c.L, q)
    pn = p[-1]
    r = float(np.hypot(pn[0], pn[1]))
    sumL = float(np.sum(c.L))
    if r <= _TIP_AT_BASE * sumL:
        u = np.array([1.0, 0.0])
    else:
        u = pn / r
    d = u[0] * p[:-1, 1] - u[1] * p[:-1, 0]
    m = float(np.max(np.abs(d)))
    if m <= _STRAIGHT_REL * sumL:
        return "straight"
    hw = _half_waves(d)
    letters = _letters(hw, _signs(q))
    first = d[np.abs(d) > _ZERO_REL * m][0]
    return letters + ("+" if first > 0 else "-")
