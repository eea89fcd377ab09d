//! Straight-chain buckling (DESIGN §2). Filled in by the buckling work.
