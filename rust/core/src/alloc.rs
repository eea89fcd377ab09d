//! Checked allocation for every buffer whose size a user controls.
//!
//! A chain of 10^5 links asks a dense solver for an `n x n` matrix of 80 GB; Rust's default
//! allocator aborts the process when such a request fails. Every user-reachable allocation
//! whose size grows with the input goes through these helpers instead, which compute the size
//! without overflow, reserve with `try_reserve_exact`, and report
//! [`Error::OutOfMemory`] (what was being allocated, for how many links, how many bytes).

use crate::error::{Error, Result};

/// Bytes of `count` values of `T`, or `None` on overflow.
pub fn bytes_of<T>(count: usize) -> Option<usize> {
    count.checked_mul(std::mem::size_of::<T>().max(1))
}

/// The [`Error::OutOfMemory`] for `count` values of `T` (`what` for `n` links).
pub fn out_of_memory<T>(what: &'static str, n: usize, count: usize) -> Error {
    let bytes = (count as u128) * (std::mem::size_of::<T>().max(1) as u128);
    Error::OutOfMemory { what, n, bytes }
}

/// An empty `Vec<T>` with room for `count` values, or [`Error::OutOfMemory`].
pub fn try_with_capacity<T>(what: &'static str, n: usize, count: usize) -> Result<Vec<T>> {
    if bytes_of::<T>(count).map_or(true, |b| b > isize::MAX as usize) {
        return Err(out_of_memory::<T>(what, n, count));
    }
    let mut v = Vec::new();
    v.try_reserve_exact(count)
        .map_err(|_| out_of_memory::<T>(what, n, count))?;
    Ok(v)
}

/// `vec![value; count]`, or [`Error::OutOfMemory`].
pub fn try_filled<T: Clone>(
    what: &'static str,
    n: usize,
    count: usize,
    value: T,
) -> Result<Vec<T>> {
    let mut v = try_with_capacity(what, n, count)?;
    v.resize(count, value);
    Ok(v)
}

/// `rows * cols` zeros for a dense matrix (column-major or row-major alike), or
/// [`Error::OutOfMemory`] when the product overflows or cannot be allocated.
pub fn try_zeros_2d(what: &'static str, n: usize, rows: usize, cols: usize) -> Result<Vec<f64>> {
    match rows.checked_mul(cols) {
        Some(count) => try_filled(what, n, count, 0.0),
        None => Err(Error::OutOfMemory {
            what,
            n,
            bytes: (rows as u128) * (cols as u128) * 8,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn impossible_sizes_are_errors_not_aborts() {
        let e = try_zeros_2d(
            "a dense pencil",
            100_000_000_000,
            100_000_000_000,
            100_000_000_000,
        )
        .unwrap_err();
        assert!(matches!(
            e,
            Error::OutOfMemory {
                n: 100_000_000_000,
                ..
            }
        ));
        assert!(e.to_string().contains("100000000000 links"), "{e}");
        let e = try_filled::<f64>("lengths", 1 << 60, 1 << 60, 1.0).unwrap_err();
        assert!(matches!(e, Error::OutOfMemory { .. }));
        assert_eq!(try_filled("x", 3, 3, 2.0).unwrap(), vec![2.0; 3]);
    }
}
