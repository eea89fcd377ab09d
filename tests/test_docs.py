"""The documentation matches the code: every ``python`` block of the user guide runs against the
installed package, and every signature in the API reference is the function's real signature."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import chainstiff as cs
import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"


def _blocks(text: str) -> list:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_user_guide_examples_run(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    blocks = _blocks((DOCS / "guide.md").read_text())
    assert len(blocks) >= 10
    namespace: dict = {}
    for i, block in enumerate(blocks):
        try:
            exec(compile(block, f"guide.md block {i}", "exec"), namespace)
        except Exception as e:  # pragma: no cover - the message is the test's output
            pytest.fail(f"guide.md python block {i} failed: {type(e).__name__}: {e}\n{block}")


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
    assert namespace["forces"].shape == (1_000_000,)
    assert [e.kind for e in namespace["curve"].events] == ["quasi-buckling"]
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
