//! Branch switching at a simple bifurcation point.
//!
//! At `u*` on a branch with direction `t`, `G_u` has a two-dimensional null space: `t` and the
//! null direction `phi = (v, -nu, 0)` of `M`. The other branch leaves along a combination with a
//! component `phi_2 = phi - <phi, t> t` (normalized); its halves are the solutions of
//! `G(u) = 0` on the hyperplanes `<phi_2, u - u* -+ eps phi_2> = 0` (`eps` half a step), which
//! the crossing branch meets at a distance of order `eps` and the first branch only at order
//! `sqrt(eps)` (checked).

use super::builder::{Builder, Switch};
use super::trace::{self, Rec};
use crate::error::Result;

impl Builder<'_> {
    pub(super) fn switch(&mut self, sw: Switch) -> Result<()> {
        let sys = &self.sys;
        let w = &sys.metric;
        let us = self.specs[sw.sp].u.clone();
        let mut phi = sw.null;
        let c = w.dot(&phi, &sw.dir);
        phi.add_scaled(-c, &sw.dir);
        let np = w.norm(&phi);
        if !(np.is_finite() && np > 1e-8) {
            return Ok(());
        }
        phi.scale(1.0 / np);
        for sg in [1.0, -1.0] {
            let mut eps = 0.5 * self.steps.h0;
            let mut got = None;
            for _ in 0..6 {
                let pred = us.axpy(sg * eps, &phi)?;
                if let Some((u, _, _)) = self.sys.correct(&pred, &phi, 12)? {
                    let r = self.sys.metric.dist(&u, &us);
                    if r >= 0.3 * eps && r <= 3.0 * eps {
                        got = Some(u);
                        break;
                    }
                }
                eps *= 0.5;
            }
            let Some(u1) = got else { continue };
            if self.covered(&u1)? {
                continue;
            }
            let sys = &self.sys;
            let ev = sys.eval(&u1)?;
            let m = sys.factor(&u1, &ev)?;
            let idx = sys.index(&m);
            let out = u1.sub(&us)?;
            let t = match sys.tangent(&m, Some(&out))? {
                Some(t) => t,
                None => continue,
            };
            let start = vec![
                Rec {
                    u: us.clone(),
                    index: idx,
                    stiffness: f64::NAN,
                },
                Rec {
                    u: u1,
                    index: idx,
                    stiffness: trace::stiffness_of(&t),
                },
            ];
            let tr = self.trace_from(start, t, Some(sw.sp))?;
            let id = self.add(tr, Some(sw.sp));
            self.born_stiffness(id, false);
        }
        Ok(())
    }
}
