"""Type stubs of the compiled extension ``chainstiff._core`` (the thin PyO3 skin of the Rust
core). The public, documented API is in :mod:`chainstiff`; these are its building blocks."""

from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, final

import numpy as np
import numpy.typing as npt

from ._diagram import BifurcationDiagram
from ._errors import ConvergenceError as ConvergenceError
from ._errors import InvalidInputError as InvalidInputError
from ._errors import UnreachableError as UnreachableError
from ._results import BucklingAnalysis, Curve, Curves, Equilibrium

__all__ = [
    "InvalidInputError", "UnreachableError", "ConvergenceError", "Chain", "simd_level",
    "critical_force", "buckling_modes", "critical_forces", "equilibria",
    "equilibrium_under_force", "tip_stiffness", "force_deflection", "force_deflection_curves",
    "critical_forces_at", "buckling_loads", "force_deflection_rows_at", "MAX_THREADS", "OPTIONS",
    "barrier_logdet", "barrier_matrix", "critical_force_gradient", "critical_force_gradients",
    "branches",
]

#: Largest accepted ``threads=`` of the parallel batch functions.
MAX_THREADS: int
#: Every option's accepted names, ``{argument: (name, ...)}``.
OPTIONS: Dict[str, Tuple[str, ...]]

@final
class Chain:
    def __new__(
        cls,
        lengths: npt.ArrayLike,
        stiffness: npt.ArrayLike,
        initial_angles: Optional[npt.ArrayLike] = None,
    ) -> "Chain": ...
    @staticmethod
    def uniform(
        n: int, length: float = 1.0, stiffness: float = 1.0, passive_base: bool = False
    ) -> "Chain": ...
    @property
    def lengths(self) -> npt.NDArray[np.float64]: ...
    @property
    def stiffness(self) -> npt.NDArray[np.float64]: ...
    @property
    def initial_angles(self) -> npt.NDArray[np.float64]: ...
    @property
    def n(self) -> int: ...
    @property
    def total_length(self) -> float: ...
    @property
    def is_straight(self) -> bool: ...
    def __len__(self) -> int: ...
    def __eq__(self, value: object, /) -> bool: ...
    def __hash__(self) -> int: ...

# A chain argument: a Chain or ``(lengths, stiffness[, initial_angles])``; options are any
# string (the binding parses them against ``OPTIONS``; the public API annotates them with the
# ``Literal`` aliases of ``chainstiff._options``).
_ChainLike = object

# --- buckling of the straight chain -------------------------------------------------------
def critical_force(chain: _ChainLike, method: str = ...) -> float: ...
def buckling_modes(chain: _ChainLike, method: str = ..., count: Optional[int] = None) -> BucklingAnalysis: ...
def critical_forces(
    lengths: npt.ArrayLike,
    stiffness: npt.ArrayLike,
    threads: Optional[int] = None,
    on_invalid: str = ...,
    start: Optional[int] = None,
    stop: Optional[int] = None,
    *,
    row_offset: Optional[int] = None,
    progress: Optional[Callable[[int], object]] = None,
) -> npt.NDArray[np.float64]: ...
def simd_level() -> str: ...

# --- equilibria, curves -------------------------------------------------------------------
def equilibria(chain: _ChainLike, dx: float, dy: float = 0.0, grid: Optional[int] = None,
               span: float = ...) -> List[Equilibrium]: ...
def equilibrium_under_force(chain: _ChainLike, fx: float, fy: float,
                            start: Optional[Sequence[float]] = None) -> Equilibrium: ...
def tip_stiffness(chain: _ChainLike, angles: Sequence[float], fx: float,
                  fy: float) -> npt.NDArray[np.float64]: ...
def force_deflection(chain: _ChainLike, dx_values: npt.ArrayLike, follow: str = ...,
                     dy: float = 0.0, grid: Optional[int] = None, span: float = ...,
                     quasi_ratio: float = 5.0, quasi_window: float = 0.05) -> Curve: ...
def force_deflection_curves(lengths: npt.ArrayLike, stiffness: npt.ArrayLike,
                            initial_angles: Optional[npt.ArrayLike],
                            dx_values: npt.ArrayLike, follow: str = ...,
                            dy: float = 0.0, grid: Optional[int] = None, span: float = ...,
                            quasi_ratio: float = 5.0,
                            quasi_window: float = 0.05) -> Curves: ...

# sweep kernels (rust/py/src/sweep.rs)
def critical_forces_at(
    lengths: npt.ArrayLike,
    stiffness: npt.ArrayLike,
    threads: Optional[int] = None,
    on_invalid: str = ...,
    row_offset: Optional[int] = None,
) -> npt.NDArray[np.float64]: ...
def buckling_loads(
    lengths: npt.ArrayLike,
    stiffness: npt.ArrayLike,
    count: Optional[int] = None,
    first_mode: bool = False,
    threads: Optional[int] = None,
    on_invalid: Optional[str] = None,  # OnInvalid or "collect"
    row_offset: Optional[int] = None,
    method: str = ...,
) -> Tuple[Any, Any, Any, Any, Any, List[Tuple[int, str]]]: ...
def force_deflection_rows_at(
    lengths: npt.ArrayLike,
    stiffness: npt.ArrayLike,
    initial_angles: Optional[npt.ArrayLike],
    dx_values: npt.ArrayLike,
    follow: str = ...,
    dy: float = 0.0,
    grid: Optional[int] = None,
    span: float = ...,
    quasi_ratio: float = 5.0,
    quasi_window: float = 0.05,
    threads: Optional[int] = None,
    on_invalid: Optional[str] = None,  # OnInvalid or "collect"
    row_offset: Optional[int] = None,
) -> Tuple[Curves, npt.NDArray[np.bool_], List[Tuple[int, str]]]: ...

# --- design: critical-force sensitivities -------------------------------------------------
# (force, d_lengths (n,), d_stiffness (n,), degenerate)
def critical_force_gradient(
    chain: _ChainLike,
) -> Tuple[float, npt.NDArray[np.float64], npt.NDArray[np.float64], bool]: ...
# (F (B,), dL (B, n), dk (B, n), degenerate (B,)) of the batch
def critical_force_gradients(
    lengths: npt.ArrayLike,
    stiffness: npt.ArrayLike,
    threads: Optional[int] = None,
    on_invalid: str = ...,
    *,
    row_offset: Optional[int] = None,
    progress: Optional[Callable[[int], object]] = None,
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.bool_]]: ...
# stiffness-allocation barrier: log det W(x), and (log det W, M (n, n)); None when infeasible
def barrier_logdet(lengths: npt.ArrayLike, x: npt.ArrayLike) -> Optional[float]: ...
def barrier_matrix(lengths: npt.ArrayLike, x: npt.ArrayLike) -> Optional[Tuple[float, npt.NDArray[np.float64]]]: ...
# bifurcation diagrams (rust/py/src/branches.rs): the binding builds the chainstiff._diagram objects
def branches(chain: _ChainLike, dx_max: float, count: Optional[int] = None, *, dx_min: Optional[float] = None,
             resolution: Optional[int] = None, load_max: Optional[float] = None) -> BifurcationDiagram: ...
