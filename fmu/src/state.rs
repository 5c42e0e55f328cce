//! The FMU state (fmi2FMUstate): the snapshot type and its serialized
//! form, self-contained little-endian bytes.
//!
//! Layout: magic `IOBSFMU1`, GUID (u32 length + UTF-8), mode (u8),
//! start time (f64), stop-time flag (u8) + stop time (f64), internal steps
//! (u64), samples (u64), parameters, inputs/outputs and percussion sums
//! (u32 count + f64 each), contact flags (u32 count + u8 each), engine
//! state (u8 flag, u32 length + bytes from the core's save_state).

use crate::boundary::Mode;

/// A complete, pointer-free copy of an instance's state (fmi2FMUstate).
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    pub guid: String,
    pub mode: Mode,
    pub start_time: f64,
    pub stop_time: Option<f64>,
    pub steps: u64,
    pub samples: u64,
    /// Parameter values in layout order.
    pub params: Vec<f64>,
    pub io: Vec<f64>,
    pub perc: Vec<f64>,
    pub contact: Vec<bool>,
    pub engine: Option<Vec<u8>>,
}

const MAGIC: &[u8; 8] = b"IOBSFMU1";

fn put_f64s(out: &mut Vec<u8>, xs: &[f64]) {
    out.extend_from_slice(&(xs.len() as u32).to_le_bytes());
    for x in xs {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

pub fn serialize(s: &Snapshot) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&(s.guid.len() as u32).to_le_bytes());
    out.extend_from_slice(s.guid.as_bytes());
    out.push(s.mode as u8);
    out.extend_from_slice(&s.start_time.to_le_bytes());
    out.push(s.stop_time.is_some() as u8);
    out.extend_from_slice(&s.stop_time.unwrap_or(0.0).to_le_bytes());
    out.extend_from_slice(&s.steps.to_le_bytes());
    out.extend_from_slice(&s.samples.to_le_bytes());
    put_f64s(&mut out, &s.params);
    put_f64s(&mut out, &s.io);
    put_f64s(&mut out, &s.perc);
    out.extend_from_slice(&(s.contact.len() as u32).to_le_bytes());
    out.extend(s.contact.iter().map(|&c| c as u8));
    match &s.engine {
        Some(e) => {
            out.push(1);
            out.extend_from_slice(&(e.len() as u32).to_le_bytes());
            out.extend_from_slice(e);
        }
        None => out.push(0),
    }
    out
}

struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        if self.b.len() - self.pos < n {
            return Err("serialized FMU state is truncated".into());
        }
        let s = &self.b[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
    fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
    fn len(&mut self, elem: usize) -> Result<usize, String> {
        let n = self.u32()? as usize;
        if n.saturating_mul(elem) > self.b.len() - self.pos {
            return Err("serialized FMU state is truncated".into());
        }
        Ok(n)
    }
    fn f64s(&mut self) -> Result<Vec<f64>, String> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
}

pub fn deserialize(bytes: &[u8]) -> Result<Snapshot, String> {
    let mut r = Reader { b: bytes, pos: 0 };
    if r.take(8).ok() != Some(&MAGIC[..]) {
        return Err("not a serialized impactobs FMU state (bad header)".into());
    }
    let n = r.len(1)?;
    let guid = String::from_utf8(r.take(n)?.to_vec()).map_err(|_| "serialized FMU state: GUID is not UTF-8".to_string())?;
    let mode = Mode::from_u8(r.u8()?).ok_or("serialized FMU state: invalid mode")?;
    let start_time = r.f64()?;
    let has_stop = r.u8()?;
    let stop = r.f64()?;
    let stop_time = match has_stop {
        0 => None,
        1 => Some(stop),
        _ => return Err("serialized FMU state: invalid stop-time flag".into()),
    };
    let steps = r.u64()?;
    let samples = r.u64()?;
    let params = r.f64s()?;
    let io = r.f64s()?;
    let perc = r.f64s()?;
    let nc = r.len(1)?;
    let contact = r
        .take(nc)?
        .iter()
        .map(|&b| match b {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err("serialized FMU state: invalid contact flag".to_string()),
        })
        .collect::<Result<Vec<bool>, String>>()?;
    let engine = match r.u8()? {
        0 => None,
        1 => {
            let n = r.len(1)?;
            Some(r.take(n)?.to_vec())
        }
        _ => return Err("serialized FMU state: invalid engine flag".into()),
    };
    if r.pos != bytes.len() {
        return Err(format!("serialized FMU state has {} unexpected trailing bytes", bytes.len() - r.pos));
    }
    if !start_time.is_finite() || params.iter().chain(&io).chain(&perc).any(|x| !x.is_finite()) {
        return Err("serialized FMU state contains a non-finite number".into());
    }
    Ok(Snapshot { guid, mode, start_time, stop_time, steps, samples, params, io, perc, contact, engine })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_corruption() {
        let s = Snapshot {
            guid: "{abc}".into(),
            mode: Mode::StepComplete,
            start_time: 0.5,
            stop_time: Some(2.0),
            steps: 7,
            samples: 3,
            params: vec![1.0, -2.5],
            io: vec![0.1, 0.2, 0.3],
            perc: vec![0.0],
            contact: vec![true],
            engine: Some(vec![1, 2, 3]),
        };
        let b = serialize(&s);
        assert_eq!(deserialize(&b).unwrap(), s);
        for cut in 0..b.len() {
            assert!(deserialize(&b[..cut]).is_err(), "truncated at {}", cut);
        }
        let mut extra = b.clone();
        extra.push(0);
        assert!(deserialize(&extra).is_err());
        let mut bad = b.clone();
        bad[0] = b'X';
        assert!(deserialize(&bad).is_err());
    }
}
