"""`chainstiff demo` reproduces the paper: exit 0 only when every printed number matches."""

from __future__ import annotations

import subprocess
import sys

import pytest


def test_demo_reproduces_the_paper_and_writes_figures(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "demo"
    res = subprocess.run(
        [sys.executable, "-m", "chainstiff", "demo", "--out", str(out)],
        capture_output=True, text=True, check=False, timeout=600,
    )
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert "DIFFERS" not in res.stdout
    assert "all numbers match the paper" in res.stdout
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert len(pngs) >= 10, pngs
    for p in out.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert p.stat().st_size > 5000
