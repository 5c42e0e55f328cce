//! `impactobs lcp FILE [--json]`: solve one LCP in the Siconos test-set
//! format. Not finding a solution is a result (exit 0, `"solved": false`,
//! `z` and `w` null, `reason` says why); unreadable or malformed files
//! and non-finite data are errors (non-zero exit).

use impactobs_core::lcp::{parse_siconos_lcp, LcpError, LcpMethod, LcpSolver, LCP_FILE_MAX_BYTES};
use impactobs_core::model::read_text_file;
use nalgebra::DVector;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// LCP file in the Siconos test-set format (dense or sparse-block storage).
    pub file: PathBuf,
    /// Print JSON: {"solved", "z", "w", "n", "method", "pivots" | "reason"}.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<(), String> {
    let shown = args.file.display();
    let text = read_text_file(&args.file, LCP_FILE_MAX_BYTES, "LCP file")?;
    let (m, q) = parse_siconos_lcp(&text).map_err(|e| format!("{}: {}", shown, e))?;
    let n = q.len();
    let mut solver = LcpSolver::new(n);
    let (mut z, mut w) = (DVector::zeros(n), DVector::zeros(n));
    let outcome = match solver.solve(&m, &q, &mut z, &mut w) {
        Ok(info) => Ok(info),
        Err(LcpError::NoSolution { reason }) => Err(reason),
        Err(e) => return Err(format!("{}: {}", shown, e)),
    };
    if args.json {
        let doc = match &outcome {
            Ok(info) => serde_json::json!({
                "solved": true,
                "n": n,
                "method": info.method.to_string(),
                "pivots": info.pivots,
                "z": z.as_slice(),
                "w": w.as_slice(),
            }),
            Err(reason) => serde_json::json!({
                "solved": false,
                "n": n,
                "reason": reason,
                "z": null,
                "w": null,
            }),
        };
        return emit(&format!("{}\n", doc));
    }
    let mut out = String::new();
    match &outcome {
        Ok(info) => {
            let how = match info.method {
                LcpMethod::Lemke => format!("by Lemke's method in {} pivots", info.pivots),
                LcpMethod::Enumeration => {
                    format!("by complementary-basis enumeration (Lemke's method stopped after {} pivots)", info.pivots)
                }
                fast => format!("exactly ({} fast path)", fast),
            };
            out += &format!("{}: n = {}, solved {}\n", shown, n, how);
            out += &format!("{:>5} {:>25} {:>25}\n", "i", "z", "w");
            for i in 0..n {
                out += &format!("{:>5} {:>25.17e} {:>25.17e}\n", i + 1, z[i], w[i]);
            }
        }
        Err(reason) => out += &format!("{}: n = {}, no solution found: {}\n", shown, n, reason),
    }
    emit(&out)
}

/// Writes to stdout; a closed pipe (e.g. `| head`) is not an error.
fn emit(text: &str) -> Result<(), String> {
    use std::io::Write;
    let mut stdout = std::io::stdout().lock();
    match stdout.write_all(text.as_bytes()).and_then(|_| stdout.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(format!("cannot write output: {}", e)),
        _ => Ok(()),
    }
}
