//! The LCP solver against the Siconos LCP test set, against independent
//! brute-force enumeration (random P-matrix and degenerate problems), and
//! the fast paths against Lemke. Every solution is checked here from the
//! data (w recomputed, signs, complementarity), not taken from the solver;
//! every "no solution" is confirmed by an enumeration that is complete.

// `!(x >= t)` on purpose: NaN must fail these checks.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use impactobs_core::lcp::{parse_siconos_lcp, solve_lcp, LcpError, LcpMethod, LcpSolver};
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::PathBuf;

// Counts allocations per thread so `solve` can be shown to allocate nothing.
struct CountingAlloc;
thread_local! { static ALLOCS: Cell<usize> = const { Cell::new(0) }; }
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, s: usize) -> *mut u8 {
        let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
        System.realloc(p, l, s)
    }
}
#[global_allocator]
static GLOBAL: CountingAlloc = CountingAlloc;

fn allocations() -> usize {
    ALLOCS.with(|c| c.get())
}

fn lcp_dir() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference/siconos/lcp");
    if p.exists() {
        p
    } else {
        PathBuf::from("/work/shared/reference/siconos/lcp")
    }
}

fn load(name: &str) -> (DMatrix<f64>, DVector<f64>) {
    let path = lcp_dir().join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {}", path.display(), e));
    parse_siconos_lcp(&text).unwrap_or_else(|e| panic!("{}: {}", name, e))
}

fn all_files() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(lcp_dir())
        .expect("Siconos LCP directory")
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".dat"))
        .collect();
    v.sort();
    v
}

/// Independent check of a claimed solution: z >= 0, w = M z + q >= -tol,
/// |z_i w_i| <= tol·max(z), tol = 1e-8 relative to the problem scale.
fn check_solution(m: &DMatrix<f64>, q: &DVector<f64>, z: &DVector<f64>) -> Result<(), String> {
    let w = m * z + q;
    let scale = q.amax() + m.amax() * z.iter().map(|v| v.abs()).sum::<f64>();
    let tol = 1e-8 * scale.max(f64::MIN_POSITIVE);
    if let Some(i) = (0..z.len()).find(|&i| !(z[i] >= 0.0)) {
        return Err(format!("z[{}] = {:e} < 0", i, z[i]));
    }
    if let Some(i) = (0..w.len()).find(|&i| !(w[i] >= -tol)) {
        return Err(format!("w[{}] = {:e} < -{:e}", i, w[i], tol));
    }
    let zmax = z.amax();
    if let Some(i) = (0..w.len()).find(|&i| !((z[i] * w[i]).abs() <= tol * zmax.max(1e-300))) {
        return Err(format!("z[{}]·w[{}] = {:e} not complementary", i, i, z[i] * w[i]));
    }
    Ok(())
}

/// A complete search for a solution (small n). If the LCP is solvable it
/// has a vertex solution z: with β = supp z and ρ a set of |β| rows among
/// {i : w_i = 0}, M_ρβ is nonsingular and z_β = −M_ρβ⁻¹ q_ρ. So trying all
/// pairs (ρ, β) of equal size (C(2n, n) of them) finds a solution whenever
/// one exists. Uses nalgebra's LU, not the solver's code.
fn brute_force(m: &DMatrix<f64>, q: &DVector<f64>) -> Option<DVector<f64>> {
    let n = q.len();
    assert!(n <= 10, "brute force is for small problems");
    let subsets: Vec<Vec<usize>> = (0u32..(1 << n)).map(|s| (0..n).filter(|&i| s & (1 << i) != 0).collect()).collect();
    for beta in &subsets {
        for rho in subsets.iter().filter(|r| r.len() == beta.len()) {
            let k = beta.len();
            let a = DMatrix::from_fn(k, k, |i, j| m[(rho[i], beta[j])]);
            let b = DVector::from_fn(k, |i, _| -q[rho[i]]);
            let zb = if k == 0 {
                DVector::zeros(0)
            } else {
                let lu = a.clone().lu();
                let d = lu.determinant().abs();
                let scale = a.amax().powi(k as i32);
                if !(d > 1e-12 * scale) {
                    continue;
                }
                match lu.solve(&b) {
                    Some(x) => x,
                    None => continue,
                }
            };
            let mut z = DVector::zeros(n);
            for (j, &c) in beta.iter().enumerate() {
                z[c] = zb[j].max(0.0);
                if zb[j] < -1e-9 * zb.amax() {
                    z[c] = f64::NAN;
                }
            }
            if check_solution(m, q, &z).is_ok() {
                return Some(z);
            }
        }
    }
    None
}

#[test]
fn parser_reads_column_major_and_block_storage() {
    // Murty's matrix is upper triangular with 2s above the unit diagonal;
    // the file prints its transpose (one column per line).
    let (m, q) = load("lcp_exp_murty.dat");
    for i in 0..6 {
        for j in 0..6 {
            let expect = if i == j { 1.0 } else if j > i { 2.0 } else { 0.0 };
            assert_eq!(m[(i, j)], expect, "M[{},{}]", i, j);
        }
    }
    assert_eq!(q, DVector::from_element(6, -1.0));
    // Sparse-block files hold the same problems as their dense twins.
    for (dense, block) in [
        ("lcp_deudeu.dat", "lcp_deudeu_block.dat"),
        ("lcp_ortiz.dat", "lcp_ortiz_block.dat"),
        ("lcp_trivial.dat", "lcp_trivial_block.dat"),
    ] {
        let (md, qd) = load(dense);
        let (mb, qb) = load(block);
        assert_eq!(md, mb, "{} vs {}", dense, block);
        assert_eq!(qd, qb, "{} vs {}", dense, block);
    }
    // Ortiz's matrix is not symmetric, so a transposed read would differ.
    let (m, _) = load("lcp_ortiz.dat");
    assert_eq!((m[(1, 0)], m[(0, 1)]), (-1.0, 1.0));
}

#[test]
fn parser_rejects_malformed_input() {
    let cases = [
        ("", "end of file"),
        ("2\n0\n2\n2\n2 2\n1 0 0 1\n-1\n", "end of file"),
        ("2\n0\n2\n2\n2 2\n1 0 x 1\n-1 -1\n", "finite number"),
        ("2\n0\n3\n3\n3 3\n", "3x3"),
        ("2\n2\n2\n2\n", "storage type 2"),
        ("-1\n", "non-negative integer"),
        ("2\n0\n2\n2\n2 2\n1 0 0 nan\n-1 -1\n", "finite number"),
        ("2\n1\n2\n2\n1\n1\n1\n3\n3\n2\n1\n0 1\n0\n0\n1 2 3 4\n-1 -1\n", "increase strictly"),
        ("2\n1\n2\n2\n1\n1\n1\n2\n2\n2\n1\n0 1\n0\n5\n1 2 3 4\n-1 -1\n", "block number 5"),
    ];
    for (text, needle) in cases {
        match parse_siconos_lcp(text) {
            Ok(_) => panic!("accepted malformed input {:?}", text),
            Err(e) => assert!(e.contains(needle), "message {:?} for {:?} lacks {:?}", e, text, needle),
        }
    }
}

#[test]
fn siconos_test_set_solved_or_proven_unsolvable() {
    let files = all_files();
    assert_eq!(files.len(), 20, "the reference set has 20 problems: {:?}", files);
    let mut unsolvable = Vec::new();
    for name in &files {
        let (m, q) = load(name);
        let n = q.len();
        let mut solver = LcpSolver::new(n);
        let mut z = DVector::zeros(n);
        let mut w = DVector::zeros(n);
        match solver.solve(&m, &q, &mut z, &mut w) {
            Ok(info) => {
                check_solution(&m, &q, &z).unwrap_or_else(|e| panic!("{}: {} ({:?})", name, e, info));
                // The reported w is M z + q (up to clamping of rounding).
                let w_true = &m * &z + &q;
                assert!((&w - &w_true).amax() <= 1e-8 * (q.amax() + m.amax() * z.amax()), "{}: w", name);
                assert!(w.min() >= 0.0, "{}: reported w has a negative entry", name);
            }
            Err(LcpError::NoSolution { reason }) => {
                assert!(n <= 10, "{}: no solution claimed for n = {} without an independent proof ({})", name, n, reason);
                if let Some(z) = brute_force(&m, &q) {
                    panic!("{}: solver found none ({}) but {:?} solves it", name, reason, z);
                }
                unsolvable.push(name.clone());
            }
            Err(e) => panic!("{}: unexpected error {}", name, e),
        }
    }
    // Pang's isolated-solution example perturbed by q1 = -1e-4: its first
    // row reads w1 = -z2 - z3 - 1e-4 < 0, so it has no solution; every
    // other problem in the set is solvable.
    let (m, q) = load("lcp_Pang_isolated_sol_perturbed.dat");
    assert!(q[0] < 0.0 && m.row(0).iter().all(|&v| v <= 0.0));
    assert_eq!(unsolvable, vec!["lcp_Pang_isolated_sol_perturbed.dat".to_string()]);
}

#[test]
fn murty_example_needs_2_pow_n_pivots_and_is_solved() {
    // Murty (1988) ch. 6: with q_i = -(2^(n+1) - 2^(i+1)) Lemke's method
    // with covering vector e takes 2^n pivots; the file is the n = 6 case.
    let (m6, q6) = load("lcp_exp_murty2.dat");
    for n in 2..=10usize {
        let m = DMatrix::from_fn(n, n, |i, j| if i == j { 1.0 } else if j > i { 2.0 } else { 0.0 });
        let q = DVector::from_fn(n, |i, _| -((1u64 << (n + 1)) as f64 - (1u64 << (i + 1)) as f64));
        if n == 6 {
            assert_eq!((&m, &q), (&m6, &q6));
        }
        let mut z = DVector::zeros(n);
        let mut w = DVector::zeros(n);
        let info = LcpSolver::new(n).solve(&m, &q, &mut z, &mut w).unwrap();
        assert_eq!(info.method, LcpMethod::Lemke);
        assert_eq!(info.pivots, 1 << n, "n = {}", n);
        check_solution(&m, &q, &z).unwrap();
        // A P-matrix: the solution is unique, so enumeration must agree.
        if n <= 8 {
            let zb = brute_force(&m, &q).unwrap();
            assert!((&z - &zb).amax() <= 1e-9 * zb.amax().max(1.0));
        }
    }
}

fn random_matrix(rng: &mut StdRng, n: usize) -> DMatrix<f64> {
    DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0))
}

/// Random P-matrices of three kinds: SPD, positive definite nonsymmetric
/// (SPD + skew) and strictly diagonally dominant with positive diagonal.
fn random_p_matrix(rng: &mut StdRng, n: usize, kind: usize) -> DMatrix<f64> {
    let a = random_matrix(rng, n);
    let spd = &a * a.transpose() + DMatrix::identity(n, n) * rng.gen_range(1e-3..1.0);
    match kind % 3 {
        0 => spd,
        1 => {
            let b = random_matrix(rng, n) * 3.0;
            spd + (&b - b.transpose())
        }
        _ => {
            let mut m = random_matrix(rng, n);
            for i in 0..n {
                let off: f64 = (0..n).filter(|&j| j != i).map(|j| m[(i, j)].abs()).sum();
                m[(i, i)] = off + rng.gen_range(0.01..1.0);
            }
            m
        }
    }
}

#[test]
fn random_p_matrices_match_enumeration() {
    let mut rng = StdRng::seed_from_u64(20240611);
    let mut lemke_used = 0;
    for trial in 0..600 {
        let n = 2 + trial % 7;
        let scale = 10f64.powi(rng.gen_range(-4..5));
        let m = random_p_matrix(&mut rng, n, trial) * scale;
        let q = DVector::from_fn(n, |_, _| rng.gen_range(-1.0..1.0) * 10f64.powi(rng.gen_range(-3..3)));
        let mut solver = LcpSolver::new(n);
        let mut z = DVector::zeros(n);
        let mut w = DVector::zeros(n);
        let info = solver.solve(&m, &q, &mut z, &mut w).unwrap_or_else(|e| panic!("trial {}: {}", trial, e));
        if info.method == LcpMethod::Lemke {
            lemke_used += 1;
        }
        check_solution(&m, &q, &z).unwrap_or_else(|e| panic!("trial {}: {}", trial, e));
        let zb = brute_force(&m, &q).expect("P-matrix LCPs are solvable");
        let err = (&z - &zb).amax();
        assert!(err <= 1e-7 * zb.amax().max(q.amax() / m.amax()), "trial {}: |z - z_enum| = {:e}", trial, err);
    }
    assert!(lemke_used > 500, "Lemke ran on only {} of 600 problems", lemke_used);
}

#[test]
fn degenerate_problems_terminate_and_are_verified() {
    let mut rng = StdRng::seed_from_u64(7);
    let mut solved = 0;
    for trial in 0..400 {
        let n = 2 + trial % 6;
        // Integer data and repeated columns make ties in the ratio test
        // and singular principal submatrices common.
        let mut m = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-2..=3) as f64);
        if trial % 2 == 0 {
            let (a, b) = (rng.gen_range(0..n), rng.gen_range(0..n));
            let col = m.column(a).into_owned();
            m.set_column(b, &col);
        }
        if trial % 3 == 0 {
            // PSD with repeated columns: a solution exists iff feasible.
            let k = DMatrix::from_fn(n, 1 + n / 2, |_, _| rng.gen_range(-1..=1) as f64);
            m = &k * k.transpose();
        }
        let q = DVector::from_fn(n, |_, _| if rng.gen_bool(0.4) { 0.0 } else { rng.gen_range(-3..=2) as f64 });
        let mut solver = LcpSolver::new(n);
        let mut z = DVector::zeros(n);
        let mut w = DVector::zeros(n);
        match solver.solve(&m, &q, &mut z, &mut w) {
            Ok(_) => {
                check_solution(&m, &q, &z).unwrap_or_else(|e| panic!("trial {}: {}\nM = {}q = {}", trial, e, m, q));
                solved += 1;
            }
            Err(LcpError::NoSolution { .. }) => {
                if let Some(zb) = brute_force(&m, &q) {
                    panic!("trial {}: solvable (z = {}) but reported unsolvable\nM = {}q = {}", trial, zb, m, q);
                }
            }
            Err(e) => panic!("trial {}: {}", trial, e),
        }
    }
    assert!(solved > 200, "only {} of 400 degenerate problems solved", solved);
}

#[test]
fn lemke_alone_handles_degenerate_copositive_plus_problems() {
    // PSD (copositive-plus) and diagonally dominant P-matrices with small
    // integer data: ties in the ratio test are the rule. Lemke's method is
    // guaranteed to solve these (or prove infeasibility, for PSD) if it
    // does not cycle, so the enumeration fallback must never be needed.
    let mut rng = StdRng::seed_from_u64(11);
    let mut lemke = 0;
    for trial in 0..600 {
        let n = 2 + trial % 9;
        let m = if trial % 2 == 0 {
            let k = DMatrix::from_fn(n, 1 + trial % n, |_, _| rng.gen_range(-1..=1) as f64);
            let mut m = &k * k.transpose();
            if trial % 4 == 0 {
                // Skew part keeps it copositive-plus: z'Mz = z'(KKᵀ)z.
                let s = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1..=1) as f64);
                m += &s - s.transpose();
            }
            m
        } else {
            let mut m = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1..=1) as f64);
            for i in 0..n {
                m[(i, i)] = n as f64;
            }
            m
        };
        let q = DVector::from_fn(n, |_, _| rng.gen_range(-2..=1) as f64);
        let mut solver = LcpSolver::new(n);
        let (mut z, mut w) = (DVector::zeros(n), DVector::zeros(n));
        match solver.solve(&m, &q, &mut z, &mut w) {
            Ok(info) => {
                assert_ne!(info.method, LcpMethod::Enumeration, "trial {}: Lemke failed\nM = {}q = {}", trial, m, q);
                check_solution(&m, &q, &z).unwrap_or_else(|e| panic!("trial {}: {}", trial, e));
                lemke += (info.method == LcpMethod::Lemke) as usize;
            }
            Err(LcpError::NoSolution { reason }) => {
                assert!(trial % 2 == 0, "trial {}: P-matrix LCP reported unsolvable: {}", trial, reason);
                assert!(reason.contains("secondary ray") || reason.contains("decouples"), "trial {}: {}", trial, reason);
                if n <= 8 {
                    assert!(brute_force(&m, &q).is_none(), "trial {}: solvable but reported unsolvable", trial);
                }
            }
            Err(e) => panic!("trial {}: {}", trial, e),
        }
    }
    assert!(lemke > 300, "Lemke ran on only {} problems", lemke);
}

#[test]
fn fast_paths_agree_with_lemke() {
    let mut rng = StdRng::seed_from_u64(99);
    for trial in 0..300 {
        let n = 1 + trial % 6;
        let diag: Vec<f64> = (0..n).map(|_| if rng.gen_bool(0.1) { -rng.gen_range(0.0..1.0) } else { rng.gen_range(0.01..100.0) }).collect();
        let m = DMatrix::from_diagonal(&DVector::from_vec(diag));
        let q = DVector::from_fn(n, |_, _| rng.gen_range(-5.0..5.0));
        let (mut z1, mut w1, mut z2, mut w2) = (DVector::zeros(n), DVector::zeros(n), DVector::zeros(n), DVector::zeros(n));
        let mut fast = LcpSolver::new(n);
        let mut slow = LcpSolver::new(n);
        slow.set_fast_paths(false);
        let r1 = fast.solve(&m, &q, &mut z1, &mut w1);
        let r2 = slow.solve(&m, &q, &mut z2, &mut w2);
        match (r1, r2) {
            (Ok(a), Ok(b)) => {
                let expect = if q.min() >= 0.0 {
                    LcpMethod::Trivial
                } else if n == 1 {
                    LcpMethod::Scalar
                } else {
                    LcpMethod::Diagonal
                };
                assert_eq!(a.method, expect);
                assert!(matches!(b.method, LcpMethod::Lemke | LcpMethod::Trivial));
                check_solution(&m, &q, &z1).unwrap();
                assert!((&z1 - &z2).amax() <= 1e-12 * z1.amax().max(1.0), "trial {}", trial);
                assert!((&w1 - &w2).amax() <= 1e-12 * q.amax(), "trial {}", trial);
            }
            (Err(LcpError::NoSolution { .. }), Err(LcpError::NoSolution { .. })) => {
                // Some row has q_i < 0 with M_ii <= 0: w_i = M_ii z_i + q_i < 0.
                assert!((0..n).any(|i| q[i] < 0.0 && m[(i, i)] <= 0.0));
            }
            (a, b) => panic!("trial {}: fast {:?} vs Lemke {:?}", trial, a, b),
        }
    }
}

#[test]
fn solve_allocates_nothing() {
    let problems: Vec<(DMatrix<f64>, DVector<f64>)> = ["lcp_mmc.dat", "lcp_tobenna.dat", "lcp_CPS_3.dat", "lcp_trivial.dat", "lcp_exp_murty2.dat"]
        .iter()
        .map(|f| load(f))
        .chain([(DMatrix::from_element(1, 1, 2.0), DVector::from_element(1, -1.0))])
        .collect();
    for (m, q) in &problems {
        let n = q.len();
        let mut solver = LcpSolver::new(n);
        let mut z = DVector::zeros(n);
        let mut w = DVector::zeros(n);
        let before = allocations();
        for _ in 0..3 {
            solver.solve(m, q, &mut z, &mut w).unwrap();
        }
        assert_eq!(allocations() - before, 0, "solve allocated (n = {})", n);
        // Views work too, without allocation.
        let before = allocations();
        solver.solve(&m.view((0, 0), (n, n)), &q.rows(0, n), &mut z.rows_mut(0, n), &mut w).unwrap();
        assert_eq!(allocations() - before, 0);
    }
}

#[test]
fn errors_are_reported_not_panicked() {
    let mut s = LcpSolver::new(2);
    let (mut z, mut w) = (DVector::zeros(2), DVector::zeros(2));
    let m = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.5, 1.0]);
    let bad_q = DVector::from_vec(vec![-1.0, f64::NAN]);
    assert!(matches!(s.solve(&m, &bad_q, &mut z, &mut w), Err(LcpError::NonFinite { what: "q", index: (1, 0) })));
    let mut bad_m = m.clone();
    bad_m[(0, 1)] = f64::INFINITY;
    let q = DVector::from_vec(vec![-1.0, -1.0]);
    assert!(matches!(s.solve(&bad_m, &q, &mut z, &mut w), Err(LcpError::NonFinite { what: "M", index: (0, 1) })));
    let e = s.solve(&DMatrix::zeros(3, 3), &q, &mut z, &mut w).unwrap_err();
    assert!(matches!(e, LcpError::Dimension { what: "M", .. }));
    assert!(e.to_string().contains("3x3"), "{}", e);
    let mut z3 = DVector::zeros(3);
    assert!(matches!(s.solve(&m, &q, &mut z3, &mut w), Err(LcpError::Dimension { what: "z", .. })));
    // Scalar without solution: w = -z - 1 < 0.
    let e = solve_lcp(&DMatrix::from_element(1, 1, -1.0), &DVector::from_element(1, -1.0)).unwrap_err();
    assert!(matches!(e, LcpError::NoSolution { .. }) && e.to_string().contains("no LCP solution"));
    // Huge but finite data must not panic or return an unverified answer.
    let mut rng = StdRng::seed_from_u64(3);
    for _ in 0..200 {
        let n = rng.gen_range(1..6);
        let m = DMatrix::from_fn(n, n, |_, _| rng.gen_range(-1.0..1.0) * 10f64.powi(rng.gen_range(-300..300)));
        let q = DVector::from_fn(n, |_, _| rng.gen_range(-1.0..1.0) * 10f64.powi(rng.gen_range(-300..300)));
        if let Ok((z, _)) = solve_lcp(&m, &q) {
            let w = &m * &z + &q;
            if w.iter().all(|v| v.is_finite()) {
                check_solution(&m, &q, &z).unwrap();
            }
        }
    }
}
