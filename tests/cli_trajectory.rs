//! Fast trajectory output of `impactobs simulate` (issue 11, item 4): the
//! CSV holds every double bit for bit as the core computes it, `--every N`
//! keeps rows k = 0, N, 2N, … of the full run, and `.npy` holds the same
//! values (header parsed here; numpy reads it in tests/test_simulate_npy.py).

use impactobs_core::moreau::Moreau;
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::Model;
use std::path::PathBuf;
use std::process::{Command, Output};

fn tmp(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli_trajectory");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn simulate(args: &[&str]) -> Output {
    let o = Command::new(env!("CARGO_BIN_EXE_impactobs")).arg("simulate").args(args).output().expect("run impactobs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    o
}

fn read_csv(path: &PathBuf) -> (String, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_string();
    let rows = lines.map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap()).collect()).collect();
    (header, rows)
}

const DT: f64 = 1e-3;
/// Several of the CLI's 8192-row CSV chunks, so that chunks formatted on
/// different threads must come out in order.
const STEPS: usize = 30_000;
const X0: [f64; 4] = [1.88e-3, -4.19e-3, 0.26, 0.87];

/// Rows t_k, q, u, g, p of the library run that the CLI call below makes.
fn library_rows(moreau: bool) -> Vec<Vec<f64>> {
    let model = Model::thesis_oscillator();
    enum S {
        P(PaoliSchatzman),
        M(Moreau),
    }
    let mut s = if moreau {
        let mut m = Moreau::new(&model, DT).unwrap();
        m.set_state(&X0[..2], &X0[2..]).unwrap();
        S::M(m)
    } else {
        let mut p = PaoliSchatzman::new(&model, DT).unwrap();
        p.set_state(&X0[..2], &X0[2..]).unwrap();
        S::P(p)
    };
    let shift = if moreau { 0.5 * DT } else { 0.0 };
    let mut rows = Vec::new();
    for k in 0..=STEPS {
        if k > 0 {
            let t = (k - 1) as f64 * DT + shift;
            let f = [0.5 + 20.0 * (2.0 * std::f64::consts::PI * 8.5 * t).sin()];
            match &mut s {
                S::P(p) => p.step(&f).unwrap(),
                S::M(m) => m.step(&f).unwrap(),
            }
        }
        let (q, u, g, p) = match &s {
            S::P(p) => (p.q(), p.u(), p.gaps(), p.percussion()),
            S::M(m) => (m.q(), m.u(), m.gaps(), m.percussion()),
        };
        rows.push([&[k as f64 * DT][..], q, u, g, p].concat());
    }
    rows
}

fn bits(rows: &[Vec<f64>]) -> Vec<Vec<u64>> {
    rows.iter().map(|r| r.iter().map(|x| x.to_bits()).collect()).collect()
}

fn cli_args<'a>(scheme: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "--scheme", scheme, "--dt", "1e-3", "--steps", "30000", "--x0", "1.88e-3,-4.19e-3,0.26,0.87", "--force-sine", "20,8.5",
        "--force-const", "0.5", "--out", out,
    ]
}

#[test]
fn csv_round_trips_every_double_exactly() {
    for (scheme, moreau) in [("paoli-schatzman", false), ("moreau", true)] {
        let out = tmp(&format!("{scheme}.csv"));
        simulate(&cli_args(scheme, out.to_str().unwrap()));
        let (header, rows) = read_csv(&out);
        assert_eq!(header, "t,q1,q2,u1,u2,g1,p1");
        let lib = library_rows(moreau);
        assert_eq!(bits(&rows), bits(&lib), "{scheme}: CSV differs from the library in some bit");
        // The run is not trivial: contacts and values of every magnitude.
        assert!(rows.iter().filter(|r| r[6] > 0.0).count() > 5, "{scheme}: no impacts");
        assert!(rows.iter().flatten().any(|x| x.abs() < 1e-6 && *x != 0.0), "{scheme}: no small values");
    }
}

#[test]
fn every_nth_row_is_the_full_runs_row() {
    let out = tmp("every.csv");
    for every in [1usize, 7, 3000, 5000] {
        let mut args = cli_args("paoli-schatzman", out.to_str().unwrap());
        let e = every.to_string();
        args.extend(["--every", e.as_str()]);
        simulate(&args);
        let (_, rows) = read_csv(&out);
        let lib = library_rows(false);
        let kept: Vec<Vec<f64>> = lib.iter().step_by(every).cloned().collect();
        assert_eq!(rows.len(), STEPS / every + 1, "--every {every}");
        assert_eq!(bits(&rows), bits(&kept), "--every {every}");
    }
}

#[test]
fn npy_holds_the_same_doubles_as_the_csv() {
    let csv = tmp("same.csv");
    let npy = tmp("same.npy");
    simulate(&cli_args("paoli-schatzman", csv.to_str().unwrap()));
    let mut args = cli_args("paoli-schatzman", npy.to_str().unwrap());
    args.extend(["--every", "3"]);
    simulate(&args);
    let (header, rows) = read_csv(&csv);
    let bytes = std::fs::read(&npy).unwrap();
    // numpy format 1.0: magic, version, u16 header length, dict, padding to 64.
    assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
    let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    assert_eq!((10 + hlen) % 64, 0);
    let dict = std::str::from_utf8(&bytes[10..10 + hlen]).unwrap();
    assert!(dict.ends_with('\n'));
    let expect_rows = STEPS / 3 + 1;
    assert_eq!(dict.trim_end(), format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({}, 7), }}", expect_rows));
    let data = &bytes[10 + hlen..];
    assert_eq!(data.len(), expect_rows * 7 * 8);
    let values: Vec<f64> = data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap())).collect();
    let from_csv: Vec<f64> = rows.iter().step_by(3).flatten().copied().collect();
    assert_eq!(values.iter().map(|x| x.to_bits()).collect::<Vec<_>>(), from_csv.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
    let mut columns = npy.as_os_str().to_owned();
    columns.push(".columns");
    assert_eq!(std::fs::read_to_string(PathBuf::from(columns)).unwrap().trim_end(), header);
}
