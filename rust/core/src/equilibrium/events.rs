//! Events on force-deflection curves (DESIGN §4) and their detection rules.
//!
//! - `bifurcation`: a straight chain leaves the straight shape (recorded at the first point
//!   with `dx > 0`, `axial_load` = the critical force of the straight chain).
//! - `buckling` / `snap`: the followed branch stops being stable and the state moves to another
//!   stable branch. `buckling` when the branch goes on as an unstable equilibrium (an
//!   eigenvalue of `Z^T H Z` crosses zero at a bifurcation: the 3-link Z shape of the paper,
//!   which then turns into a U shape), `snap` when it ends at a fold in the deflection
//!   (snap-through). The label letters are not used: at a bifurcation the new branch starts
//!   with the old shape and changes letters only later.
//! - `quasi-buckling`: the branch stays stable but the tangent stiffness `d axial_load / d dx`
//!   falls by a factor `>= ratio` (default 5) within a window of `window * sum L` (default
//!   0.05); one event per collapse, at its steepest fall.

/// Kind of an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EventKind {
    Bifurcation,
    Buckling,
    Snap,
    QuasiBuckling,
}

impl EventKind {
    /// `"bifurcation"`, `"buckling"`, `"snap"`, `"quasi-buckling"`.
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::Bifurcation => "bifurcation",
            EventKind::Buckling => "buckling",
            EventKind::Snap => "snap",
            EventKind::QuasiBuckling => "quasi-buckling",
        }
    }
}

/// An event on a curve; `index` is the curve point at which it is recorded (the first point
/// after it).
#[derive(Debug, Clone, PartialEq)]
pub struct Event {
    pub kind: EventKind,
    pub index: usize,
    pub dx: f64,
    pub axial_load: f64,
    pub stiffness_before: f64,
    pub stiffness_after: f64,
    pub q_before: Vec<f64>,
    pub q_after: Vec<f64>,
    pub label_before: String,
    pub label_after: String,
}

/// The letters of a label without its side (`"ZU+" -> "ZU"`).
pub fn letters(label: &str) -> &str {
    label.trim_end_matches(['+', '-'])
}

/// Kind of a loss of stability by the topology of the followed branch: `buckling` when it goes
/// on past the critical point as an unstable equilibrium (a bifurcation: another branch takes
/// over, as in the 3-link Z case), `snap` when it ends there (a fold in the deflection:
/// snap-through).
pub fn jump_kind(branch_continues: bool) -> EventKind {
    if branch_continues {
        EventKind::Buckling
    } else {
        EventKind::Snap
    }
}

/// Quasi-buckling events of a curve: stable stretches (not crossing a point in `breaks`, the
/// indices of jump events) where the stiffness falls from `s_i > 0` to `<= s_i / ratio`
/// within `window` of dx. Consecutive flagged points form one collapse, recorded at the
/// steepest fall; before/after are taken half a window either side of it.
#[allow(clippy::too_many_arguments)]
pub(crate) fn quasi_buckling(
    dx: &[f64],
    stiff: &[f64],
    stable: &[bool],
    angles: &[Vec<f64>],
    labels: &[String],
    axial: &[f64],
    window: f64,
    ratio: f64,
    breaks: &[usize],
) -> Vec<Event> {
    let m = dx.len();
    let is_brk = |i: usize| breaks.contains(&i);
    let mut flag = vec![false; m];
    let mut flag_ok: Vec<bool> = (0..m).map(|i| stable[i] && stiff[i].is_finite()).collect();
    for &b in breaks {
        if b < m {
            flag_ok[b] = false;
        }
    }
    for i in 0..m {
        let si = stiff[i];
        if !(stable[i] && si.is_finite() && si > 0.0) {
            continue;
        }
        let mut j = i + 1;
        while j < m && dx[j] - dx[i] <= window + 1e-12 {
            if is_brk(j) || !(stable[j] && stiff[j].is_finite()) {
                break;
            }
            if stiff[j] <= si / ratio {
                for f in flag.iter_mut().take(j + 1).skip(i) {
                    *f = true;
                }
            }
            j += 1;
        }
    }
    let half = 0.5 * window + 1e-12;
    let mut events = Vec::new();
    let mut i = 0;
    while i < m {
        if !flag[i] {
            i += 1;
            continue;
        }
        let mut j = i;
        while j + 1 < m && flag[j + 1] && !is_brk(j + 1) {
            j += 1;
        }
        let s = if j > i {
            let mut best = f64::INFINITY;
            let mut bi = i;
            for t in i..j {
                let slope = (stiff[t + 1] - stiff[t]) / (dx[t + 1] - dx[t]);
                if slope < best {
                    best = slope;
                    bi = t;
                }
            }
            bi + 1
        } else {
            i
        };
        let (mut lo, mut hi) = (i, j);
        while lo > 0 && flag_ok[lo - 1] && dx[s] - dx[lo - 1] <= half {
            lo -= 1;
        }
        while lo < s && dx[s] - dx[lo] > half {
            lo += 1;
        }
        while hi + 1 < m && flag_ok[hi + 1] && dx[hi + 1] - dx[s] <= half {
            hi += 1;
        }
        while hi > s && dx[hi] - dx[s] > half {
            hi -= 1;
        }
        events.push(Event {
            kind: EventKind::QuasiBuckling,
            index: s,
            dx: dx[s],
            axial_load: axial[s],
            stiffness_before: stiff[lo],
            stiffness_after: stiff[hi],
            q_before: angles[lo].clone(),
            q_after: angles[hi].clone(),
            label_before: labels[lo].clone(),
            label_after: labels[hi].clone(),
        });
        i = j + 1;
    }
    events
}
