"""The exceptions of chainstiff, raised alike by the Rust core (through the binding) and by
:mod:`chainstiff.reference`, so one ``except`` clause serves both.

Pure Python with no dependency: the reference and its standalone tests load it without the
compiled extension.
"""

from __future__ import annotations

__all__ = ["InvalidInputError", "InvalidTypeError", "UnreachableError", "ConvergenceError"]


class InvalidInputError(ValueError):
    """An argument is out of its domain; the message names it and the index."""

    __module__ = "chainstiff"


class UnreachableError(ValueError):
    """The requested tip position is out of the chain's reach."""

    __module__ = "chainstiff"


class ConvergenceError(ArithmeticError):
    """An iterative solver stopped before reaching its tolerance (the input was fine, the
    iteration was not)."""

    __module__ = "chainstiff"


class InvalidTypeError(InvalidInputError, TypeError):
    """An argument of the wrong kind: both an :class:`InvalidInputError` (a ``ValueError``)
    and a ``TypeError``, so either ``except`` catches it (like NumPy's ``AxisError``)."""

    __module__ = "chainstiff"
