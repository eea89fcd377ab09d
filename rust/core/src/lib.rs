//! chainstiff-core: buckling, equilibria and force-deflection curves of planar serial chains
//! with elastic revolute joints (compliant manipulators) under compressive tip loading.
//!
//! Pure Rust, no Python. Conventions, equations and names are those of `docs/theory.md` and
//! of the paper by Zhao, Klimchik, Pashkevich and Chablat (*Non-linear stiffness behavior of
//! planar serial robotic manipulators*); equation numbers in doc comments are the paper's.

pub mod alloc;
pub mod buckling;
pub mod cancel;
pub mod chain;
pub mod equilibrium;
pub mod error;
pub mod kinematics;
pub mod norms;
pub mod options;
pub mod shape;

pub use chain::Chain;
pub use error::{Error, Result};
