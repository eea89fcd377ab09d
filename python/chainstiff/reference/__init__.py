"""Pure-NumPy reference implementation of the chainstiff public API.

This module is an independent twin of the Rust engine: it shares no numeric code with it and
is what property tests and benchmarks compare the engine against.  It only depends on NumPy
and on the plain result containers of :mod:`chainstiff._results`.

Conventions are those of the docs' theory page, ``docs/theory.md`` (equation numbers are the paper's, Zhao, Klimchik,
Pashkevich, Chablat, *Non-linear stiffness behavior of planar serial robotic manipulators*):

* ``q`` are relative joint angles, ``theta_j = q_1 + ... + q_j`` absolute link angles, the tip
  is ``(sum L cos theta, sum L sin theta)`` (eq. 21) and ``J`` is eq. 23.
* ``F = (fx, fy)`` is the external tip force, equilibrium ``k * (q - q0) = J^T F`` (eq. 6/22),
  compression means ``fx < 0`` and ``axial_load = -fx``.
* ``dx = x0 - x``, ``dy = y - y0`` with ``(x0, y0)`` the tip of ``q0``.

A *chain* argument is any object with ``lengths``, ``stiffness`` and ``initial_angles``
attributes, or a tuple ``(lengths, stiffness)`` / ``(lengths, stiffness, initial_angles)``.

The package's modules mirror the core's: :mod:`.chain` (arguments), :mod:`.kinematics`,
:mod:`.shape` (signs, half-waves, labels), :mod:`.buckling`, :mod:`.kkt`, :mod:`.equilibrium`
(the grid and force control), :mod:`.continuation`, :mod:`.events`, :mod:`.curve` and
:mod:`.branches` (bifurcation diagrams).
Errors are the package's own (:class:`chainstiff.ConvergenceError`, an ``ArithmeticError``;
:class:`chainstiff.InvalidInputError`, a ``ValueError``).
"""

from __future__ import annotations

from .._errors import ConvergenceError, InvalidInputError
from .branches import branches
from .buckling import buckling_modes, critical_force, critical_forces
from .curve import force_deflection
from .equilibrium import equilibria, equilibrium_under_force
from .kinematics import energy, jacobian, tip, tip_force, tip_stiffness

__all__ = [
    "ConvergenceError",
    "InvalidInputError",
    "branches",
    "buckling_modes",
    "critical_force",
    "critical_forces",
    "equilibria",
    "equilibrium_under_force",
    "force_deflection",
    "tip_stiffness",
    "tip",
    "jacobian",
    "energy",
    "tip_force",
]
