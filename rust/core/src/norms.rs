//! The few norms the solvers scale their tolerances by, written once: `max |x_i|`
//! (the infinity norm), `max |x_i - y_i|` and the largest entry of a non-negative vector (a
//! chain's largest stiffness or length). NaN entries are skipped (`f64::max`), as the
//! callers' finiteness checks come first.

/// `max_i |x_i|`; `0` for an empty slice.
pub fn max_abs(x: &[f64]) -> f64 {
    x.iter().fold(0.0f64, |m, &v| m.max(v.abs()))
}

/// `max_i |x_i - y_i|` over the common length.
pub fn max_abs_diff(x: &[f64], y: &[f64]) -> f64 {
    x.iter()
        .zip(y)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()))
}

/// `max_i x_i` of a vector of non-negative entries (`0` for an empty slice).
pub fn max_entry(x: &[f64]) -> f64 {
    x.iter().fold(0.0f64, |m, &v| m.max(v))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn norms() {
        assert_eq!(max_abs(&[1.0, -3.0, 2.0]), 3.0);
        assert_eq!(max_abs(&[]), 0.0);
        assert_eq!(max_abs_diff(&[1.0, 2.0], &[1.5, -1.0]), 3.0);
        assert_eq!(max_entry(&[0.0, 2.5, 1.0]), 2.5);
    }
}
