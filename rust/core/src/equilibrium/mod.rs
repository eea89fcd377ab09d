//! Equilibria, curves and events (DESIGN §3-4). Filled in by the equilibria work.
