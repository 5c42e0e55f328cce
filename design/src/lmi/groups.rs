//! The exact split of the LMI into uncoupled groups.
//!
//! Let the states, constraints and rows of Ḡ (original outputs) fall into
//! groups g such that A, B, C, D, Ḡ, J have no entry coupling two groups
//! (the connected components of their sparsity graph). With a
//! block-diagonal output basis, Φ − tΛ then splits exactly: phase 1's
//! t* = max_g t*_g and phase 2's optimum is max_g g*_g, so every group is
//! solved alone.
//!
//! *Proof.* (≥) For a feasible (P, S, L̄2, t), the principal sub-block of
//! Φ − tΛ on group g's rows and columns is Φ_g(P_gg, S_gg, L̄2,gg) − tΛ_g,
//! since (PA)_gg = Σ_h P_gh A_hg = P_gg A_gg for block-diagonal A, and so
//! for PB, SḠ, SJ, L̄2Ḡ, L̄2J and the constants. A principal sub-block of
//! a negative semidefinite matrix is negative semidefinite, and P ⪰ δI
//! gives P_gg ⪰ δI: t ≥ t*_g for every g (and g ≥ g*_g, the entries of
//! S_gg, L̄2,gg being entries of S, L̄2). (≤) The block-diagonal P, S, L̄2
//! assembled from the group optima make Φ − tΛ, after a permutation,
//! block diagonal with blocks Φ_g − tΛ_g: feasible for t = max_g t*_g
//! (g = max_g g*_g). ∎ δ and the phase-2 margin stay the undivided
//! problem's.

use super::scaled::{output_basis, ScaledSystem};
use crate::error::DesignError;
use nalgebra::DMatrix;

/// One group: states, constraints and rows of Ḡ (indices into the
/// scaled system) that couple only among themselves.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Group {
    pub(crate) states: Vec<usize>,
    pub(crate) constraints: Vec<usize>,
    pub(crate) rows: Vec<usize>,
}

impl Group {
    /// Order 2N_g + m_g of the group's LMI.
    pub(crate) fn lmi_order(&self) -> usize {
        2 * self.states.len() + self.constraints.len()
    }
}

fn find(p: &mut [usize], mut i: usize) -> usize {
    while p[i] != i {
        p[i] = p[p[i]];
        i = p[i];
    }
    i
}

fn union(p: &mut [usize], i: usize, j: usize) {
    let (a, b) = (find(p, i), find(p, j));
    if a != b {
        p[a.max(b)] = a.min(b);
    }
}

/// Connected components of the coupling graph of (A, B, C, D, Ḡ, J) in
/// the original outputs. Groups without states are dropped (their rows
/// get zero gains: they read no state).
pub(crate) fn groups(sys: &ScaledSystem) -> Vec<Group> {
    let (nx, m, q) = (sys.a.nrows(), sys.b.ncols(), sys.gbar_out.nrows());
    let mut parent: Vec<usize> = (0..nx + m + q).collect();
    for i in 0..nx {
        for j in 0..nx {
            if sys.a[(i, j)] != 0.0 {
                union(&mut parent, i, j);
            }
        }
        for c in 0..m {
            if sys.b[(i, c)] != 0.0 || sys.c[(c, i)] != 0.0 {
                union(&mut parent, i, nx + c);
            }
        }
    }
    for c in 0..m {
        for e in 0..m {
            if sys.d[(c, e)] != 0.0 {
                union(&mut parent, nx + c, nx + e);
            }
        }
    }
    for r in 0..q {
        for i in 0..nx {
            if sys.gbar_out[(r, i)] != 0.0 {
                union(&mut parent, nx + m + r, i);
            }
        }
        for c in 0..m {
            if sys.j_out[(r, c)] != 0.0 {
                union(&mut parent, nx + m + r, nx + c);
            }
        }
    }
    let mut index = vec![usize::MAX; nx + m + q];
    let mut out: Vec<Group> = Vec::new();
    for v in 0..nx + m + q {
        let root = find(&mut parent, v);
        if index[root] == usize::MAX {
            index[root] = out.len();
            out.push(Group { states: vec![], constraints: vec![], rows: vec![] });
        }
        let g = &mut out[index[root]];
        if v < nx {
            g.states.push(v);
        } else if v < nx + m {
            g.constraints.push(v - nx);
        } else {
            g.rows.push(v - nx - m);
        }
    }
    out.retain(|g| !g.states.is_empty());
    out
}

/// The sub-problem of one group, in its own orthonormal output basis.
pub(crate) struct Block {
    pub(crate) group: Group,
    pub(crate) a: DMatrix<f64>,
    pub(crate) b: DMatrix<f64>,
    pub(crate) c: DMatrix<f64>,
    pub(crate) d: DMatrix<f64>,
    /// basis · Ḡ_g (q_g × N_g), orthonormal rows.
    pub(crate) gbar: DMatrix<f64>,
    /// basis · J_g.
    pub(crate) j: DMatrix<f64>,
    pub(crate) basis: DMatrix<f64>,
}

fn sub(m: &DMatrix<f64>, rows: &[usize], cols: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(rows.len(), cols.len(), |i, j| m[(rows[i], cols[j])])
}

/// Group g's block with the orthonormal basis of its own Ḡ_g.
pub(crate) fn block(sys: &ScaledSystem, g: Group) -> Result<Block, DesignError> {
    let basis = output_basis(&sub(&sys.gbar_out, &g.rows, &g.states))?;
    Ok(block_in_basis(sys, g, basis))
}

fn block_in_basis(sys: &ScaledSystem, g: Group, basis: DMatrix<f64>) -> Block {
    let (s, c, r) = (&g.states, &g.constraints, &g.rows);
    Block {
        a: sub(&sys.a, s, s),
        b: sub(&sys.b, s, c),
        c: sub(&sys.c, c, s),
        d: sub(&sys.d, c, c),
        gbar: &basis * sub(&sys.gbar_out, r, s),
        j: &basis * sub(&sys.j_out, r, c),
        basis,
        group: g,
    }
}

/// The whole system as one block, in the block-diagonal basis of its
/// groups (rows outside every group keep the identity): the undivided
/// LMI that the split must reproduce.
pub(crate) fn whole(sys: &ScaledSystem, groups: &[Group]) -> Result<Block, DesignError> {
    let q = sys.gbar_out.nrows();
    let mut basis = DMatrix::identity(q, q);
    for g in groups {
        let bg = output_basis(&sub(&sys.gbar_out, &g.rows, &g.states))?;
        for (a, &i) in g.rows.iter().enumerate() {
            for (b, &j) in g.rows.iter().enumerate() {
                basis[(i, j)] = bg[(a, b)];
            }
        }
    }
    let all = Group { states: (0..sys.a.nrows()).collect(), constraints: (0..sys.b.ncols()).collect(), rows: (0..q).collect() };
    Ok(block_in_basis(sys, all, basis))
}

/// The whole system as one block in the global basis of Ḡ (one group:
/// exactly today's undivided problem).
pub(crate) fn single(sys: &ScaledSystem) -> Block {
    let all = Group { states: (0..sys.a.nrows()).collect(), constraints: (0..sys.b.ncols()).collect(), rows: (0..sys.gbar_out.nrows()).collect() };
    block_in_basis(sys, all, sys.basis.clone())
}
