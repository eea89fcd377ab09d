"""Tidy frames of curves and events: values are the result's arrays, dtypes, the caller's
index in the ``chain`` column, a Parquet round trip, and the message without pandas."""

import math
import pickle
import sys

import chainstiff as cs
import numpy as np
import pytest
from _helpers import phi_on_axis

pd = pytest.importorskip("pandas")

POINT_COLS = ["point", "dx", "fx", "fy", "axial_load", "energy", "stiffness", "stable", "label"]
EVENT_COLS = ["kind", "point", "dx", "axial_load", "stiffness_before", "stiffness_after",
              "label_before", "label_after"]
FLOATS = ["dx", "fx", "fy", "axial_load", "energy", "stiffness"]

# rows of batch(): a straight 3-link chain, the 3-link Z-shape that buckles to U, a bent one


def batch(index=None):
    a1, a2 = math.pi / 10, -math.pi / 10
    q3 = [phi_on_axis(a1, a2), a1, a2]  # the Z-shape that buckles to U
    L = [[2.0, 2.0, 1.0], [1.0, 1.0, 1.0], [0.5, 0.7, 0.9]]
    K = [[0.0, 3.0, 1.0], [0.0, 1.0, 1.0], [1.0, 2.0, 0.5]]
    Q = [[0.0, 0.0, 0.0], q3, [0.2, -0.3, 0.25]]
    dx = np.linspace(0.0, 1.0, 51)
    if index is not None:
        cols = ["a", "b", "c"]
        L, K, Q = (pd.DataFrame(v, index=index, columns=cols) for v in (L, K, Q))
    return L, K, Q, dx


def two_link_rows():
    # the 2-link chain [L, L], k = [0, k]: bifurcation at F_C = 2k/L (closed form)
    L = np.array([[2.0, 2.0], [1.0, 1.0]])
    K = np.array([[0.0, 3.0], [0.0, 0.5]])
    return L, K, np.zeros((2, 2)), np.linspace(0.0, 0.5, 11)


def test_curves_frame_values_dtypes_and_order():
    L, K, Q, dx = batch()
    c = cs.force_deflection_curves(L, K, Q, dx)
    B, m = c.fx.shape
    f = c.to_frame()
    assert list(f.columns) == ["chain"] + POINT_COLS
    assert len(f) == B * m
    np.testing.assert_array_equal(f["chain"], np.repeat(np.arange(B), m))
    np.testing.assert_array_equal(f["point"], np.tile(np.arange(m), B))
    for col in FLOATS:
        assert f[col].dtype == np.float64
        np.testing.assert_array_equal(f[col].to_numpy(), getattr(c, col).ravel())
    assert f["stable"].dtype == bool and f["chain"].dtype == np.int64 and f["point"].dtype == np.int64
    np.testing.assert_array_equal(f["stable"], c.stable.ravel())
    assert list(f["label"]) == [lb for row in c.labels for lb in row]
    assert pd.api.types.is_string_dtype(f["label"])
    # a chain's rows are that chain's Curve frame
    one = c[1].to_frame()
    assert list(one.columns) == POINT_COLS
    pd.testing.assert_frame_equal(f[f["chain"] == 1][POINT_COLS].reset_index(drop=True), one)


def test_events_frame_matches_events_and_closed_form():
    L, K, Q, dx = two_link_rows()
    c = cs.force_deflection_curves(L, K, Q, dx)
    ev = c.events_frame()
    assert list(ev.columns) == ["chain"] + EVENT_COLS
    flat = [(b, e) for b, evs in enumerate(c.events) for e in evs]
    assert len(ev) == len(flat) >= 2
    for row, (b, e) in zip(ev.itertuples(index=False), flat):
        assert row.chain == b and row.kind == e.kind and row.point == e.index
        assert (row.dx, row.axial_load) == (e.dx, e.axial_load)
        assert (row.stiffness_before, row.stiffness_after) == (e.stiffness_before, e.stiffness_after)
        assert (row.label_before, row.label_after) == (e.label_before, e.label_after)
    # each straight chain bifurcates at dx = 0 under F_C = 2k/L
    bif = ev[ev["kind"] == "bifurcation"]
    np.testing.assert_allclose(bif["axial_load"], 2 * K[:, 1] / L[:, 0], rtol=1e-12)
    assert ev["point"].dtype == np.int64 and ev["axial_load"].dtype == np.float64
    one = c[0].events_frame()
    assert list(one.columns) == EVENT_COLS and len(one) == len(c.events[0])


def test_snap_event_of_the_three_link_chain():
    L, K, Q, dx = batch()
    c = cs.force_deflection_curves(L, K, Q, dx)
    ev = c.events_frame()
    kinds = set(ev[ev["chain"] == 1]["kind"])
    assert kinds & {"buckling", "snap"}, ev
    snap = ev[(ev["chain"] == 1) & ev["kind"].isin(["buckling", "snap"])].iloc[0]
    assert snap["label_before"].startswith("Z")
    pts = c.to_frame()
    later = pts[(pts["chain"] == 1) & (pts["point"] >= snap["point"] + 5)]
    assert len(later) and later["label"].str.startswith("U").all()


def test_dataframe_rows_keep_their_index():
    idx = pd.Index([101, 205, 307], name="design")
    L, K, Q, dx = batch(idx)
    c = cs.force_deflection_curves(L, K, Q, dx)
    plain = cs.force_deflection_curves(*batch()[:3], dx)
    np.testing.assert_array_equal(c.axial_load, plain.axial_load)
    m = len(dx)
    f = c.to_frame()
    np.testing.assert_array_equal(f["chain"], np.repeat(idx.to_numpy(), m))
    ev = c.events_frame()
    want = [idx[b] for b, evs in enumerate(c.events) for _ in evs]
    assert list(ev["chain"]) == want
    # a string index, and the index survives pickling
    sidx = pd.Index(["x", "y", "z"])
    c2 = cs.force_deflection_curves(*batch(sidx)[:3], dx, threads=1)
    assert list(pickle.loads(pickle.dumps(c2)).to_frame()["chain"].unique()) == ["x", "y", "z"]
    # an explicit index overrides
    assert list(plain.to_frame(index=["p", "q", "r"])["chain"].unique()) == ["p", "q", "r"]
    with pytest.raises(ValueError, match="3 curves"):
        plain.to_frame(index=["p"])


def test_multiindex_gives_one_column_per_level():
    mi = pd.MultiIndex.from_tuples([("a", 1), ("a", 2), ("b", 1)], names=["family", None])
    L, K, Q, dx = batch(mi)
    f = cs.force_deflection_curves(L, K, Q, dx).to_frame()
    assert list(f.columns[:2]) == ["family", "chain_1"]
    assert list(f["family"].iloc[:: len(dx)]) == ["a", "a", "b"]


def test_parquet_round_trip(tmp_path):
    pytest.importorskip("pyarrow")
    L, K, Q, dx = batch(pd.Index(["r1", "r2", "r3"], name="id"))
    c = cs.force_deflection_curves(L, K, Q, dx)
    for name, frame in (("points", c.to_frame()), ("events", c.events_frame())):
        path = tmp_path / f"{name}.parquet"
        frame.to_parquet(path)
        back = pd.read_parquet(path)
        pd.testing.assert_frame_equal(back, frame, check_dtype=False)
        for col in frame.columns:
            assert back[col].dtype.kind == frame[col].dtype.kind or pd.api.types.is_string_dtype(frame[col])


def test_nan_rows_and_no_events():
    L = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, 1.0]])
    K = np.ones((2, 3))
    q0 = np.array([[0.2, -0.4, 0.3], [0.2, -0.4, 0.3]])
    dx = np.linspace(0, 0.1, 5)
    c = cs.force_deflection_curves(L, K, q0, dx, on_invalid="nan")
    f = c.to_frame()
    bad = f[f["chain"] == 1]
    assert bad[["fx", "axial_load", "energy"]].isna().all().all() and set(bad["label"]) == {""}
    assert not f[f["chain"] == 0]["fx"].isna().any()
    ev = c.events_frame()
    assert list(ev.columns) == ["chain"] + EVENT_COLS and (ev["chain"] != 1).all()
    empty = cs.force_deflection_curves(L[:1], K[:1], q0[:1], np.linspace(0, 1e-3, 3)).events_frame()
    assert len(empty) == 0 and list(empty.columns) == ["chain"] + EVENT_COLS


def test_clear_message_without_pandas(monkeypatch):
    L, K, Q, dx = two_link_rows()
    c = cs.force_deflection_curves(L, K, Q, dx)
    monkeypatch.setitem(sys.modules, "pandas", None)
    for call in (c.to_frame, c.events_frame, c[0].to_frame, c[0].events_frame):
        with pytest.raises(ImportError, match=r'pip install "chainstiff\[io\]"'):
            call()


def test_dask_blocks_name_their_global_rows():
    dask = pytest.importorskip("dask")
    da = pytest.importorskip("dask.array")
    import chainstiff.dask as csd

    L, K, Q, dx = batch()
    L, K, Q = (np.tile(np.asarray(v), (2, 1)) for v in (L, K, Q))  # 6 rows
    blocks = csd.force_deflection_curves(da.from_array(L, chunks=(4, 3)), da.from_array(K, chunks=(4, 3)),
                                         da.from_array(Q, chunks=(4, 3)), dx)
    with dask.config.set(scheduler="synchronous"):
        parts = dask.compute(*blocks)
    frame = pd.concat([p.to_frame() for p in parts], ignore_index=True)
    direct = cs.force_deflection_curves(L, K, Q, dx).to_frame()
    pd.testing.assert_frame_equal(frame, direct)
