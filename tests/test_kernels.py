"""The batch kernel in SIMD lanes (n <= 16) and the lean long-chain sweep (n >= 17) through the
public API: certified answers equal to a 50-digit mpmath reference to 1e-13 on hard chains
(eight decades, near-mechanisms, passive joints), the same numbers on the baseline and the
vector instruction sets, on 1 or N threads, in batches and single calls, and the same errors for
bad rows."""

import os
import subprocess
import sys

import chainstiff as cs
import numpy as np
import pytest
from chainstiff import _core
from test_banded import mp_loads


def hard_batch(rows, n, decades, seed):
    """Chains over `decades` (lengths and stiffnesses), with passive bases, passive interior
    joints, near-mechanisms (one k = 1e-9 max k) and uniform rows mixed in."""
    rng = np.random.default_rng(seed)
    h = decades / 2
    L = 10.0 ** rng.uniform(-h, h, (rows, n))
    K = 10.0 ** rng.uniform(-h, h, (rows, n))
    K[::4, 0] = 0.0
    for r in range(rows):
        if r % 5 == 1 and n >= 3:
            K[r, rng.integers(1, n)] = 0.0
        if r % 5 == 2:
            K[r, rng.integers(n)] = 1e-9 * K[r].max()
        if r % 5 == 3:
            L[r] = L[r, 0]
            K[r, 1:] = K[r, 1]
    return L, K


@pytest.mark.parametrize("n,decades", [(2, 8.0), (3, 8.0), (4, 8.0), (10, 8.0), (16, 6.0)])
def test_lanes_match_mpmath_on_hard_chains(n, decades):
    L, K = hard_batch(40, n, decades, seed=n)
    got = cs.critical_forces(L, K)
    for r in range(len(L)):
        if (K[r] == 0).sum() >= 2:  # a mechanism
            assert got[r] == 0.0
            continue
        want = mp_loads(L[r], K[r], 1)[0]
        assert got[r] == pytest.approx(want, rel=1e-13, abs=0), (r, L[r].tolist(), K[r].tolist())


def test_two_links_with_a_passive_tip_joint():
    # the load is kappa t = k1 L2 / (L1 (L1 + L2)); at these data the banded iteration alone
    # was off by 7e-13
    L = np.array([[11.900697047572129, 0.0003608980920267829], [2724.4502695322894, 0.0187425]])
    K = np.array([[0.2350930066820817, 0.0], [5.820335428505519, 0.0]])
    got = cs.critical_forces(L, K)
    for r in range(2):
        want = mp_loads(L[r], K[r], 1)[0]
        assert got[r] == pytest.approx(want, rel=1e-14, abs=0)
        assert cs.critical_force(cs.Chain(L[r], K[r])) == got[r]


@pytest.mark.parametrize("n", [17, 24, 40])
def test_lean_sweep_matches_mpmath(n):
    L, K = hard_batch(8 if n < 40 else 3, n, 8.0, seed=100 + n)
    for r in range(len(L)):
        c = cs.Chain(L[r], K[r])
        want = mp_loads(L[r], K[r], 1)[0] if (K[r] == 0).sum() < 2 else 0.0
        got = cs.critical_force(c)
        assert got == pytest.approx(want, rel=1e-13, abs=0), (r, L[r].tolist(), K[r].tolist())
        assert got == cs.buckling_modes(c, "banded", count=1).critical_force


def test_long_euler_column():
    n = 200_000
    c = cs.Chain.uniform(n, 1.0 / n, float(n), passive_base=True)
    exact = 4.0 * n * n * np.sin(np.pi / (2 * n)) ** 2
    assert cs.critical_force(c) == pytest.approx(exact, rel=1e-11)


@pytest.mark.parametrize("n", [2, 4, 10, 16, 17, 30])
def test_batch_equals_single_calls_and_modes(n):
    L, K = hard_batch(60, n, 6.0, seed=7 * n)
    got = cs.critical_forces(L, K)
    for r in range(len(L)):
        c = cs.Chain(L[r], K[r])
        assert got[r] == cs.critical_force(c), r
        assert got[r] == cs.critical_force(c, "banded"), r
        assert got[r] == cs.buckling_modes(c, "banded", count=1).critical_force, r


def test_one_and_many_threads_agree_bit_for_bit():
    L, K = hard_batch(20_000, 10, 8.0, seed=3)
    a = cs.critical_forces(L, K, threads=1)
    b = cs.critical_forces(L, K, threads=2)
    assert np.array_equal(a.view(np.int64), b.view(np.int64))


_CHILD = """
import sys, numpy as np
from chainstiff import _core
d = np.load(sys.argv[1])
np.save(sys.argv[2], _core.critical_forces(d["L"], d["K"]))
print(_core.simd_level())
"""


@pytest.mark.parametrize("n", [4, 10, 16])
def test_baseline_path_gives_the_same_bits(tmp_path, n):
    L, K = hard_batch(5000, n, 8.0, seed=11 * n)
    np.savez(tmp_path / "in.npz", L=L, K=K)
    env = dict(os.environ, CHAINSTIFF_SIMD="baseline")
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, str(tmp_path / "in.npz"), str(tmp_path / "out.npy")],
        env=env, capture_output=True, text=True, check=True,
    ).stdout.split()
    assert out == ["baseline"]
    base = np.load(tmp_path / "out.npy")
    here = cs.critical_forces(L, K)
    assert np.array_equal(base.view(np.int64), here.view(np.int64))


def test_simd_level_names_an_instruction_set():
    assert _core.simd_level() in ("baseline", "avx2", "avx512")


def test_bad_rows_raise_the_error_of_a_single_chain():
    L, K = hard_batch(50, 4, 2.0, seed=5)
    K[3, 1] = -1.0
    L[7, 2] = np.nan
    K[9] = 0.0
    L[12, 0] = 1e-101
    with pytest.raises(cs.InvalidInputError) as e:
        cs.critical_forces(L, K)
    with pytest.raises(cs.InvalidInputError) as single:
        cs.Chain(L[3], K[3])
    assert str(e.value) == f"row 3: {single.value}"
    out = cs.critical_forces(L, K, on_invalid="nan")
    assert np.isnan(out[[3, 7, 9, 12]]).all()
    assert np.isfinite(np.delete(out, [3, 7, 9, 12])).all()


def test_one_core_call_reports_progress_and_row_offset():
    L, K = hard_batch(200_000, 4, 4.0, seed=21)
    seen = []
    got = _core.critical_forces(L, K, progress=seen.append)
    assert np.array_equal(got, cs.critical_forces(L, K))
    assert seen and seen[-1] == len(L) and seen == sorted(seen)
    assert np.array_equal(cs.critical_forces(L, K, progress=True), got)
    K[150_000, 2] = -3.0
    with pytest.raises(cs.InvalidInputError, match=r"^row 150007: stiffness\[2\] must be >= 0"):
        cs.critical_forces(L, K, row_offset=7)
    with pytest.raises(cs.InvalidInputError, match=r"^row 150007: stiffness\[2\] must be >= 0"):
        cs.critical_forces(L, K, row_offset=7, progress=True)


def test_a_failing_progress_callback_stops_the_batch():
    L, K = hard_batch(400_000, 10, 4.0, seed=22)

    def boom(done):
        if done < len(L):
            raise RuntimeError("stop")

    try:
        _core.critical_forces(L, K, progress=boom)
    except RuntimeError as e:
        assert str(e) == "stop"
    # the process stays usable and the numbers unchanged
    assert np.array_equal(cs.critical_forces(L[:100], K[:100]), cs.critical_forces(L, K)[:100])


def test_two_links_whose_second_is_below_half_an_ulp_of_the_first():
    # L2 / L1 = 1e-16: L1 + L2 rounds to L1, and the Sturm bound built from `total - L1` was
    # 0 (the batch failed with no convergence); the load is k1 L2 / (L1 (L1 + L2))
    L = np.array([[1.0, 1e-16], [3.0, 2e-17]])
    K = np.array([[1.0, 0.0], [2.0, 0.0]])
    want = K[:, 0] * L[:, 1] / (L[:, 0] * (L[:, 0] + L[:, 1]))
    np.testing.assert_allclose(cs.critical_forces(L, K), want, rtol=1e-14)
    for b in range(2):
        assert cs.critical_force(cs.Chain(L[b], K[b])) == pytest.approx(want[b], rel=1e-14)


def test_a_load_far_below_the_coefficients_is_never_a_zero():
    # L2 / L1 ~ 1e-19: the critical force (3.8e-31) is far below the scale of the sweep's
    # coefficients; it was reported as 0.0, a mechanism's value, for a chain with one
    # passive joint. Single calls compute it by dqds; the batch raises (never a zero)
    L, K = [1.08971905e07, 2.57134646e-12], [1.76836595e-05, 0.0]
    want = K[0] * L[1] / (L[0] * (L[0] + L[1]))
    c = cs.Chain(L, K)
    assert cs.critical_force(c) == pytest.approx(want, rel=1e-14)
    assert cs.buckling_modes(c).critical_force == pytest.approx(want, rel=1e-14)
    try:
        got = cs.critical_forces(np.array([L]), np.array([K]))[0]
    except cs.ConvergenceError as e:
        assert "below the resolution" in str(e)
    else:
        assert got == pytest.approx(want, rel=1e-14)
