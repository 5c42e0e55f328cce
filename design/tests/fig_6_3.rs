//! Fig. 6.3 of the seed: case II, extended observer — the largest entry of
//! the gains L1..L6 of the scaled system of §6.5 against Δt², log-log.
//! The seed finds the gains roughly inversely proportional to Δt²; with
//! the small-gain objective of `design` the fitted slope is near −1.

mod common_design;

use common_design::{assert_certified, case_output};
use impactobs_design::{self as design, DesignOptions, Objective};
use impactobs_core::observer::ObserverKind;
use impactobs_core::{DiscreteLcs, Model};
use impactobs_plot::{save_png, Panel, Series};
use std::path::PathBuf;

fn slope(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx) * (a - mx)).sum();
    sxy / sxx
}

#[test]
fn largest_gain_grows_like_inverse_dt_squared() {
    let model = Model::two_mass(Some(case_output(2)));
    let dts = [2e-3, 1.5e-3, 1e-3, 7e-4, 5e-4, 3e-4, 2e-4, 1.5e-4, 1e-4];
    let opts = DesignOptions { objective: Objective::SmallGains, ..DesignOptions::default() };
    let (mut dt2, mut gmax) = (Vec::new(), Vec::new());
    for &dt in &dts {
        let lcs = DiscreteLcs::new(&model, dt);
        let d = design::design(&lcs, ObserverKind::ExtendedPassivity, &opts).unwrap();
        let g = d.gains.as_ref().unwrap_or_else(|| panic!("dt {dt}: {:?} {:?}", d.outcome, d.note));
        assert_certified(&lcs, ObserverKind::ExtendedPassivity, g, &format!("dt {dt}"));
        dt2.push(dt * dt);
        gmax.push(design::max_gain_entry(d.scaled_gains.as_ref().unwrap()));
    }
    let lx: Vec<f64> = dt2.iter().map(|v| v.ln()).collect();
    let ly: Vec<f64> = gmax.iter().map(|v| v.ln()).collect();
    let s = slope(&lx, &ly);

    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let fit: Vec<f64> = {
        let (mx, my) = (lx.iter().sum::<f64>() / lx.len() as f64, ly.iter().sum::<f64>() / ly.len() as f64);
        lx.iter().map(|x| (my + s * (x - mx)).exp()).collect()
    };
    let panel = Panel { log_x: true, log_y: true, ..Panel::new("max |gain entry| (scaled system)") }
        .with(Series::points("design (small-gain objective)", dt2.clone(), gmax.clone()))
        .with(Series::dashed(format!("fit, slope {:.2}", s), dt2.clone(), fit));
    // The committed copy in docs/figures is refreshed only on request, so a
    // test run leaves the work tree clean.
    let update_docs = std::env::var_os("IMPACTOBS_UPDATE_DOCS").is_some();
    for dir in ["out/figures", "docs/figures"] {
        if dir.starts_with("docs") && !update_docs {
            continue;
        }
        let d = root.join(dir);
        std::fs::create_dir_all(&d).unwrap();
        save_png(&d.join("fig_6_3.png"), "Fig. 6.3: case II, extended observer", "Δt² (s²)", &[panel.clone()], 800, 500).unwrap();
    }
    assert!((-1.3..=-0.7).contains(&s), "log-log slope {s} (gains {gmax:?})");
}
