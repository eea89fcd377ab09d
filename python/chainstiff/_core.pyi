"""Type stubs of the compiled extension ``chainstiff._core`` (the thin PyO3 skin of the Rust
core). The public, documented API is in :mod:`chainstiff`; these are its building blocks."""

from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import numpy.typing as npt

#: Largest accepted ``threads=`` of the parallel batch functions.
MAX_THREADS: int

class InvalidInputError(ValueError): ...
class UnreachableError(ValueError): ...
class ConvergenceError(ArithmeticError): ...

class Chain:
    def __init__(
        self,
        lengths: npt.ArrayLike,
        stiffness: npt.ArrayLike,
        initial_angles: Optional[npt.ArrayLike] = None,
    ) -> None: ...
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
    def __eq__(self, other: object) -> bool: ...
    def __hash__(self) -> int: ...

# --- buckling of the straight chain -------------------------------------------------------
def critical_force(chain: Chain, method: str = "auto") -> float: ...

# {"critical_force": float, "method": str, "eigenvalues": ndarray | None,
#  "modes": [{"load", "angles", "transverse_reaction", "energy_factor", "half_waves",
#             "signs", "label", "stable"}, ...]}
def buckling_modes(chain: Chain, method: str = "auto", count: Optional[int] = None) -> Dict[str, Any]: ...
def critical_forces(
    lengths: npt.ArrayLike,
    stiffness: npt.ArrayLike,
    threads: Optional[int] = None,
    on_invalid: str = "raise",
    start: Optional[int] = 0,
    stop: Optional[int] = None,
    *,
    row_offset: Optional[int] = None,
    progress: Optional[Callable[[int], object]] = None,
) -> npt.NDArray[np.float64]: ...
def simd_level() -> str: ...

# --- equilibria, curves -------------------------------------------------------------------
# (angles, fx, fy, energy, kind, label, dx, dy, tip_stiffness (2, 2))
_EqTuple = Tuple[npt.NDArray[np.float64], float, float, float, str, str, float, float,
                 npt.NDArray[np.float64]]
# (kind, index, dx, axial_load, stiffness_before, stiffness_after, angles_before,
#  angles_after, label_before, label_after)
_EventTuple = Tuple[str, int, float, float, float, float, npt.NDArray[np.float64],
                    npt.NDArray[np.float64], str, str]
# (dx, dy, fx, fy, energy, angles, stiffness, stable, labels, events); per-point arrays are
# (m,) for one curve and (B, m) for a batch (angles (m, n) / (B, m, n); labels and events
# nested per chain in a batch)
_CurveTuple = Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64],
                    npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64],
                    npt.NDArray[np.float64], npt.NDArray[np.bool_], list, list]

def equilibria(chain: Chain, dx: float, dy: float = 0.0, grid: Optional[int] = None,
               span: float = ...) -> List[_EqTuple]: ...
def equilibrium_under_force(chain: Chain, fx: float, fy: float,
                            start: Optional[Sequence[float]] = None) -> _EqTuple: ...
def tip_stiffness(chain: Chain, angles: Sequence[float], fx: float,
                  fy: float) -> npt.NDArray[np.float64]: ...
def force_deflection(chain: Chain, dx_values: npt.ArrayLike, follow: str = "stable",
                     dy: float = 0.0, grid: Optional[int] = None, span: float = ...,
                     quasi_ratio: float = 5.0, quasi_window: float = 0.05) -> _CurveTuple: ...
def force_deflection_curves(lengths: npt.ArrayLike, stiffness: npt.ArrayLike,
                            initial_angles: Optional[npt.ArrayLike],
                            dx_values: npt.ArrayLike, follow: str = "stable",
                            dy: float = 0.0, grid: Optional[int] = None, span: float = ...,
                            quasi_ratio: float = 5.0,
                            quasi_window: float = 0.05) -> _CurveTuple: ...

# sweep kernels (rust/py/src/sweep.rs)
def critical_forces_at(
    lengths: npt.ArrayLike,
    stiffness: npt.ArrayLike,
    threads: Optional[int] = None,
    on_invalid: str = "raise",
    row_offset: Optional[int] = None,
) -> npt.NDArray[np.float64]: ...
def buckling_loads(
    lengths: npt.ArrayLike,
    stiffness: npt.ArrayLike,
    count: Optional[int] = None,
    first_mode: bool = False,
    threads: Optional[int] = None,
    on_invalid: str = "raise",
    row_offset: Optional[int] = None,
    method: str = "banded",
) -> Tuple[Any, Any, Any, Any, Any, List[Tuple[int, str]]]: ...
def force_deflection_rows_at(
    lengths: npt.ArrayLike,
    stiffness: npt.ArrayLike,
    initial_angles: Optional[npt.ArrayLike],
    dx_values: npt.ArrayLike,
    follow: str = "stable",
    dy: float = 0.0,
    grid: Optional[int] = None,
    span: float = ...,
    quasi_ratio: float = 5.0,
    quasi_window: float = 0.05,
    threads: Optional[int] = None,
    on_invalid: str = "raise",
    row_offset: Optional[int] = None,
) -> Tuple[Any, ...]: ...

# --- design: critical-force sensitivities -------------------------------------------------
# (force, d_lengths (n,), d_stiffness (n,), degenerate)
def critical_force_gradient(
    chain: Chain,
) -> Tuple[float, npt.NDArray[np.float64], npt.NDArray[np.float64], bool]: ...
# (F (B,), dL (B, n), dk (B, n), degenerate (B,)) for rows start..stop
def critical_force_gradients(
    lengths: npt.ArrayLike,
    stiffness: npt.ArrayLike,
    threads: Optional[int] = None,
    on_invalid: str = "raise",
    start: Optional[int] = None,
    stop: Optional[int] = None,
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.bool_]]: ...
# stiffness-allocation barrier: log det W(x), and (log det W, M (n, n)); None when infeasible
def barrier_logdet(lengths: npt.ArrayLike, x: npt.ArrayLike) -> Optional[float]: ...
def barrier_matrix(lengths: npt.ArrayLike, x: npt.ArrayLike) -> Optional[Tuple[float, npt.NDArray[np.float64]]]: ...
