"""The ``chainstiff`` command line: ``critical``, ``modes``, ``curve``, ``branches``, ``sweep``, ``optimize`` and
``demo``.

Every command prints a human-readable table by default and machine-readable output with
``--json``; errors are one line on stderr and a non-zero exit status.

``--json`` output is strict JSON (RFC 8259), readable by any parser: a number that is not
finite (the infinite tangent stiffness of a straight state, a NaN) is written as ``null``.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
from typing import Any, Dict, List, Optional, Sequence, get_args

import numpy as np

from ._options import Follow, Method

EXIT_USAGE = 2


class CliError(Exception):
    """An error reported as one line and exit status 2."""


def _jsonable(v: Any) -> Any:
    """``v`` with NumPy scalars and arrays made Python values and non-finite floats ``None``."""
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return [_jsonable(x) for x in v.tolist()]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    return v


def _dumps(obj: Any) -> str:
    """Strict JSON: non-finite numbers become ``null`` (``allow_nan=False`` guards it)."""
    return json.dumps(_jsonable(obj), allow_nan=False)


def _floats(text: str, name: str) -> List[float]:
    try:
        return [float(v) for v in text.replace(";", ",").split(",") if v.strip() != ""]
    except ValueError:
        raise CliError(f"{name} must be comma-separated numbers, got {text!r}") from None


def _chain(args: argparse.Namespace) -> Any:
    import chainstiff as cs

    lengths = _floats(args.lengths, "--lengths")
    if args.stiffness is None:
        raise CliError("--stiffness is required")
    stiffness = _floats(args.stiffness, "--stiffness")
    if len(stiffness) == 1 and len(lengths) > 1:
        stiffness = stiffness * len(lengths)
    q0 = _floats(args.initial_angles, "--initial-angles") if getattr(args, "initial_angles", None) else None
    return cs.Chain(lengths, stiffness, q0)


def _add_chain_args(p: argparse.ArgumentParser, initial: bool = False) -> None:
    p.add_argument("--lengths", required=True, help="link lengths, comma-separated (e.g. 1,1,1,1)")
    p.add_argument(
        "--stiffness",
        required=True,
        help="joint stiffnesses, comma-separated; one value is repeated for every joint; 0 = passive",
    )
    if initial:
        p.add_argument(
            "--initial-angles",
            default=None,
            help="relative joint angles of the unloaded shape (radians), comma-separated; default straight",
        )
    p.add_argument(
        "--json",
        action="store_true",
        help="machine-readable output: strict JSON, non-finite numbers (e.g. the infinite "
        "stiffness of a straight state) written as null",
    )


def _mode_dict(m: Any) -> Dict[str, Any]:
    return {
        "load": m.load,
        "energy_factor": m.energy_factor,
        "label": m.label,
        "signs": m.signs,
        "half_waves": m.half_waves,
        "stable": m.stable,
        "angles": [float(v) for v in m.angles],
        "transverse_reaction": m.transverse_reaction,
    }


def cmd_critical(args: argparse.Namespace) -> int:
    import chainstiff as cs

    chain = _chain(args)
    if getattr(args, "gradient", False):
        return _critical_gradient(cs, chain, args)
    f = cs.critical_force(chain, method=args.method)
    if args.json:
        print(_dumps({"critical_force": f, "method": args.method, "n": chain.n}))
    else:
        print(f"critical force: {f:.10g}")
    return 0


def _critical_gradient(cs: Any, chain: Any, args: argparse.Namespace) -> int:
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", cs.NonDifferentiableWarning)
        g = cs.critical_force(chain, method=args.method, gradient=True)
    if args.json:
        print(json.dumps({"critical_force": g.force, "n": chain.n, "d_lengths": [float(v) for v in g.d_lengths],
                          "d_stiffness": [float(v) for v in g.d_stiffness], "degenerate": g.degenerate}))
    else:
        print(f"critical force: {g.force:.10g}")
        print(f"{'joint/link':>10}  {'dF/dL':>14}  {'dF/dk':>14}")
        for i, (a, b) in enumerate(zip(g.d_lengths, g.d_stiffness), 1):
            print(f"{i:>10}  {a:>14.8g}  {b:>14.8g}")
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    return 0


def cmd_optimize(args: argparse.Namespace) -> int:
    import chainstiff as cs

    lengths = _floats(args.lengths, "--lengths")
    n = len(lengths)

    def vec(text: Optional[str], name: str, default: float) -> Any:
        if text is None:
            return default
        v = _floats(text, name)
        return v[0] if len(v) == 1 else v

    weights = vec(args.weights, "--weights", 1.0) if args.weights else None
    bounds = (vec(args.lower, "--lower", 0.0), vec(args.upper, "--upper", float("inf")))
    d = cs.optimize_stiffness(lengths, args.target, weights=weights, bounds=bounds)
    if args.json:
        text = json.dumps({
            "stiffness": [float(v) for v in d.stiffness], "cost": d.cost, "lower_bound": d.lower_bound,
            "duality_gap": d.duality_gap, "critical_force": d.critical_force, "target_force": d.target_force,
            "active_mode_loads": [m.load for m in d.active_modes], "iterations": d.iterations,
        })
    else:
        lines = [f"optimal stiffness of {n} joints for critical force >= {d.target_force:.10g}",
                 f"cost {d.cost:.10g}  (lower bound {d.lower_bound:.10g}, duality gap {d.duality_gap:.2e}, "
                 f"{d.iterations} Newton steps)",
                 f"critical force {d.critical_force:.10g}; active modes at loads "
                 + ", ".join(f"{m.load:.8g} ({m.label})" for m in d.active_modes),
                 "joint,stiffness"]
        lines += [f"{i},{v:.12g}" for i, v in enumerate(d.stiffness, 1)]
        text = "\n".join(lines)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
        print(f"written to {args.out}", file=sys.stderr)
    else:
        print(text)
    return 0


def cmd_modes(args: argparse.Namespace) -> int:
    import chainstiff as cs

    chain = _chain(args)
    a = cs.buckling_modes(chain, method=args.method, count=args.count)
    if args.json:
        out: Dict[str, Any] = {
            "critical_force": a.critical_force,
            "method": a.method,
            "modes": [_mode_dict(m) for m in a.modes],
        }
        if a.eigenvalues is not None:
            out["eigenvalues"] = [float(v) for v in a.eigenvalues]
        print(_dumps(out))
        return 0
    print(f"critical force: {a.critical_force:.10g}   (method {a.method}, {chain.n} links)")
    print(f"{'#':>3}  {'load':>12}  {'energy factor':>13}  {'shape':<5} {'signs':<{max(5, chain.n)}}  "
          f"{'half-waves':>10}  stability   angles (unit norm with fy)")
    for i, m in enumerate(a.modes, 1):
        ang = ", ".join(f"{v:+.4f}" for v in m.angles[:8]) + (" ..." if len(m.angles) > 8 else "")
        print(f"{i:>3}  {m.load:>12.6g}  {m.energy_factor:>13.6g}  {m.label:<5} "
              f"{m.signs[:40]:<{max(5, chain.n)}}  {m.half_waves:>10}  "
              f"{'stable' if m.stable else 'unstable':<10}  ({ang}; fy {m.transverse_reaction:+.4f})")
    if a.eigenvalues is not None:
        print("eigenvalues of B^-1 A: " + ", ".join(f"{v:.4f}" for v in a.eigenvalues))
    return 0


def _curve_rows(c: Any) -> List[Dict[str, Any]]:
    rows = []
    for i in range(len(c)):
        row = {
            "dx": c.dx[i],
            "dy": c.dy[i],
            "fx": c.fx[i],
            "fy": c.fy[i],
            "axial_load": c.axial_load[i],
            "energy": c.energy[i],
            "stiffness": c.stiffness[i],
            "stable": bool(c.stable[i]),
            "label": c.labels[i],
        }
        for j, q in enumerate(c.angles[i]):
            row[f"q{j + 1}"] = q
        rows.append(row)
    return rows


def _event_dict(e: Any) -> Dict[str, Any]:
    return {
        "kind": e.kind,
        "index": e.index,
        "dx": e.dx,
        "axial_load": e.axial_load,
        "stiffness_before": e.stiffness_before,
        "stiffness_after": e.stiffness_after,
        "label_before": e.label_before,
        "label_after": e.label_after,
        "angles_before": [float(v) for v in e.angles_before],
        "angles_after": [float(v) for v in e.angles_after],
    }


def cmd_curve(args: argparse.Namespace) -> int:
    import chainstiff as cs

    chain = _chain(args)
    if args.points < 2:
        raise CliError(f"--points must be >= 2, got {args.points}")
    try:
        dx = np.linspace(args.dx_min, args.dx_max, args.points)
    except MemoryError:
        raise CliError(f"--points {args.points} is too many to hold in memory "
                       f"({8 * args.points} bytes for dx alone)") from None
    c = cs.force_deflection(chain, dx, follow=args.follow)
    rows = _curve_rows(c)
    if args.json or args.format == "json":
        text = _dumps(
            {"follow": c.follow, "points": rows, "events": [_event_dict(e) for e in c.events]}
        )
    else:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(rows[0].keys()), lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.12g}" if isinstance(v, float) else v) for k, v in r.items()})
        text = buf.getvalue().rstrip("\n")
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    else:
        print(text)
    for e in c.events:
        print(f"event: {e!r}", file=sys.stderr)
    if args.plot:
        from . import plot

        fig, _ = plot.curve(c)
        fig.savefig(args.plot, dpi=120)
        print(f"plot written to {args.plot}", file=sys.stderr)
    return 0


def _read_designs(path: str) -> Any:
    """The designs file as ``(column names, blocks)``: CSV or Parquet, read in blocks by
    pyarrow (see :func:`chainstiff._sweep.read_blocks`). Columns L1..Ln and k1..kn (a
    shorter chain leaves its trailing cells empty), or ``lengths`` and ``stiffness`` holding
    ``;``-separated lists."""
    from ._sweep import read_blocks

    return read_blocks(path)


def cmd_sweep(args: argparse.Namespace) -> int:
    from ._sweep import run_sweep

    def cols(text: Optional[str]) -> Optional[List[str]]:
        return [c.strip() for c in text.split(",") if c.strip()] if text else None

    rows, bad = run_sweep(
        args.designs, args.out, method=args.method, count=args.count, modes=not args.no_modes,
        angles=args.angles, threads=args.threads, lengths_columns=cols(args.lengths_columns),
        stiffness_columns=cols(args.stiffness_columns), progress=not args.no_progress,
    )
    print(
        f"{rows - bad} designs computed, {bad} bad rows"
        + (f"; results in {args.out}" if args.out else ""),
        file=sys.stderr,
    )
    return 1 if bad else 0


def _branch_rows(br: Any) -> List[Dict[str, Any]]:
    rows = []
    for i in range(len(br)):
        row: Dict[str, Any] = {
            "point": i, "dx": br.dx[i], "fx": br.fx[i], "fy": br.fy[i], "axial_load": br.axial_load[i],
            "energy": br.energy[i], "stiffness": br.stiffness[i], "index": int(br.index[i]),
            "stable": bool(br.stable[i]), "label": br.labels[i],
        }
        for j, q in enumerate(br.angles[i]):
            row[f"q{j + 1}"] = q
        rows.append(row)
    return rows


def _special_dict(p: Any) -> Dict[str, Any]:
    return {"kind": p.kind, "dx": p.dx, "load": p.load, "fx": p.fx, "fy": p.fy, "energy": p.energy,
            "branches": list(p.branches), "angles": [float(v) for v in p.angles]}


def cmd_branches(args: argparse.Namespace) -> int:
    import chainstiff as cs

    chain = _chain(args)
    d = cs.branches(chain, args.dx_max, args.count, dx_min=args.dx_min, resolution=args.resolution,
                    load_max=args.load_max)
    if args.json or args.format == "json":
        text = _dumps({
            "dx_min": d.dx_min, "dx_max": d.dx_max, "load_max": d.load_max,
            "branches": [{"label": b.label, "end": b.end, "points": _branch_rows(b)} for b in d.branches],
            "points": [_special_dict(p) for p in d.points],
        })
    else:
        rows = [{"branch": i, **r} for i, b in enumerate(d.branches) for r in _branch_rows(b)]
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(rows[0].keys()), lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.12g}" if isinstance(v, float) else v) for k, v in r.items()})
        text = buf.getvalue().rstrip("\n")
    if args.out:
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    else:
        print(text)
    for p in d.points:
        print(f"special point: {p!r}", file=sys.stderr)
    for i, b in enumerate(d.branches):
        if b.end in ("max-points", "stalled"):
            print(f"warning: branch {i} ({b.label}) ends early: {b.end}", file=sys.stderr)
    if args.plot:
        from . import plot

        fig, _ = plot.diagram(d)
        fig.savefig(args.plot, dpi=120)
        print(f"plot written to {args.plot}", file=sys.stderr)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from .demo import run

    return run(out=args.out, plots=not args.no_plots)


EPILOG = {
    "critical": "example:\n  chainstiff critical --lengths 1,1,1,1 --stiffness 1,1,1,1\n"
    "  chainstiff critical --lengths 1,1,1 --stiffness 0,1,1 --json",
    "modes": "example:\n  chainstiff modes --lengths 1,1,1,1 --stiffness 1 --method paper",
    "curve": "example:\n  chainstiff curve --lengths 1,1,1,1 --stiffness 1 "
    "--initial-angles -0.2417,0.6821,-0.7958,0.5170 --dx-max 1.2 --points 121 --plot z.png",
    "sweep": "example:\n  chainstiff sweep designs.csv --out results.csv\n"
    "  chainstiff sweep designs.parquet --out results.parquet --count 2\n\n"
    "designs.csv has a header with columns L1..Ln and k1..kn (a shorter chain leaves its\n"
    "trailing cells empty), or columns 'lengths' and 'stiffness' with ';'-separated lists.\n"
    "Only empty cells are absent (an empty cell before a filled one is an error of its row);\n"
    "a 'nan' is a value, and an error. Every input column is kept in the output, CSV fields\n"
    "are quoted only where needed, and the file is streamed in blocks of 262,144 rows, so\n"
    "memory does not grow with its length. Exit status 1 when any row failed.",
    "branches": "example:\n  chainstiff branches --lengths 1,1,1,1 --stiffness 1 --dx-max 0.5 --plot fig16.png\n"
    "  chainstiff branches --lengths 1,1,1 --stiffness 0,1,1 --initial-angles=-0.1043,0.3142,-0.3142 "
    "--dx-max 0.3 --json\n\n"
    "CSV: one row per point of every branch (branch, point, dx, fx, fy, axial_load, energy,\n"
    "stiffness, index, stable, label, q1..qn); the special points (bifurcation, fold,\n"
    "limit-point) go to stderr. JSON: the branches with their points, and the special points.",
    "demo": "example:\n  chainstiff demo --out ./chainstiff-demo",
    "optimize": "example:\n  chainstiff optimize --lengths 1,1,1,1,1,1,1,1,1,1 --target 1\n"
    "  chainstiff optimize --lengths 1,2,1 --target 2 --weights 1,1,2 --upper 10 --json",
}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="chainstiff",
        description="Buckling, equilibria and force-deflection curves of compliant planar serial chains.",
        epilog="run 'chainstiff COMMAND --help' for a command's options and an example",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    fmt = argparse.RawDescriptionHelpFormatter
    methods = list(get_args(Method))

    s = sub.add_parser("critical", help="critical force of a straight chain", epilog=EPILOG["critical"],
                       formatter_class=fmt)
    _add_chain_args(s)
    s.add_argument("--method", default="auto", choices=methods)
    s.add_argument("--gradient", action="store_true",
                   help="also print the exact sensitivities dF/dL and dF/dk (banded solver)")
    s.set_defaults(func=cmd_critical)

    s = sub.add_parser("modes", help="buckling modes of a straight chain", epilog=EPILOG["modes"],
                       formatter_class=fmt)
    _add_chain_args(s)
    s.add_argument("--method", default="auto", choices=methods)
    s.add_argument("--count", type=int, default=None, help="number of modes (lowest first)")
    s.set_defaults(func=cmd_modes)

    s = sub.add_parser("curve", help="force-deflection curve (CSV or JSON)", epilog=EPILOG["curve"],
                       formatter_class=fmt)
    _add_chain_args(s, initial=True)
    s.add_argument("--dx-min", type=float, default=0.0, help="first tip deflection (default 0)")
    s.add_argument("--dx-max", type=float, required=True, help="last tip deflection")
    s.add_argument("--points", type=int, default=101, help="number of points (default 101)")
    s.add_argument("--follow", default="stable", choices=list(get_args(Follow)))
    s.add_argument("--format", default="csv", choices=["csv", "json"],
                   help="table format (json: strict JSON, as --json)")
    s.add_argument("--out", default=None, help="write the table to this file instead of stdout")
    s.add_argument("--plot", default=None, help="also draw the curve into this PNG file")
    s.set_defaults(func=cmd_curve)

    s = sub.add_parser("branches", help="bifurcation diagram: every branch and its special points (CSV or JSON)",
                       epilog=EPILOG["branches"], formatter_class=fmt)
    _add_chain_args(s, initial=True)
    s.add_argument("--dx-max", type=float, required=True, help="largest deflection of the window")
    s.add_argument("--dx-min", type=float, default=0.0, help="smallest deflection (default 0)")
    s.add_argument("--count", type=int, default=None,
                   help="straight chains: buckling modes whose branch pairs are traced (default min(n-1, 5))")
    s.add_argument("--resolution", type=int, default=200,
                   help="about this many points along a branch crossing the window (default 200)")
    s.add_argument("--load-max", type=float, default=None,
                   help="branches end at this |axial load| (default 10 load scales)")
    s.add_argument("--format", default="csv", choices=["csv", "json"],
                   help="table format (json: strict JSON, as --json)")
    s.add_argument("--out", default=None, help="write the table to this file instead of stdout")
    s.add_argument("--plot", default=None, help="also draw the diagram into this PNG file")
    s.set_defaults(func=cmd_branches)

    s = sub.add_parser("sweep", help="critical force and first mode of many designs from a CSV",
                       epilog=EPILOG["sweep"], formatter_class=fmt)
    s.add_argument("designs", help="CSV or Parquet (.parquet, .pq) file, one design per row")
    s.add_argument("--out", default=None,
                   help="results file: CSV, or Parquet for .parquet/.pq (default: CSV on stdout)")
    s.add_argument("--method", default="auto", choices=methods)
    s.add_argument("--count", type=int, default=1, help="loads per design (columns load2.. beyond the first)")
    s.add_argument("--threads", type=int, default=None, help="worker threads (default: every core)")
    s.add_argument("--no-modes", action="store_true", help="loads only: no first-mode label, signs, half-waves")
    s.add_argument("--angles", action="store_true", help="also the first mode's joint angles q1..qn")
    s.add_argument("--lengths-columns", default=None, help="comma-separated names of the length columns")
    s.add_argument("--stiffness-columns", default=None, help="comma-separated names of the stiffness columns")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_sweep)

    s = sub.add_parser("optimize", help="minimum-cost joint stiffnesses for a critical force (certified)",
                       epilog=EPILOG["optimize"], formatter_class=fmt)
    s.add_argument("--lengths", required=True, help="link lengths, comma-separated")
    s.add_argument("--target", type=float, required=True, help="required critical force")
    s.add_argument("--weights", default=None, help="cost weights, comma-separated (default 1)")
    s.add_argument("--lower", default=None, help="lower bounds on k: one value or comma-separated (default 0)")
    s.add_argument("--upper", default=None, help="upper bounds on k: one value or comma-separated (default inf)")
    s.add_argument("--out", default=None, help="write the result to this file instead of stdout")
    s.add_argument("--json", action="store_true", help="machine-readable JSON output")
    s.set_defaults(func=cmd_optimize)

    s = sub.add_parser("demo", help="reproduce the paper's headline numbers and figures",
                       epilog=EPILOG["demo"], formatter_class=fmt)
    s.add_argument("--out", default="chainstiff-demo", help="folder for the PNG figures")
    s.add_argument("--no-plots", action="store_true", help="numbers only, no figures")
    s.set_defaults(func=cmd_demo)
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args.func(args))
    except (CliError, ValueError, ArithmeticError, ImportError, MemoryError) as e:
        print(f"chainstiff {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as e:  # an output file that cannot be written (a missing folder, no rights)
        if isinstance(e, BrokenPipeError):  # pragma: no cover - e.g. piped into head
            return 0
        print(f"chainstiff {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # pragma: no cover - e.g. piped into head
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
