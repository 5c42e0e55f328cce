//! LCPs at the ends of the double range (issue 10, items 2, 12, 13): a
//! solution beyond f64 is "no solution" with the reason, never a "solved"
//! inf; data near f64::MAX with a representable solution is solved and
//! verified; Siconos problems scaled by powers of two give the same z bit
//! for bit; a file whose header promises more numbers than it holds is
//! refused before anything of that size is allocated.

use impactobs_core::lcp::{parse_siconos_lcp, LcpError, LcpSolver, LCP_MAX_DIM};
use nalgebra::{DMatrix, DVector};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::PathBuf;

/// Largest single allocation made on this thread while armed.
struct Largest;
thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}
fn note(size: usize) {
    let _ = ARMED.try_with(|a| {
        if a.get() {
            let _ = LARGEST.try_with(|l| l.set(l.get().max(size)));
        }
    });
}
unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}
#[global_allocator]
static GLOBAL: Largest = Largest;

fn largest_allocation<T>(f: impl FnOnce() -> T) -> (T, usize) {
    LARGEST.with(|l| l.set(0));
    ARMED.with(|a| a.set(true));
    let r = f();
    ARMED.with(|a| a.set(false));
    (r, LARGEST.with(|l| l.get()))
}

fn solve(m: &DMatrix<f64>, q: &DVector<f64>, fast: bool) -> Result<(DVector<f64>, DVector<f64>), LcpError> {
    let n = q.len();
    let mut s = LcpSolver::new(n);
    s.set_fast_paths(fast);
    let (mut z, mut w) = (DVector::zeros(n), DVector::zeros(n));
    s.solve(m, q, &mut z, &mut w).map(|_| (z, w))
}

#[test]
fn a_solution_beyond_the_double_range_is_not_solved() {
    // z_i = 1e10 / 1e-300 = 1e310 > f64::MAX: no representable solution.
    for n in [1usize, 2, 3] {
        let m = DMatrix::from_diagonal_element(n, n, 1e-300);
        let q = DVector::from_element(n, -1e10);
        for fast in [true, false] {
            match solve(&m, &q, fast) {
                Err(LcpError::NoSolution { reason }) => {
                    assert!(reason.contains("range") || reason.contains("representable"), "n = {n}, fast = {fast}: {reason}")
                }
                other => panic!("n = {n}, fast = {fast}: expected no solution, got {:?}", other),
            }
        }
    }
}

#[test]
fn data_near_the_largest_double_is_solved() {
    // M = 1e308·(all ones), q = −1e308·e: every z >= 0 with Σz = 1 solves it
    // (w = 1e308·(Σz − 1) = 0); z = (1, 0, ..) is one.
    for (n, big) in [(2usize, 1e308), (3, 1e308), (2, f64::MAX), (2, 1e-300), (4, 3e-308)] {
        let m = DMatrix::from_element(n, n, big);
        let q = DVector::from_element(n, -big);
        for fast in [true, false] {
            let (z, w) = solve(&m, &q, fast).unwrap_or_else(|e| panic!("n = {n}, {big:e}, fast = {fast}: {e}"));
            assert!(z.iter().all(|&v| v >= 0.0 && v.is_finite()), "{z}");
            assert!((z.sum() - 1.0).abs() <= 1e-12, "n = {n}, {big:e}: Σz = {}", z.sum());
            // w checked in units of the data (w / big), independent of the solver.
            for i in 0..n {
                let wi = z.iter().sum::<f64>() - 1.0;
                assert!(wi.abs() <= 1e-12 && (w[i] / big).abs() <= 1e-12, "w = {w}");
                assert!(w[i] >= 0.0);
            }
        }
    }
}

fn siconos_dir() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference/siconos/lcp");
    if p.exists() {
        p
    } else {
        PathBuf::from("/work/shared/reference/siconos/lcp")
    }
}

#[test]
fn siconos_problems_scaled_to_the_ends_of_the_range_give_the_same_z() {
    let mut files: Vec<PathBuf> = std::fs::read_dir(siconos_dir()).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    let mut compared = 0;
    for path in &files {
        let (m, q) = parse_siconos_lcp(&std::fs::read_to_string(path).unwrap()).unwrap();
        let Ok((z, _)) = solve(&m, &q, true) else { continue };
        let top = m.amax().max(q.amax());
        // Powers of two that take the largest entry to about 1e300 and 1e-300.
        for target in [1e300f64, 1e-300] {
            let c = 2f64.powi((target / top).log2().floor() as i32);
            let (zc, wc) = solve(&(&m * c), &(&q * c), true)
                .unwrap_or_else(|e| panic!("{} scaled by {c:e}: {e}", path.display()));
            assert_eq!(z, zc, "{} scaled by {c:e}", path.display());
            assert!(wc.iter().all(|v| v.is_finite() && *v >= 0.0));
        }
        compared += 1;
    }
    assert_eq!(compared, files.len() - 1, "all but Pang's perturbed problem are solvable");
}

#[test]
fn a_header_promising_more_numbers_than_the_file_holds_is_refused_before_allocating() {
    for n in [4000usize, LCP_MAX_DIM] {
        let text = format!("{n}\n0\n{n}\n{n}\n{n} {n}\n1 2 3\n4 5 6\n");
        let (r, largest) = largest_allocation(|| parse_siconos_lcp(&text));
        let e = r.unwrap_err();
        assert!(e.contains(&format!("n = {n}")) && e.contains("only"), "{e}");
        assert!(largest < 1 << 16, "n = {n}: allocated {largest} bytes before refusing");
    }
    // Beyond the supported size: refused by the size alone.
    let (r, largest) = largest_allocation(|| parse_siconos_lcp("100000\n0\n100000\n100000\n100000 100000\n1 2 3 4 5 6\n"));
    assert!(r.unwrap_err().contains("100000"));
    assert!(largest < 1 << 16, "allocated {largest} bytes");
    // Sparse storage with q too short for n.
    let (r, largest) = largest_allocation(|| parse_siconos_lcp("3000\n1\n3000\n3000\n0\n1 2 3\n"));
    assert!(r.unwrap_err().contains("only"));
    assert!(largest < 1 << 16, "allocated {largest} bytes");
}
