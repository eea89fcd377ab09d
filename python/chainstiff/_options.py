"""The names of the options passed by name, as ``Literal`` types for annotations and type
checkers. The core declares each list once and the binding parses against it
(``chainstiff._core.OPTIONS``; a test checks that these aliases agree with it)."""

from __future__ import annotations

from typing import Literal

__all__ = ["Method", "Follow", "OnInvalid"]

#: The buckling solvers (``method=``).
Method = Literal["auto", "paper", "dense", "banded"]
#: Which equilibrium a force-deflection curve follows (``follow=``).
Follow = Literal["stable", "global"]
#: What a batch does with an invalid row (``on_invalid=``).
OnInvalid = Literal["raise", "nan"]
