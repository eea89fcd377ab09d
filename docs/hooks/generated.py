"""MkDocs hooks: pages whose content comes from the code, so they cannot drift from it.

- ``cli.md``: the ``--help`` of ``chainstiff`` and of each subcommand, from the argparse parser.
- ``gallery.md``: the demo's figures, produced by ``chainstiff.demo`` during the build.
- ``performance.md``, ``accuracy.md``: timings and errors measured during the build.
- ``guide.md``: the optimal stiffness profiles and their coalesced modes (``optimize_stiffness``
  and ``chainstiff.plot.optimal_design`` for equal links, n = 10 and 100).
"""

from __future__ import annotations

import contextlib
import io
import tempfile
from pathlib import Path

from mkdocs.structure.files import File

_GALLERY_DIR = Path(tempfile.mkdtemp(prefix="chainstiff-gallery-"))
_FIGURES: list = []
_DESIGN_DIR = Path(tempfile.mkdtemp(prefix="chainstiff-design-"))
_DESIGN_FIGURES = ("optimal-design-10.png", "optimal-design-100.png")
_GENERATED: dict = {}


def _help(argv: list) -> str:
    from chainstiff.cli import build_parser

    parser = build_parser()
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.suppress(SystemExit):
        parser.parse_args([*argv, "--help"])
    return buf.getvalue().rstrip()


def _cli_markdown() -> str:
    from chainstiff.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    parts = ["## chainstiff\n", "```text\n" + _help([]) + "\n```\n"]
    for name in sub.choices:
        parts.append(f"## chainstiff {name}\n")
        parts.append("```text\n" + _help([name]) + "\n```\n")
    return "\n".join(parts)


def on_files(files, config):
    import matplotlib

    matplotlib.use("Agg")
    from chainstiff import demo

    with contextlib.redirect_stdout(io.StringIO()):
        demo.run(out=str(_GALLERY_DIR))
    _FIGURES.clear()
    for png in sorted(_GALLERY_DIR.glob("*.png")):
        f = File(f"gallery/{png.name}", str(_GALLERY_DIR), config["site_dir"], config["use_directory_urls"])
        f.abs_src_path = str(png)
        files.append(f)
        _FIGURES.append(png.name)
    _design_figures(files, config)
    _GENERATED["performance"] = _performance_markdown(files, config)
    _GENERATED["accuracy"] = _accuracy_markdown()
    return files


def _design_figures(files, config) -> None:
    import chainstiff as cs
    import matplotlib.pyplot as plt
    from chainstiff import plot

    for name in _DESIGN_FIGURES:
        n = int(name[len("optimal-design-") : -4])
        fig, _ = plot.optimal_design(cs.optimize_stiffness([1.0] * n, target_force=1.0))
        fig.savefig(_DESIGN_DIR / name, dpi=100)
        plt.close(fig)
        f = File(f"design/{name}", str(_DESIGN_DIR), config["site_dir"], config["use_directory_urls"])
        f.abs_src_path = str(_DESIGN_DIR / name)
        files.append(f)
    _GENERATED["optimal-design-figures"] = "\n".join(
        f"![optimal stiffness and coalesced modes, {name[15:-4]} equal links](design/{name})\n"
        for name in _DESIGN_FIGURES
    )


def on_page_markdown(markdown, page, config, files):
    if "<!-- cli-help -->" in markdown:
        markdown = markdown.replace("<!-- cli-help -->", _cli_markdown())
    if "<!-- gallery -->" in markdown:
        items = [f"### {name[:-4]}\n\n![{name[:-4]}](gallery/{name})\n" for name in _FIGURES]
        markdown = markdown.replace("<!-- gallery -->", "\n".join(items))
    for key, text in _GENERATED.items():
        markdown = markdown.replace(f"<!-- {key} -->", text)
    return markdown


# ------------------------------------------------------------------------------------------
# performance and accuracy: measured while the site is built, on the machine that builds it
# ------------------------------------------------------------------------------------------


def _best_time(fn, repeat: int = 5) -> float:
    import time

    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _performance_markdown(site_files, config) -> str:
    import chainstiff as cs
    import matplotlib.pyplot as plt
    import numpy as np

    rows = []
    ns = [4, 16, 64, 256, 1024, 4096, 16384, 65536, 262144, 1048576]
    for n in ns:
        chain = cs.Chain.uniform(n)
        t = _best_time(lambda chain=chain: cs.critical_force(chain), repeat=5 if n < 10**5 else 2)
        tr = None
        if n <= 256:
            ref = ([1.0] * n, [1.0] * n)
            tr = _best_time(lambda ref=ref: cs.reference.critical_force(ref), repeat=3)
        rows.append((n, t, tr))
    fig, ax = plt.subplots(figsize=(6.4, 4.2), layout="constrained")
    ax.loglog([r[0] for r in rows], [r[1] for r in rows], "o-", label="chainstiff (banded, Rust)")
    ref_rows = [r for r in rows if r[2] is not None]
    ax.loglog([r[0] for r in ref_rows], [r[2] for r in ref_rows], "s--", label="NumPy reference (dense)")
    ax.set_xlabel("links n")
    ax.set_ylabel("time of one critical force [s]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    png = _GALLERY_DIR / "performance-critical-force.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    f = File("performance-critical-force.png", str(_GALLERY_DIR), config["site_dir"], config["use_directory_urls"])
    site_files.append(f)
    table = ["| n | chainstiff | reference | ratio | per link |", "|---:|---:|---:|---:|---:|"]
    for n, t, tr in rows:
        ref = f"{tr * 1e3:.3g} ms" if tr is not None else "—"
        ratio = f"{tr / t:.0f}x" if tr is not None else "—"
        table.append(f"| {n} | {t * 1e3:.3g} ms | {ref} | {ratio} | {t / n * 1e9:.3g} ns |")
    rng = np.random.default_rng(0)
    L = rng.uniform(0.5, 2, (1_000_000, 4))
    k = rng.uniform(1, 10, (1_000_000, 4))
    cs.critical_forces(L, k)
    tb = _best_time(lambda: cs.critical_forces(L, k), repeat=3)
    return (
        "![time against n](performance-critical-force.png)\n\n" + "\n".join(table)
        + f"\n\nA batch of 10^6 four-link designs (`cs.critical_forces`, all cores): {tb * 1e3:.0f} ms,"
        + f" {tb * 1e3:.3g} ns per design.\n"
    )


def _accuracy_markdown() -> str:
    import math

    import chainstiff as cs
    import mpmath as mp

    lines = ["### Euler's column", "",
             "Pinned base, `n` links of length `1/n`, `k = n` (so `EI = l = 1`): the exact discrete load is "
             "`4 n^2 sin^2(pi / 2n)`, and the continuum limit is `pi^2`. (At `n = 10^6`, `pi^2 - F_c` is "
             "about `8e-12`, so the rounding of `F_c` itself, a few `1e-15` relative, shows in the last column.)", "",
             "| n | chainstiff | relative error vs exact | `n^2 (pi^2 - F_c)` (→ pi^4/12 = 8.117) |",
             "|---:|---:|---:|---:|"]
    for n in [10, 100, 1000, 10**4, 10**5, 10**6]:
        f = cs.critical_force(cs.Chain.uniform(n, length=1 / n, stiffness=n, passive_base=True))
        with mp.workdps(40):
            exact = 4 * mp.mpf(n) ** 2 * mp.sin(mp.pi / (2 * n)) ** 2
            rel = abs((mp.mpf(f) - exact) / exact)
        lines.append(f"| {n} | {f:.15g} | {float(rel):.1e} | {n**2 * (math.pi**2 - f):.6f} |")
    lines += ["", "### Against 50-digit arithmetic", "",
              "Chains whose `k / L` spread over many decades, where a dense solver loses digits; "
              "the reference value is the lowest eigenvalue of the pencil computed by mpmath at 50 digits.", "",
              "| chain | 50-digit load | banded | rel. error | dense | rel. error |", "|---|---:|---:|---:|---:|---:|"]
    cases = [("L = (1, 1e-8, 1, 1), k = 1", [1, 1e-8, 1, 1], [1, 1, 1, 1]),
             ("L = 1, k = (1, 1, 1, 1e16)", [1, 1, 1, 1], [1, 1, 1, 1e16]),
             ("L = 1, k = (1e-30, 1, 1, 1, 1, 1e30)", [1] * 6, [1e-30, 1, 1, 1, 1, 1e30])]
    import warnings

    for name, L, k in cases:
        exact = _mp_lowest(L, k)
        chain = cs.Chain(L, k)
        b = cs.critical_force(chain, method="banded")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d = cs.critical_force(chain, method="dense")
        lines.append(f"| {name} | {exact:.15g} | {b:.15g} | {abs(b - exact) / exact:.1e} | {d:.6g} | "
                     f"{abs(d - exact) / exact:.1e} |")
    lines += ["", "### The paper's Table 3", "", "| mode | label | load (chainstiff) | paper |", "|---|---|---:|---:|"]
    paper = {"U": "0.9240", "ZU": "2.3057", "Z": "3.5199 (rounded eigenvalue; exact 3.5203)"}
    for i, m in enumerate(cs.buckling_modes(cs.Chain.uniform(4)).modes):
        lines.append(f"| {i + 1} | {m.label} | {m.load:.6f} | {paper.get(m.label, '')} |")
    return "\n".join(lines) + "\n"


def _mp_lowest(L, k) -> float:
    """Lowest eigenvalue of P y = lambda T y at 50 digits (independent of the library)."""
    import mpmath as mp

    with mp.workdps(50):
        n, m = len(L), len(L) - 1
        Lm = [mp.mpf(float(x)) for x in L]
        km = [mp.mpf(float(x)) for x in k]
        th = mp.zeros(n, m)
        for j in range(n):
            if j < m:
                th[j, j] = 1 / Lm[j]
            if j >= 1:
                th[j, j - 1] = -1 / Lm[j]
        q = th.copy()
        for i in range(1, n):
            for c in range(m):
                q[i, c] = th[i, c] - th[i - 1, c]
        P = q.T * mp.diag(km) * q
        T = th.T * mp.diag(Lm) * th
        Li = mp.inverse(mp.cholesky(T))
        S = Li * P * Li.T
        ev = sorted(mp.eigsy((S + S.T) / 2, eigvals_only=True))
        return float(ev[0])
