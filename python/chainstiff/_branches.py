"""Bifurcation diagrams: every equilibrium branch, stable and unstable, with its folds, limit
points and bifurcation points (theory page, "Bifurcation diagrams").

A thin wrapper: the Rust core validates the arguments, traces the branches and locates the
special points; the binding builds the :class:`~chainstiff.BifurcationDiagram` itself.
"""

from __future__ import annotations

from typing import Optional

from . import _core
from ._diagram import BifurcationDiagram

__all__ = ["branches"]


def branches(chain: object, dx_max: float, count: Optional[int] = None, *, dx_min: float = 0.0,
             resolution: int = 200, load_max: Optional[float] = None) -> BifurcationDiagram:
    """The bifurcation diagram of a chain: every equilibrium branch in ``dx_min <= dx <= dx_max``.

    The equilibria under displacement control (the tip on ``y = y0`` at ``x = x0 - dx``) form
    curves in the angles, the tip force and ``dx``. Each is followed by pseudo-arclength
    continuation, so it passes folds in ``dx`` and in the load; along it the stability index
    (the number of unstable directions, from the inertia of the reduced Hessian) is tracked,
    and where it changes the fold or bifurcation point is located by solving the branch
    equations together with a test function that vanishes there (``t_d = 0`` for a fold, the
    reduced Hessian's eigenvalue nearest zero for a bifurcation, ``d load / ds = 0`` for a
    limit point), to round-off, independently of the sampling. Every step is O(n).

    Where branches start:

    - a straight chain (``q0[1:] == 0``): the straight shape at ``dx = 0`` under every load up
      to just above the last traced buckling load (label ``"straight"``), and at each of the
      ``count`` lowest buckling loads a pair of branches (``+`` and ``-``) leaving along the
      mode's shape;
    - a bent chain: the unloaded shape, followed both ways; for ``n <= 6`` every equilibrium the
      grid search (:func:`equilibria`) finds at ``dx_min``, then at four deflections across the
      window every one not on a branch yet; for longer chains the unloaded shape mirrored across
      its chord (the branch on the other side) and the equilibria near the three lowest buckling
      modes of the straightened chain, both sides, in the middle of the window (the branches of
      a nearly straight chain's imperfect bifurcations);
    - at every simple bifurcation point found, the two halves of the branch crossing there.

    Parameters
    ----------
    chain : Chain or tuple
        The chain (at most one passive joint: a mechanism has no isolated equilibria).
    dx_max : float
        Largest deflection of the window.
    count : int, optional
        Straight chains: the number of buckling modes whose branch pairs are traced, lowest
        first (``1 <= count <= n - 1``; default ``min(n - 1, 5)``). Must be None for a bent
        chain.
    dx_min : float, default 0
        Smallest deflection of the window (0 for a straight chain, which cannot stretch;
        negative values pull a bent chain).
    resolution : int, default 200
        Step control: the largest continuation step is ``1 / resolution`` of the window in a
        scaled arclength (deflection over the window's width, load over a load scale, angles in
        radians), so a branch crossing the window gets a few hundred points; steps are shorter
        where the branch turns. Between 10 and 100000.
    load_max : float, optional
        Branches end where ``|axial_load|`` reaches this. Default: ten times the load scale (the
        largest traced buckling load of a straight chain, the critical force of the straightened
        chain otherwise).

    Returns
    -------
    BifurcationDiagram
        ``.branches`` (each a :class:`Branch`: arrays ``dx, fx, fy, axial_load, energy,
        angles, stiffness, index, stable``, the shape ``label`` and per-point ``labels``, and
        why it ``end`` s) and ``.points`` (each a :class:`SpecialPoint`: ``kind``
        ``"bifurcation"``, ``"fold"`` or ``"limit-point"``, ``dx``, ``load``, the ``branches``
        through it).

    Raises
    ------
    InvalidInputError
        A bad argument (named), a mechanism, ``count`` for a bent chain, ``dx_min != 0`` for a
        straight chain, or a window that puts the tip out of reach.
    ConvergenceError
        A branch cannot leave its buckling mode.

    See Also
    --------
    chainstiff.plot.diagram : draws the diagram.
    force_deflection : the one branch a test rig follows (``follow="stable"``).

    Examples
    --------
    The straight 4-link chain: three branch pairs leave the straight shape at the buckling loads.

    >>> import chainstiff as cs
    >>> d = cs.branches(cs.Chain.uniform(4), 0.5)
    >>> [(p.kind, round(p.load, 4)) for p in d.points]
    [('bifurcation', 0.924), ('bifurcation', 2.3057), ('bifurcation', 3.5203)]
    >>> [(b.label, int(b.index[-1])) for b in d.branches]
    [('straight', 3), ('U+', 0), ('U-', 0), ('ZU+', 1), ('ZU-', 1), ('Z+', 2), ('Z-', 2)]
    >>> round(float(d.branches[1].axial_load[-1]), 4)  # U+ at dx = 0.5
    0.9681

    The 3-link Z-shaped chain breaks its symmetry: the symmetric branch goes unstable at a
    bifurcation point, where two asymmetric (stable) branches are born.

    >>> import math
    >>> from chainstiff.demo import three_link_initial
    >>> z = cs.Chain([1, 1, 1], [0, 1, 1], three_link_initial(math.pi / 10, -math.pi / 10))
    >>> bp = [p for p in cs.branches(z, 0.2).points if p.kind == "bifurcation"][0]
    >>> round(bp.dx, 6), round(bp.load, 6), bp.branches
    (0.040735, 1.012252, (0, 1, 2))
    """
    return _core.branches(chain, dx_max, count, dx_min=dx_min, resolution=resolution,
                          load_max=load_max)
