//! Recorded runs: what a rig measures (sample times, positions q, force
//! inputs f), read from the `simulate` CSV/.npy column layout of DESIGN.md
//! (`t,q1..qn,…`; columns `f1..fs` when present), or from outputs
//! `y1..yp` (compare's measurement dump, an LCM log of measurement_t)
//! when the template's G measures positions only. Velocity, gap and
//! percussion columns are ignored: the identification uses only what a
//! rig's sensors give.

use crate::model::{num, Model};
use nalgebra::DMatrix;
use std::path::Path;

/// Largest file read (a 100 s run at 20 kHz with 9 columns is ~60 MB of CSV).
pub const RUN_FILE_MAX_BYTES: u64 = 2 << 30;

/// One recorded run on a uniform time grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    /// Where it came from (for messages).
    pub source: String,
    /// Sampling period (s).
    pub dt: f64,
    /// Time of the first sample (s).
    pub t0: f64,
    /// Positions: `q[i][k]` is q_{i+1} at sample k.
    pub q: Vec<Vec<f64>>,
    /// Force inputs `f[r][k]`, if the file has `f1..fs` columns (else
    /// [`Recording::set_force`] supplies them).
    pub f: Option<Vec<Vec<f64>>>,
}

impl Recording {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.q.first().map_or(0, |c| c.len())
    }

    /// True when there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Fills the force columns from a known input: constants plus
    /// `amp·sin(2π·hz·t)` on input 1, at t_k (where `simulate`'s
    /// Paoli–Schatzman scheme evaluates them).
    pub fn set_force(&mut self, constant: &[f64], sine: Option<(f64, f64)>) {
        let n = self.len();
        let mut f = vec![vec![0.0; n]; constant.len()];
        for (r, col) in f.iter_mut().enumerate() {
            for (k, x) in col.iter_mut().enumerate() {
                *x = constant[r];
                if let (0, Some((amp, hz))) = (r, sine) {
                    let t = self.t0 + k as f64 * self.dt;
                    *x += amp * (2.0 * std::f64::consts::PI * hz * t).sin();
                }
            }
        }
        self.f = Some(f);
    }

    /// Builds a recording from columns named by `header`, checking every
    /// value and the time grid. The model's n positions are required
    /// (`q1..qn`, or its p outputs `y1..yp` when they measure positions
    /// only), its s forces are taken when all of `f1..fs` are present.
    pub fn from_columns(source: &str, header: &[String], cols: Vec<Vec<f64>>, model: &Model) -> Result<Recording, String> {
        let (n, s) = (model.dof(), model.num_inputs());
        let find = |name: &str| header.iter().position(|h| h.trim() == name);
        let t_col = find("t").ok_or_else(|| format!("{}: no `t` column (header: {})", source, header.join(",")))?;
        if find("q1").is_none() && find("y1").is_some() {
            return Recording::from_outputs(source, header, cols, model);
        }
        let mut q_idx = Vec::with_capacity(n);
        for i in 1..=n {
            let name = format!("q{}", i);
            q_idx.push(find(&name).ok_or_else(|| {
                format!("{}: no `{}` column; the template has {} degrees of freedom (header: {})", source, name, n, header.join(","))
            })?);
        }
        let f_idx: Option<Vec<usize>> = (1..=s).map(|r| find(&format!("f{}", r))).collect();
        let rows = cols.first().map_or(0, |c| c.len());
        let mut used = vec![t_col];
        used.extend(&q_idx);
        if let Some(fi) = &f_idx {
            used.extend(fi);
        }
        for &c in &used {
            if let Some(k) = cols[c].iter().position(|x| !x.is_finite()) {
                return Err(format!("{}: row {} column `{}` is {} (only finite numbers are accepted)", source, k + 1, header[c], cols[c][k]));
            }
        }
        if rows < 2 {
            return Err(format!("{}: {} rows; a run needs many samples", source, rows));
        }
        let t = &cols[t_col];
        let dt = t[1] - t[0];
        if !(dt > 0.0) {
            return Err(format!("{}: the time column does not increase", source));
        }
        // A gap or a non-uniform grid breaks the time-shift filters.
        for k in 1..rows {
            let step = t[k] - t[k - 1];
            if (step - dt).abs() > 1e-6 * dt + 1e-12 * t[k].abs() {
                return Err(format!(
                    "{}: gap or non-uniform sampling at row {} (t = {} s, step {} s instead of {} s); split the run there",
                    source,
                    k + 1,
                    num(t[k]),
                    num(step),
                    num(dt)
                ));
            }
        }
        let take = |c: usize| cols[c].clone();
        Ok(Recording {
            source: source.to_string(),
            dt,
            t0: t[0],
            q: q_idx.iter().map(|&c| take(c)).collect(),
            f: f_idx.map(|fi| fi.iter().map(|&c| take(c)).collect()),
        })
    }

    /// Outputs y1..yp turned into positions q = P y, P the least-squares
    /// inverse of G's position block (G must not see velocities).
    fn from_outputs(source: &str, header: &[String], cols: Vec<Vec<f64>>, model: &Model) -> Result<Recording, String> {
        let (n, p) = (model.dof(), model.num_outputs());
        let map = position_map(&model.output, n).map_err(|e| format!("{}: the run has outputs y1..y{} instead of q1..q{}, but {}", source, p, n, e))?;
        let find = |name: &str| header.iter().position(|h| h.trim() == name);
        let mut y_idx = Vec::with_capacity(p);
        for r in 1..=p {
            y_idx.push(find(&format!("y{}", r)).ok_or_else(|| {
                format!("{}: no `y{}` column; the template has {} outputs (header: {})", source, r, p, header.join(","))
            })?);
        }
        let rows = cols.first().map_or(0, |c| c.len());
        let mut h: Vec<String> = header.iter().filter(|x| !x.trim().starts_with('q') && !x.trim().starts_with('y')).cloned().collect();
        let mut c: Vec<Vec<f64>> =
            header.iter().zip(&cols).filter(|(x, _)| !x.trim().starts_with('q') && !x.trim().starts_with('y')).map(|(_, c)| c.clone()).collect();
        for &yi in &y_idx {
            if let Some(k) = cols[yi].iter().position(|x| !x.is_finite()) {
                return Err(format!("{}: row {} column `{}` is {} (only finite numbers are accepted)", source, k + 1, header[yi], cols[yi][k]));
            }
        }
        for i in 0..n {
            h.push(format!("q{}", i + 1));
            c.push((0..rows).map(|k| (0..p).map(|r| map[(i, r)] * cols[y_idx[r]][k]).sum()).collect());
        }
        Recording::from_columns(source, &h, c, model)
    }

    /// Reads a `simulate` CSV, or a `.npy` with its `X.npy.columns` header file.
    pub fn read(path: &Path, model: &Model) -> Result<Recording, String> {
        let source = path.display().to_string();
        let is_npy = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("npy"));
        let (header, cols) = if is_npy { read_npy(path)? } else { read_csv(path)? };
        Recording::from_columns(&source, &header, cols, model)
    }
}

/// P with q = P y for outputs y = G x = G_q q (G's velocity block zero,
/// G_q of rank n): P = (G_qᵀG_q)⁻¹G_qᵀ.
pub fn position_map(g: &DMatrix<f64>, n: usize) -> Result<DMatrix<f64>, String> {
    if g.ncols() != 2 * n {
        return Err(format!("G has {} columns, not 2n = {}", g.ncols(), 2 * n));
    }
    if g.columns(n, n).iter().any(|&x| x != 0.0) {
        return Err("the template's outputs (measurement.output) see velocities; identify needs positions".into());
    }
    let gq = g.columns(0, n).into_owned();
    let gtg = gq.transpose() * &gq;
    let svd = gtg.clone().svd(false, false);
    let (smax, smin) = (svd.singular_values.max(), svd.singular_values.min());
    if !(smin > 1e-12 * smax) {
        return Err("the template's outputs do not determine every position (G's position block has rank < n)".into());
    }
    let inv = gtg.try_inverse().ok_or("G's position block is singular")?;
    Ok(inv * gq.transpose())
}

fn check_size(path: &Path) -> Result<(), String> {
    let meta = std::fs::metadata(path).map_err(|e| format!("cannot read {}: {}", path.display(), e))?;
    if meta.len() > RUN_FILE_MAX_BYTES {
        return Err(format!("{}: {} bytes, more than the {} accepted", path.display(), meta.len(), RUN_FILE_MAX_BYTES));
    }
    Ok(())
}

/// CSV with a header line; columns of f64.
fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>), String> {
    check_size(path)?;
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {}", path.display(), e))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap_or("").split(',').map(|h| h.trim().to_string()).collect();
    let mut cols = vec![Vec::new(); header.len()];
    for (k, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let mut count = 0;
        for (c, field) in line.split(',').enumerate() {
            if c >= header.len() {
                count = c + 1;
                break;
            }
            let x = field.trim().parse::<f64>().map_err(|_| {
                format!("{}: row {} column `{}`: {:?} is not a number", path.display(), k + 1, header[c], field)
            })?;
            cols[c].push(x);
            count = c + 1;
        }
        if count != header.len() {
            return Err(format!("{}: row {} has {} fields, the header {}", path.display(), k + 1, count, header.len()));
        }
    }
    Ok((header, cols))
}

/// numpy v1/v2 `<f8` C-order 2-D array; column names from `X.npy.columns`.
fn read_npy(path: &Path) -> Result<(Vec<String>, Vec<Vec<f64>>), String> {
    check_size(path)?;
    let p = path.display();
    let cols_path = format!("{}.columns", path.display());
    let header_text = std::fs::read_to_string(&cols_path).map_err(|e| format!("cannot read the column names {}: {}", cols_path, e))?;
    let header: Vec<String> = header_text.lines().next().unwrap_or("").split(',').map(|h| h.trim().to_string()).collect();
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read {}: {}", p, e))?;
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(format!("{}: not a numpy .npy file", p));
    }
    let (hlen, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        v => return Err(format!("{}: unsupported .npy version {}", p, v)),
    };
    let dict = bytes.get(start..start + hlen).map(String::from_utf8_lossy).ok_or_else(|| format!("{}: truncated header", p))?;
    if !dict.contains("'descr': '<f8'") || !dict.contains("'fortran_order': False") {
        return Err(format!("{}: expected a C-order little-endian float64 array, header {}", p, dict.trim()));
    }
    let shape: Vec<usize> = dict
        .split("'shape':")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .map(|s| s.trim().trim_start_matches('(').split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_default();
    if shape.len() != 2 || shape[1] != header.len() {
        return Err(format!("{}: shape {:?} does not match the {} columns named in {}", p, shape, header.len(), cols_path));
    }
    let data = &bytes[start + hlen..];
    if data.len() != shape[0] * shape[1] * 8 {
        return Err(format!("{}: {} data bytes for shape {:?}", p, data.len(), shape));
    }
    let mut cols = vec![Vec::with_capacity(shape[0]); shape[1]];
    for (i, chunk) in data.chunks_exact(8).enumerate() {
        cols[i % shape[1]].push(f64::from_le_bytes(chunk.try_into().expect("8 bytes")));
    }
    Ok((header, cols))
}
