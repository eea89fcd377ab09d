"""Minimum total stiffness of a chain of equal links for a required critical force, with its
certificate, compared with uniform stiffness; optionally plots the profile and its modes.

usage: python examples/optimal_stiffness.py [N] [plot.png]
"""

from __future__ import annotations

import sys

import chainstiff as cs
import numpy as np

n = int(sys.argv[1]) if len(sys.argv) > 1 else 10
d = cs.optimize_stiffness(np.ones(n), target_force=1.0)
uniform = n / cs.critical_force(cs.Chain.uniform(n))  # total stiffness of the uniform design
print(f"{n} links, critical force >= 1: optimal total stiffness {d.cost:.6f} "
      f"(certified within {d.duality_gap:.1e}), uniform {uniform:.6f}, saving {1 - d.cost / uniform:.1%}")
print(f"coalesced modes at the optimum: {len(d.active_modes)} "
      f"({', '.join(m.label for m in d.active_modes)}), {d.iterations} Newton steps")
print("stiffness profile:", np.array2string(d.stiffness, precision=3, max_line_width=100))
if len(sys.argv) > 2:
    from chainstiff import plot

    fig, _ = plot.optimal_design(d)
    fig.savefig(sys.argv[2], dpi=110)
    print(f"plot written to {sys.argv[2]}")
