//! Shape descriptors of modes and equilibria: sign pattern, half-waves and the paper's
//! U / Z / ZU labels (docs/theory.md §2). The NumPy reference implements the same rules.

use crate::norms::max_abs;

/// Relative threshold below which an entry counts as zero.
const ZERO_REL: f64 = 1e-8;
/// A tip closer to the base than this times `sum L` has no chord direction: the lateral
/// displacements are measured from the x axis.
const TIP_AT_BASE: f64 = 1e-12;
/// A shape whose nodes all lie within this times `sum L` of the chord is `"straight"`.
const STRAIGHT_REL: f64 = 1e-9;

/// Sign pattern of the joint angles, one of `+`, `-`, `0` per joint.
pub fn signs(q: &[f64]) -> String {
    let m = max_abs(q);
    q.iter()
        .map(|&v| {
            if m == 0.0 || v.abs() <= ZERO_REL * m {
                '0'
            } else if v > 0.0 {
                '+'
            } else {
                '-'
            }
        })
        .collect()
}

/// `1 +` the number of sign changes of the node lateral displacements `d`, ignoring
/// entries of magnitude `<= 1e-8 max|d|`.
pub fn half_waves(d: &[f64]) -> usize {
    let m = max_abs(d);
    let mut changes = 0;
    let mut last = 0.0f64;
    for &v in d {
        if m == 0.0 || v.abs() <= ZERO_REL * m {
            continue;
        }
        if last != 0.0 && v.signum() != last {
            changes += 1;
        }
        last = v.signum();
    }
    1 + changes
}

/// The paper's label: `U` for one half-wave, `Z` when the joint signs strictly alternate,
/// `ZU` otherwise.
pub fn label(half_waves: usize, signs: &str) -> &'static str {
    if half_waves == 1 {
        return "U";
    }
    let b = signs.as_bytes();
    let alternating = !b.contains(&b'0') && b.windows(2).all(|w| w[0] != w[1]);
    if alternating {
        "Z"
    } else {
        "ZU"
    }
}

/// Node lateral displacements of a buckling mode, `y_j = sum_{s<=j} L_s theta_s`
/// for `j = 1..n-1` (linearised kinematics). `q` has one angle per link; the result has one
/// entry per inner node present in both (empty for fewer than two links).
pub fn mode_lateral(lengths: &[f64], q: &[f64]) -> Vec<f64> {
    let inner = lengths.len().min(q.len()).saturating_sub(1);
    let (mut theta, mut y) = (0.0, 0.0);
    lengths
        .iter()
        .zip(q)
        .take(inner)
        .map(|(&l, &qj)| {
            theta += qj;
            y += l * theta;
            y
        })
        .collect()
}

/// `(half_waves(&mode_lateral(lengths, q)), signs(q))` without the intermediate vector: the
/// same lateral displacements, thresholds and counts, in two passes.
pub fn mode_descriptors(lengths: &[f64], q: &[f64]) -> (usize, String) {
    let inner = lengths.len().min(q.len()).saturating_sub(1);
    let (mut theta, mut y, mut dmax, mut qmax) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (j, (&l, &qj)) in lengths.iter().zip(q).enumerate() {
        qmax = qmax.max(qj.abs());
        if j < inner {
            theta += qj;
            y += l * theta;
            dmax = dmax.max(y.abs());
        }
    }
    for &qj in &q[lengths.len().min(q.len())..] {
        qmax = qmax.max(qj.abs());
    }
    // branch-free: the sign classes of high modes are irregular, and a mispredicted branch
    // per entry would cost more than the arithmetic
    let qthr = ZERO_REL * qmax;
    let signs: Vec<u8> = q
        .iter()
        .map(|&qj| {
            let nonzero = !((qmax == 0.0) | (qj.abs() <= qthr));
            let sign = if qj < 0.0 { b'-' } else { b'+' };
            if nonzero {
                sign
            } else {
                b'0'
            }
        })
        .collect();
    let dthr = ZERO_REL * dmax;
    let (mut theta, mut y) = (0.0f64, 0.0f64);
    let (mut changes, mut last) = (0usize, 0i8);
    for (&l, &qj) in lengths.iter().zip(q).take(inner) {
        theta += qj;
        y += l * theta;
        let counted = !((dmax == 0.0) | (y.abs() <= dthr));
        let sg = (y > 0.0) as i8 - (y < 0.0) as i8;
        changes += (counted & (last != 0) & (sg != last)) as usize;
        last = if counted { sg } else { last };
    }
    // ASCII by construction
    let signs = String::from_utf8(signs).unwrap_or_default();
    (1 + changes, signs)
}

/// Signed distances of the inner nodes `1..n-1` of a configuration from its chord (the
/// line from the base to the tip), positive to the left of the chord. Empty for fewer than
/// two links (or angles).
pub fn chord_lateral(lengths: &[f64], q: &[f64]) -> Vec<f64> {
    let (mut theta, mut x, mut y) = (0.0f64, 0.0f64, 0.0f64);
    let pts: Vec<(f64, f64)> = lengths
        .iter()
        .zip(q)
        .map(|(&l, &qj)| {
            theta += qj;
            x += l * theta.cos();
            y += l * theta.sin();
            (x, y)
        })
        .collect();
    let Some((&(tx, ty), inner)) = pts.split_last() else {
        return Vec::new();
    };
    let r = tx.hypot(ty);
    let (ux, uy) = if r > TIP_AT_BASE * lengths.iter().sum::<f64>() {
        (tx / r, ty / r)
    } else {
        (1.0, 0.0)
    };
    inner.iter().map(|&(px, py)| ux * py - uy * px).collect()
}

/// The label of the straight shape, which the followers also test for (one spelling).
pub const STRAIGHT: &str = "straight";

/// Label of an equilibrium shape: [`STRAIGHT`], or `U`/`Z`/`ZU` with the side of the first
/// significant node (`"U+"`, `"Z-"`).
pub fn equilibrium_label(lengths: &[f64], q: &[f64]) -> String {
    let d = chord_lateral(lengths, q);
    let m = max_abs(&d);
    let total: f64 = lengths.iter().sum();
    if m <= STRAIGHT_REL * total {
        return STRAIGHT.to_string();
    }
    let side = d
        .iter()
        .find(|v| v.abs() > ZERO_REL * m)
        .map(|&v| if v > 0.0 { '+' } else { '-' })
        .unwrap_or('+');
    format!("{}{}", label(half_waves(&d), &signs(q)), side)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descriptors_equal_the_separate_rules() {
        let l = [1.0, 0.5, 2.0, 0.7, 1.3, 0.9];
        for q in [
            vec![0.3, -0.2, 0.9, 0.1, -0.4, 0.2],
            vec![0.0, 1.0, -1.0, 1.0, -1.0, 0.5],
            vec![1.0, -1.0, 0.0, 0.0, 0.0, 0.0],
            vec![0.0; 6],
            vec![1e-12, 1.0, -2.0, 1.0, 1e-10, -1.0],
        ] {
            let want = (half_waves(&mode_lateral(&l, &q)), signs(&q));
            assert_eq!(mode_descriptors(&l, &q), want, "{q:?}");
        }
    }

    #[test]
    fn paper_table3_shapes() {
        let l = [1.0; 4];
        let u = [0.5185, -0.0902, -0.6156, -0.5721];
        assert_eq!(signs(&u), "+---");
        assert_eq!(half_waves(&mode_lateral(&l, &u)), 1);
        assert_eq!(label(1, "+---"), "U");
        let zu = [0.3863, -0.6009, -0.2026, 0.6628];
        assert_eq!(half_waves(&mode_lateral(&l, &zu)), 2);
        assert_eq!(label(2, &signs(&zu)), "ZU");
        let z = [0.2062, -0.5713, 0.6623, -0.4356];
        assert_eq!(half_waves(&mode_lateral(&l, &z)), 3);
        assert_eq!(label(3, &signs(&z)), "Z");
    }

    #[test]
    fn degenerate_sizes_give_empty_descriptors() {
        assert!(mode_lateral(&[], &[]).is_empty());
        assert!(mode_lateral(&[1.0], &[0.3]).is_empty());
        assert_eq!(mode_lateral(&[1.0, 2.0], &[0.5]), Vec::<f64>::new());
        assert_eq!(
            mode_lateral(&[1.0, 2.0, 1.0], &[0.5, -1.0, 0.5]),
            vec![0.5, -0.5]
        );
        assert!(chord_lateral(&[], &[]).is_empty());
        assert!(chord_lateral(&[1.0], &[0.2]).is_empty());
        assert_eq!(equilibrium_label(&[], &[]), "straight");
        assert_eq!(half_waves(&[]), 1);
        assert_eq!(signs(&[]), "");
    }

    #[test]
    fn equilibrium_labels_with_side() {
        let l = [1.0; 3];
        assert_eq!(equilibrium_label(&l, &[0.0; 3]), "straight");
        assert_eq!(equilibrium_label(&l, &[0.3, -0.3, -0.3]), "U+");
        assert_eq!(equilibrium_label(&l, &[-0.3, 0.9, -0.9]), "Z-");
    }
}
