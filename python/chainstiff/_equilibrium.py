"""Equilibria, force control, tip stiffness and force-deflection curves (theory §3-5 of the docs).

Thin wrappers over the Rust core (:mod:`chainstiff._core`): the core validates, computes and
returns the result objects of :mod:`chainstiff._results`; this module documents them.
"""

from __future__ import annotations

import math
from typing import List, Optional, Sequence

import numpy as np
import numpy.typing as npt

from . import _arrays, _core
from ._options import Follow, OnInvalid
from ._results import Curve, Curves, Equilibrium

__all__ = [
    "equilibria",
    "equilibrium_under_force",
    "tip_stiffness",
    "force_deflection",
    "force_deflection_curves",
]


def _float(name: str, v: object) -> float:
    if np.iscomplexobj(v):  # type: ignore[arg-type]  # float() would drop the imaginary part of a NumPy complex
        raise _core.InvalidInputError(f"{name} must be a real number, got {v!r}")
    try:
        f = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise _core.InvalidInputError(f"{name} must be a number, got {v!r}") from None
    except OverflowError:  # an int beyond float64 (2**1024)
        raise _core.InvalidInputError(f"{name} is too large for a float64: got {v!r}") from None
    return f


def equilibria(chain: object, dx: float, dy: float = 0.0, *, grid: Optional[int] = None,
               span: float = math.pi) -> List[Equilibrium]:
    """All equilibria found at the tip displacement ``(dx, dy)``, lowest energy first.

    The paper's energy method (sections 2-3): the first ``n - 2`` angles are scanned over
    ``q0_i + linspace(-span, span, grid)``; the last two follow from two-link inverse kinematics
    (eq. 9) on both elbow branches; grid points near stationary points of the reduced energy
    (minima, maxima and saddle cells) are polished by Newton on the KKT system
    ``k (q - q0) = J^T F``, ``tip(q) = tip(q0) + (-dx, dy)``. Each equilibrium is classified by
    the eigenvalues of the reduced Hessian ``Z^T H Z`` (``"min"`` = stable under displacement
    control).

    Parameters
    ----------
    chain : Chain or tuple
        The chain, ``n <= 6`` (for longer chains use ``force_deflection(follow="stable")``).
    dx, dy : float
        Tip displacement: ``dx = x0 - x`` (positive toward the base), ``dy = y - y0``.
    grid : int, optional
        Points per scanned angle (>= 3); default 361, 121, 41, 21 for n = 3, 4, 5, 6.
    span : float
        Half-width of the scanned range around ``q0`` (radians, > 0).

    Returns
    -------
    list of Equilibrium
        Lowest energy first; symmetric twins ``"+"`` before ``"-"``.

    Raises
    ------
    InvalidInputError
        Bad arguments, or ``n > 6``.
    UnreachableError
        The target is out of the chain's reach.
    ConvergenceError
        No equilibrium found, or (straight chain, ``dx > 0``, ``dy = 0``) fewer than its
        ``2(n - 1)`` post-buckling equilibria: the grid cannot resolve the case. Small
        deflections are also seeded from the buckling modes (amplitude from
        ``dx ~ a^2 sum_s L_s theta_s^2 / 2``), so the result is never silently empty.

    Examples
    --------
    >>> import chainstiff as cs
    >>> eqs = cs.equilibria(cs.Chain([1, 1, 1], [0, 1, 1]), 0.01)
    >>> [e.label for e in eqs]
    ['U+', 'U-', 'Z+', 'Z-']
    >>> [e.stable for e in eqs]
    [True, True, False, False]
    >>> round(eqs[0].axial_load, 3)
    1.002
    """
    return _core.equilibria(chain, _float("dx", dx), _float("dy", dy), grid, _float("span", span))


def equilibrium_under_force(chain: object, fx: float, fy: float,
                            start: Optional[Sequence[float]] = None) -> Equilibrium:
    """Equilibrium under a given tip force (force control, the tip is free).

    Solves ``k (q - q0) = J(q)^T F`` by Newton with a line search on the residual, from
    ``start`` (default ``q0``). ``kind`` is ``"min"`` (stable) when the Hessian ``H`` of the
    potential ``E - F . tip`` is positive definite, ``"max"`` when negative definite, else
    ``"saddle"``.

    Parameters
    ----------
    chain : Chain or tuple
    fx, fy : float
        Tip force in the base frame (compression: ``fx < 0``).
    start : array_like, shape (n,), optional
        Starting angles of the iteration.

    Returns
    -------
    Equilibrium

    Raises
    ------
    ConvergenceError
        No equilibrium found within 100 iterations.

    Examples
    --------
    >>> import chainstiff as cs
    >>> e = cs.equilibrium_under_force(cs.Chain([1, 1], [1, 1], [0.3, -0.6]), -0.1, 0.0)
    >>> e.kind, round(e.axial_load, 3)
    ('min', 0.1)
    """
    return _core.equilibrium_under_force(chain, _float("fx", fx), _float("fy", fy), start)


def tip_stiffness(chain: object, angles: Sequence[float], fx: float, fy: float) -> np.ndarray:
    """Tip stiffness ``dF / d tip`` (2 x 2) of a loaded configuration.

    From the KKT sensitivities ``[[H, -J^T], [J, 0]] [dq; dF] = [0; I]`` (valid with passive
    joints): rows ``fx, fy``, columns ``x, y``. NaN where the KKT matrix is singular (e.g. a
    straight chain). ``d axial_load / d dx`` at fixed ``dy`` is entry ``[0, 0]``.

    Examples
    --------
    >>> import math, chainstiff as cs
    >>> a = math.pi / 6
    >>> K = cs.tip_stiffness(cs.Chain([1, 1], [0, 1], [a, -2 * a]), [a, -2 * a], 0.0, 0.0)
    >>> K.shape
    (2, 2)
    """
    return _core.tip_stiffness(chain, angles, _float("fx", fx), _float("fy", fy))


def force_deflection(chain: object, dx_values: npt.ArrayLike, follow: Follow = "stable", *,
                     dy: float = 0.0, grid: Optional[int] = None, span: float = math.pi,
                     quasi_ratio: float = 5.0, quasi_window: float = 0.05) -> Curve:
    """Force-deflection curve of a displacement sweep ``dx_values`` at fixed ``dy``.

    Parameters
    ----------
    chain : Chain or tuple
    dx_values : array_like, 1-D
        Finite, strictly increasing tip deflections ``x0 - x``.
    follow : {"stable", "global"}
        ``"stable"`` (any n): continuation from the unloaded shape (``q0``, ``F = 0`` at
        ``dx = 0``) with a KKT-tangent predictor and a Newton corrector; where the followed
        equilibrium stops being stable (fold, or an eigenvalue of ``Z^T H Z`` crossing zero) the
        state jumps to the nearby stable branch (perturbation along the critical eigenvector
        and energy minimisation on the constraint) and an event is recorded: ``"buckling"``
        when the followed branch goes on as an unstable equilibrium (a bifurcation, e.g. the
        3-link Z shape that then turns into a U), ``"snap"`` when it ends at a fold
        (snap-through). A straight chain (``q0[1:] == 0``, rotated by ``alpha = q0[0]`` or
        not) leaves the straight shape along its first buckling mode, on the ``+`` side
        (``"bifurcation"``, ``dx = 0``, recorded at the first ``dx > 0``, ``axial_load`` =
        the critical force times ``cos(alpha)``, ``stiffness_after`` the initial
        post-buckling slope). ``"global"`` (n <= 6): the lowest-energy equilibrium of
        :func:`equilibria` at each point; where it switches branches the event is located
        where the energies of the two continuous branches cross.
    dy : float
        Transverse tip displacement, constant over the sweep.
    grid, span : optional
        Grid of the ``"global"`` policy (see :func:`equilibria`).
    quasi_ratio, quasi_window : float
        Quasi-buckling, the knee of a stable branch: an interior maximum ``dx*`` of the fall
        rate ``-d k_t / d dx`` of the tangent stiffness where, with ``W = quasi_window *
        sum(L)``, ``k_t(dx* - W/2) >= quasi_ratio * k_t(dx* + W/2) > 0`` (the chain changes
        over abruptly from a stiff to a soft response while staying stable). Defaults 5 and
        0.05. A stiffness falling through zero is a ``"limit-point"`` (a force maximum, where
        force control would snap). Every event is located between samples on the
        continuous branch, so its ``dx`` does not depend on the sampling.

    Returns
    -------
    Curve
        Per point ``dx, dy, fx, fy, axial_load, energy, angles, stiffness`` (``d axial_load /
        d dx`` from the KKT sensitivities; ``inf`` for a straight state), ``stable``,
        ``labels``; and ``events``.

    Raises
    ------
    InvalidInputError
        Bad arguments (``dx_values`` not finite or not strictly increasing names the index).
    UnreachableError
        A target out of reach.
    ConvergenceError
        No stable equilibrium could be followed.

    Examples
    --------
    >>> import numpy as np, chainstiff as cs
    >>> c = cs.force_deflection(cs.Chain([1, 1], [0, 1]), np.linspace(0.0, 0.5, 11))
    >>> [e.kind for e in c.events], round(c.events[0].axial_load, 6)
    (['bifurcation'], 2.0)
    >>> round(c.events[0].stiffness_after, 6)  # k / (3 L^2), from eq. 1-3
    0.333333
    """
    return _core.force_deflection(chain, dx_values, follow, _float("dy", dy), grid,
                                  _float("span", span), _float("quasi_ratio", quasi_ratio),
                                  _float("quasi_window", quasi_window))


def force_deflection_curves(lengths: npt.ArrayLike, stiffness: npt.ArrayLike,
                            initial_angles: Optional[npt.ArrayLike], dx_values: npt.ArrayLike,
                            follow: Follow = "stable", *,
                            dy: float = 0.0, grid: Optional[int] = None, span: float = math.pi,
                            quasi_ratio: float = 5.0, quasi_window: float = 0.05,
                            threads: Optional[int] = None, on_invalid: OnInvalid = "raise",
                            progress: bool = False, row_offset: int = 0) -> Curves:
    """Force-deflection curves of many chains on one sweep, in parallel (GIL released).

    Parameters
    ----------
    lengths, stiffness : array_like, shape (B, n)
        One chain per row.
    initial_angles : array_like, shape (B, n), or None
        Unloaded shapes (``None``: straight).
    dx_values : array_like, shape (m,) or (B, m)
        The common sweep, or one per row (finite, strictly increasing).
    follow, dy, grid, span, quasi_ratio, quasi_window
        As in :func:`force_deflection`.
    threads, on_invalid, progress, row_offset
        As in :func:`critical_forces`: worker threads (the numbers do not depend on it), NaN
        rows (no events, empty labels) for invalid input under ``on_invalid="nan"``, a tqdm
        bar, and the global index of the first row in error messages.

    Returns
    -------
    Curves
        ``(B, m)`` arrays ``fx, fy, axial_load, energy, stiffness, stable`` (``angles`` is
        ``(B, m, n)``), per-chain ``labels`` and ``events``; ``curves[b]`` is row ``b``'s
        :class:`Curve`, with the same numbers as :func:`force_deflection` whatever the thread
        count.

    Raises
    ------
    InvalidInputError
        Naming the argument and the bad row.

    Examples
    --------
    >>> import numpy as np, chainstiff as cs
    >>> L = np.ones((2, 3)); k = np.array([[0, 1, 1], [1, 1, 1.0]])
    >>> q0 = np.array([[-0.3, 0.5, 0.4], [0.2, -0.4, 0.3]])
    >>> curves = cs.force_deflection_curves(L, k, q0, np.linspace(0, 0.3, 4))
    >>> curves.axial_load.shape
    (2, 4)
    >>> [len(c) for c in curves]
    [4, 4]
    """
    if (threads is not None or on_invalid != "raise" or progress or row_offset or np.ndim(dx_values) == 2
            or _arrays.is_pandas(lengths) or _arrays.is_pandas(stiffness)):
        from ._sweep import force_deflection_rows

        return force_deflection_rows(lengths, stiffness, initial_angles, dx_values, follow, _float("dy", dy),
                                     grid, _float("span", span), _float("quasi_ratio", quasi_ratio),
                                     _float("quasi_window", quasi_window), threads, on_invalid,
                                     progress, row_offset)
    return _core.force_deflection_curves(lengths, stiffness, initial_angles, dx_values, follow,
                                         _float("dy", dy), grid, _float("span", span),
                                         _float("quasi_ratio", quasi_ratio),
                                         _float("quasi_window", quasi_window))
