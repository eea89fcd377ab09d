"""examples/tour.ipynb runs from top to bottom in a fresh kernel, and the numbers it shows are
right: checked against the NumPy reference and closed forms, not against itself."""

from __future__ import annotations

import re
from pathlib import Path

import chainstiff as cs
import numpy as np
import pytest

NOTEBOOK = Path(__file__).resolve().parent.parent / "examples" / "tour.ipynb"


def _text(cell) -> str:
    out = []
    for o in cell.get("outputs", []):
        if o.get("output_type") == "stream":
            out.append(o["text"])
        elif "data" in o and "text/plain" in o["data"]:
            out.append(o["data"]["text/plain"])
    return "".join(out)


def test_tour_notebook_executes_and_shows_right_numbers(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    from nbclient import NotebookClient

    nb = nbformat.read(NOTEBOOK, as_version=4)
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    code = [c for c in nb.cells if c.cell_type == "code"]
    errors = [c.source for c in code if any(o.get("output_type") == "error" for o in c.get("outputs", []))]
    assert not errors, errors

    shown = float(_text(code[1]).splitlines()[0])
    assert shown == pytest.approx(cs.reference.critical_force(([1.0] * 4, [1.0] * 4)), rel=1e-12)
    assert "('U', '+---'" in _text(code[2])

    euler = re.findall(r"n\^2 \(pi\^2 - F_c\) = ([0-9.]+)", _text(code[5]))
    assert len(euler) == 4
    assert float(euler[-1]) == pytest.approx(np.pi**4 / 12, rel=1e-3)  # the 1/n^2 law

    assert _text(code[-1]).strip() == "True"  # the scaling law on 1000 designs
    figures = [o for c in code for o in c.get("outputs", []) if "image/png" in o.get("data", {})]
    assert len(figures) >= 2
