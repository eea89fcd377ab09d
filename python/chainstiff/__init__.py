"""chainstiff: when and how a compliant planar serial manipulator buckles.

Critical forces and buckling modes of straight chains, equilibria and force-deflection curves
of straight and non-straight chains, their stability and events (buckling, snap-through,
quasi-buckling). A Rust core does the numerics; :mod:`chainstiff.reference` is an independent
pure-NumPy twin of the same functions.
"""

from __future__ import annotations

from ._branches import branches
from ._buckling import *  # noqa: F401,F403
from ._buckling import __all__ as _buckling_all
from ._core import Chain
from ._design import *  # noqa: F401,F403
from ._design import __all__ as _design_all
from ._diagram import BifurcationDiagram, Branch, SpecialPoint
from ._equilibrium import *  # noqa: F401,F403
from ._equilibrium import __all__ as _equilibrium_all
from ._errors import ConvergenceError, InvalidInputError, InvalidTypeError, UnreachableError
from ._options import Follow, Method, OnInvalid
from ._results import BucklingAnalysis, Curve, Curves, Equilibrium, Event, Mode

__version__ = "0.1.0"


def __getattr__(name: str):  # lazy: reference and plot load only when asked for
    if name in ("reference", "plot"):
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'chainstiff' has no attribute {name!r}")


__all__ = [
    "Chain",
    "InvalidInputError",
    "InvalidTypeError",
    "UnreachableError",
    "ConvergenceError",
    "Mode",
    "BucklingAnalysis",
    "Equilibrium",
    "Event",
    "Curve",
    "Curves",
    "Method",
    "Follow",
    "OnInvalid",
    "BifurcationDiagram",
    "Branch",
    "SpecialPoint",
    "branches",
    "reference",  # noqa: F405 (lazy, see __getattr__)
    *_buckling_all,
    *_equilibrium_all,
    *_design_all,
]
