"""Quick start: the critical force of a straight chain, a force-deflection curve of a bent one,
and a plot of it.  Run: ``python examples/quickstart.py [output.png]``."""

from __future__ import annotations

import sys

import chainstiff as cs
import numpy as np

# A straight 4-link chain with equal links and springs (the paper's section 4.2 example).
chain = cs.Chain.uniform(4)
modes = cs.buckling_modes(chain)
print(f"critical force: {modes.critical_force:.4f}")  # 0.9240
for m in modes.modes:
    print(f"  {m.label:<2} {m.signs}  load {m.load:.4f}  {'stable' if m.stable else 'unstable'}")

# The same chain bent into the paper's Z-shape (Table 1), pushed 1.2 link lengths.
z = cs.Chain([1] * 4, [1] * 4, initial_angles=[-0.2417, 0.6821, -0.7958, 0.5170])
curve = cs.force_deflection(z, np.linspace(0.0, 1.2, 241))
for e in curve.events:
    print(f"{e.kind} at dx = {e.dx:.3f}: stiffness {e.stiffness_before:.3g} -> {e.stiffness_after:.3g}")

if len(sys.argv) > 1:
    import chainstiff.plot as csp

    fig, ax = csp.curve(curve, label="Z-shape")
    fig.savefig(sys.argv[1], dpi=120)
    print(f"plot written to {sys.argv[1]}")
