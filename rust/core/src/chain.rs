//! The planar serial chain: link lengths, joint stiffnesses and the unloaded shape (docs/theory.md §1).

use crate::alloc::{out_of_memory, try_filled, try_with_capacity};
use crate::error::{Error, Result};

/// A validated planar chain of `n >= 2` rigid links joined by elastic revolute joints.
///
/// Joint `i` (0-based here) has a torsional spring of stiffness `stiffness[i] >= 0`
/// (force x length / radian); `0` is a passive joint. `lengths[i] > 0` (length units).
/// `initial_angles` are the relative joint angles of the unloaded shape `q0` (radians).
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    lengths: Vec<f64>,
    stiffness: Vec<f64>,
    initial_angles: Vec<f64>,
}

/// Smallest and largest magnitude accepted for a length or a non-zero stiffness. Within
/// `[1e-100, 1e100]` every product the solvers form stays a normal float; a chain outside it
/// should be given in other units.
pub const MAGNITUDE_RANGE: (f64, f64) = (1e-100, 1e100);

fn out_of_range(v: f64) -> bool {
    v < MAGNITUDE_RANGE.0 || v > MAGNITUDE_RANGE.1
}

/// Whether every length is in [`MAGNITUDE_RANGE`] and every stiffness is `0` or in it (NaN
/// and infinities fail the comparisons), and at least one stiffness is not zero: branch-free
/// over blocks of eight entries, so that the compiler vectorises it. [`validate`] words the
/// error of what this rejects.
#[inline]
pub fn entries_ok(lengths: &[f64], stiffness: &[f64]) -> bool {
    const B: usize = 8;
    let (lo, hi) = MAGNITUDE_RANGE;
    let mut good = [true; B];
    let mut active = [false; B];
    let len_ok = |x: f64| (x >= lo) & (x <= hi);
    let (lc, kc) = (lengths.chunks_exact(B), stiffness.chunks_exact(B));
    let (lr, kr) = (lc.remainder(), kc.remainder());
    for (l, k) in lc.zip(kc) {
        for j in 0..B {
            let y = k[j];
            good[j] &= len_ok(l[j]) & ((y == 0.0) | len_ok(y));
            active[j] |= y != 0.0;
        }
    }
    let mut ok = good.iter().all(|&g| g) && lr.len() == kr.len();
    let mut any = active.iter().any(|&a| a);
    for (&x, &y) in lr.iter().zip(kr) {
        ok &= len_ok(x) & ((y == 0.0) | len_ok(y));
        any |= y != 0.0;
    }
    ok & any
}

/// Checks lengths and stiffnesses of a chain without building it (used by batch paths
/// that must not allocate per row).
pub fn validate(lengths: &[f64], stiffness: &[f64]) -> Result<()> {
    let n = lengths.len();
    if n >= 2 && stiffness.len() == n && entries_ok(lengths, stiffness) {
        return Ok(());
    }
    if n < 2 {
        return Err(Error::invalid(
            "lengths",
            None,
            format!("must have at least 2 links, got {n}"),
        ));
    }
    if stiffness.len() != n {
        return Err(Error::invalid(
            "stiffness",
            None,
            format!(
                "must have the same size as lengths ({n}), got {}",
                stiffness.len()
            ),
        ));
    }
    for (i, &l) in lengths.iter().enumerate() {
        if !l.is_finite() {
            return Err(Error::invalid(
                "lengths",
                Some(i),
                format!("must be finite, got {l}"),
            ));
        }
        if l <= 0.0 {
            return Err(Error::invalid(
                "lengths",
                Some(i),
                format!("must be > 0, got {l}"),
            ));
        }
        if out_of_range(l) {
            return Err(Error::invalid(
                "lengths",
                Some(i),
                format!("must be between 1e-100 and 1e100 (change units), got {l:e}"),
            ));
        }
    }
    let mut active = 0usize;
    for (i, &k) in stiffness.iter().enumerate() {
        if !k.is_finite() {
            return Err(Error::invalid(
                "stiffness",
                Some(i),
                format!("must be finite, got {k}"),
            ));
        }
        if k < 0.0 {
            return Err(Error::invalid(
                "stiffness",
                Some(i),
                format!("must be >= 0, got {k}"),
            ));
        }
        if k > 0.0 {
            if out_of_range(k) {
                return Err(Error::invalid(
                    "stiffness",
                    Some(i),
                    format!("must be 0 or between 1e-100 and 1e100 (change units), got {k:e}"),
                ));
            }
            active += 1;
        }
    }
    if active == 0 {
        return Err(Error::invalid(
            "stiffness",
            None,
            "has every joint passive (all zero): the chain has no elastic joint",
        ));
    }
    Ok(())
}

/// `n` zeros, from zeroed memory (the pages of a large array are mapped on first use, not
/// written here), or [`Error::OutOfMemory`].
fn try_zeros(what: &'static str, n: usize) -> Result<Vec<f64>> {
    use std::alloc::{alloc_zeroed, Layout};
    if n == 0 {
        return Ok(Vec::new());
    }
    let layout = Layout::array::<f64>(n).map_err(|_| out_of_memory::<f64>(what, n, n))?;
    // SAFETY: `layout` has a non-zero size; the pointer, when not null, is an allocation of
    // the global allocator with the layout of `n` f64 (all bits zero: the value 0.0), which
    // is what `Vec::from_raw_parts` requires for length and capacity `n`.
    unsafe {
        let p = alloc_zeroed(layout) as *mut f64;
        if p.is_null() {
            return Err(out_of_memory::<f64>(what, n, n));
        }
        Ok(Vec::from_raw_parts(p, n, n))
    }
}

impl Chain {
    /// Builds and validates a chain. `initial_angles = None` is the straight chain.
    pub fn new(
        lengths: Vec<f64>,
        stiffness: Vec<f64>,
        initial_angles: Option<Vec<f64>>,
    ) -> Result<Self> {
        validate(&lengths, &stiffness)?;
        let n = lengths.len();
        let initial_angles = match initial_angles {
            None => try_zeros("the initial angles", n)?,
            Some(q0) => {
                if q0.len() != n {
                    return Err(Error::invalid(
                        "initial_angles",
                        None,
                        format!("must have the same size as lengths ({n}), got {}", q0.len()),
                    ));
                }
                if let Some(i) = q0.iter().position(|v| !v.is_finite()) {
                    return Err(Error::invalid(
                        "initial_angles",
                        Some(i),
                        format!("must be finite, got {}", q0[i]),
                    ));
                }
                q0
            }
        };
        Ok(Chain {
            lengths,
            stiffness,
            initial_angles,
        })
    }

    /// `n` equal links of `length` and equal joints of `stiffness`; `passive_base` makes
    /// joint 1 passive (`k_1 = 0`), as in the paper's 2- and 3-link examples.
    ///
    /// Errors: [`Error::InvalidInput`] for `n < 2` or a bad `length`/`stiffness`;
    /// [`Error::OutOfMemory`] (naming `n` and the bytes) when the three arrays of `n` values
    /// cannot be allocated (e.g. `n = 10^10` needs 240 GB), never an abort.
    pub fn uniform(n: usize, length: f64, stiffness: f64, passive_base: bool) -> Result<Self> {
        if n < 2 {
            return Err(Error::invalid("n", None, format!("must be >= 2, got {n}")));
        }
        if !(length.is_finite() && length > 0.0) {
            return Err(Error::invalid(
                "length",
                None,
                format!("must be finite and > 0, got {length}"),
            ));
        }
        if !(stiffness.is_finite() && stiffness > 0.0) {
            return Err(Error::invalid(
                "stiffness",
                None,
                format!("must be finite and > 0, got {stiffness}"),
            ));
        }
        // One reservation of the total first (then released): under Linux's default overcommit
        // heuristic a single request larger than RAM + swap fails at once, whereas three
        // requests that each fit would all succeed and the process be killed while filling.
        const WHAT: &str = "a uniform chain (lengths, stiffnesses, angles)";
        match n.checked_mul(3) {
            Some(total) => drop(try_with_capacity::<f64>(WHAT, n, total)?),
            None => {
                return Err(Error::OutOfMemory {
                    what: WHAT,
                    n,
                    bytes: 24 * n as u128,
                })
            }
        }
        let l = try_filled("the link lengths", n, n, length)?;
        let mut k = try_filled("the joint stiffnesses", n, n, stiffness)?;
        if passive_base {
            if let Some(k0) = k.first_mut() {
                *k0 = 0.0;
            }
        }
        let q0 = try_zeros("the initial angles", n)?;
        Chain::new(l, k, Some(q0))
    }

    /// Number of links (= number of joints).
    pub fn n(&self) -> usize {
        self.lengths.len()
    }
    /// Link lengths `L`.
    pub fn lengths(&self) -> &[f64] {
        &self.lengths
    }
    /// Joint stiffnesses `k`.
    pub fn stiffness(&self) -> &[f64] {
        &self.stiffness
    }
    /// Unloaded joint angles `q0`.
    pub fn initial_angles(&self) -> &[f64] {
        &self.initial_angles
    }
    /// Total length `sum L`.
    pub fn total_length(&self) -> f64 {
        self.lengths.iter().sum()
    }
    /// True when `q0` is the straight shape (all zero).
    pub fn is_straight(&self) -> bool {
        self.initial_angles.iter().all(|&q| q == 0.0)
    }
    /// Checks that `q` has one finite entry per joint.
    pub fn check_angles(&self, name: &'static str, q: &[f64]) -> Result<()> {
        if q.len() != self.n() {
            return Err(Error::invalid(
                name,
                None,
                format!(
                    "must have one angle per joint ({}), got {}",
                    self.n(),
                    q.len()
                ),
            ));
        }
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(
                name,
                Some(i),
                format!("must be finite, got {}", q[i]),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_input_with_name_and_index() {
        let e = Chain::new(vec![1.0, -1.0], vec![1.0, 1.0], None).unwrap_err();
        assert_eq!(e.to_string(), "lengths[1] must be > 0, got -1");
        let e = Chain::new(vec![1.0, f64::NAN], vec![1.0, 1.0], None).unwrap_err();
        assert!(e.to_string().starts_with("lengths[1] must be finite"));
        let e = Chain::new(vec![1.0, 1.0], vec![1.0, -2.0], None).unwrap_err();
        assert_eq!(e.to_string(), "stiffness[1] must be >= 0, got -2");
        let e = Chain::new(vec![1.0], vec![1.0], None).unwrap_err();
        assert!(e.to_string().contains("at least 2"));
        let e = Chain::new(vec![1.0, 1.0], vec![1.0], None).unwrap_err();
        assert!(e
            .to_string()
            .starts_with("stiffness must have the same size"));
        let e = Chain::new(vec![1.0, 1.0], vec![0.0, 0.0], None).unwrap_err();
        assert!(e.to_string().contains("every joint passive"));
        let e = Chain::new(vec![1.0, 5e-324], vec![1.0, 1.0], None).unwrap_err();
        assert!(e
            .to_string()
            .starts_with("lengths[1] must be between 1e-100 and 1e100"));
        let e = Chain::new(vec![1.0, 1.0], vec![0.0, 1e101], None).unwrap_err();
        assert!(e
            .to_string()
            .starts_with("stiffness[1] must be 0 or between"));
        let e = Chain::new(vec![1.0, 1.0], vec![1.0, 1.0], Some(vec![0.0])).unwrap_err();
        assert!(e
            .to_string()
            .starts_with("initial_angles must have the same size"));
        let e = Chain::new(
            vec![1.0, 1.0],
            vec![1.0, 1.0],
            Some(vec![0.0, f64::INFINITY]),
        )
        .unwrap_err();
        assert!(e
            .to_string()
            .starts_with("initial_angles[1] must be finite"));
    }

    #[test]
    fn uniform_passive_base() {
        let c = Chain::uniform(3, 2.0, 5.0, true).unwrap();
        assert_eq!(c.stiffness(), &[0.0, 5.0, 5.0]);
        assert_eq!(c.total_length(), 6.0);
        assert!(c.is_straight());
        assert!(Chain::uniform(1, 1.0, 1.0, false).is_err());
    }

    #[test]
    fn impossible_uniform_sizes_are_out_of_memory_errors() {
        // 2^62 values overflow a byte count; 2^58 values (2 EiB) exceed any address space.
        for n in [1usize << 62, 1 << 58, usize::MAX] {
            match Chain::uniform(n, 1.0, 1.0, false) {
                Err(Error::OutOfMemory { n: got, bytes, .. }) => {
                    assert_eq!(got, n);
                    assert_eq!(bytes, n as u128 * 24);
                }
                other => panic!("n = {n}: {other:?}"),
            }
        }
        let e = Chain::uniform(1 << 58, 1.0, 1.0, true)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("288230376151711744 links") && e.contains("6917529027641081856 bytes"),
            "{e}"
        );
    }
}
