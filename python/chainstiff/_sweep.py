"""Batch paths that the public functions hand over to: force-deflection curves of rows with
per-row sweeps, a thread count, a policy for bad rows and a global row offset.

Each row is computed by the core exactly as a single :func:`chainstiff.force_deflection` call,
so the numbers equal the plain batch path and do not depend on ``threads``.
"""

from __future__ import annotations

from typing import Any, List, Optional

import numpy as np

from . import _arrays, _core
from ._errors import InvalidInputError

#: Rows per call into the core when a progress bar is shown (curves cost milliseconds each).
CURVE_CHUNK_ROWS = 256


def force_deflection_rows(lengths: Any, stiffness: Any, initial_angles: Any, dx_values: Any,
                          follow: str, dy: float, grid: Optional[int], span: float,
                          quasi_ratio: float, quasi_window: float, threads: Optional[int],
                          on_invalid: str, progress: bool, row_offset: int) -> Any:
    """:func:`chainstiff.force_deflection_curves` with its batch options (see there)."""
    from ._results import Curves

    row_offset = _arrays.check_row_offset(row_offset)
    rows = _arrays.as_rows(lengths, stiffness)
    L, K = rows.lengths, rows.stiffness
    B, n = L.shape
    q0 = None
    if initial_angles is not None:
        q = _arrays._to_float(initial_angles, "initial_angles")
        try:
            q0 = np.ascontiguousarray(np.broadcast_to(q, rows.batch_shape + (n,)).reshape(B, n))
        except ValueError:
            raise InvalidInputError(
                f"initial_angles of shape {q.shape} do not broadcast to the chains' shape "
                f"{rows.batch_shape + (n,)}") from None
    dx = _arrays._to_float(dx_values, "dx_values")
    if dx.ndim not in (1, 2):
        raise InvalidInputError(f"dx_values must have shape (m,) or (B, m), got {dx.shape}")
    if dx.ndim == 2 and dx.shape[0] not in (1, B):
        raise InvalidInputError(f"dx_values must have shape (m,) or ({B}, m), got {dx.shape}")
    per_row = dx.ndim == 2 and dx.shape[0] == B and B != 1
    dx2 = np.ascontiguousarray(np.atleast_2d(dx))
    parts: List[Curves] = []

    def chunk(start: int, stop: int) -> None:
        d = dx2[start:stop] if per_row else dx2
        curves, _ok, _errors = _core.force_deflection_rows_at(
            L[start:stop], K[start:stop], None if q0 is None else q0[start:stop], d, follow, dy,
            grid, span, quasi_ratio, quasi_window, threads, on_invalid, row_offset + start)
        parts.append(curves)

    _arrays.run_chunks(B, CURVE_CHUNK_ROWS, progress, "force_deflection_curves", chunk)
    from ._frames import keep_index

    return keep_index(parts[0] if len(parts) == 1 else Curves.concatenate(parts), rows.index)


# --------------------------------------------------------------------------------------------
# The `chainstiff sweep` engine: columnar read (pyarrow CSV in blocks, or Parquet), batch
# solve, columnar write through a temporary file renamed into place.

#: Rows solved and written per block: large enough that the per-block Python work is noise,
#: small enough that a block's arrays stay a few tens of MB.
BLOCK_ROWS = 1 << 18

#: Bytes per CSV read: the reader reads up to 32 blocks ahead in the background, so this
#: bounds the read-ahead (64 MB), not the rows per block (see ``_coalesce``).
CSV_READ_BYTES = 1 << 21


_IO_HINT = 'the sweep reads and writes with pyarrow: pip install "chainstiff[io]" (or pyarrow)'


def require_pyarrow() -> Any:
    try:
        import pyarrow
    except ImportError:
        raise ImportError(f"pyarrow is missing; {_IO_HINT}") from None
    return pyarrow


def _lone_cr(path: str, line: int) -> None:
    raise ValueError(
        f"{path}:{line}: a carriage return without a newline (old Mac line endings); save the file "
        "with LF or CRLF line endings"
    )


def record_lines(path: str, chunk: int = 1 << 24) -> np.ndarray:
    """Physical line number (1-based) where each CSV record starts, header first.

    A record ends at a newline outside double quotes (quote parity; an escaped ``""`` keeps
    it); empty lines (``""`` or ``"\\r"``) are no records, as for pyarrow's reader, so record
    ``i`` of the reader is ``out[i]`` whatever blank lines or quoted newlines precede it.
    NumPy over ``chunk``-byte blocks: memory is one block plus 8 bytes a record.
    """
    parts: List[np.ndarray] = []
    carry_end, carry_line, n_nl, parity, last = -1, 1, 0, 0, 0
    offset, pending_cr = 0, False
    with open(path, "rb") as fh:
        while True:
            raw = fh.read(chunk)
            if not raw:
                break
            if (parity == 0 and not pending_cr and 34 not in raw and 13 not in raw
                    and b"\n\n" not in raw and not (raw[:1] == b"\n" and (offset == 0 or last == 10))):
                # no quote, no carriage return, no blank line: every newline ends a record
                # of one line (byte scans only; the general rule below gives the same)
                k = raw.count(b"\n")
                if k:
                    parts.append(np.concatenate([[carry_line], np.arange(n_nl + 2, n_nl + k + 1)]))
                    carry_end, carry_line = offset + raw.rfind(b"\n"), n_nl + k + 1
                n_nl += k
                last = raw[-1]
                offset += len(raw)
                continue
            b = np.frombuffer(raw, dtype=np.uint8)
            if pending_cr and b[0] != 10:
                _lone_cr(path, n_nl)
            cr = np.flatnonzero(b[:-1] == 13)
            lone = cr[b[cr + 1] != 10]
            if len(lone):
                _lone_cr(path, n_nl + 1 + int(np.count_nonzero(b[: lone[0]] == 10)))
            pending_cr = bool(b[-1] == 13)
            nl = np.flatnonzero(b == 10)
            q = np.flatnonzero(b == 34)
            par = (parity + np.searchsorted(q, nl)) % 2
            ends = nl[par == 0]
            ords = n_nl + np.flatnonzero(par == 0)
            if len(ends):
                g = ends + offset
                prev = np.concatenate([[carry_end], g[:-1]])
                start_line = np.concatenate([[carry_line], ords[:-1] + 2])
                length = g - prev - 1
                before = np.where(ends > 0, b[np.maximum(ends - 1, 0)], last)
                blank = (length == 0) | ((length == 1) & (before == 13))
                parts.append(start_line[~blank])
                carry_end, carry_line = int(g[-1]), int(ords[-1]) + 2
            n_nl += len(nl)
            parity = (parity + len(q)) % 2
            last = int(b[-1])
            offset += len(b)
    length = offset - carry_end - 1
    if length > 1 or (length == 1 and last != 13):
        parts.append(np.array([carry_line]))
    return np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, dtype=np.int64)


def design_columns(names: List[str], lengths_cols: Optional[List[str]],
                   stiffness_cols: Optional[List[str]]) -> Any:
    """``(L columns, k columns, listed)``: explicit names, else ``L1..Ln`` / ``k1..kn``
    (any case), else the ``lengths``/``stiffness`` list columns (``listed``)."""
    if lengths_cols or stiffness_cols:
        if not (lengths_cols and stiffness_cols):
            raise ValueError("--lengths-columns and --stiffness-columns go together")
        missing = [c for c in lengths_cols + stiffness_cols if c not in names]
        if missing:
            raise ValueError(f"no column {missing[0]!r} in the file (columns: {names})")
        if len(lengths_cols) != len(stiffness_cols):
            raise ValueError(f"{len(lengths_cols)} lengths columns but {len(stiffness_cols)} stiffness columns")
        return lengths_cols, stiffness_cols, False

    def numbered(letter: str) -> List[str]:
        cols = [f for f in names if f[:1].lower() == letter and f[1:].isdigit()]
        return sorted(cols, key=lambda f: int(f[1:]))

    lcols, kcols = numbered("l"), numbered("k")
    if lcols and kcols:
        for cols in (lcols, kcols):
            want = [f"{cols[0][0]}{j + 1}" for j in range(len(cols))]
            if [c[0] + str(int(c[1:])) for c in cols] != want:
                raise ValueError(f"columns {cols} are not numbered 1..{len(cols)}")
        if len(lcols) != len(kcols):
            raise ValueError(f"{len(lcols)} length columns but {len(kcols)} stiffness columns")
        return lcols, kcols, False
    if "lengths" in names and "stiffness" in names:
        return ["lengths"], ["stiffness"], True
    raise ValueError(f"expected columns L1..Ln and k1..kn, or 'lengths' and 'stiffness' "
                     f"(';'-separated lists), or --lengths-columns/--stiffness-columns; got {names}")


_CORE_INDEX = __import__("re").compile(r"\b(lengths|stiffness)\[(\d+)\]")


# pyarrow imports pandas (0.3-0.5 s, a third of a 10^6-row sweep) the first time `pa.array`,
# `to_numpy` or a scalar fill meets data, to check for pandas objects; the sweep therefore
# moves its arrays between NumPy and Arrow through their buffers.

def _arrow(values: np.ndarray, typ: Any, mask: Optional[np.ndarray] = None) -> Any:
    """A pyarrow array of the 1-D NumPy ``values`` (of ``typ``'s width), null where ``mask``."""
    import pyarrow as pa

    v = np.ascontiguousarray(values, dtype=typ.to_pandas_dtype())
    validity, nulls = None, 0
    if mask is not None:
        nulls = int(np.count_nonzero(mask))
        if nulls:
            validity = pa.py_buffer(np.packbits(~np.asarray(mask, dtype=bool), bitorder="little"))
    return pa.Array.from_buffers(typ, len(v), [validity, pa.py_buffer(v)], null_count=nulls)


def _strings(values: List[str]) -> Any:
    """A pyarrow string array of a few Python strings."""
    import pyarrow as pa

    data = [v.encode("utf-8") for v in values]
    ends = np.zeros(len(data) + 1, dtype=np.int64)
    np.cumsum([len(d) for d in data], out=ends[1:])
    arr = pa.LargeStringArray.from_buffers(len(data), pa.py_buffer(ends), pa.py_buffer(b"".join(data)))
    return arr.cast(pa.string())


def _valid(arr: Any) -> np.ndarray:
    """The validity of a pyarrow array as a bool array (all true without nulls)."""
    n = len(arr)
    if arr.null_count == 0:
        return np.ones(n, dtype=bool)
    bits = np.frombuffer(arr.buffers()[0], dtype=np.uint8)
    return np.unpackbits(bits, bitorder="little", count=arr.offset + n)[arr.offset:].astype(bool)


def _float64s(arr: Any) -> np.ndarray:
    """A float64 pyarrow array as a NumPy array, NaN where null."""
    out = np.frombuffer(arr.buffers()[1], dtype=np.float64, count=len(arr), offset=8 * arr.offset).copy()
    if arr.null_count:
        out[~_valid(arr)] = np.nan
    return out


def _floats_of(col: Any, name: str, errors: dict) -> Any:
    """``(values, empty)``: a pyarrow column as float64 (NaN where empty) and the mask of its
    empty (null) cells. A cell that is not a number is an error of its row
    (``errors[row] = message``) and NaN; a text ``nan`` is a value (which the core rejects by
    name), not an empty cell."""
    import pyarrow as pa
    import pyarrow.compute as pc

    if isinstance(col, pa.ChunkedArray):
        col = col.combine_chunks() if col.num_chunks != 1 else col.chunk(0)
    empty = ~_valid(col)
    if pa.types.is_floating(col.type) or pa.types.is_integer(col.type) or pa.types.is_decimal(col.type):
        if col.type != pa.float64():
            col = pc.cast(col, pa.float64())
        return _float64s(col), empty
    try:
        return _float64s(pc.cast(col, pa.float64())), empty
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
        pass
    out = np.full(len(col), np.nan)
    for i, v in enumerate(col.to_pylist()):
        if v is None or (isinstance(v, str) and v.strip() == ""):
            empty[i] = True
            continue
        try:
            out[i] = float(v)
        except (TypeError, ValueError):
            errors.setdefault(i, f"column {name}: not a number: {v!r}")
    return out, empty


def _list_rows(col: Any, name: str, errors: dict) -> List[List[float]]:
    rows = []
    for i, v in enumerate(col.to_pylist()):
        vals: List[float] = []
        if v is not None:
            for j, t in enumerate(str(v).replace(",", ";").split(";")):
                if t.strip() == "":
                    continue
                try:
                    vals.append(float(t))
                except ValueError:
                    errors.setdefault(i, f"column {name}: entry {j + 1} is not a number: {t.strip()!r}")
        rows.append(vals)
    return rows


def design_matrix(batch: Any, lcols: List[str], kcols: List[str], listed: bool,
                  errors: dict) -> Any:
    """``(L, K, n)``: ``(g, N)`` NaN-padded lengths and stiffnesses of a block and the links
    of each row; a bad row gets ``errors[row]`` (an empty cell before a filled one, unequal
    counts, fewer than 2 links, a non-number)."""
    g = batch.num_rows
    if listed:
        lr = _list_rows(batch.column(lcols[0]), lcols[0], errors)
        kr = _list_rows(batch.column(kcols[0]), kcols[0], errors)
        N = int(max([len(r) for r in lr + kr] + [2]))
        L = np.full((g, N), np.nan)
        K = np.full((g, N), np.nan)
        nL = np.array([len(r) for r in lr], dtype=np.int64)
        nK = np.array([len(r) for r in kr], dtype=np.int64)
        for i, (a, b) in enumerate(zip(lr, kr)):
            L[i, :len(a)] = a
            K[i, :len(b)] = b
    else:
        N = len(lcols)
        L = np.empty((g, N))
        K = np.empty((g, N))
        EL = np.empty((g, N), dtype=bool)
        EK = np.empty((g, N), dtype=bool)
        for M, E, names_ in ((L, EL, lcols), (K, EK, kcols)):
            for j, c in enumerate(names_):
                M[:, j], E[:, j] = _floats_of(batch.column(c), c, errors)
        cols = np.arange(N)
        nL = np.zeros(g, dtype=np.int64)
        nK = np.zeros(g, dtype=np.int64)
        for E, nn, names_ in ((EL, nL, lcols), (EK, nK, kcols)):
            # only empty cells are absent: one before a filled cell is an inner gap (an
            # error), after the last filled one it shortens the chain; a NaN is a value
            present = ~E
            filled = present.any(axis=1)
            nn[:] = np.where(filled, N - np.argmax(present[:, ::-1], axis=1), 0)
            inner = E & (cols[None, :] < nn[:, None])
            for r in np.flatnonzero(inner.any(axis=1)):
                j = int(np.argmax(inner[r]))
                errors.setdefault(int(r), f"column {names_[j]} is empty but a later one is filled "
                                          f"(only trailing cells may be left empty)")
    for r in np.flatnonzero(nL != nK):
        errors.setdefault(int(r), f"{nL[r]} lengths but {nK[r]} stiffnesses")
    for r in np.flatnonzero((nL == nK) & (nL < 2)):
        errors.setdefault(int(r), f"a chain needs at least 2 links, got {nL[r]}")
    return L, K, nL


def solve_block(L: np.ndarray, K: np.ndarray, n: np.ndarray, errors: dict, count: int,
                modes: bool, angles: bool, method: str, threads: Optional[int],
                lcols: List[str], kcols: List[str], listed: bool) -> dict:
    """Loads (and the first mode) of the good rows of a block, grouped by chain length; the
    failures of the solver (invalid values, no convergence) become row errors."""
    g, N = L.shape
    loads = np.full((g, count), np.nan)
    label = np.full(g, 255, dtype=np.uint8)   # the core's codes: U, Z, ZU; 255 for none
    signs = np.zeros((g, N), dtype=np.uint8)  # ASCII per joint, NUL past the chain / none
    hw = np.zeros(g, dtype=np.int64)
    q = np.full((g, N), np.nan) if angles else None
    bad = np.zeros(g, dtype=bool)
    if errors:
        bad[list(errors)] = True
    good = n[~bad]
    lengths = [int(good[0])] if len(good) and (good == good[0]).all() else np.unique(good)
    for nn in lengths:
        # every row of the block at once (the common case) without gathering copies
        whole = len(good) == g and len(lengths) == 1
        rows: Any = slice(None) if whole else np.flatnonzero((n == nn) & ~bad)
        nn = int(nn)
        c = min(count, nn - 1)
        r = _core.buckling_loads(np.ascontiguousarray(L[rows, :nn]), np.ascontiguousarray(K[rows, :nn]),
                                 c, modes, threads, "collect", 0, method)
        loads[rows, :c] = r[0]
        if modes:
            label[rows] = r[1]
            signs[rows, :nn] = r[3]
            hw[rows] = r[2]
            if q is not None:
                q[rows, :nn] = r[4]
        for local, msg in r[5]:
            i = int(local) if whole else int(rows[local])
            m = _CORE_INDEX.search(msg)
            if m and not listed:
                col = (lcols if m.group(1) == "lengths" else kcols)[int(m.group(2))]
                msg = f"column {col}: {msg}"
            errors[i] = msg
    return {"loads": loads, "label": label, "signs": signs, "half_waves": hw, "angles": q}


def _is_parquet(path: str) -> bool:
    return path.lower().endswith((".parquet", ".pq"))


def read_blocks(path: str, block_bytes: int = CSV_READ_BYTES) -> Any:
    """``(names, iterator of (table, positions, skipped))`` over the designs file in blocks.

    CSV (pyarrow's streaming reader: BOM, CRLF, quoted fields and quoted newlines, blank lines
    skipped) or Parquet (by row group). Every cell is read as text for CSV (a bad cell is an
    error of its row, not of the file), typed columns for Parquet. ``positions`` are the
    0-based record indices of the table's rows; ``skipped`` lists ``(record, message)`` of
    rows the CSV parser rejected (wrong field count).
    """
    pa = require_pyarrow()
    if _is_parquet(path):
        import pyarrow.parquet as pq

        try:
            f = pq.ParquetFile(path)
        except (OSError, pa.ArrowInvalid) as e:
            raise ValueError(f"cannot read {path}: {e}") from None
        names = list(f.schema_arrow.names)

        def gen_pq() -> Any:
            start = 0
            # one reader per row group: a reader over all of them pre-buffers (and keeps)
            # every column chunk it has read until the end, the whole file's bytes
            for rg in range(f.num_row_groups):
                for b in f.iter_batches(batch_size=BLOCK_ROWS, row_groups=[rg]):
                    t = pa.Table.from_batches([b])
                    yield t, np.arange(start, start + t.num_rows), []
                    start += t.num_rows
        return names, gen_pq()

    import pyarrow.csv as pcsv

    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 20)
    except OSError as e:
        raise ValueError(f"cannot read {path}: {e.strerror}") from None
    # pyarrow needs every record inside one read: reads of 8x the longest line of the first
    # MB (at least block_bytes), 64 MB when not even one line ends there (very long chains)
    cut = head.split(b"\n")[:-1]
    block_bytes = max(block_bytes, 8 * max(len(c) for c in cut)) if len(cut) >= 2 else max(block_bytes, 1 << 26)
    text = head.decode("utf-8-sig", errors="replace").lstrip("\r\n")
    first: List[str] = next(iter(__import__("csv").reader([text.splitlines()[0] if text else ""])), [])
    names = [c.strip() for c in first]
    if not names or names == [""]:
        raise ValueError(f"{path}: no header line")
    skipped: List[Any] = []

    def handler(row: Any) -> str:
        skipped.append((int(row.number) - 2, f"expected {row.expected_columns} fields, "
                                              f"got {row.actual_columns}"))
        return "skip"

    def gen_csv() -> Any:
        try:
            reader = pcsv.open_csv(
                path,
                read_options=pcsv.ReadOptions(use_threads=False, block_size=block_bytes),
                parse_options=pcsv.ParseOptions(newlines_in_values=True, invalid_row_handler=handler),
                convert_options=pcsv.ConvertOptions(column_types={c: pa.string() for c in first},
                                                    null_values=[""], strings_can_be_null=True),
            )
        except (OSError, pa.ArrowInvalid) as e:
            raise ValueError(f"cannot read {path}: {e}") from None
        nxt = 0
        pending: List[Any] = []
        for b in reader:
            t = pa.Table.from_batches([b])
            pending.extend(skipped)
            skipped.clear()
            pending.sort()
            g = t.num_rows
            # the table's rows fill the next record indices that the parser did not reject
            s = 0
            while s < len(pending) and pending[s][0] < nxt + g + s:
                s += 1
            total = g + s
            rej = {r: m for r, m in pending[:s]}
            pending = pending[s:]
            pos = np.array([r for r in range(nxt, nxt + total) if r not in rej], dtype=np.int64) \
                if rej else np.arange(nxt, nxt + total)
            yield t, pos, sorted(rej.items())
            nxt += total
        pending.extend(skipped)
        if pending:
            yield reader.schema.empty_table(), np.zeros(0, dtype=np.int64), sorted(pending)
    return names, _coalesce(gen_csv(), BLOCK_ROWS)


def _coalesce(blocks: Any, min_rows: int) -> Any:
    """Joins consecutive ``(table, positions, skipped)`` blocks until each has at least
    ``min_rows`` rows (the last may have fewer)."""
    import pyarrow as pa

    tables: List[Any] = []
    poss: List[np.ndarray] = []
    rej: List[Any] = []
    rows = 0
    for t, pos, skipped in blocks:
        tables.append(t)
        poss.append(pos)
        rej.extend(skipped)
        rows += t.num_rows + len(skipped)
        if rows >= min_rows:
            yield pa.concat_tables(tables).combine_chunks(), np.concatenate(poss), rej
            tables, poss, rej, rows = [], [], [], 0
    if tables or rej:
        if not tables:
            raise AssertionError("rejected rows without a schema")  # gen_csv always yields a table
        yield pa.concat_tables(tables).combine_chunks(), np.concatenate(poss), rej


def check_output(out: Optional[str]) -> Optional[str]:
    """Fails before any computing when ``out`` cannot be written: a missing directory, a
    directory, an unwritable place. Returns the temporary path (same directory) that the
    results go to until they are complete."""
    import os
    import tempfile

    if out is None:
        return None
    if os.path.isdir(out):
        raise ValueError(f"--out {out} is a directory")
    d = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(d):
        raise ValueError(f"--out {out}: directory {d} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(out) + ".", suffix=".part", dir=d)
    except OSError as e:
        raise ValueError(f"--out {out}: cannot write there: {e.strerror}") from None
    os.close(fd)
    return tmp


def run_sweep(path: str, out: Optional[str], *, method: str = "auto", count: int = 1,
              modes: bool = True, angles: bool = False, threads: Optional[int] = None,
              lengths_columns: Optional[List[str]] = None, stiffness_columns: Optional[List[str]] = None,
              progress: bool = False, stderr: Any = None, stdout: Any = None,
              block_bytes: int = CSV_READ_BYTES) -> Any:
    """The ``chainstiff sweep`` command: returns ``(rows, bad)``; writes the results to ``out``
    (CSV, or Parquet for ``.parquet``/``.pq``; stdout CSV when None) through a temporary file
    renamed into place once complete, and one line per bad row to ``stderr``."""
    import os
    import sys

    pa = require_pyarrow()
    global _LABEL_TEXT
    _LABEL_TEXT = _strings(["U", "Z", "ZU", ""])
    stderr = stderr or sys.stderr
    threads = _arrays.check_threads(threads)
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ValueError(f"--count must be an int >= 1, got {count!r}")
    names, blocks = read_blocks(path, block_bytes)
    lcols, kcols, listed = design_columns(names, lengths_columns, stiffness_columns)
    parquet_in = _is_parquet(path)
    lines = None if parquet_in else record_lines(path)[1:]  # data records (header first)
    tmp = check_output(out)
    writer: Any = None
    sink: Any = None
    rows_done = bad = 0
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=None if lines is None else len(lines), unit="design", desc="sweep", file=stderr)
    try:
        for t, pos, rejected in blocks:
            errors: dict = {}
            L, K, n = design_matrix(t, lcols, kcols, listed, errors)
            res = solve_block(L, K, n, errors, count, modes, angles, method, threads, lcols, kcols, listed)
            # rows in file order: the parsed ones and those the parser rejected
            total = len(pos) + len(rejected)
            if rejected:
                recs = np.sort(np.concatenate([pos, np.array([r for r, _ in rejected], dtype=np.int64)]))
                where = np.searchsorted(recs, pos)
                take = np.full(total, -1, dtype=np.int64)
                take[where] = np.arange(len(pos))
            else:
                recs, take = pos, np.arange(total)
            if rejected:
                idx = _arrow(take, pa.int64(), take < 0)
                cols = {c: t.column(c).take(idx) for c in t.column_names}
            else:
                cols = {c: t.column(c) for c in t.column_names}

            def spread(v: np.ndarray, fill: Any, take: np.ndarray = take, total: int = total,
                       rejected: Any = rejected) -> np.ndarray:
                if not rejected:
                    return v
                o = np.full((total,) + v.shape[1:], fill, dtype=v.dtype)
                o[take >= 0] = v
                return o

            # messages by row: index 0 is "" (no error); built in Arrow, not per-row objects
            msg_list = [""]
            msg_at = np.zeros(total, dtype=np.int32)
            if errors:
                where_err = np.searchsorted(recs, pos[np.fromiter(errors, dtype=np.int64)]) if rejected \
                    else np.fromiter(errors, dtype=np.int64)
                msg_at[where_err] = np.arange(1, len(errors) + 1)
                msg_list.extend(errors.values())
            for r, m in rejected:
                msg_list.append(m)
                msg_at[np.searchsorted(recs, r)] = len(msg_list) - 1
            where_line = lines[recs] if lines is not None else recs
            cols["line" if lines is not None else "row"] = _arrow(where_line, pa.int64())
            nn = n.copy()
            if errors:
                nn[np.fromiter(errors, dtype=np.int64)] = 0
            cols["n"] = _arrow(spread(nn, 0), pa.int64())
            ld = spread(res["loads"], np.nan)
            cols["critical_force"] = _arrow(ld[:, 0], pa.float64(), np.isnan(ld[:, 0]))
            for j in range(1, count):
                cols[f"load{j + 1}"] = _arrow(ld[:, j], pa.float64(), np.isnan(ld[:, j]))
            if modes:
                cols["label"] = _LABEL_TEXT.take(_arrow(np.minimum(spread(res["label"], 255), 3), pa.int64()))
                cols["signs"] = _ascii_rows(spread(res["signs"], 0))
                hw = spread(res["half_waves"], 0)
                cols["half_waves"] = _arrow(hw, pa.int64(), hw == 0)
                if res["angles"] is not None:
                    qa = spread(res["angles"], np.nan)
                    for j in range(qa.shape[1]):
                        cols[f"q{j + 1}"] = _arrow(qa[:, j], pa.float64(), np.isnan(qa[:, j]))
            cols["error"] = _strings(msg_list).take(_arrow(msg_at, pa.int32()))
            table = pa.Table.from_arrays(list(cols.values()), names=list(cols))
            for i in np.flatnonzero(msg_at):
                where = f"{path}:{where_line[i]}" if lines is not None else f"{path}: row {where_line[i]}"
                print(f"{where}: {msg_list[msg_at[i]]}", file=stderr)
            bad += int(np.count_nonzero(msg_at))
            rows_done += total
            if writer is None:
                schema = table.schema
                writer, sink = _open_writer(out, tmp, schema, stdout)
            writer.write_table(table if table.schema.equals(schema) else table.cast(schema))
            del table, cols, res, L, K, n, t
            if bar is not None:
                bar.update(total)
        if writer is None:
            raise ValueError(f"{path}: no designs")
        writer.close()
        writer = None
        if sink is not None and sink is not True:
            sink.close()
        if tmp is not None and out is not None:
            os.replace(tmp, out)
            tmp = None
    finally:
        if bar is not None:
            bar.close()
        if writer is not None:
            try:
                writer.close()
            except Exception:  # noqa: BLE001 - the original error matters, not this one
                pass
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
    return rows_done, bad


_LABEL_TEXT: Any = None


def _ascii_rows(b: np.ndarray) -> Any:
    """A pyarrow string array from ``(g, N)`` ASCII bytes, each row up to its first NUL
    (``""`` for a row of NULs), built from the buffers: no Python string per row."""
    import pyarrow as pa

    g = b.shape[0]
    keep = b != 0
    ends = np.zeros(g + 1, dtype=np.int64)
    np.cumsum(keep.sum(axis=1), out=ends[1:])
    data = np.ascontiguousarray(b[keep])
    arr = pa.LargeStringArray.from_buffers(g, pa.py_buffer(ends), pa.py_buffer(data))
    return arr.cast(pa.string())


class _TextSink:
    """Bytes written to a text stream that has no binary buffer (stdout captured as a StringIO)."""

    closed = False

    def __init__(self, stream: Any) -> None:
        self.stream = stream

    def write(self, data: Any) -> int:
        self.stream.write(bytes(data).decode("utf-8"))
        return len(data)

    def flush(self) -> None:
        self.stream.flush()


def _binary(stream: Any) -> Any:
    """The binary side of a text stream (its ``buffer``, else a decoding adapter)."""
    buf = getattr(stream, "buffer", None)
    return buf if buf is not None else _TextSink(stream)


def _has_special(chunk: Any) -> bool:
    """Whether any value of a string array holds a byte that CSV must quote (a delimiter, a
    quote or a line break): one scan of its data buffer."""
    bufs = chunk.buffers()
    if len(bufs) < 3 or bufs[2] is None:
        return False
    data = memoryview(bufs[2]).tobytes()
    return any(ch in data for ch in (b",", b'"', b"\r", b"\n"))


def _bool_values(arr: Any) -> np.ndarray:
    """The values of a boolean pyarrow array (whatever they are under a null)."""
    bits = np.frombuffer(arr.buffers()[1], dtype=np.uint8)
    return np.unpackbits(bits, bitorder="little", count=arr.offset + len(arr))[arr.offset:].astype(bool)


class _CsvOut:
    """CSV rows quoted only where a value needs it (RFC 4180: a delimiter, a quote or a line
    break), with pyarrow's writer: its ``"needed"`` style quotes every text value and its
    ``"none"`` style refuses such values, so the header is written here and each block in
    runs of rows that need no quotes (style ``"none"``) or do (``"needed"``)."""

    #: A block with more runs than this is written in one piece with quoted text.
    MAX_RUNS = 64

    def __init__(self, sink: Any, schema: Any) -> None:
        import csv
        import io

        import pyarrow as pa
        import pyarrow.csv as pcsv

        self.sink, self.schema = sink, schema
        self.text = [f.name for f in schema if pa.types.is_string(f.type) or pa.types.is_large_string(f.type)]
        head = io.StringIO()
        csv.writer(head, lineterminator="\n").writerow(schema.names)
        sink.write(head.getvalue().encode("utf-8"))
        self.plain = pcsv.WriteOptions(include_header=False, quoting_style="none")
        self.quoted = pcsv.WriteOptions(include_header=False, quoting_style="needed")

    def write_table(self, table: Any) -> None:
        import pyarrow.compute as pc
        import pyarrow.csv as pcsv

        need = None
        for c in self.text:
            col = table.column(c)
            if not any(_has_special(chunk) for chunk in col.chunks):
                continue  # no row of this column needs quotes (a byte scan, no regex)
            m = pc.fill_null(pc.match_substring_regex(col, '[,"\r\n]'), False)
            need = m if need is None else pc.or_(need, m)
        if need is not None and hasattr(need, "combine_chunks"):
            need = need.combine_chunks()
        rows = np.zeros(table.num_rows, dtype=bool) if need is None \
            else _valid(need) & _bool_values(need)
        if not rows.any():
            pcsv.write_csv(table, self.sink, self.plain)
            return
        cuts = np.flatnonzero(np.diff(rows.astype(np.int8))) + 1
        if len(cuts) + 1 > self.MAX_RUNS:
            pcsv.write_csv(table, self.sink, self.quoted)
            return
        bounds = np.concatenate([[0], cuts, [table.num_rows]])
        for a, b in zip(bounds[:-1], bounds[1:]):
            pcsv.write_csv(table.slice(int(a), int(b - a)), self.sink, self.quoted if rows[a] else self.plain)

    def close(self) -> None:
        self.sink.flush()


def _open_writer(out: Optional[str], tmp: Optional[str], schema: Any, stdout: Any) -> Any:
    import sys

    import pyarrow as pa

    if out is not None and _is_parquet(out):
        import pyarrow.parquet as pq

        # dictionary pages for the text columns only (labels, signs, errors, ids): on unique
        # floats pyarrow would build a dictionary and then give up on it, for every page
        text = [f.name for f in schema if pa.types.is_string(f.type) or pa.types.is_large_string(f.type)]
        w = pq.ParquetWriter(tmp, schema, use_dictionary=text or False)
        sink: Any = True
    else:
        sink = open(tmp, "wb") if tmp is not None else _binary(stdout or sys.stdout)
        w = _CsvOut(sink, schema)
        if tmp is None:
            sink = None
    return w, sink
