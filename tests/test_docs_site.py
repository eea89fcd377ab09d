"""The documentation site builds in strict mode (every warning an error: a broken link, a
docstring numpydoc cannot parse, a missing API object), and its generated pages carry the
program's own output."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_site_builds_strict_with_generated_pages(tmp_path):
    site = tmp_path / "site"
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1", MPLBACKEND="Agg")
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"), "-d", str(site)],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    pages = ["index.html", "theory/index.html", "performance/index.html", "accuracy/index.html",
             "reference/index.html", "cli/index.html", "gallery/index.html"]
    for page in pages:
        assert (site / page).is_file(), page
    assert not (site / "hooks").exists(), "the build hooks are not published"
    cli = (site / "cli" / "index.html").read_text()
    for sub in ["critical", "modes", "curve", "sweep", "demo"]:
        assert f"chainstiff {sub}" in cli
    assert "usage: chainstiff critical" in cli
    reference = (site / "reference" / "index.html").read_text()
    for name in ["critical_force", "buckling_modes", "force_deflection", "Chain", "Curves"]:
        assert f'id="chainstiff.{name}"' in reference, name
    gallery = sorted((site / "gallery").glob("*.png"))
    assert len(gallery) >= 10 and all(p.stat().st_size > 5000 for p in gallery)
    accuracy = (site / "accuracy" / "index.html").read_text()
    assert "1.23240811781" in accuracy  # the 50-digit load of L = (1, 1e-8, 1, 1), printed by the build
    assert (site / "performance-critical-force.png").stat().st_size > 5000
