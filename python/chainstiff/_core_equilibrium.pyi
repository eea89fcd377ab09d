# Stubs of the equilibrium functions of chainstiff._core (to be merged into _core.pyi).
from typing import List, Optional, Sequence, Tuple

import numpy as np
import numpy.typing as npt

from ._core import Chain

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
def force_deflection(chain: Chain, dx_values: Sequence[float], follow: str = "stable",
                     dy: float = 0.0, grid: Optional[int] = None, span: float = ...,
                     quasi_ratio: float = 5.0, quasi_window: float = 0.05) -> _CurveTuple: ...
def force_deflection_curves(lengths: npt.ArrayLike, stiffness: npt.ArrayLike,
                            initial_angles: Optional[npt.ArrayLike],
                            dx_values: Sequence[float], follow: str = "stable",
                            dy: float = 0.0, grid: Optional[int] = None, span: float = ...,
                            quasi_ratio: float = 5.0,
                            quasi_window: float = 0.05) -> _CurveTuple: ...
