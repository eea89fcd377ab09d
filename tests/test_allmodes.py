"""Every buckling mode (``buckling_modes(count=None)``, dqds loads + twisted-factorisation
shapes) against an mpmath reference at 60 digits: loads within 1e-12 relative, shapes within
1e-8 wherever the load's relative gap to its neighbours exceeds 1e-6; the AccuracyWarning of
the reproduction methods; MemoryError instead of an abort."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import chainstiff as cs
import mpmath as mp
import numpy as np
import pytest

ISSUE_CHAINS = [
    # (lengths, stiffness, true critical force from the 50-digit solve)
    ([1, 1e-8, 1, 1], [1] * 4, 1.232408117810015),
    ([1] * 4, [1, 1, 1, 1e16], 1.181270695591156),
    ([1] * 6, [1e-30, 1, 1, 1, 1, 1e30], 0.2881113307447736),
]


def mp_modes(L, k, dps=60):
    """All loads (ascending) and joint-angle shapes (unit norm rows) of P y = lambda T y."""
    with mp.workdps(dps):
        n, m = len(L), len(L) - 1
        L = [mp.mpf(float(x)) for x in L]
        k = [mp.mpf(float(x)) for x in k]
        th = mp.zeros(n, m)
        for j in range(n):
            if j < m:
                th[j, j] = 1 / L[j]
            if j >= 1:
                th[j, j - 1] = -1 / L[j]
        q = th.copy()
        for i in range(1, n):
            for c in range(m):
                q[i, c] = th[i, c] - th[i - 1, c]
        P = q.T * mp.diag(k) * q
        T = th.T * mp.diag(L) * th
        Li = mp.inverse(mp.cholesky(T))
        S = Li * P * Li.T
        S = (S + S.T) / 2
        ev, Z = mp.eigsy(S)
        order = sorted(range(m), key=lambda i: ev[i])
        loads = [ev[i] for i in order]
        shapes = []
        for i in order:
            y = Li.T * Z[:, i]
            qq = q * y
            v = np.array([float(x) for x in qq])
            shapes.append(v / np.linalg.norm(v))
        return [max(float(x), 0.0) for x in loads], shapes


def relgaps(loads):
    g = []
    for i, v in enumerate(loads):
        d = math.inf
        if i > 0:
            d = min(d, abs(v - loads[i - 1]))
        if i + 1 < len(loads):
            d = min(d, abs(loads[i + 1] - v))
        g.append(d / v if v > 0 else 0.0)
    return g


def errors(L, k, dps=60):
    """(max relative load error, max shape error where relgap > 1e-6) of the default path."""
    a = cs.buckling_modes(cs.Chain(L, k))
    want, shapes = mp_modes(L, k, dps)
    assert len(a.modes) == len(L) - 1
    gaps = relgaps(want)
    le, se = 0.0, 0.0
    for m, w, s, g in zip(a.modes, want, shapes, gaps):
        if w == 0.0 or w < 1e-40:
            assert m.load == 0.0
            continue
        le = max(le, abs(m.load - w) / w)
        if g > 1e-6:
            v = np.asarray(m.angles) / np.linalg.norm(m.angles)
            se = max(se, min(np.linalg.norm(v - s), np.linalg.norm(v + s)))
    return le, se


def family(kind, seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 22))
    if kind == "twelve-decades":
        # k/L over twelve decades: k over ten, L over two
        L = 10.0 ** rng.uniform(-1, 1, n)
        k = 10.0 ** rng.uniform(-5, 5, n)
    elif kind == "passive-base":
        L = 10.0 ** rng.uniform(-1, 1, n)
        k = 10.0 ** rng.uniform(-5, 5, n)
        k[0] = 0.0
    elif kind == "near-mechanism":
        L = 10.0 ** rng.uniform(-1, 1, n)
        k = 10.0 ** rng.uniform(-3, 3, n)
        k[rng.integers(n)] = 1e-9 * k.max()
        k[0] = 0.0 if seed % 2 else k[0]
    elif kind == "mechanism":
        n = max(n, 4)
        L = 10.0 ** rng.uniform(-1, 1, n)
        k = 10.0 ** rng.uniform(-3, 3, n)
        k[rng.choice(n, 2 + seed % 2, replace=False)] = 0.0
    elif kind == "passive-interior":
        n = max(n, 3)
        L = 10.0 ** rng.uniform(-1, 1, n)
        k = 10.0 ** rng.uniform(-3, 3, n)
        k[rng.integers(1, n)] = 0.0
    else:
        raise ValueError(kind)
    if not k.any():
        k[-1] = 1.0
    return list(L), list(k)


FAMILIES = ["twelve-decades", "passive-base", "near-mechanism", "mechanism", "passive-interior"]


@pytest.mark.parametrize("kind", FAMILIES)
@pytest.mark.parametrize("seed", range(4))
def test_every_mode_matches_mpmath(kind, seed):
    L, k = family(kind, seed)
    le, se = errors(L, k)
    assert le <= 1e-12, (kind, seed, le)
    assert se <= 1e-8, (kind, seed, se)


@pytest.mark.parametrize("L,k,want", ISSUE_CHAINS)
def test_issue_chains_every_mode(L, k, want):
    a = cs.buckling_modes(cs.Chain(L, k))
    assert abs(a.critical_force - want) <= 1e-14 * want
    le, se = errors(L, k, dps=100)
    assert le <= 1e-12 and se <= 1e-8, (le, se)
    # the default and the critical force agree to the last digit
    assert a.critical_force == cs.critical_force(cs.Chain(L, k))


def test_uniform_pinned_closed_form_every_mode():
    # passive base, uniform: lambda_j = 4 k/L sin^2(j pi / 2n), shapes q ~ discrete sines
    n = 1000
    a = cs.buckling_modes(cs.Chain([1.0] * n, [0.0] + [1.0] * (n - 1)))
    assert len(a.modes) == n - 1
    j = np.arange(1, n)
    want = 4 * np.sin(j * np.pi / (2 * n)) ** 2
    got = np.array([m.load for m in a.modes])
    assert np.max(np.abs(got - want) / want) < 1e-12
    # node displacements y_i ~ sin(j pi i / n), so theta and q follow; check mode 3
    i = np.arange(0, n + 1)
    y = np.sin(3 * np.pi * i / n)
    th = np.diff(y)
    q = np.diff(np.concatenate([[0.0], th]))
    q /= np.linalg.norm(q)
    v = np.asarray(a.modes[2].angles)
    v = v / np.linalg.norm(v)
    assert min(np.linalg.norm(v - q), np.linalg.norm(v + q)) < 1e-9


def test_count_none_is_every_mode_past_1000_links():
    a = cs.buckling_modes(cs.Chain.uniform(1500))
    assert len(a.modes) == 1499
    assert a.method == "banded"
    loads = [m.load for m in a.modes]
    assert loads == sorted(loads)
    assert all(abs(m.energy_factor - m.load) <= 1e-6 * m.load for m in a.modes)


def test_mode_shapes_are_t_orthogonal():
    # distinct loads of a symmetric pencil: the shapes are T-orthogonal (sum L theta_i theta_j)
    L, k = family("twelve-decades", 11)
    a = cs.buckling_modes(cs.Chain(L, k))
    th = np.array([np.cumsum(m.angles) for m in a.modes])
    G = th * np.asarray(L) @ th.T
    d = np.sqrt(np.diag(G))
    C = G / np.outer(d, d)
    assert np.max(np.abs(C - np.eye(len(C)))) < 1e-8


@pytest.mark.parametrize("L,k,want", ISSUE_CHAINS)
@pytest.mark.parametrize("method", ["dense"])
def test_reproduction_methods_warn_on_the_issue_chains(L, k, want, method):
    c = cs.Chain(L, k)
    with pytest.warns(cs.AccuracyWarning, match=f'method="{method}".*"banded"'):
        cs.critical_force(c, method=method)
    with pytest.warns(cs.AccuracyWarning):
        cs.buckling_modes(c, method=method)


def test_paper_never_reports_a_mechanism():
    c = cs.Chain([1, 1e-8, 1, 1], [1] * 4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", cs.AccuracyWarning)
        f = cs.critical_force(c, method="paper")
    assert f > 0.0
    assert abs(f - 1.232408117810015) < 1e-6
    # paper on the other two issue chains: right, or warned
    for L, k, want in ISSUE_CHAINS[1:]:
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            f = cs.critical_force(cs.Chain(L, k), method="paper")
        assert f > 0.0
        warned = any(issubclass(x.category, cs.AccuracyWarning) for x in w)
        assert warned or abs(f - want) <= 1e-8 * want


@pytest.mark.parametrize("method", ["paper", "dense"])
@pytest.mark.parametrize(
    "chain",
    [cs.Chain.uniform(4), cs.Chain([1, 2, 0.5], [0, 1, 3]), cs.Chain.uniform(6, passive_base=True)],
)
def test_reproduction_methods_do_not_warn_on_benign_chains(method, chain):
    with warnings.catch_warnings():
        warnings.simplefilter("error", cs.AccuracyWarning)
        cs.critical_force(chain, method=method)
        cs.buckling_modes(chain, method=method)


def test_accuracy_warning_is_a_user_warning():
    assert issubclass(cs.AccuracyWarning, UserWarning)
    assert "AccuracyWarning" in cs.__all__


CHILD = r"""
import sys, chainstiff as cs
c = cs.Chain.uniform(10**5)
for call in (lambda: cs.critical_force(c, "dense"),
             lambda: cs.buckling_modes(c, method="paper"),
             lambda: cs.buckling_modes(c, method="dense"),
             lambda: cs.buckling_modes(c)):
    try:
        call()
    except MemoryError as e:
        msg = str(e)
        assert "100000 links" in msg and "bytes" in msg, msg
        print("MemoryError", msg)
    else:
        print("no error")
print("alive")
"""


def test_memory_error_not_abort_at_100000_links():
    r = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[-1] == "alive"
    assert sum(line.startswith("MemoryError") for line in lines) == 4, r.stdout
    # the all-modes error points to count=
    assert "count=" in lines[3]
