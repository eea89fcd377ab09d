"""The scripts in examples/ run and print what they promise."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def run(*args: str) -> str:
    res = subprocess.run([sys.executable, *args], capture_output=True, text=True, check=False, timeout=300)
    assert res.returncode == 0, res.stderr
    return res.stdout


def test_quickstart(tmp_path):
    pytest.importorskip("matplotlib")
    png = tmp_path / "z.png"
    out = run(str(EXAMPLES / "quickstart.py"), str(png))
    assert "critical force: 0.9240" in out
    assert "quasi-buckling at dx = 0.163" in out
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_design_sweep():
    out = run(str(EXAMPLES / "design_sweep.py"), "2000")
    assert out.startswith("2000 designs: critical force")
    assert "its first mode: U" in out


def test_optimal_stiffness(tmp_path):
    pytest.importorskip("scipy")
    pytest.importorskip("matplotlib")
    png = tmp_path / "opt.png"
    out = run(str(EXAMPLES / "optimal_stiffness.py"), "10", str(png))
    assert "10 links, critical force >= 1: optimal total stiffness 47.142857" in out
    assert "coalesced modes at the optimum: 2" in out
    assert png.read_bytes()[:4] == b"\x89PNG"
