//! Figures for impactobs: stacked panels sharing one x axis, written as PNG
//! with plotters' bitmap backend. Text uses DejaVu Sans from the system
//! (Debian `fonts-dejavu-core`), so no font is vendored; without it the
//! figure is still drawn, only without text.

#![deny(missing_docs)]

use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
/// How a series is drawn.
pub enum Style {
    /// A solid line.
    Line,
    /// A dashed line.
    Dashed,
    /// Markers only.
    Points,
}

#[derive(Clone, Debug)]
/// One curve of a panel.
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Abscissae (the shared x axis).
    pub x: Vec<f64>,
    /// Ordinates, as many as `x`.
    pub y: Vec<f64>,
    /// How it is drawn.
    pub style: Style,
}

impl Series {
    /// A solid-line series.
    pub fn line(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Series {
        Series { label: label.into(), x, y, style: Style::Line }
    }
    /// A dashed-line series.
    pub fn dashed(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Series {
        Series { label: label.into(), x, y, style: Style::Dashed }
    }
    /// A series of markers.
    pub fn points(label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Series {
        Series { label: label.into(), x, y, style: Style::Points }
    }
}

#[derive(Clone, Debug, Default)]
/// One panel of a figure: its series over the shared x axis.
pub struct Panel {
    /// Label of the y axis.
    pub y_label: String,
    /// The curves.
    pub series: Vec<Series>,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
}

impl Panel {
    /// An empty panel.
    pub fn new(y_label: impl Into<String>) -> Panel {
        Panel { y_label: y_label.into(), ..Default::default() }
    }
    /// The panel with `s` added.
    pub fn with(mut self, s: Series) -> Panel {
        self.series.push(s);
        self
    }
}

const FONT_PATHS: [&str; 2] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

fn fonts_ready() -> bool {
    static READY: OnceLock<bool> = OnceLock::new();
    *READY.get_or_init(|| {
        for p in FONT_PATHS {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(40, 40, 40),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(160, 160, 160),
];

/// Tick text: plain decimals for moderate magnitudes, else `1.5e-9` style,
/// trimmed of float noise (log axes produce values like 0.99999e-6).
fn fmt_tick(v: &f64) -> String {
    let v = *v;
    if v == 0.0 || !v.is_finite() {
        return "0".into();
    }
    let a = v.abs();
    if (1e-3..1e5).contains(&a) {
        let s = format!("{:.4}", v);
        let s = s.trim_end_matches('0').trim_end_matches('.');
        return if s == "-0" { "0".into() } else { s.to_string() };
    }
    let s = format!("{:.2e}", v);
    let (mant, exp) = s.split_once('e').unwrap_or((&s, "0"));
    let mant = mant.trim_end_matches('0').trim_end_matches('.');
    format!("{}e{}", mant, exp)
}

fn range(vals: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return if log { (1e-3, 1.0) } else { (0.0, 1.0) };
    }
    if log {
        if hi <= lo {
            return (lo / 2.0, hi * 2.0);
        }
        let f = (hi / lo).powf(0.03);
        (lo / f, hi * f)
    } else {
        if hi <= lo {
            let d = if lo == 0.0 { 1.0 } else { lo.abs() * 0.1 };
            return (lo - d, hi + d);
        }
        let pad = 0.04 * (hi - lo);
        (lo - pad, hi + pad)
    }
}

/// Draws `panels` stacked vertically (shared x label at the bottom) into a
/// `width`×`height` PNG at `path`, creating parent folders.
pub fn save_png(path: &Path, title: &str, x_label: &str, panels: &[Panel], width: u32, height: u32) -> Result<(), String> {
    if panels.is_empty() {
        return Err("a figure needs at least one panel".into());
    }
    for p in panels {
        for s in &p.series {
            if s.x.len() != s.y.len() {
                return Err(format!("series `{}` has {} x and {} y values", s.label, s.x.len(), s.y.len()));
            }
        }
    }
    if let Some(dir) = path.parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {}", dir.display(), e))?;
        }
    }
    let text = fonts_ready();
    let e = |e: &dyn std::fmt::Display| format!("drawing {}: {}", path.display(), e);
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let body = if text && !title.is_empty() {
        let (top, rest) = root.split_vertically(30);
        top.titled(title, ("sans-serif", 20)).map_err(|x| e(&x))?;
        rest
    } else {
        root.clone()
    };
    let areas = body.split_evenly((panels.len(), 1));
    for (i, (panel, area)) in panels.iter().zip(areas.iter()).enumerate() {
        let last = i + 1 == panels.len();
        let (x0, x1) = range(panel.series.iter().flat_map(|s| s.x.iter().copied()), panel.log_x);
        let (y0, y1) = range(panel.series.iter().flat_map(|s| s.y.iter().copied()), panel.log_y);
        let mut builder = ChartBuilder::on(area);
        builder.margin(8).x_label_area_size(if text { if last { 40 } else { 22 } } else { 0 }).y_label_area_size(if text { 70 } else { 0 });
        macro_rules! draw {
            ($chart:expr) => {{
                let mut chart = $chart;
                let mut mesh = chart.configure_mesh();
                mesh.light_line_style(RGBColor(235, 235, 235));
                mesh.x_label_formatter(&fmt_tick).y_label_formatter(&fmt_tick);
                if text {
                    mesh.y_desc(panel.y_label.as_str()).label_style(("sans-serif", 13));
                    if last {
                        mesh.x_desc(x_label);
                    }
                } else {
                    mesh.disable_x_axis().disable_y_axis();
                }
                mesh.draw().map_err(|x| e(&x))?;
                for (j, s) in panel.series.iter().enumerate() {
                    let color = PALETTE[j % PALETTE.len()];
                    let pts = s.x.iter().zip(&s.y).map(|(&a, &b)| (a, b)).filter(|(a, b)| {
                        a.is_finite() && b.is_finite() && (!panel.log_x || *a > 0.0) && (!panel.log_y || *b > 0.0)
                    });
                    let anno = match s.style {
                        Style::Line => chart.draw_series(LineSeries::new(pts, color.stroke_width(1))).map_err(|x| e(&x))?,
                        Style::Dashed => chart
                            .draw_series(DashedLineSeries::new(pts, 6, 4, color.stroke_width(1)))
                            .map_err(|x| e(&x))?,
                        Style::Points => chart
                            .draw_series(pts.map(|p| Cross::new(p, 3, color.stroke_width(1))))
                            .map_err(|x| e(&x))?,
                    };
                    if text && !s.label.is_empty() {
                        anno.label(s.label.as_str()).legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2))
                        });
                    }
                }
                if text && panel.series.iter().any(|s| !s.label.is_empty()) {
                    chart
                        .configure_series_labels()
                        .background_style(WHITE.mix(0.8))
                        .border_style(RGBColor(200, 200, 200))
                        .label_font(("sans-serif", 12))
                        .position(SeriesLabelPosition::UpperRight)
                        .draw()
                        .map_err(|x| e(&x))?;
                }
            }};
        }
        match (panel.log_x, panel.log_y) {
            (false, false) => draw!(builder.build_cartesian_2d(x0..x1, y0..y1).map_err(|x| e(&x))?),
            (true, false) => draw!(builder.build_cartesian_2d((x0..x1).log_scale(), y0..y1).map_err(|x| e(&x))?),
            (false, true) => draw!(builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale()).map_err(|x| e(&x))?),
            (true, true) => draw!(builder.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale()).map_err(|x| e(&x))?),
        }
    }
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_text_is_short() {
        assert_eq!(fmt_tick(&0.999999999e-6), "1e-6");
        assert_eq!(fmt_tick(&2.5e-9), "2.5e-9");
        assert_eq!(fmt_tick(&0.25), "0.25");
        assert_eq!(fmt_tick(&-1200.0), "-1200");
        assert_eq!(fmt_tick(&0.0), "0");
        assert_eq!(fmt_tick(&123456.0), "1.23e5");
    }

    #[test]
    fn writes_a_png_with_the_requested_size() {
        let dir = std::env::temp_dir().join(format!("impactobs-plot-{}", std::process::id()));
        let path = dir.join("sine.png");
        let x: Vec<f64> = (0..200).map(|i| i as f64 * 0.01).collect();
        let y: Vec<f64> = x.iter().map(|t| (6.0 * t).sin()).collect();
        let panels = [
            Panel::new("y").with(Series::line("sin", x.clone(), y.clone())),
            Panel { log_y: true, ..Panel::new("exp") }.with(Series::points("exp", x.clone(), x.iter().map(|t| t.exp()).collect())),
        ];
        save_png(&path, "test", "t (s)", &panels, 640, 480).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        // IHDR width/height, big endian, at offsets 16 and 20.
        assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 640);
        assert_eq!(u32::from_be_bytes(bytes[20..24].try_into().unwrap()), 480);
        let bad = [Panel::new("y").with(Series::line("bad", vec![0.0], vec![]))];
        assert!(save_png(&path, "", "", &bad, 10, 10).is_err());
        std::fs::remove_dir_all(dir).ok();
    }
}
