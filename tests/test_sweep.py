"""`chainstiff sweep`: strict parsing (BOM, CRLF, quotes, blank lines, true line numbers,
inner empty cells), row errors, output checks, atomic write, Parquet, full precision."""

import csv
import os

import chainstiff as cs
import numpy as np
import pytest
from chainstiff.cli import main

pa = pytest.importorskip("pyarrow")


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


MESSY = (
    '\ufeffid,L1,L2,L3,k1,k2,k3\r\n'
    '"a,1",1,1,1,0,1,1\r\n'
    '\r\n'
    'b,1,-1,1,1,1,1\r\n'
    'c,2,2,,0,4,\r\n'
    '"multi\nline",1,1,1,1,1,x\r\n'
    'e,1,,1,1,,1\r\n'
    'f,1,1\r\n'
    'g,1,1e-16,1,1,1,1\r\n'
    'h,0.3,0.7,1.1,2,3,5,9\r\n'
)


def test_messy_csv_true_lines_and_row_errors(tmp_path, capsys):
    src = tmp_path / "d.csv"
    src.write_bytes(MESSY.encode("utf-8"))
    out = tmp_path / "out.csv"
    code, _, err = run(capsys, "sweep", str(src), "--out", str(out), "--no-progress", "--method", "dense")
    assert code == 1
    rows = list(csv.DictReader(open(out, newline="", encoding="utf-8")))
    assert [r["id"] for r in rows] == ["a,1", "b", "c", "multi\nline", "e", "", "g", ""]
    by = {r["line"]: r for r in rows}
    dense = cs.buckling_modes(cs.Chain([1, 1, 1], [0, 1, 1]), method="dense", count=1)
    assert float(by["2"]["critical_force"]) == dense.critical_force == pytest.approx(1.0, rel=1e-14)
    assert by["2"]["label"] == "U" and by["2"]["signs"] == "+--"
    assert float(by["5"]["critical_force"]) == pytest.approx(4.0, rel=1e-14)  # 2 links: k2 (L1+L2)/(L1 L2)
    assert "column L2" in by["4"]["error"] and "lengths[1]" in by["4"]["error"]
    assert "column k3" in by["6"]["error"] and "'x'" in by["6"]["error"]
    assert "column L2 is empty" in by["8"]["error"]          # inner empty cell: an error
    assert "expected 7 fields, got 3" in by["9"]["error"]     # short row
    assert "dense: the Cholesky factorisation of T failed" in by["10"]["error"]  # a solver failure is a row error
    assert "expected 7 fields, got 8" in by["11"]["error"]    # extra field
    for line in (4, 6, 8, 9, 10, 11):
        assert f"{src}:{line}: " in err
    assert "2 designs computed, 6 bad rows" in err


def test_full_precision_and_default_method(tmp_path, capsys):
    rng = np.random.default_rng(1)
    L = rng.uniform(0.1, 3, (50, 4))
    K = rng.uniform(0.1, 3, (50, 4))
    src = tmp_path / "d.csv"
    with open(src, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([f"L{j}" for j in range(1, 5)] + [f"k{j}" for j in range(1, 5)])
        for a, b in zip(L, K):
            w.writerow([repr(float(v)) for v in a] + [repr(float(v)) for v in b])
    out = tmp_path / "o.csv"
    code, _, _ = run(capsys, "sweep", str(src), "--out", str(out), "--no-progress", "--count", "2")
    assert code == 0
    rows = list(csv.DictReader(out.read_text().splitlines()))
    want = cs.buckling_loads(L, K, count=2)
    np.testing.assert_array_equal([float(r["critical_force"]) for r in rows], want[:, 0])
    np.testing.assert_array_equal([float(r["load2"]) for r in rows], want[:, 1])
    assert [int(r["line"]) for r in rows] == list(range(2, 52))


def test_parquet_in_and_out_keep_columns(tmp_path, capsys):
    import pyarrow.parquet as pq

    L = np.ones((5, 3))
    K = np.array([[1, 1, 1], [0, 1, 1], [0, 0, 1], [1, 2, 3], [1, -1, 1.0]])
    t = pa.table({"design": [10, 11, 12, 13, 14], **{f"a{j}": L[:, j] for j in range(3)},
                  **{f"b{j}": K[:, j] for j in range(3)}})
    src = tmp_path / "d.parquet"
    pq.write_table(t, src)
    out = tmp_path / "r.parquet"
    code, _, err = run(capsys, "sweep", str(src), "--out", str(out), "--no-progress",
                       "--lengths-columns", "a0,a1,a2", "--stiffness-columns", "b0,b1,b2")
    assert code == 1 and f"{src}: row 4: column b1" in err
    r = pq.read_table(out).to_pydict()
    assert r["design"] == [10, 11, 12, 13, 14]
    np.testing.assert_array_equal(r["critical_force"][:4], cs.critical_forces(L[:4], K[:4]))
    assert r["critical_force"][4] is None and r["label"][4] == ""
    assert r["critical_force"][2] == 0.0  # a mechanism


def test_output_checked_before_computing_and_never_truncated(tmp_path, capsys, monkeypatch):
    src = tmp_path / "d.csv"
    src.write_text("L1,L2,k1,k2\n1,1,0,1\n")
    code, _, err = run(capsys, "sweep", str(src), "--out", str(tmp_path / "missing" / "o.csv"), "--no-progress")
    assert code == 2 and "does not exist" in err
    code, _, err = run(capsys, "sweep", str(src), "--out", str(tmp_path), "--no-progress")
    assert code == 2 and "is a directory" in err
    # a failure while computing leaves the previous complete file in place, and no temp file
    out = tmp_path / "o.csv"
    out.write_text("previous results\n")
    import chainstiff._sweep as sw

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(sw, "solve_block", boom)
    with pytest.raises(KeyboardInterrupt):
        main(["sweep", str(src), "--out", str(out), "--no-progress"])
    assert out.read_text() == "previous results\n"
    assert sorted(os.listdir(tmp_path)) == ["d.csv", "o.csv"]  # no temporary file left


def test_list_columns_and_blank_line_numbers(tmp_path, capsys):
    src = tmp_path / "d.csv"
    src.write_text("lengths,stiffness\n\n\n1;1,0;1\n\n1;1;1,1;x;1\n")
    out = tmp_path / "o.csv"
    code, _, err = run(capsys, "sweep", str(src), "--out", str(out), "--no-progress")
    assert code == 1 and f"{src}:6: column stiffness" in err
    rows = list(csv.DictReader(out.read_text().splitlines()))
    assert rows[0]["line"] == "4" and float(rows[0]["critical_force"]) == pytest.approx(2.0, rel=1e-14)


def test_csv_quotes_only_where_needed(tmp_path, capsys):
    src = tmp_path / "d.csv"
    src.write_text('id,L1,L2,L3,k1,k2,k3\nplain,1,1,1,0,1,1\n"a,1",1,1,1,1,1,1\n"q""x",2,2,2,1,1,1\n')
    out = tmp_path / "o.csv"
    code, _, _ = run(capsys, "sweep", str(src), "--out", str(out), "--no-progress")
    assert code == 0
    text = out.read_text()
    head, first = text.splitlines()[:2]
    assert head == "id,L1,L2,L3,k1,k2,k3,line,n,critical_force,label,signs,half_waves,error"
    assert first.startswith("plain,1,1,1,0,1,1,2,3,1,U,+--,1,"), first  # no quotes at all
    assert '"a,1"' in text and '"q""x"' in text
    rows = list(csv.DictReader(text.splitlines(keepends=True)))
    assert [r["id"] for r in rows] == ["plain", "a,1", 'q"x']
    want = cs.buckling_modes(cs.Chain([1, 1, 1], [0, 1, 1]), method="banded", count=1)
    assert float(rows[0]["critical_force"]) == want.critical_force
    assert [r["label"] for r in rows] == [want.modes[0].label, "U", "U"]


def test_text_nan_is_a_value_not_an_empty_cell(tmp_path, capsys):
    # an empty inner cell is a gap; a text nan is a value the core rejects by name; a
    # trailing nan does not silently shorten the chain
    src = tmp_path / "d.csv"
    src.write_text("L1,L2,L3,k1,k2,k3\n1,nan,1,1,1,1\n1,,1,1,1,1\n1,1,NaN,1,1,\n1,1,,1,1,\n")
    out = tmp_path / "o.csv"
    code, _, err = run(capsys, "sweep", str(src), "--out", str(out), "--no-progress")
    assert code == 1
    assert f"{src}:2: column L2: lengths[1] must be finite" in err and "empty" not in err.splitlines()[0]
    assert f"{src}:3: column L2 is empty but a later one is filled" in err
    assert f"{src}:4: 3 lengths but 2 stiffnesses" in err
    rows = list(csv.DictReader(out.read_text().splitlines()))
    assert float(rows[3]["critical_force"]) == pytest.approx(cs.critical_force(cs.Chain([1, 1], [1, 1])), rel=1e-15)
    assert "3 designs" not in err and "1 designs computed, 3 bad rows" in err


def test_blocks_do_not_change_the_output(tmp_path, monkeypatch):
    # tiny reads and tiny blocks (rows rejected by the parser falling in any block, quoted
    # newlines across read boundaries) give the file that one block gives
    import io

    import chainstiff._sweep as sw

    src = tmp_path / "d.csv"
    src.write_bytes((MESSY + MESSY.replace("\ufeffid,L1,L2,L3,k1,k2,k3\r\n", "") * 3).encode("utf-8"))
    outs = []
    for block_rows, block_bytes in ((1 << 18, 1 << 21), (3, 64), (1, 100)):
        monkeypatch.setattr(sw, "BLOCK_ROWS", block_rows)
        out = tmp_path / f"o{block_rows}.csv"
        err = io.StringIO()
        rows, bad = sw.run_sweep(str(src), str(out), method="dense", block_bytes=block_bytes, stderr=err)
        outs.append((out.read_bytes(), err.getvalue(), rows, bad))
    assert outs[0][2:] == (32, 24)
    assert outs[1] == outs[0] and outs[2] == outs[0]


def test_parquet_row_groups_are_read_one_at_a_time(tmp_path, capsys):
    import pyarrow.parquet as pq

    rng = np.random.default_rng(3)
    L, K = rng.uniform(0.5, 2, (1000, 3)), rng.uniform(0.1, 10, (1000, 3))
    t = pa.table({**{f"L{j + 1}": L[:, j] for j in range(3)}, **{f"k{j + 1}": K[:, j] for j in range(3)}})
    src = tmp_path / "d.parquet"
    pq.write_table(t, src, row_group_size=300)
    import chainstiff._sweep as sw

    _, blocks = sw.read_blocks(str(src))
    sizes = [b[0].num_rows for b in blocks]
    assert sizes == [300, 300, 300, 100]
    out = tmp_path / "o.parquet"
    code, _, _ = run(capsys, "sweep", str(src), "--out", str(out), "--no-progress")
    assert code == 0
    r = pq.read_table(out)
    np.testing.assert_array_equal(r["critical_force"].to_numpy(), cs.critical_forces(L, K))
    assert r["row"].to_pylist() == list(range(1000))
    lab = cs.buckling_loads(L, K, labels=True)
    assert r["label"].to_pylist() == list(lab[1]) and r["signs"].to_pylist() == list(lab[2])


def test_lone_carriage_returns_are_a_clear_error(tmp_path):
    from chainstiff.cli import main

    p = tmp_path / "mac.csv"
    p.write_bytes(b"L1,L2,k1,k2\r1,1,0,1\r")
    assert main(["sweep", str(p), "--no-progress", "--out", str(tmp_path / "o.csv")]) == 2
    assert not (tmp_path / "o.csv").exists()


def test_record_lines_by_byte_counts_equal_the_general_rule(tmp_path):
    # blocks without quotes, carriage returns or blank lines take a byte-count path; blank
    # lines, a leading blank line, quoted line breaks and CRLF take the general rule; every
    # split of the file into blocks gives the reader's record lines
    import random

    from chainstiff._sweep import record_lines

    rng = random.Random(5)
    for trial in range(200):
        lines = ["a,b"]
        for i in range(rng.randint(0, 25)):
            r = rng.random()
            lines.append("" if r < 0.1 else f'"x\ny",{i}' if r < 0.15 else f"{i},{2 * i}")
        eol = "\r\n" if trial % 5 == 0 else "\n"
        text = eol.join(lines) + (eol if rng.random() < 0.7 else "")
        if rng.random() < 0.2:
            text = eol + text
        path = tmp_path / f"t{trial}.csv"
        path.write_bytes(text.encode())
        # the reference: physical line where each non-empty record starts
        want, line, i = [], 1, 0
        while i < len(text):
            start, quoted = line, False
            j = i
            while j < len(text) and (quoted or text[j] != "\n"):
                quoted ^= text[j] == '"'
                line += text[j] == "\n"
                j += 1
            if text[i:j].rstrip("\r") != "":
                want.append(start)
            line += 1
            i = j + 1
        for chunk in (1, 2, 3, 7, 1 << 20):
            assert list(record_lines(str(path), chunk)) == want, (trial, chunk, text)
