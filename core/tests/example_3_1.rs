//! Example 3.1 of the seed (Fig. 3.2): a bouncing ball, m = 1, g = 9.81,
//! q(0) = 0.75, u(0) = 0, stepped by Paoli–Schatzman with restitution 0.5
//! and 0. The seed: for 0.5 the discrete solution penetrates the
//! constraint at impacts, for 0 it does not; velocity reversals take two
//! steps, obeying γ_{k+1} + ε γ_{k−1} = 0 (3.67).

use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_core::Model;
use impactobs_plot::{save_png, Panel, Series, Style};
use std::path::PathBuf;

const DT: f64 = 0.01;
const STEPS: usize = 200;
const G: f64 = 9.81;

struct Run {
    t: Vec<f64>,
    q: Vec<f64>,
    u: Vec<f64>,
    p: Vec<f64>,
}

fn run(eps: f64) -> Run {
    let model = Model::from_toml_str(&format!(
        "[system]\nmass = [[1.0]]\ndamping = [[0.0]]\nstiffness = [[0.0]]\n\n[[constraint]]\nw = [1.0]\nrestitution = {eps:?}\n"
    ))
    .unwrap();
    let mut ps = PaoliSchatzman::new(&model, DT).unwrap();
    ps.set_state(&[0.75], &[0.0]).unwrap();
    let mut r = Run { t: vec![0.0], q: vec![0.75], u: vec![0.0], p: vec![0.0] };
    for _ in 0..STEPS {
        ps.step(&[-G]).unwrap();
        r.t.push(ps.time());
        r.q.push(ps.q()[0]);
        r.u.push(ps.u()[0]);
        r.p.push(ps.percussion()[0]);
    }
    r
}

/// Impacts of the flight phase: runs of consecutive steps with P > 0 that
/// start from a clearly negative velocity (the resting phase excluded).
fn impacts(r: &Run) -> Vec<(usize, usize)> {
    let mut out = vec![];
    let mut k = 1;
    while k < r.p.len() {
        if r.p[k] > 0.0 {
            let start = k;
            while k < r.p.len() && r.p[k] > 0.0 {
                k += 1;
            }
            if r.u[start - 1] < -3.0 * G * DT {
                out.push((start, k - start));
            }
        } else {
            k += 1;
        }
    }
    out
}

#[test]
fn restitution_half_penetrates_and_reverses_over_two_steps() {
    let r = run(0.5);
    let imp = impacts(&r);
    assert!(imp.len() >= 3, "expected several bounces, found {:?}", imp);
    for &(k, len) in &imp {
        // Velocity reversal over two consecutive steps (fast impacts; slow
        // ones, where gravity acts over the impact, may take a third).
        if r.u[k - 1] < -1.0 {
            assert_eq!(len, 2, "impact at step {} lasts {} steps", k, len);
        }
        assert!(len == 2 || len == 3, "impact at step {} lasts {} steps", k, len);
        assert!(r.u[k - 1] < 0.0 && r.u[k + len - 1] > 0.0);
        assert!(r.u[k] > r.u[k - 1] && r.u[k] < r.u[k + len - 1], "intermediate velocity {} not between {} and {}", r.u[k], r.u[k - 1], r.u[k + 1]);
        // (3.67): γ_{j+1} + ε γ_{j−1} = 0 across two consecutive steps with ζ = 0.
        for j in k..k + len - 1 {
            assert!((r.u[j + 1] + 0.5 * r.u[j - 1]).abs() <= 1e-12 * r.u[j - 1].abs(), "u {} vs −ε u {}", r.u[j + 1], -0.5 * r.u[j - 1]);
        }
        // Penetration: the gap is negative at the impact.
        let depth = r.q[k - 1..=k + len - 1].iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(depth < -1e-4, "impact at step {}: no penetration (min q = {:e})", k, depth);
    }
    assert!(imp.iter().filter(|i| i.1 == 2).count() >= 3);
}

#[test]
fn restitution_zero_does_not_penetrate() {
    let r = run(0.0);
    let min_q = r.q.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(min_q >= -1e-15, "penetration {:e} with restitution 0", min_q);
    let imp = impacts(&r);
    assert_eq!(imp.len(), 1, "a plastic impact happens once: {:?}", imp);
    let k = imp[0].0;
    // ζ_k = g_{k+1} = 0: the ball lands exactly on the constraint and stays.
    assert!(r.q[k].abs() <= 1e-15);
    for j in k + 1..r.q.len() {
        assert!(r.q[j].abs() <= 1e-15 && r.u[j].abs() <= 1e-12, "step {}: q {:e} u {:e}", j, r.q[j], r.u[j]);
    }
}

/// Fig. 3.2: writes the figure and checks that what it plots is the
/// bouncing ball of Example 3.1 (impact and flight times, rises against
/// the closed form of free flight; the plastic ball stays down).
#[test]
fn figure_3_2() {
    let (a, b) = (run(0.5), run(0.0));
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = root.join("out/figures/example_3_1.png");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    let panels = vec![
        Panel {
            y_label: "q (m)".into(),
            series: vec![
                Series { label: "ε = 0.5".into(), x: a.t.clone(), y: a.q.clone(), style: Style::Line },
                Series { label: "ε = 0".into(), x: b.t.clone(), y: b.q.clone(), style: Style::Dashed },
            ],
            log_x: false,
            log_y: false,
        },
        Panel {
            y_label: "u (m/s)".into(),
            series: vec![
                Series { label: "ε = 0.5".into(), x: a.t.clone(), y: a.u.clone(), style: Style::Line },
                Series { label: "ε = 0".into(), x: b.t.clone(), y: b.u.clone(), style: Style::Dashed },
                Series { label: "ε = 0.5 steps".into(), x: a.t.clone(), y: a.u.clone(), style: Style::Points },
            ],
            log_x: false,
            log_y: false,
        },
    ];
    save_png(&out, "Example 3.1: Paoli–Schatzman bouncing ball (Δt = 0.01 s)", "t (s)", &panels, 900, 600).unwrap();
    // What the figure shows, against the closed form of free flight: the
    // first impact at t_1 = √(2h/g) (h = 0.75 m); after each impact the
    // ball leaves with the plotted rebound velocity u⁺ and returns after
    // 2u⁺/g, rising u⁺²/(2g) in between. Impacts are resolved to the step
    // (Δt) and the sampled apex to one step's travel.
    let (t_half, q_half, u_half) = (&a.t, &a.q, &a.u);
    assert_figure_has_curves(&out, 900, 600);
    let t1 = (2.0 * 0.75 / G).sqrt();
    let imp = impacts(&a);
    assert!(imp.len() >= 3, "the figure shows several bounces: {:?}", imp);
    assert!((t_half[imp[0].0] - t1).abs() <= 2.0 * DT, "first impact plotted at {:.3} s, closed form {:.3} s", t_half[imp[0].0], t1);
    let (mut worst_flight, mut worst_apex) = (0.0f64, 0.0f64);
    for w in imp.windows(2) {
        let (end, next) = (w[0].0 + w[0].1 - 1, w[1].0);
        let up = u_half[end];
        let flight = t_half[next] - t_half[end];
        worst_flight = worst_flight.max((flight - 2.0 * up / G).abs());
        assert!((flight - 2.0 * up / G).abs() <= 2.0 * DT, "flight from {:.3} s: {:.3} s, closed form {:.3} s", t_half[end], flight, 2.0 * up / G);
        let apex = q_half[end..next].iter().cloned().fold(f64::NEG_INFINITY, f64::max) - q_half[end];
        let want = up * up / (2.0 * G);
        worst_apex = worst_apex.max((apex - want).abs());
        assert!((apex - want).abs() <= up * DT + G * DT * DT, "rise after {:.3} s: {:.4} m, closed form {:.4} m", t_half[end], apex, want);
    }
    eprintln!("figure 3.2: first impact {:.3} s (closed form {:.3} s); flights within {:.4} s, rises within {:.2e} m of free flight", t_half[imp[0].0], t1, worst_flight, worst_apex);
    // The ε = 0 curve lands once, at t_1, and stays on the constraint.
    let q_plastic = &b.q;
    let land = b.p.iter().position(|&p| p > 0.0).unwrap();
    assert!((b.t[land] - t1).abs() <= 2.0 * DT, "plastic impact plotted at {:.3} s, closed form {:.3} s", b.t[land], t1);
    assert!(q_plastic[land..].iter().all(|q| q.abs() <= 1e-15));
    // The committed copy in docs/figures is refreshed only on request
    // (IMPACTOBS_UPDATE_DOCS=1), so a test run leaves the work tree clean.
    if std::env::var_os("IMPACTOBS_UPDATE_DOCS").is_some() {
        let docs = root.join("docs/figures");
        std::fs::create_dir_all(&docs).unwrap();
        std::fs::copy(&out, docs.join("example_3_1.png")).unwrap();
    }
}

/// The written PNG has the requested size and, besides the background,
/// at least three colours drawn over a curve's length (axes and the two
/// simulated series): a blank or truncated figure fails.
fn assert_figure_has_curves(path: &std::path::Path, width: u32, height: u32) {
    let decoder = png::Decoder::new(std::fs::File::open(path).expect("open the figure"));
    let mut reader = decoder.read_info().expect("a PNG");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("decode the figure");
    assert_eq!((info.width, info.height), (width, height));
    let channels = info.color_type.samples();
    let mut counts = std::collections::HashMap::<&[u8], usize>::new();
    for px in buf[..info.buffer_size()].chunks_exact(channels) {
        *counts.entry(px).or_default() += 1;
    }
    let mut by_count: Vec<usize> = counts.values().copied().collect();
    by_count.sort_unstable_by(|a, b| b.cmp(a));
    let background = by_count[0];
    assert!(background < (width * height) as usize * 95 / 100, "the figure is almost blank ({} of {} pixels one colour)", background, width * height);
    let drawn = by_count[1..].iter().filter(|&&c| c >= width as usize / 2).count();
    assert!(drawn >= 3, "only {} colours cover half a figure width (colour counts {:?})", drawn, &by_count[..by_count.len().min(8)]);
    // Grid, axes and text are grey, so the greys above pass without any
    // series. The second and third series are drawn in the plot crate's
    // red and green: count pixels of those hues (anti-aliased edges too).
    let hue = |px: &[u8], main: usize| {
        let (r, g, b) = (px[0] as i32, px[1] as i32, px[2] as i32);
        let c = [r, g, b];
        (0..3).filter(|&i| i != main).all(|i| c[main] - c[i] > 60)
    };
    let pixels: Vec<&[u8]> = buf[..info.buffer_size()].chunks_exact(channels).collect();
    let red = pixels.iter().filter(|px| hue(px, 0)).count();
    let green = pixels.iter().filter(|px| hue(px, 1)).count();
    assert!(red >= width as usize / 2, "the ε = 0 curves (red) are missing: {red} red pixels");
    assert!(green >= 50, "the step markers (green) are missing: {green} green pixels");
}
