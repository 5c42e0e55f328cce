//! The byte layout of saved observer states (see the module docs of
//! [`crate::observer`], "Saved state").

use super::api::ObserverError;
use crate::gains::ObserverKind;

const STATE_MAGIC: &[u8; 4] = b"IOBS";
const STATE_VERSION: u8 = 1;
const STATE_HEADER_LEN: usize = 4 + 1 + 1 + 2 + 16;

/// Writes an observer state: header `IOBS`, format version (u8), kind
/// (u8), two reserved zero bytes, n, m, s, p (u32 each), then the values
/// appended with [`StateWriter::f64s`] / [`StateWriter::flag`], all
/// little-endian.
pub struct StateWriter<'a> {
    out: &'a mut Vec<u8>,
}

impl<'a> StateWriter<'a> {
    /// Writes the header for an observer of `kind` with model dimensions `dims`.
    pub fn new(out: &'a mut Vec<u8>, kind: ObserverKind, dims: [u32; 4]) -> StateWriter<'a> {
        out.extend_from_slice(STATE_MAGIC);
        out.push(STATE_VERSION);
        out.push(kind as u8);
        out.extend_from_slice(&[0, 0]);
        for d in dims {
            out.extend_from_slice(&d.to_le_bytes());
        }
        StateWriter { out }
    }
    /// Appends values.
    pub fn f64s(&mut self, xs: &[f64]) -> &mut Self {
        for x in xs {
            self.out.extend_from_slice(&x.to_le_bytes());
        }
        self
    }
    /// Appends a flag (one byte, 0 or 1).
    pub fn flag(&mut self, b: bool) -> &mut Self {
        self.out.push(b as u8);
        self
    }
    /// Small codes (e.g. a contact solver's warm start), one byte each.
    pub fn codes(&mut self, c: &[u8]) -> &mut Self {
        self.out.extend_from_slice(c);
        self
    }
}

/// Reads what [`StateWriter`] wrote, checking every field.
pub struct StateReader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> StateReader<'a> {
    /// Checks the header against the expected kind and dimensions.
    pub fn new(bytes: &'a [u8], kind: ObserverKind, dims: [u32; 4]) -> Result<StateReader<'a>, ObserverError> {
        let bad = |m: String| ObserverError::Config(format!("cannot load observer state: {}", m));
        if bytes.len() < STATE_HEADER_LEN || &bytes[..4] != STATE_MAGIC {
            return Err(bad("not an impactobs observer state (bad header)".into()));
        }
        if bytes[4] != STATE_VERSION {
            return Err(bad(format!("format version {} is not supported (expected {})", bytes[4], STATE_VERSION)));
        }
        if bytes[5] != kind as u8 {
            let saved = ObserverKind::from_index(bytes[5] as i64).map(|k| k.name()).unwrap_or("unknown");
            return Err(bad(format!("it was saved by a {} observer, this is {}", saved, kind.name())));
        }
        let mut saved = [0u32; 4];
        for (i, d) in saved.iter_mut().enumerate() {
            let o = 8 + 4 * i;
            *d = u32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
        }
        if saved != dims {
            return Err(bad(format!(
                "model dimensions (n, m, s, p) = {:?} differ from this observer's {:?}",
                saved, dims
            )));
        }
        Ok(StateReader { bytes, pos: STATE_HEADER_LEN })
    }
    /// Reads `xs.len()` values, refusing non-finite ones.
    pub fn f64s(&mut self, xs: &mut [f64]) -> Result<&mut Self, ObserverError> {
        let need = 8 * xs.len();
        if self.bytes.len() < self.pos + need {
            return Err(ObserverError::Config("cannot load observer state: it is truncated".into()));
        }
        for x in xs.iter_mut() {
            let mut b = [0u8; 8];
            b.copy_from_slice(&self.bytes[self.pos..self.pos + 8]);
            *x = f64::from_le_bytes(b);
            self.pos += 8;
            if !x.is_finite() {
                return Err(ObserverError::Config("cannot load observer state: it contains a non-finite number".into()));
            }
        }
        Ok(self)
    }
    /// Reads a flag byte (0 or 1).
    pub fn flag(&mut self) -> Result<bool, ObserverError> {
        if self.bytes.len() <= self.pos {
            return Err(ObserverError::Config("cannot load observer state: it is truncated".into()));
        }
        let b = self.bytes[self.pos];
        self.pos += 1;
        match b {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(ObserverError::Config("cannot load observer state: a flag byte is neither 0 nor 1".into())),
        }
    }
    /// Reads `c.len()` code bytes (validated by the caller).
    pub fn codes(&mut self, c: &mut [u8]) -> Result<&mut Self, ObserverError> {
        if self.bytes.len() < self.pos + c.len() {
            return Err(ObserverError::Config("cannot load observer state: it is truncated".into()));
        }
        c.copy_from_slice(&self.bytes[self.pos..self.pos + c.len()]);
        self.pos += c.len();
        Ok(self)
    }
    /// Fails if bytes are left over.
    pub fn finish(&self) -> Result<(), ObserverError> {
        if self.pos != self.bytes.len() {
            return Err(ObserverError::Config(format!(
                "cannot load observer state: {} unexpected trailing bytes",
                self.bytes.len() - self.pos
            )));
        }
        Ok(())
    }
}
