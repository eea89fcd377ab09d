"""A design sweep: the critical force of many random 6-link designs at once, and the design
that buckles last for a given total length.  Run: ``python examples/design_sweep.py [rows]``."""

from __future__ import annotations

import sys

import chainstiff as cs
import numpy as np

rows = int(sys.argv[1]) if len(sys.argv) > 1 else 100_000
rng = np.random.default_rng(0)
lengths = rng.dirichlet(np.ones(6), size=rows) * 1.2  # total length 1.2 m
stiffness = rng.uniform(5.0, 50.0, size=(rows, 6))  # N m / rad
stiffness[:, 0] = 0.0  # a passive base pin

forces = cs.critical_forces(lengths, stiffness, progress=rows >= 1_000_000)
best = int(np.argmax(forces))
print(f"{rows} designs: critical force {forces.min():.3g} .. {forces.max():.3g} N")
print(f"best design #{best}: lengths {np.round(lengths[best], 3)}, stiffness {np.round(stiffness[best], 1)}")
mode = cs.buckling_modes(cs.Chain(lengths[best], stiffness[best]), count=1).modes[0]
print(f"its first mode: {mode.label} {mode.signs}, load {mode.load:.4g} N")
