//! The fallback of [`ContactSolver`]: Lemke on the Stewart–Trinkle LCP.

use super::error::StepError;
use super::solver::*;

impl ContactSolver {
    /// Lemke on the Stewart–Trinkle LCP; sets `lam` and the guess.
    pub(super) fn lemke(&mut self, active: &[bool], c: &[f64]) -> Result<(), StepError> {
        self.lemke_calls += 1;
        let (m, nf) = (self.m, self.nf);
        let l = m + 3 * nf;
        let (b1, b2, sg) = (m, m + nf, m + 2 * nf);
        self.lcp_m.fill(0.0);
        for a in 0..m {
            if !active[a] {
                self.lcp_m[(a, a)] = 1.0;
                self.lcp_q[a] = 1.0;
                continue;
            }
            self.lcp_q[a] = self.v0[a];
            for bb in 0..m {
                if active[bb] {
                    self.lcp_m[(a, bb)] = self.gat(a, bb);
                }
            }
            for i in 0..nf {
                let v = self.gat(a, m + i);
                self.lcp_m[(a, b1 + i)] = v;
                self.lcp_m[(a, b2 + i)] = -v;
            }
        }
        for i in 0..nf {
            let ti = m + i;
            for bb in 0..m {
                if active[bb] {
                    let v = self.gat(ti, bb);
                    self.lcp_m[(b1 + i, bb)] = v;
                    self.lcp_m[(b2 + i, bb)] = -v;
                }
            }
            for i2 in 0..nf {
                let v = self.gat(ti, m + i2);
                self.lcp_m[(b1 + i, b1 + i2)] = v;
                self.lcp_m[(b1 + i, b2 + i2)] = -v;
                self.lcp_m[(b2 + i, b1 + i2)] = -v;
                self.lcp_m[(b2 + i, b2 + i2)] = v;
            }
            self.lcp_m[(b1 + i, sg + i)] = 1.0;
            self.lcp_m[(b2 + i, sg + i)] = 1.0;
            self.lcp_m[(sg + i, b1 + i)] = -1.0;
            self.lcp_m[(sg + i, b2 + i)] = -1.0;
            self.lcp_q[b1 + i] = self.v0[ti];
            self.lcp_q[b2 + i] = -self.v0[ti];
            self.lcp_q[sg + i] = c[i];
        }
        debug_assert_eq!(self.lcp_m.nrows(), l);
        self.lcp
            .solve(&self.lcp_m, &self.lcp_q, &mut self.lcp_z, &mut self.lcp_w)
            .map_err(|e| StepError::Contact(e.to_string()))?;
        for a in 0..m {
            let p = if active[a] { self.lcp_z[a].max(0.0) } else { 0.0 };
            self.lam[a] = p;
            self.guess[a] = if p > 0.0 { CLOSED } else { OPEN };
        }
        for i in 0..nf {
            let ci = c[i];
            let pt = (self.lcp_z[b1 + i] - self.lcp_z[b2 + i]).clamp(-ci, ci);
            self.lam[m + i] = pt;
            self.guess[m + i] = if ci == 0.0 {
                FREE
            } else if pt >= ci * (1.0 - 1e-9) {
                SLIDE_NEG
            } else if pt <= -ci * (1.0 - 1e-9) {
                SLIDE_POS
            } else {
                STICK
            };
        }
        Ok(())
    }
}
