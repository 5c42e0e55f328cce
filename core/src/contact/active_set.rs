//! The primal–dual active-set method on the stored guess (the common,
//! allocation-free path of [`ContactSolver`]).

use super::dim::{Dim, Dyn, Fix};
use super::solver::*;

impl ContactSolver {
    /// Primal–dual active set from the stored guess; true if a guess
    /// passed every check (its λ is then in `lam`).
    #[inline(always)]
    pub(super) fn active_set(&mut self, active: &[bool], c: &[f64]) -> bool {
        if self.table_start.is_empty() {
            return false;
        }
        match self.nc {
            2 => self.active_set_in(Fix::<2>, active, c),
            3 => self.active_set_in(Fix::<3>, active, c),
            nc => self.active_set_in(Dyn(nc), active, c),
        }
    }

    #[inline(always)]
    fn active_set_in<C: Dim>(&mut self, dim: C, active: &[bool], c: &[f64]) -> bool {
        let nc = dim.get();
        let m = self.m;
        let g = &self.g[..nc * nc];
        let gid = &self.g_inv_diag[..nc];
        let v0 = &self.v0[..nc];
        let guess = &mut self.guess[..nc];
        let lam = &mut self.lam[..nc];
        let r = &mut self.resid[..nc];
        let rhs = &mut self.rhs[..nc];
        let eidx = &mut self.eidx[..nc];
        let c = &c[..nc - m];
        let active = &active[..m];
        for i in 0..nc - m {
            if c[i] == 0.0 {
                guess[m + i] = FREE;
            } else if guess[m + i] == FREE {
                guess[m + i] = STICK;
            }
        }
        for j in 0..m {
            if !active[j] {
                guess[j] = OPEN;
            }
        }
        let mut vmax = f64::MIN_POSITIVE;
        for &v in v0.iter() {
            if v.abs() > vmax {
                vmax = v.abs();
            }
        }
        let max_iter = 2 * nc + 4;
        for _ in 0..max_iter {
            // Equalities E: closed normals and sticking frictions; fixed λ elsewhere.
            let mut mask = 0usize;
            let mut k = 0usize;
            for cc in 0..nc {
                let gs = guess[cc];
                let in_e = if cc < m { gs == CLOSED } else { gs == STICK };
                lam[cc] = 0.0;
                if in_e {
                    mask |= 1 << cc;
                    eidx[k] = cc;
                    k += 1;
                } else if cc >= m {
                    if gs == SLIDE_POS {
                        lam[cc] = -c[cc - m];
                    } else if gs == SLIDE_NEG {
                        lam[cc] = c[cc - m];
                    }
                }
            }
            let mut start = self.table_start[mask];
            let mut probe = usize::MAX;
            if start == usize::MAX {
                // Dependent directions (e.g. a stop and a friction contact on
                // the same coordinate): a sticking friction cannot be an
                // equality together with the others. Solve without the last
                // one and let the resulting γ pick its sliding direction.
                let Some(a) = (0..k).rev().find(|&a| eidx[a] >= m) else { return false };
                probe = eidx[a];
                for b in a..k - 1 {
                    eidx[b] = eidx[b + 1];
                }
                k -= 1;
                mask &= !(1 << probe);
                start = self.table_start[mask];
                if start == usize::MAX {
                    return false;
                }
            }
            // r = v0 + G λ with the fixed part of λ.
            r.copy_from_slice(v0);
            for cc in 0..nc {
                let l = lam[cc];
                if l != 0.0 {
                    let col = &g[cc * nc..cc * nc + nc];
                    for a in 0..nc {
                        r[a] += col[a] * l;
                    }
                }
            }
            if k > 0 {
                // λ_E = −G_EE⁻¹ r_E, then r += G_{:,E} λ_E.
                for a in 0..k {
                    rhs[a] = -r[eidx[a]];
                }
                let inv = &self.inv[start..start + k * k];
                for a in 0..k {
                    let row = &inv[a * k..a * k + k];
                    let mut s = 0.0;
                    for b in 0..k {
                        s += row[b] * rhs[b];
                    }
                    lam[eidx[a]] = s;
                }
                for a in 0..k {
                    let e = eidx[a];
                    let l = lam[e];
                    let col = &g[e * nc..e * nc + nc];
                    for b in 0..nc {
                        r[b] += col[b] * l;
                    }
                }
            }
            let mut vs = vmax;
            for cc in 0..nc {
                let x = (g[cc * nc + cc] * lam[cc]).abs();
                if x > vs {
                    vs = x;
                }
            }
            let tol = TOL * vs;
            if probe != usize::MAX {
                if r[probe] > tol {
                    guess[probe] = SLIDE_POS;
                } else if r[probe] < -tol {
                    guess[probe] = SLIDE_NEG;
                } else {
                    return false;
                }
                continue;
            }
            let mut ok = true;
            for cc in 0..nc {
                let gs = guess[cc];
                if cc < m {
                    if !active[cc] {
                        continue;
                    }
                    if gs == CLOSED {
                        if lam[cc] < -tol * gid[cc] {
                            guess[cc] = OPEN;
                            ok = false;
                        } else if lam[cc] < 0.0 {
                            lam[cc] = 0.0; // round-off: keep P_N >= 0 exact
                        }
                    } else if r[cc] < -tol {
                        guess[cc] = CLOSED;
                        ok = false;
                    }
                } else {
                    let ci = c[cc - m];
                    match gs {
                        STICK => {
                            let l = lam[cc];
                            let slack = tol * gid[cc];
                            if l > ci + slack {
                                guess[cc] = SLIDE_NEG;
                                ok = false;
                            } else if l < -ci - slack {
                                guess[cc] = SLIDE_POS;
                                ok = false;
                            } else {
                                lam[cc] = l.clamp(-ci, ci); // round-off: |P_T| <= c exact
                            }
                        }
                        SLIDE_POS => {
                            if r[cc] < -tol {
                                guess[cc] = STICK;
                                ok = false;
                            }
                        }
                        SLIDE_NEG => {
                            if r[cc] > tol {
                                guess[cc] = STICK;
                                ok = false;
                            }
                        }
                        _ => {}
                    }
                }
            }
            if ok {
                return true;
            }
        }
        false
    }
}
