"""Design tools: exact sensitivities of the critical force and globally optimal stiffness
allocation.

Sensitivities come from the Rust core (first-order eigenvalue perturbation of the buckling
pencil on the banded solver's certified load and mode). :func:`optimize_stiffness` solves the
convex problem ``min w.k  s.t.  F_c(k) >= F_target, lo <= k <= hi`` (``F_c`` is concave and
positively homogeneous of degree 1 in ``k``) by a primal barrier method on the banded linear
matrix inequality ``P(k) - F_target T >= 0`` and certifies the result with a lower bound from
a linear program over supergradient cuts of the lowest modes (duality gap).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any, Optional, Tuple

import numpy as np

from . import _core
from ._core import Chain
from ._errors import ConvergenceError, InvalidInputError

__all__ = ["NonDifferentiableWarning", "Gradient", "BatchGradient", "OptimalDesign", "optimize_stiffness"]


class NonDifferentiableWarning(UserWarning):
    """The lowest buckling load is (numerically) double, so the critical force has no
    derivative there; the value returned is a one-sided derivative (a supergradient in the
    stiffnesses, since the critical force is concave in them)."""


class Gradient(tuple):
    """``(force, d_lengths, d_stiffness)`` of :func:`chainstiff.critical_force` with
    ``gradient=True``; unpacks as a 3-tuple.

    Attributes
    ----------
    force : float
        The critical force.
    d_lengths, d_stiffness : ndarray, shape (n,)
        ``dF/dL`` and ``dF/dk`` (read-only).
    degenerate : bool
        True where the lowest load is double within a relative ``1e-8`` (no derivative: the
        values are one-sided, a supergradient in ``k``; a
        :class:`NonDifferentiableWarning` is issued).
    """

    degenerate: bool

    def __new__(cls, force: float, d_lengths: np.ndarray, d_stiffness: np.ndarray, degenerate: bool):
        d_lengths.setflags(write=False)
        d_stiffness.setflags(write=False)
        obj = super().__new__(cls, (float(force), d_lengths, d_stiffness))
        obj.degenerate = bool(degenerate)
        return obj

    @property
    def force(self) -> float:
        return self[0]

    @property
    def d_lengths(self) -> np.ndarray:
        return self[1]

    @property
    def d_stiffness(self) -> np.ndarray:
        return self[2]

    def __repr__(self) -> str:
        return (
            f"Gradient(force={self[0]:.10g}, d_lengths={np.array2string(self[1], precision=4)}, "
            f"d_stiffness={np.array2string(self[2], precision=4)}"
            + (", degenerate=True" if self.degenerate else "")
            + ")"
        )


class BatchGradient(tuple):
    """``(F (B,), dL (B, n), dk (B, n))`` of :func:`chainstiff.critical_forces` with
    ``gradient=True``; unpacks as a 3-tuple. ``degenerate`` is a ``(B,)`` bool array (rows
    whose lowest load is double: one-sided values, see :class:`Gradient`)."""

    degenerate: np.ndarray

    def __new__(cls, f: np.ndarray, dl: np.ndarray, dk: np.ndarray, degenerate: np.ndarray):
        obj = super().__new__(cls, (f, dl, dk))
        obj.degenerate = degenerate
        return obj


def _warn_degenerate(what: str) -> None:
    warnings.warn(
        f"{what}: the lowest buckling load is double (relative gap < 1e-8), so the critical force "
        "has no derivative there; returning a one-sided derivative (a supergradient in the stiffnesses)",
        NonDifferentiableWarning,
        stacklevel=3,
    )


def critical_force_gradient(chain: Chain) -> Gradient:
    """Critical force and its exact derivatives (see :func:`chainstiff.critical_force`)."""
    f, dl, dk, deg = _core.critical_force_gradient(chain)
    if deg:
        _warn_degenerate("critical_force")
    return Gradient(f, dl, dk, deg)


def critical_forces_gradient(
    L: np.ndarray, K: np.ndarray, threads: Optional[int], on_invalid: str, progress: bool,
    row_offset: int = 0,
) -> BatchGradient:
    """Batch gradients (see :func:`chainstiff.critical_forces`): one core call, the progress
    bar advancing from the calling thread while the workers run."""
    if not progress:
        f, dl, dk, deg = _core.critical_force_gradients(L, K, threads, on_invalid, row_offset=row_offset)
    else:
        from tqdm.auto import tqdm

        bar = tqdm(total=L.shape[0], unit="chain", desc="critical_forces")
        try:
            f, dl, dk, deg = _core.critical_force_gradients(
                L, K, threads, on_invalid, row_offset=row_offset,
                progress=lambda done: bar.update(done - bar.n))
        finally:
            bar.close()
    if deg.any():
        rows_ = np.flatnonzero(deg)
        _warn_degenerate(f"critical_forces rows {rows_[:5].tolist()}{' ...' if len(rows_) > 5 else ''}")
    return BatchGradient(f, dl, dk, deg)


# --- optimal stiffness allocation -------------------------------------------------------------


@dataclass(frozen=True, repr=False, eq=False)
class OptimalDesign:
    """Result of :func:`optimize_stiffness`: a certified globally optimal stiffness allocation.

    Attributes
    ----------
    lengths : ndarray, shape (n,)
        The link lengths (given).
    stiffness : ndarray, shape (n,)
        The optimal joint stiffnesses (feasible: ``critical_force >= target_force``, within the
        bounds).
    cost : float
        ``weights . stiffness`` (an upper bound on the optimum).
    lower_bound : float
        A certified lower bound on the optimal cost: the value of the Lagrangian dual at the
        multipliers of supergradient cuts (valid for every feasible design, see the guide).
    duality_gap : float
        ``(cost - lower_bound) / cost``: the optimum is within this relative distance of
        ``cost``.
    critical_force : float
        The critical force of ``stiffness`` (certified banded load).
    target_force : float
        The requested critical force.
    active_modes : tuple of Mode
        The buckling modes of the optimum that carry the certificate (positive dual
        weights), lowest load first; two or more when the lowest loads coalesce.
    mode_weights : ndarray
        Their dual weights (Lagrange multipliers of the cuts, in cost per unit force).
    weights, lower, upper : ndarray, shape (n,)
        The cost weights and the bounds used.
    iterations : int
        Newton steps of the barrier method.
    """

    lengths: np.ndarray
    stiffness: np.ndarray
    cost: float
    lower_bound: float
    duality_gap: float
    critical_force: float
    target_force: float
    active_modes: Tuple[Any, ...]
    mode_weights: np.ndarray
    weights: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    iterations: int

    def __post_init__(self) -> None:
        for name in ("lengths", "stiffness", "mode_weights", "weights", "lower", "upper"):
            a = np.array(getattr(self, name), dtype=float, copy=True)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def chain(self) -> Chain:
        """The optimal chain."""
        return Chain(self.lengths, self.stiffness)

    def __repr__(self) -> str:
        st = np.array2string(self.stiffness, precision=5, threshold=12, edgeitems=3)
        loads = ", ".join(f"{m.load:.8g}" for m in self.active_modes)
        return (
            f"OptimalDesign(n={len(self.stiffness)}, cost={self.cost:.10g}, "
            f"lower_bound={self.lower_bound:.10g}, duality_gap={self.duality_gap:.2e}, "
            f"critical_force={self.critical_force:.10g} (target {self.target_force:.10g}), "
            f"active_modes=[{loads}], iterations={self.iterations}, stiffness={st})"
        )

    def to_frame(self) -> Any:
        """One row per joint: ``joint, length, stiffness, weight, lower, upper`` (pandas)."""
        try:
            import pandas as pd
        except ImportError as e:  # pragma: no cover - optional dependency
            raise ImportError("OptimalDesign.to_frame needs pandas (pip install pandas)") from e
        return pd.DataFrame(
            {
                "joint": np.arange(1, len(self.stiffness) + 1),
                "length": self.lengths,
                "stiffness": self.stiffness,
                "weight": self.weights,
                "lower": self.lower,
                "upper": self.upper,
            }
        )


def _scipy() -> Any:
    try:
        import scipy.linalg
        import scipy.optimize
        import scipy.sparse  # noqa: F401
    except ImportError as e:  # pragma: no cover - scipy is in the "design" extra
        raise ImportError(
            "optimize_stiffness needs SciPy (banded Cholesky, HiGHS LP): pip install 'chainstiff[design]'"
        ) from e
    return scipy


def _vector(v: Any, n: int, name: str, default: float) -> np.ndarray:
    if v is None:
        return np.full(n, default)
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be numbers, got {v!r}") from None
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise InvalidInputError(f"{name} must have shape ({n},) like lengths, got {a.shape}")
    return a


def _q_matrix(L: np.ndarray) -> Any:
    """Sparse ``A`` (m x n) with ``q = A^T y``: column i holds the coefficients of joint i's
    angle in the node displacements, so ``P(k) = A diag(k) A^T``."""
    import scipy.sparse as sp

    n = len(L)
    m = n - 1
    a = 1.0 / L
    rows, cols, vals = [], [], []
    for i in range(n):
        ap = a[i - 1] if i >= 1 else 0.0
        for node, c in ((i - 1, ap), (i, -(ap + a[i])), (i + 1, a[i])):
            if 1 <= node <= m and c != 0.0:
                rows.append(node - 1)
                cols.append(i)
                vals.append(c)
    return sp.csr_matrix((vals, (rows, cols)), shape=(m, n))


def _t_banded(L: np.ndarray) -> np.ndarray:
    """``T`` in the upper banded storage of ``scipy.linalg.cholesky_banded`` (3 rows)."""
    a = 1.0 / L
    m = len(L) - 1
    ab = np.zeros((3, m))
    ab[2] = a[:-1] + a[1:]
    ab[1, 1:] = -a[1:-1]
    return ab


def _p_banded(L: np.ndarray, k: np.ndarray) -> np.ndarray:
    """``P(k) = Dq^T diag(k) Dq`` in upper banded storage: joint i's angle is
    ``q_i = a_{i-1} Y_{i-1} - (a_{i-1} + a_i) Y_i + a_i Y_{i+1}`` (``a = 1 / L``, node
    displacements ``Y``, ``Y_0 = Y_n = 0``), a rank-one term on unknowns ``i-2, i-1, i``."""
    n = len(L)
    m = n - 1
    a = 1.0 / L
    ap = np.concatenate([[0.0], a[:-1]])
    c = np.stack([ap, -(ap + a), a])  # coefficients on unknowns i-2, i-1, i
    ab = np.zeros((3, m + 4))  # padded: column j + 2 is unknown j
    base = np.arange(n)  # unknown index of coefficient r is base + r - 2
    for r in range(3):
        np.add.at(ab[2], base + r, k * c[r] * c[r])
        for s_ in range(r + 1, 3):
            np.add.at(ab[2 - (s_ - r)], base + s_, k * c[r] * c[s_])
    return ab[:, 2 : m + 2].copy()


def _mode_cut(L: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Supergradient ``g`` of the critical force in ``k`` from any joint-angle vector ``q``:
    ``F(k') <= g . k'`` for every ``k' >= 0`` (Rayleigh: ``F(k') <= sum k' q^2 / sum L theta^2``)."""
    theta = np.cumsum(q)
    return q * q / float(np.dot(L, theta * theta))


def optimize_stiffness(
    lengths: Any,
    target_force: float,
    weights: Any = None,
    bounds: Any = None,
    tol: float = 1e-9,
    max_iter: int = 500,
) -> OptimalDesign:
    """Globally optimal joint stiffnesses for a required critical force, with a certificate.

    Solves ``min w . k  subject to  F_c(k) >= target_force,  lower <= k <= upper`` for a
    straight chain of the given link lengths. ``F_c`` (the lowest buckling load) is the
    minimum of Rayleigh quotients that are linear in ``k``, hence concave and positively
    homogeneous of degree 1, so the problem is convex: the linear matrix inequality
    ``P(k) - F T >= 0`` with the banded pencil of the chain. It is solved by a primal barrier
    (path-following Newton) method on ``-log det(P(k) - F T)`` using banded Cholesky
    factorisations, which handles coalescing lowest loads (where gradient methods stall).
    The result is then certified independently of the barrier iterates: it is made exactly
    feasible with the banded solver (a feasible point scaled by ``F / F_c(k)`` where the
    bounds allow, else moved towards ``upper``), and a lower bound comes from the lowest
    modes of the optimum: every mode shape ``q`` gives a cut ``F_c(k) <= g . k``
    (``g_i = q_i^2 / sum L theta^2``), a linear program (SciPy's HiGHS) over those cuts gives
    dual weights, and the Lagrangian dual value at those weights is a lower bound valid for
    every feasible design. ``duality_gap`` is the relative distance between the two.

    Parameters
    ----------
    lengths : array_like, shape (n,)
        Link lengths (``n >= 2``, finite, ``> 0``).
    target_force : float
        Required critical force (``> 0``).
    weights : array_like, shape (n,), optional
        Cost weights ``w > 0`` (default ones: the total stiffness).
    bounds : (lower, upper), optional
        Bounds on ``k``, each a scalar or an ``(n,)`` array; ``upper`` may be ``inf``
        (default ``(0, inf)``). ``lower == upper`` fixes a joint.
    tol : float
        Target relative duality gap of the barrier method (the certificate is computed
        afterwards and reported whatever it is).
    max_iter : int
        Cap on Newton steps.

    Returns
    -------
    OptimalDesign

    Raises
    ------
    InvalidInputError
        For bad input, or when no design within the bounds reaches ``target_force``.
    ConvergenceError
        When the barrier method used all ``max_iter`` Newton steps and the certified duality
        gap is still above ``100 * tol`` (the design found is not reported as optimal).
    ImportError
        Without SciPy (``pip install 'chainstiff[design]'``).

    Examples
    --------
    >>> import chainstiff as cs
    >>> d = cs.optimize_stiffness([1.0] * 4, target_force=1.0)
    >>> d.critical_force >= 1.0 - 1e-9, d.duality_gap < 1e-7
    (True, True)
    >>> bool(d.cost < 4 / cs.critical_force(cs.Chain.uniform(4)))  # beats uniform stiffness
    True
    """
    scipy = _scipy()
    from ._buckling import buckling_modes, critical_force

    try:
        L = np.asarray(lengths, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"lengths must be numbers, got {lengths!r}") from None
    if L.ndim != 1 or len(L) < 2:
        raise InvalidInputError(f"lengths must be 1-D with at least 2 links, got shape {L.shape}")
    n = len(L)
    Chain(L, np.ones(n))  # validates the lengths (names the index)
    try:
        F = float(target_force)
    except (TypeError, ValueError):
        raise InvalidInputError(f"target_force must be a number, got {target_force!r}") from None
    if not (math.isfinite(F) and F > 0):
        raise InvalidInputError(f"target_force must be finite and > 0, got {target_force!r}")
    w = _vector(weights, n, "weights", 1.0)
    for i, v in enumerate(w):
        if not (math.isfinite(v) and v > 0):
            raise InvalidInputError(f"weights[{i}] must be finite and > 0, got {v}")
    if bounds is None:
        lo, hi = np.zeros(n), np.full(n, np.inf)
    else:
        try:
            blo, bhi = bounds
        except (TypeError, ValueError):
            raise InvalidInputError(f"bounds must be a pair (lower, upper), got {bounds!r}") from None
        lo = _vector(0.0 if blo is None else blo, n, "bounds[0]", 0.0)
        hi = _vector(np.inf if bhi is None else bhi, n, "bounds[1]", np.inf)
    for i in range(n):
        if not (math.isfinite(lo[i]) and lo[i] >= 0):
            raise InvalidInputError(f"bounds[0][{i}] (lower) must be finite and >= 0, got {lo[i]}")
        if not (hi[i] >= lo[i]) or math.isnan(hi[i]):
            raise InvalidInputError(f"bounds[1][{i}] (upper) must be >= lower {lo[i]}, got {hi[i]}")

    # Dimensionless problem: k = F * Lbar * x, lengths / Lbar, target 1.
    Lbar = float(np.mean(L))
    ks = F * Lbar
    Ln = L / Lbar
    xlo, xhi = lo / ks, hi / ks

    def fc(x: np.ndarray) -> float:
        return float(critical_force(Chain(Ln, x)))

    # Feasibility and a strictly interior start.
    free = xhi > xlo
    big = np.where(np.isfinite(xhi), xhi, np.maximum(xlo, 1.0) * 1e6 + 1e6)
    if fc(big) < 1.0:
        raise InvalidInputError(
            f"no stiffness within the bounds reaches target_force {F:g}: the largest allowed "
            f"stiffnesses give {fc(big) * F:.6g}"
        )
    x0 = None
    s0 = 2.0 / max(fc(np.where(free, 1.0, xlo) + xlo), 1e-300)  # scaling law: F_c(s0) ~ 2
    for theta in (0.5, 0.9, 0.99, 0.999, 1 - 1e-5, 1 - 1e-7):
        for s in s0 * 10.0 ** np.arange(0, 13, 2):
            cand = np.where(np.isfinite(xhi), xlo + theta * (xhi - xlo), xlo + s * (1 + xlo))
            if fc(cand) > 1.0 + 1e-6:
                x0 = cand
                break
        if x0 is not None:
            break
    iterations = 0
    if x0 is None:  # the feasible set has (numerically) no interior: the upper bounds
        x = big.copy()
    else:
        with _one_blas_thread():
            x, iterations = _barrier(scipy, Ln, x0, w, xlo, xhi, free, tol, max_iter)

    # Certificate: exact feasibility by the banded solver, then the dual bound.
    x = _make_feasible(fc, x, xlo, xhi, big)
    xf = fc(x)
    cost = float(np.dot(w, x))
    chain = Chain(Ln, x)
    count = min(n - 1, 8)
    modes = buckling_modes(chain, method="banded", count=count).modes
    Q = np.array([np.asarray(m.angles, dtype=float) for m in modes])
    # cuts from the modes and, within the cluster of (nearly) coalesced lowest loads, from
    # combinations of pairs of them: the dual matrix on a multiple eigenspace is a PSD matrix
    # in the span, not only a weighting of the computed basis
    cluster = [i for i, m in enumerate(modes) if m.load <= modes[0].load * (1 + 1e-3)]
    coef = [np.eye(len(modes))[i] for i in range(len(modes))]
    for a in range(len(cluster)):
        for b in range(a + 1, len(cluster)):
            for phi in np.linspace(0.0, np.pi, 8, endpoint=False)[1:]:
                c = np.zeros(len(modes))
                c[cluster[a]], c[cluster[b]] = math.cos(phi), math.sin(phi)
                coef.append(c)
    A = np.array(coef)
    cuts = np.array([_mode_cut(Ln, q) for q in A @ Q])
    lb, cw = _dual_bound(scipy, cuts, w, xlo, xhi)
    # the dual matrix on the cluster's span is S = sum_j c_j a_j a_j^T (a_j: cut j's
    # coefficients there); its eigenvectors are the cuts that the fixed angles only
    # approximate: add them and solve again while the bound improves
    for _ in range(4 if len(cluster) > 1 else 0):
        cost_now = float(np.dot(w, x))
        if cost_now <= 0 or (cost_now - lb) / cost_now <= 0.1 * tol:
            break
        Ac = A[:, cluster]
        S = (Ac * cw[:, None]).T @ Ac
        ev, V = np.linalg.eigh(S)
        new = []
        for j in range(len(cluster)):
            if ev[j] > 1e-12 * max(float(ev[-1]), 1e-300):
                c = np.zeros(len(modes))
                c[cluster] = V[:, j]
                new.append(c)
        if not new:
            break
        A2 = np.vstack([A, np.array(new)])
        cuts2 = np.vstack([cuts, [_mode_cut(Ln, q) for q in np.array(new) @ Q]])
        lb2, cw2 = _dual_bound(scipy, cuts2, w, xlo, xhi)
        if lb2 <= lb:
            break
        A, cuts, lb, cw = A2, cuts2, lb2, cw2
    per_mode = (A * A).T @ cw  # each cut's weight shared among its modes by c_i^2
    big_w = 1e-9 * max(float(per_mode.max()), 1e-300)
    active = tuple(m for m, c in zip(modes, per_mode) if c > big_w)
    weights_active = np.array([c for c in per_mode if c > big_w])
    gap = max(0.0, (cost - lb) / cost) if cost > 0 else 0.0
    if iterations >= max_iter and gap > 100 * tol:
        raise ConvergenceError(
            f"optimize_stiffness: the barrier method used all max_iter={max_iter} Newton steps and "
            f"its design is certified only within a duality gap of {gap:.2e} (tol {tol:g}); "
            "raise max_iter"
        )
    # back to physical units: stiffness ks x, loads F x (modes are scale-free in k only)
    scale_modes = tuple(_rescale_mode(m, F, L, x * ks) for m in active)
    return OptimalDesign(
        lengths=L,
        stiffness=x * ks,
        cost=cost * ks,
        lower_bound=lb * ks,
        duality_gap=gap,
        critical_force=xf * F,
        target_force=F,
        active_modes=scale_modes,
        mode_weights=weights_active * ks / F,
        weights=w,
        lower=lo,
        upper=hi,
        iterations=iterations,
    )


def _one_blas_thread() -> Any:
    """One BLAS thread for the barrier's dense Cholesky solves (with threadpoolctl, when
    installed): many threads gain little at these sizes and stall when the cores are busy."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _rescale_mode(m: Any, F: float, L: np.ndarray, k: np.ndarray) -> Any:
    from ._results import Mode

    return Mode(
        load=m.load * F,
        angles=m.angles,
        transverse_reaction=m.transverse_reaction * F,
        energy_factor=m.energy_factor * F,
        half_waves=m.half_waves,
        signs=m.signs,
        label=m.label,
        stable=m.stable,
    )


def _make_feasible(fc: Any, x: np.ndarray, xlo: np.ndarray, xhi: np.ndarray, big: np.ndarray) -> np.ndarray:
    """A point with ``F_c >= 1`` (certified load) near ``x``: scaled by ``1 / F_c`` (the
    scaling law) where that stays within the upper bounds, else moved towards the upper
    bounds by bisection (``F_c`` is concave, so its superlevel set meets the segment in an
    interval)."""
    f = fc(x)
    if f > 1.0:  # strictly inside (a barrier iterate): scale down onto F_c = 1 where allowed
        y = x / f
        if np.all(y >= xlo):
            for _ in range(5):
                if fc(y) >= 1.0:
                    return y
                y = np.minimum(y * (1 + 1e-15), xhi)
        return x
    if f == 1.0:
        return x
    s = (1.0 / f) * (1 + 4e-16) if f > 0 else np.inf
    if np.isfinite(s) and np.all(s * x <= xhi):
        y = s * x
        for _ in range(5):
            if fc(y) >= 1.0:
                return y
            y = np.minimum(y * (1 + 1e-15), xhi)
    a, b = 0.0, 1.0  # x + t (big - x): t = 1 is feasible
    for _ in range(100):
        t = 0.5 * (a + b)
        if fc(x + t * (big - x)) >= 1.0:
            b = t
        else:
            a = t
    return x + b * (big - x)


def _dual_bound(scipy: Any, G: np.ndarray, w: np.ndarray, xlo: np.ndarray, xhi: np.ndarray) -> Tuple[float, np.ndarray]:
    """Lower bound on ``min w.x s.t. F_c(x) >= 1, xlo <= x <= xhi`` from the cuts
    ``F_c(x) <= G_j . x``: multipliers ``c >= 0`` from the LP ``min w.x s.t. G x >= 1`` (HiGHS),
    then the Lagrangian dual value ``sum c + sum_i min_{x_i in [lo_i, hi_i]} (w - G^T c)_i x_i``,
    a valid bound for any ``c >= 0`` whatever the LP's tolerances (``c`` is scaled down where
    an unbounded joint would make it ``-inf``)."""
    from scipy.optimize import linprog

    bnds = [(float(a), None if not np.isfinite(b) else float(b)) for a, b in zip(xlo, xhi)]
    # HiGHS's default tolerances (1e-7) would leave multipliers that certify only to ~1e-8
    res = linprog(w, A_ub=-G, b_ub=-np.ones(len(G)), bounds=bnds, method="highs",
                  options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10})
    if res.status != 0 or res.ineqlin is None:
        return 0.0, np.zeros(len(G))
    c = np.maximum(-np.asarray(res.ineqlin.marginals, dtype=float), 0.0)
    unb = ~np.isfinite(xhi)

    def value(c: np.ndarray) -> float:
        r = w - G.T @ c
        r = np.where(unb & (r < 0) & (r > -1e-15 * w), 0.0, r)
        lo_part = np.where(r >= 0, r * xlo, np.where(np.isfinite(xhi), r * np.where(np.isfinite(xhi), xhi, 0), -np.inf))
        return float(c.sum() + lo_part.sum())

    load = G.T @ c
    if np.any(unb & (load > w)):
        c = c * float(np.min(w[unb & (load > w)] / load[unb & (load > w)])) * (1 - 1e-15)
    return max(value(c), 0.0), c


def _barrier(
    scipy: Any,
    L: np.ndarray,
    x0: np.ndarray,
    w: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    free: np.ndarray,
    tol: float,
    max_iter: int,
) -> Tuple[np.ndarray, int]:
    """Path-following barrier method for ``min w.x s.t. P(x) - T > 0, lo < x < hi``.

    In the variables ``z = T y`` the pencil is ``P = T W_P T`` with
    ``W_P = diag(x_2..x_n) + x_1 u u^T`` (``u = T^-1 e_1 / L_1``), so
    ``P - T > 0  <=>  W(x) = W_P - T^-1 > 0``, where ``T^-1`` is the string's Green's function:
    exact, positive arithmetic, and ``W`` is far better conditioned than the assembled
    pentadiagonal ``P - T`` (``~n^2`` instead of ``~n^4``). ``W`` is a diagonal plus rank-one
    semiseparable matrix, factored in O(n) by the core, which makes the barrier value
    and the feasibility test of a step O(n) and ``W^-1`` O(n^2). Newton on
    ``t w.x - log det W(x) - sum log(x - lo) - sum log(hi - x)``: gradient
    ``t w_i - b_i^T W^-1 b_i - ...``, Hessian ``(b_i^T W^-1 b_j)^2 + ...`` with ``b_1 = u``,
    ``b_i = e_{i-1}`` (a dense Cholesky solve, the only O(n^3) step), a backtracking (Armijo)
    line search inside the feasible set, and ``t`` multiplied by ``mu`` per centring (a
    smaller ``mu`` where centring took many steps)."""
    from scipy.linalg import LinAlgError, cho_factor, cho_solve, eigh

    n = len(L)
    fin_hi = np.isfinite(hi) & free
    has_lo = free
    nb = int(has_lo.sum() + fin_hi.sum())
    nu = float(n - 1 + nb)  # barrier parameter: the duality gap on the central path is nu / t
    idx = np.flatnonzero(free)
    hi_f = np.where(fin_hi, hi, 0.0)

    def barrier(x: np.ndarray) -> Tuple[float, Any]:
        """``-log det W - sum log(x - lo) - sum log(hi - x)`` (without the cost term)."""
        if np.any(x[has_lo] <= lo[has_lo]) or np.any(x[fin_hi] >= hi[fin_hi]):
            return math.inf, None
        ld = _core.barrier_logdet(L, x)
        if ld is None:
            return math.inf, None
        val = -ld
        val -= float(np.sum(np.log(x[has_lo] - lo[has_lo])))
        val -= float(np.sum(np.log(hi[fin_hi] - x[fin_hi])))
        return val, True

    def newton_system(x: np.ndarray, fac: Any) -> Tuple[np.ndarray, Any]:
        """Gradient of the barrier and a solver with its Hessian (free joints only)."""
        r = _core.barrier_matrix(L, x)
        if r is None:  # pragma: no cover - x passed barrier() just before
            raise ArithmeticError("the barrier matrix is not positive definite at a feasible point")
        M = r[1]
        gb = -np.diag(M).copy()
        gb[has_lo] -= 1.0 / (x[has_lo] - lo[has_lo])
        gb[fin_hi] += 1.0 / (hi_f[fin_hi] - x[fin_hi])
        Mf = M[np.ix_(idx, idx)] if len(idx) < n else M
        H = np.multiply(Mf, Mf, out=Mf)
        bd = np.zeros(n)
        bd[has_lo] += 1.0 / (x[has_lo] - lo[has_lo]) ** 2
        bd[fin_hi] += 1.0 / (hi_f[fin_hi] - x[fin_hi]) ** 2
        H[np.diag_indices_from(H)] += bd[idx]
        try:
            with warnings.catch_warnings():  # near the optimum H is ill-conditioned by design
                warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
                c = cho_factor(H, check_finite=False)
            return gb, lambda r: cho_solve(c, r, check_finite=False)
        except (LinAlgError, ValueError):
            ev, V = eigh(H, check_finite=False)
            ev = np.maximum(ev, 1e-14 * max(float(ev[-1]), 1e-300))
            return gb, lambda r: V @ ((V.T @ r) / ev)

    x = x0.copy()
    bval, fac = barrier(x)
    if fac is None:
        return x, 0
    # the t that best centres the start: minimises the Newton decrement of t w + grad B
    gb, sol = newton_system(x, fac)
    hw = sol(w[idx])
    t = -float(np.dot(hw, gb[idx])) / float(np.dot(hw, w[idx]))
    if not (t > 0 and math.isfinite(t)):
        t = nu / max(float(np.dot(w, x)), 1e-300)
    it = 0
    mu = _MU
    while it < max_iter:
        steps = stalled = 0
        # the last centring ends at nu / t in [tol/16, tol/4] of the cost (t grows by mu = 4):
        # the primal gap leaves room for the certificate's own rounding within tol
        final = nu / t < 0.25 * tol * float(np.dot(w, x))
        while it < max_iter:
            core_check()
            it += 1
            steps += 1
            if steps > 1:
                gb, sol = newton_system(x, fac)
            gi = t * w[idx] + gb[idx]
            d = np.zeros(n)
            d[idx] = -sol(gi)
            dec = float(-np.dot(gi, d[idx]))
            if not (dec > 0.0) or not math.isfinite(dec):
                break
            # backtracking line search inside the feasible set (the barrier is +inf
            # outside); the cost change is formed directly, not as a difference of totals
            wd = t * float(np.dot(w, d))
            step = 1.0
            fn = None
            while step > 1e-12:
                bn, fn = barrier(x + step * d)
                if fn is not None and (bn - bval) + step * wd <= -0.25 * step * dec:
                    break
                fn = None
                step *= 0.5
            if fn is None:
                # rounding: take the damped step 1 / (1 + lambda) if it stays feasible
                step = 1.0 / (1.0 + math.sqrt(dec))
                bn, fn = barrier(x + step * d)
                if fn is None:
                    break
            x, bval, fac = x + step * d, bn, fn
            # approximate centring suffices on the way (Newton decrement lambda < 1/2); the
            # last centring is carried to the accuracy of the arithmetic
            if dec < (1e-6 if final else 0.25) or (final and step == 1.0 and dec < 1e-3):
                break
            stalled = stalled + 1 if step < 1.0 / 64 else 0
            if stalled >= 4:  # rounding limits the centring: go on (or stop) with this point
                break
        if final or it >= max_iter:
            break
        t *= mu
        gb, sol = newton_system(x, fac)
    return x, it


#: Factor of the barrier parameter per centring (small: the centrings stay short).
_MU = 4.0


def core_check() -> None:
    """Gives Ctrl-C a chance between Newton steps (the steps are NumPy/SciPy calls)."""
    return None
