//! `--dump DIR`: the truth, the measurement streams and every row's
//! estimates as CSV (header line with the column names, full double
//! precision), written while the run streams, so a user can replay or
//! re-evaluate them.
//!
//! - `truth_dt{Δt}.csv`: `t,q1..qn,u1..un` at every sample of that stream;
//! - `measurements_dt{Δt}.csv`: `t,y1..yp,f1..fs,contact1..contactm`
//!   (contact 0/1: contact during (t_{k−1}, t_k]), what the observers read;
//! - `estimates_{observer}[_{objective}]_dt{Δt}.csv`: `t,q_hat1..,u_hat1..`,
//!   t the instant the estimate refers to (its estimate offset applied).
//!
//! `--dump-lcm DIR`: `measurements_dt{Δt}.lcmlog`, the same measurements
//! as `measurement_t` events (lcm-logger format, channel
//! IMPACTOBS_MEASUREMENT, utime and event time = t in µs), which
//! `impactobs-lcm replay` reads.

use impactobs_lcm::logfile::LogWriter;
use impactobs_lcm::types::Measurement;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

pub struct Csv {
    w: BufWriter<File>,
    fmt: zmij::Buffer,
    path: PathBuf,
}

impl Csv {
    /// The file name of the dump `stem`.
    pub fn file_name(stem: &str) -> String {
        format!("{}.csv", stem)
    }

    /// Writes to `write_to` (a temporary of the output policy) the dump
    /// shown as `path`.
    pub fn create(write_to: &Path, path: PathBuf, header: &[String]) -> Result<Csv, String> {
        let f = File::create(write_to).map_err(|e| format!("cannot create {}: {}", path.display(), e))?;
        let mut c = Csv { w: BufWriter::new(f), fmt: zmij::Buffer::new(), path };
        c.w.write_all(header.join(",").as_bytes()).and_then(|_| c.w.write_all(b"\n")).map_err(|e| c.err(e))?;
        Ok(c)
    }

    fn err(&self, e: std::io::Error) -> String {
        format!("cannot write {}: {}", self.path.display(), e)
    }

    /// One line: t, then each slice's values.
    pub fn line(&mut self, t: f64, parts: &[&[f64]]) -> Result<(), String> {
        self.line_open(t, parts)?;
        self.w.write_all(b"\n").map_err(|e| self.err(e))
    }

    /// Like [`Csv::line`] with contact flags as 0/1 at the end.
    pub fn line_flags(&mut self, t: f64, parts: &[&[f64]], flags: &[bool]) -> Result<(), String> {
        self.line_open(t, parts)?;
        for &c in flags {
            self.w.write_all(if c { b",1" } else { b",0" }).map_err(|e| self.err(e))?;
        }
        self.w.write_all(b"\n").map_err(|e| self.err(e))
    }

    fn line_open(&mut self, t: f64, parts: &[&[f64]]) -> Result<(), String> {
        let mut res = self.w.write_all(self.fmt.format(t).as_bytes());
        for x in parts.iter().flat_map(|p| p.iter()) {
            res = res.and_then(|_| self.w.write_all(b",")).and_then(|_| self.w.write_all(self.fmt.format(*x).as_bytes()));
        }
        res.map_err(|e| self.err(e))
    }

    pub fn finish(mut self) -> Result<String, String> {
        self.w.flush().map_err(|e| self.err(e))?;
        Ok(self.path.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default())
    }
}

/// Column names `prefix1..prefixN`.
pub fn names(prefix: &str, count: usize) -> Vec<String> {
    (1..=count).map(|i| format!("{}{}", prefix, i)).collect()
}

/// The header of an estimates file for n DOF.
pub fn estimate_header(n: usize) -> Vec<String> {
    let mut h = vec!["t".to_string()];
    h.extend(names("q_hat", n));
    h.extend(names("u_hat", n));
    h
}

/// The channel `impactobs-lcm` reads by default.
pub const MEASUREMENT_CHANNEL: &str = "IMPACTOBS_MEASUREMENT";

/// One stream's measurements as an LCM log of `measurement_t`.
pub struct LcmLog {
    w: LogWriter,
    msg: Measurement,
    buf: Vec<u8>,
    path: PathBuf,
}

impl LcmLog {
    /// The file name of the log of `stem`.
    pub fn file_name(stem: &str) -> String {
        format!("{}.lcmlog", stem)
    }

    /// Writes to `write_to` (a temporary of the output policy) the log shown as `path`.
    pub fn create(write_to: &Path, path: PathBuf, p: usize, s: usize, m: usize) -> Result<LcmLog, String> {
        let f = File::create(write_to).map_err(|e| format!("cannot create {}: {}", path.display(), e))?;
        let w = LogWriter::new(f).map_err(|e| format!("cannot write {}: {}", path.display(), e))?;
        let msg = Measurement { num_outputs: p as i32, y: vec![0.0; p], num_inputs: s as i32, f: vec![0.0; s], num_contacts: m as i32, contact: vec![false; m], ..Default::default() };
        Ok(LcmLog { w, msg, buf: Vec::new(), path })
    }

    /// One sample taken at t (s).
    pub fn sample(&mut self, t: f64, y: &[f64], f: &[f64], contact: &[bool]) -> Result<(), String> {
        self.msg.utime = (t * 1e6).round() as i64;
        self.msg.y.copy_from_slice(y);
        self.msg.f.copy_from_slice(f);
        self.msg.contact.copy_from_slice(contact);
        self.buf.clear();
        self.msg.encode_into(&mut self.buf).map_err(|e| format!("cannot encode a measurement for {}: {:?}", self.path.display(), e))?;
        self.w.write_event(self.msg.utime, MEASUREMENT_CHANNEL.as_bytes(), &self.buf).map_err(|e| format!("cannot write {}: {}", self.path.display(), e))
    }

    pub fn finish(mut self) -> Result<String, String> {
        self.w.finish().map_err(|e| format!("cannot write {}: {}", self.path.display(), e))?;
        Ok(self.path.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default())
    }
}
