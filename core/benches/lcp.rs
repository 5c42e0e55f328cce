//! Lemke on the two largest Siconos test problems (lcp_mmc, n = 26, and
//! lcp_tobenna, n = 40, read at bench time) and the one-constraint fast
//! path the time-stepping schemes hit every step.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use impactobs_core::lcp::{parse_siconos_lcp, LcpMethod, LcpSolver};
use nalgebra::{DMatrix, DVector};
use std::path::PathBuf;

fn load(name: &str) -> (DMatrix<f64>, DVector<f64>) {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/reference/siconos/lcp").join(name);
    let p = if p.exists() { p } else { PathBuf::from("/work/shared/reference/siconos/lcp").join(name) };
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {}", p.display(), e));
    parse_siconos_lcp(&text).unwrap()
}

fn bench_problem(c: &mut Criterion, label: &str, m: DMatrix<f64>, q: DVector<f64>, method: LcpMethod) {
    let n = q.len();
    let mut solver = LcpSolver::new(n);
    let (mut z, mut w) = (DVector::zeros(n), DVector::zeros(n));
    let info = solver.solve(&m, &q, &mut z, &mut w).unwrap();
    assert_eq!(info.method, method, "{}", label);
    c.bench_function(label, |b| {
        b.iter(|| solver.solve(black_box(&m), black_box(&q), &mut z, &mut w).unwrap())
    });
}

fn lcp(c: &mut Criterion) {
    let (m, q) = load("lcp_mmc.dat");
    bench_problem(c, "lcp/lemke/mmc (n=26)", m, q, LcpMethod::Lemke);
    let (m, q) = load("lcp_tobenna.dat");
    bench_problem(c, "lcp/lemke/tobenna (n=40)", m, q, LcpMethod::Lemke);
    let m = DMatrix::from_element(1, 1, 2.5e-4);
    let q = DVector::from_element(1, -1.3e-3);
    bench_problem(c, "lcp/scalar (n=1, active)", m.clone(), q, LcpMethod::Scalar);
    bench_problem(c, "lcp/trivial (n=1, open)", m, DVector::from_element(1, 1e-3), LcpMethod::Trivial);
}

criterion_group!(benches, lcp);
criterion_main!(benches);
