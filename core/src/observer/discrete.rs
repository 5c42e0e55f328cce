//! What the discrete observers of chapter 6 (passivity (6.34)/(6.42) and
//! deadbeat) share: the stacked estimate x = (q̂, û) and their saved-state
//! layout with configuration fingerprint and checksum.

use super::api::ObserverError;
use super::state::{StateReader, StateWriter};
use crate::gains::ObserverKind;
use nalgebra::{DMatrix, DVector};

/// Writes (q̂0, û0) into x = (q̂, û); lengths other than n leave x unchanged.
pub(crate) fn set_stacked_estimate(x: &mut DVector<f64>, n: usize, q0_hat: &[f64], u0_hat: &[f64]) {
    if q0_hat.len() == n && u0_hat.len() == n {
        x.rows_mut(0, n).copy_from_slice(q0_hat);
        x.rows_mut(n, n).copy_from_slice(u0_hat);
    }
}

// ------------------------------------------------------------ state bytes
//
// The shared layout of `observer::StateWriter` (header with kind and model
// dimensions, then little-endian f64 values): dt, the configuration
// fingerprint as two 32-bit halves, the number of samples processed, the
// observer's variables, and an FNV-1a checksum (two halves) of all bytes
// before it, so a state only loads into an observer with the same model,
// gains and Δt, and damaged bytes are refused.

/// What a saved state must match besides its length.
pub(crate) struct StateId {
    pub kind: ObserverKind,
    /// (n, m, s, p) as in `observer::model_dims`.
    pub dims: [u32; 4],
    pub dt: f64,
    pub fingerprint: u64,
}

fn u64_halves(v: u64) -> [f64; 2] {
    [(v >> 32) as f64, (v & 0xffff_ffff) as f64]
}

fn from_halves(h: &[f64]) -> Option<u64> {
    let ok = |x: f64| x >= 0.0 && x <= u32::MAX as f64 && x.fract() == 0.0;
    (ok(h[0]) && ok(h[1])).then(|| ((h[0] as u64) << 32) | h[1] as u64)
}

/// Writes a discrete observer's state (see the layout above).
pub(crate) fn save_discrete_state(out: &mut Vec<u8>, id: &StateId, samples: u64, parts: &[&[f64]]) {
    let start = out.len();
    {
        let mut w = StateWriter::new(out, id.kind, id.dims);
        w.f64s(&[id.dt]).f64s(&u64_halves(id.fingerprint)).f64s(&[samples as f64]);
        for p in parts {
            w.f64s(p);
        }
    }
    let mut h = Fingerprint::new();
    h.add_bytes(&out[start..]);
    for x in u64_halves(h.finish()) {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

/// Reads a state written by [`save_discrete_state`] into `dst` (the same
/// parts in the same order); `check` may refuse the values. Everything is
/// validated before anything is copied, so a refused state changes nothing.
/// Returns the number of samples processed.
pub(crate) fn load_discrete_state(
    bytes: &[u8],
    id: &StateId,
    dst: &mut [&mut [f64]],
    check: impl Fn(&[f64]) -> Result<(), String>,
) -> Result<u64, ObserverError> {
    let bad = |s: &str| ObserverError::Config(format!("cannot load observer state: {}", s));
    let mut r = StateReader::new(bytes, id.kind, id.dims)?;
    let mut pre = [0.0; 4];
    r.f64s(&mut pre)?;
    if pre[0].to_bits() != id.dt.to_bits() {
        return Err(bad(&format!("it is for dt = {}, this observer has dt = {}", crate::model::num_exact(pre[0]), crate::model::num_exact(id.dt))));
    }
    if from_halves(&pre[1..3]) != Some(id.fingerprint) {
        return Err(bad("it comes from an observer with another model or other gains"));
    }
    let samples = pre[3];
    if !(samples >= 0.0 && samples.fract() == 0.0 && samples < 9.0e15) {
        return Err(bad("bad sample count"));
    }
    let total: usize = dst.iter().map(|d| d.len()).sum();
    let mut vals = vec![0.0; total];
    r.f64s(&mut vals)?;
    let mut sum = [0.0; 2];
    r.f64s(&mut sum)?;
    r.finish()?;
    let mut h = Fingerprint::new();
    h.add_bytes(&bytes[..bytes.len() - 16]);
    if from_halves(&sum) != Some(h.finish()) {
        return Err(bad("checksum mismatch (damaged bytes)"));
    }
    check(&vals).map_err(|e| bad(&e))?;
    let mut at = 0;
    for d in dst.iter_mut() {
        d.copy_from_slice(&vals[at..at + d.len()]);
        at += d.len();
    }
    Ok(samples as u64)
}

/// FNV-1a, 64 bit: the configuration fingerprint and the checksum of saved
/// states (corruption detection, not security).
pub(crate) struct Fingerprint(u64);

impl Fingerprint {
    pub fn new() -> Self {
        Fingerprint(0xcbf2_9ce4_8422_2325)
    }
    pub fn add_bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    pub fn add_u64(&mut self, v: u64) {
        self.add_bytes(&v.to_le_bytes());
    }
    pub fn add_f64(&mut self, v: f64) {
        self.add_u64(v.to_bits());
    }
    pub fn add_slice(&mut self, v: &[f64]) {
        self.add_u64(v.len() as u64);
        for &x in v {
            self.add_f64(x);
        }
    }
    pub fn add_matrix(&mut self, m: &DMatrix<f64>) {
        self.add_u64(m.nrows() as u64);
        self.add_slice(m.as_slice());
    }
    pub fn finish(&self) -> u64 {
        self.0
    }
}
