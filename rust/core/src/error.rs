//! Typed errors of the core. The Python binding maps each variant to an exception class.

use thiserror::Error;

/// Every failure the core can report. No numeric routine panics on user input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// An input is out of its domain. `name` is the argument (`"lengths"`), `index` the
    /// offending entry where there is one.
    #[error("{}", fmt_invalid(name, *index, reason))]
    InvalidInput {
        name: &'static str,
        index: Option<usize>,
        reason: String,
    },
    /// An iterative method ran through its iteration cap (`iterations`) before reaching its
    /// tolerance. `residual` is the last relative residual, NaN where the method has none to
    /// report (the message then leaves it out).
    #[error("{method} did not converge after {iterations} iterations{}: {hint}", fmt_residual(*residual))]
    NoConvergence {
        method: &'static str,
        iterations: usize,
        residual: f64,
        hint: String,
    },
    /// A factorisation or an iteration broke down before it could finish, whatever the
    /// iteration count: a singular or non-finite pivot, an overflow, a vector that vanished,
    /// a value below what the method can resolve, a search that found nothing. `what` says
    /// which step failed and why.
    #[error("{method}: {what}")]
    Breakdown { method: &'static str, what: String },
    /// The requested tip position is out of the chain's reach.
    #[error("the tip target ({x:.6}, {y:.6}) is out of reach: {reason}")]
    Unreachable { x: f64, y: f64, reason: String },
    /// A buffer whose size grows with the input could not be allocated: `what` for a chain
    /// of `n` links needs `bytes` bytes.
    #[error("{what} for a chain of {n} links needs {} which cannot be allocated", fmt_bytes(*bytes))]
    OutOfMemory {
        what: &'static str,
        n: usize,
        bytes: u128,
    },
    /// The computation was cancelled through its [`crate::cancel::Token`] (Ctrl-C).
    #[error("interrupted")]
    Interrupted,
}

fn fmt_bytes(bytes: u128) -> String {
    const UNITS: [&str; 5] = ["bytes", "kB", "MB", "GB", "TB"];
    let mut v = bytes as f64;
    let mut u = 0;
    while v >= 1000.0 && u + 1 < UNITS.len() {
        v /= 1000.0;
        u += 1;
    }
    if u == 0 {
        format!("{bytes} bytes")
    } else {
        format!("{v:.3} {} ({bytes} bytes)", UNITS[u])
    }
}

fn fmt_residual(residual: f64) -> String {
    if residual.is_finite() {
        format!(" (residual {residual:.3e})")
    } else {
        String::new()
    }
}

fn fmt_invalid(name: &str, index: Option<usize>, reason: &str) -> String {
    match index {
        Some(i) => format!("{name}[{i}] {reason}"),
        None => format!("{name} {reason}"),
    }
}

impl Error {
    /// Shorthand for [`Error::Breakdown`].
    pub fn breakdown(method: &'static str, what: impl Into<String>) -> Self {
        Error::Breakdown {
            method,
            what: what.into(),
        }
    }

    /// Shorthand for [`Error::InvalidInput`].
    pub fn invalid(name: &'static str, index: Option<usize>, reason: impl Into<String>) -> Self {
        Error::InvalidInput {
            name,
            index,
            reason: reason.into(),
        }
    }
}

/// Result alias of the core.
pub type Result<T> = std::result::Result<T, Error>;
