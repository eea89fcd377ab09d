"""The documentation matches the code: every example of the pages runs as a doctest against the
installed package and its shown output is compared, the README's example runs and its outputs are
asserted, and every signature in the API reference is the function's real signature."""

from __future__ import annotations

import doctest
import inspect
import re
from pathlib import Path

import chainstiff as cs
import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"


def _blocks(text: str) -> list:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def _pycon(text: str) -> list:
    return re.findall(r"```pycon\n(.*?)```", text, flags=re.S)


# The pages whose examples are doctests: every ```pycon block of a page runs in one namespace, in
# order, and each shown output must match (ELLIPSIS, NORMALIZE_WHITESPACE), so a wrong number in
# the docs fails here.
DOCTEST_PAGES = {"guide.md": 18, "index.md": 1, "getting-started.md": 1, "api.md": 19, "dask.md": 3}
DOCTEST_FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def _run_page(page: str) -> doctest.TestResults:
    blocks = _pycon((DOCS / page).read_text())
    test = doctest.DocTestParser().get_doctest("\n".join(blocks), {}, page, str(DOCS / page), 0)
    runner = doctest.DocTestRunner(optionflags=DOCTEST_FLAGS)
    out: list = []
    try:
        runner.run(test, out=out.append, clear_globs=True)
    finally:
        import matplotlib.pyplot as plt

        plt.close("all")
    if runner.failures:
        pytest.fail(f"{page}: {runner.failures} of {runner.tries} examples failed\n" + "".join(out))
    return runner.summarize(verbose=False)


@pytest.mark.parametrize("page", sorted(DOCTEST_PAGES))
def test_page_examples_and_outputs(page, tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    if page == "dask.md":
        pytest.importorskip("dask.distributed")
    monkeypatch.chdir(tmp_path)
    text = (DOCS / page).read_text()
    assert len(_pycon(text)) >= DOCTEST_PAGES[page], f"{page} lost its examples"
    assert not re.search(r"```python\n>>>", text)
    results = _run_page(page)
    assert results.attempted >= DOCTEST_PAGES[page] and results.failed == 0


def test_no_untested_python_examples():
    """The pages' code is doctest (```pycon); ```python is left only for the API reference's
    signature blocks, which test_api_reference_signatures_match_the_functions checks."""
    for page in DOCTEST_PAGES:
        for block in _blocks((DOCS / page).read_text()):
            first = block.strip().splitlines()[0]
            signature = re.match(r"(cs|csp)\.[A-Za-z_.]+\(", first)
            assert page == "api.md" and signature, f"{page}: a python block that is not tested\n{block}"


def test_doctest_catches_a_wrong_output(tmp_path):
    """The runner compares outputs: a page with a wrong number fails."""
    bad = "```pycon\n>>> import chainstiff as cs\n>>> round(cs.critical_force(cs.Chain.uniform(4)), 5)\n0.92404\n```\n"
    test = doctest.DocTestParser().get_doctest("\n".join(_pycon(bad)), {}, "bad", "bad", 0)
    runner = doctest.DocTestRunner(optionflags=DOCTEST_FLAGS)
    runner.run(test, out=lambda s: None)
    assert runner.failures == 1 and runner.tries == 2


def test_readme_example_runs(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    blocks = _blocks((DOCS.parent / "README.md").read_text())
    assert blocks, "README.md has no python example"
    namespace: dict = {}
    for block in blocks:
        exec(compile(block, "README.md", "exec"), namespace)
    # the outputs the README shows in its comments, each compared with the computed value
    block = blocks[0]
    shown = {
        "# 0.9240... (paper Table 3)": f"{cs.critical_force(namespace['chain']):.4f}" == "0.9240",
        "# ('U', '+---')": (namespace["modes"].modes[0].label, namespace["modes"].modes[0].signs)
        == ("U", "+---"),
        "# (Event('quasi-buckling' at dx=..., ...),)":
            [e.kind for e in namespace["curve"].events] == ["quasi-buckling"],
    }
    for comment, ok in shown.items():
        assert comment in block, f"README.md no longer shows {comment!r}: update this test"
        assert ok, f"README.md shows {comment!r}, the code gives otherwise"
    assert namespace["forces"].shape == (1_000_000,)
    assert repr(namespace["curve"].events[0]).startswith("Event('quasi-buckling' at dx=")
    assert (tmp_path / "z-shape.png").stat().st_size > 5000


def _documented_signatures() -> list:
    text = (DOCS / "api.md").read_text()
    found = []
    for block in re.findall(r"```python\n(.*?)```", text, flags=re.S):
        first = block.strip().splitlines()[0]
        m = re.match(r"cs\.([a-z_]+)\((.*)\)\s*(->.*)?$", first)
        if m and "=" not in first.split("(")[0]:
            found.append((m.group(1), m.group(2)))
    return found


def _params(text: str) -> list:
    names = []
    for part in text.split(","):
        part = part.strip()
        if part and part not in ("*", "/"):
            names.append(part.split("=")[0].strip())
    return names


def test_api_reference_signatures_match_the_functions():
    documented = _documented_signatures()
    names = {name for name, _ in documented}
    for public in ["critical_force", "buckling_modes", "critical_forces", "equilibria",
                   "equilibrium_under_force", "force_deflection", "force_deflection_curves",
                   "tip_stiffness"]:
        assert public in names, f"docs/api.md has no signature for cs.{public}"
    for name, params in documented:
        fn = getattr(cs, name)
        real = [p for p in inspect.signature(fn).parameters]
        assert _params(params) == real, f"cs.{name}: docs say ({params}), code has {real}"
