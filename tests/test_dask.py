"""chainstiff.dask: blocks give exactly the direct call's numbers, errors name global rows,
on a two-process distributed cluster too."""

import chainstiff as cs
import numpy as np
import pytest

da = pytest.importorskip("dask.array")
csd = pytest.importorskip("chainstiff.dask")


def _rows(B, n=4, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.2, 3.0, (B, n)), rng.uniform(0.0, 5.0, (B, n))


def test_blocks_equal_direct_and_errors_name_the_global_row():
    L, K = _rows(5000)
    F = csd.critical_forces(da.from_array(L, chunks=1200), da.from_array(K, chunks=1200)).compute()
    np.testing.assert_array_equal(F, cs.critical_forces(L, K))
    P = csd.buckling_loads(da.from_array(L, chunks=700), np.ones(4), count=3).compute()
    np.testing.assert_array_equal(P, cs.buckling_loads(L, np.ones(4), count=3))
    K[3605, 1] = -2.0
    with pytest.raises(cs.InvalidInputError, match=r"^row 3605: stiffness\[1\] must be >= 0"):
        csd.critical_forces(da.from_array(L, chunks=1200), da.from_array(K, chunks=1200)).compute()
    F = csd.critical_forces(da.from_array(L, chunks=1200), K, on_invalid="nan").compute()
    assert np.isnan(F[3605]) and np.isfinite(np.delete(F, 3605)).all()


def test_dataframes_and_curves():
    pd = pytest.importorskip("pandas")
    dd = pytest.importorskip("dask.dataframe")
    import dask

    L, K = _rows(40, 3)
    df = dd.from_pandas(pd.DataFrame(K, columns=["k1", "k2", "k3"]), npartitions=3)
    s = csd.critical_forces(np.ones(3), df).compute()
    np.testing.assert_array_equal(s.to_numpy(), cs.critical_forces(np.ones(3), K))
    q0 = np.tile([0.2, -0.4, 0.3], (4, 1))
    blocks = dask.compute(*csd.force_deflection_curves(da.from_array(L[:4], chunks=2), K[:4] + 0.5, q0,
                                                       np.linspace(0, 0.3, 4)))
    direct = cs.force_deflection_curves(L[:4], K[:4] + 0.5, q0, np.linspace(0, 0.3, 4))
    np.testing.assert_array_equal(np.concatenate([b.fx for b in blocks]), direct.fx)


def test_distributed_cluster_two_processes_million_rows():
    distributed = pytest.importorskip("distributed")
    L, K = _rows(10**6)
    direct = cs.critical_forces(L, K)
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                                  dashboard_address=None) as cluster, distributed.Client(cluster):
        F = csd.critical_forces(da.from_array(L, chunks=250_000), da.from_array(K, chunks=250_000)).compute()
        np.testing.assert_array_equal(F, direct)
        K[600_005, 3] = np.nan
        with pytest.raises(cs.InvalidInputError, match=r"row 600005: stiffness\[3\] must be finite"):
            csd.critical_forces(da.from_array(L, chunks=250_000), da.from_array(K, chunks=250_000)).compute()
