"""Long chains: the O(n) stable curve against Euler's elastica and against the dense reference.

The elastica's higher modes (unstable branches, which the stable curve does not follow) are
tested against the same closed form in rust/core/tests/elastica.rs: modes 1 to 3, error ~ 1/n^2,
stability index m - 1.

A pinned-base chain of n links of length h = l / n with joint stiffness k = EI / h (passive
base, tip on the guide) is the discretised pinned-pinned column. Its post-buckling load against
the end shortening tends to the elastica's, in complete elliptic integrals with p = sin(a/2)
(a the end slope): P = 4 K(p)^2 EI / l^2 and shortening / l = 2 (1 - E(p) / K(p)), with an
error falling like 1/n^2.
"""

from __future__ import annotations

import chainstiff as cs
import mpmath
import numpy as np
import pytest
from chainstiff import reference as ref

mpmath.mp.dps = 30


def elastica_load(shortening: float, ei: float = 1.0, length: float = 1.0) -> float:
    """Load of the first elastica mode at the end shortening (0 < shortening < 2 length)."""

    def eq(p):
        m = p * p
        return 2 * (1 - mpmath.ellipe(m) / mpmath.ellipk(m)) - shortening / length

    p = mpmath.findroot(eq, (mpmath.mpf("1e-6"), mpmath.mpf("0.999999")), solver="anderson")
    return float(4 * mpmath.ellipk(p * p) ** 2 * ei / length**2)


def test_elastica_closed_form_reduces_to_euler_at_zero_shortening():
    assert elastica_load(1e-10) == pytest.approx(np.pi**2, rel=1e-8)


@pytest.mark.parametrize("shortening", [0.05, 0.3, 0.9])
def test_elastica_closed_form_is_self_consistent(shortening):
    # against a direct quadrature of the elastica: x-extent = l (2 E/K - 1)
    p_load = elastica_load(shortening)
    kk = np.sqrt(p_load) / 2
    m = float(mpmath.findroot(lambda m: mpmath.ellipk(m) - kk, 0.5))
    assert 2 * (1 - float(mpmath.ellipe(m)) / float(mpmath.ellipk(m))) == pytest.approx(shortening)


def test_stable_curve_converges_to_the_elastica_like_one_over_n_squared():
    dxs = np.linspace(0.0, 0.9, 46)
    want = np.array([elastica_load(d) if d > 0 else np.nan for d in dxs])
    errors = []
    for n in (16, 32, 64, 128):
        chain = cs.Chain.uniform(n, length=1.0 / n, stiffness=float(n), passive_base=True)
        c = cs.force_deflection(chain, dxs)
        assert c.events[0].kind == "bifurcation"
        assert np.all(c.stable)
        assert [e.kind for e in c.events] == ["bifurcation"]
        errors.append(float(np.max(np.abs(c.axial_load[1:] - want[1:]) / want[1:])))
    ratios = [errors[i] / errors[i + 1] for i in range(len(errors) - 1)]
    assert all(3.6 < r < 4.4 for r in ratios), (errors, ratios)
    assert errors[-1] < 2e-4


def test_thousand_link_curve_is_within_the_discretisation_error_of_the_elastica():
    # 200 points at n = 1000 on the O(n) kernels (milliseconds; the dense follower took
    # minutes): the 1/n^2 error of the tests above, about 1e-6 here
    n = 1000
    chain = cs.Chain.uniform(n, length=1.0 / n, stiffness=float(n), passive_base=True)
    dxs = np.linspace(0.0, 0.8, 200)
    c = cs.force_deflection(chain, dxs)
    assert [e.kind for e in c.events] == ["bifurcation"] and np.all(c.stable)
    want = np.array([elastica_load(d) for d in dxs[1:]])
    assert np.max(np.abs(c.axial_load[1:] / want - 1)) < 5e-6


def elastica_load_where_the_ends_meet(ei: float = 1.0, length: float = 1.0) -> float:
    """Load of the first elastica mode at the end shortening ``length`` (the pinned ends
    meet): ``E(p) = K(p) / 2``."""
    m = mpmath.findroot(lambda m: mpmath.ellipe(m) / mpmath.ellipk(m) - 0.5,
                        (mpmath.mpf("0.5"), mpmath.mpf("0.99")), solver="anderson")
    return float(4 * mpmath.ellipk(m) ** 2 * ei / length**2)


def test_the_stable_elastica_ends_where_the_ends_meet_with_a_buckling():
    # past an end shortening of the column's length the pinned ends would pass through each
    # other: the stable branch ends there (the loop turns freely about the passive base),
    # the curve reports a buckling, and the load there converges to the elastica's like 1/n^2
    p_meet = elastica_load_where_the_ends_meet()
    assert p_meet == pytest.approx(21.549087443518, rel=1e-12)
    dxs = np.linspace(0.0, 1.2, 121)
    dxs = dxs[np.abs(dxs - 1.0) > 1e-9]  # no sample where the ends touch
    errors = []
    for n in (16, 32, 64, 128):
        chain = cs.Chain.uniform(n, length=1.0 / n, stiffness=float(n), passive_base=True)
        c = cs.force_deflection(chain, dxs)
        assert [e.kind for e in c.events] == ["bifurcation", "buckling"]
        ev = c.events[1]
        assert ev.dx == pytest.approx(1.0, abs=1e-6) and ev.index == np.searchsorted(dxs, 1.0)
        errors.append(abs(ev.axial_load / p_meet - 1))
    ratios = [errors[i] / errors[i + 1] for i in range(len(errors) - 1)]
    assert all(3.9 < r < 4.1 for r in ratios), (errors, ratios)
    assert errors[-1] < 1e-4


@pytest.mark.parametrize("seed", range(6))
def test_random_bent_chains_match_the_dense_reference(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 9))
    k = rng.uniform(0.3, 3.0, n)
    if seed % 2:
        k[0] = 0.0
    chain = cs.Chain(rng.uniform(0.5, 1.5, n), k, rng.uniform(-0.3, 0.3, n))
    dxs = np.linspace(0.0, 0.5 * float(np.sum(chain.lengths)), 26)
    a = cs.force_deflection(chain, dxs)
    b = ref.force_deflection(chain, dxs)
    np.testing.assert_allclose(a.angles, b.angles, atol=1e-7)
    np.testing.assert_allclose(a.axial_load, b.axial_load, rtol=1e-7, atol=1e-9)
    assert [e.kind for e in a.events] == [e.kind for e in b.events]


def test_force_control_and_tip_stiffness_of_a_long_chain_match_the_small_load_limit():
    # far below buckling, a straight chain under a small transverse load bends like a
    # cantilever of springs; compare against the dense reference at n = 40
    n = 40
    chain = cs.Chain.uniform(n, length=1.0 / n, stiffness=float(n))
    a = cs.equilibrium_under_force(chain, -1.0, 0.05)
    b = ref.equilibrium_under_force(chain, -1.0, 0.05)
    np.testing.assert_allclose(a.angles, b.angles, atol=1e-10)
    ka = cs.tip_stiffness(chain, a.angles, a.fx, a.fy)
    kb = ref.tip_stiffness(chain, b.angles, b.fx, b.fy)
    np.testing.assert_allclose(ka, kb, rtol=1e-8)
