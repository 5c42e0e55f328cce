//! Offline replay: a measurement log through the node into an estimate log.
//!
//! The input is read by [`LogReader`] (it skips damaged stretches and says
//! where), the output written by [`LogWriter`] (every failed write is
//! counted; the file is cut back to whole events). The output may not be
//! the input file (same device and inode, whatever the path): that is
//! refused before anything is written. Each estimate's event timestamp is
//! that of the input event that completed its observer step.

use crate::logfile::{Item, LogReader, LogWriter, Skipped};
use crate::node::{DropReason, Node};
use std::fs::{File, OpenOptions};
use std::io::BufReader;
use std::os::unix::fs::MetadataExt;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

/// Listed individually (stderr and summary) up to this many per kind;
/// all are counted.
const LISTED: usize = 1000;
const PRINTED: usize = 100;

/// A measurement event the node dropped.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DroppedEvent {
    /// Byte offset of the event in the input log.
    pub offset: u64,
    /// Its event number.
    pub eventnum: i64,
    /// The drop reason's name ([`crate::node::DropReason::name`]).
    pub reason: &'static str,
}

#[derive(Clone, Debug, Default)]
/// What one replay read, dropped and wrote.
pub struct ReplayReport {
    /// Size of the input log.
    pub input_bytes: u64,
    /// Events read.
    pub events: u64,
    /// Events on the measurement channel.
    pub measurements: u64,
    /// Damaged stretches skipped.
    pub skipped_regions: u64,
    /// Bytes in them.
    pub skipped_bytes: u64,
    /// The first `LISTED` (1000) skipped stretches.
    pub skipped: Vec<Skipped>,
    /// Measurement events the node dropped.
    pub dropped_events: u64,
    /// The first `LISTED` (1000) measurement events the node dropped.
    pub dropped: Vec<DroppedEvent>,
    /// Events written to the output log.
    pub written: u64,
    /// Writes that failed.
    pub write_errors: u64,
    /// Output offset and error of the first failed write.
    pub first_write_error: Option<(u64, String)>,
    /// The read error that ended the replay, if any.
    pub read_error: Option<String>,
    /// Stopped by a signal before the end of the log.
    pub stopped: bool,
}

impl ReplayReport {
    fn note_drop(&mut self, d: DroppedEvent, count: u64, quiet: bool) {
        self.dropped_events += count;
        if !quiet && self.dropped.len() < PRINTED {
            eprintln!("impactobs-lcm: replay: measurement event {} at offset {} dropped ({})", d.eventnum, d.offset, d.reason);
        }
        if self.dropped.len() < LISTED {
            self.dropped.push(d);
        }
    }

    /// Everything in the log went through: nothing skipped, dropped or
    /// unwritten, and the whole log was read.
    pub fn complete(&self) -> bool {
        self.skipped_regions == 0 && self.dropped_events == 0 && self.write_errors == 0 && self.read_error.is_none() && !self.stopped
    }

    /// What was lost, in one sentence (empty when complete).
    pub fn losses(&self) -> String {
        let mut v = Vec::new();
        if self.skipped_regions > 0 {
            v.push(format!("{} damaged byte(s) of the input skipped in {} place(s)", self.skipped_bytes, self.skipped_regions));
        }
        if self.dropped_events > 0 {
            v.push(format!("{} measurement(s) dropped", self.dropped_events));
        }
        if self.write_errors > 0 {
            v.push(format!("{} estimate(s) could not be written", self.write_errors));
        }
        if let Some(e) = &self.read_error {
            v.push(format!("reading the input failed: {}", e));
        }
        if self.stopped {
            v.push("stopped by a signal before the end of the input".into());
        }
        v.join("; ")
    }

    /// The report as one JSON object (the --summary file).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "input_bytes": self.input_bytes,
            "events": self.events,
            "measurements": self.measurements,
            "skipped_regions": self.skipped_regions,
            "skipped_bytes": self.skipped_bytes,
            "skipped": self.skipped.iter().map(|s| serde_json::json!({
                "offset": s.offset, "bytes": s.len, "why": s.reason.describe()
            })).collect::<Vec<_>>(),
            "dropped_events": self.dropped_events,
            "dropped": self.dropped.iter().map(|d| serde_json::json!({
                "offset": d.offset, "eventnum": d.eventnum, "reason": d.reason
            })).collect::<Vec<_>>(),
            "written": self.written,
            "write_errors": self.write_errors,
            "first_write_error": self.first_write_error.as_ref().map(|(o, e)| serde_json::json!({"offset": o, "error": e})),
            "read_error": self.read_error,
            "stopped": self.stopped,
            "complete": self.complete(),
        })
    }

    /// Human-readable lines for the end-of-run summary.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "replay: {} events read ({} bytes), {} measurements, {} estimates written\n",
            self.events, self.input_bytes, self.measurements, self.written
        );
        s += &format!(
            "replay: skipped {} damaged stretch(es), {} bytes; {} measurement event(s) dropped; {} write error(s)\n",
            self.skipped_regions, self.skipped_bytes, self.dropped_events, self.write_errors
        );
        if let Some((off, e)) = &self.first_write_error {
            s += &format!("replay: first write error at output offset {}: {}\n", off, e);
        }
        s
    }
}

/// Open `output` for writing, refusing when it is the file `input` is.
fn open_output(input: &File, input_path: &Path, output: &Path) -> Result<File, String> {
    let im = input.metadata().map_err(|e| format!("{}: {}", input_path.display(), e))?;
    // Not truncated yet: first make sure it is not the input.
    let f = OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(false)
        .open(output)
        .map_err(|e| format!("cannot write log {}: {}", output.display(), e))?;
    let om = f.metadata().map_err(|e| format!("{}: {}", output.display(), e))?;
    if om.dev() == im.dev() && om.ino() == im.ino() {
        return Err(format!(
            "--output {} is the input log {} (same file): replay never writes to its input; give another output file",
            output.display(),
            input_path.display()
        ));
    }
    if om.is_file() {
        f.set_len(0).map_err(|e| format!("cannot write log {}: {}", output.display(), e))?;
    }
    Ok(f)
}

/// Replay `input` through `node` into `output` (module doc). Err only for
/// what stops the replay from running at all (files, the node refusing
/// the stream); losses are in the report.
pub fn replay(
    input: &Path,
    output: &Path,
    node: &mut Node,
    in_channel: &str,
    out_channel: &str,
    stop: &AtomicBool,
    quiet: bool,
) -> Result<ReplayReport, String> {
    let inf = File::open(input).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => format!("{}: no such log file", input.display()),
        _ => format!("cannot read log {}: {}", input.display(), e),
    })?;
    if inf.metadata().map(|m| m.is_dir()).unwrap_or(false) {
        return Err(format!("cannot read log {}: it is a directory", input.display()));
    }
    let outf = open_output(&inf, input, output)?;
    let mut writer = LogWriter::new(outf).map_err(|e| format!("cannot write log {}: {}", output.display(), e))?;
    let mut reader = LogReader::new(BufReader::with_capacity(1 << 16, inf));
    let mut rep = ReplayReport::default();
    let in_ch = in_channel.as_bytes();
    let out_ch = out_channel.as_bytes();
    let mut last_ts = 0i64;
    // Offset and number of the event the node holds (node::Node::holding).
    let mut held: Option<(u64, i64)> = None;
    let write = |rep: &mut ReplayReport, writer: &mut LogWriter, ts: i64, buf: &[u8]| {
        let at = writer.offset();
        match writer.write_event(ts, out_ch, buf) {
            Ok(()) => {
                rep.written += 1;
                true
            }
            Err(e) => {
                rep.write_errors += 1;
                if rep.first_write_error.is_none() {
                    if !quiet {
                        eprintln!("impactobs-lcm: replay: cannot write to {} at offset {}: {}", output.display(), at, e);
                    }
                    rep.first_write_error = Some((at, e.to_string()));
                }
                false
            }
        }
    };
    loop {
        if stop.load(Ordering::Relaxed) {
            rep.stopped = true;
            break;
        }
        let Some(item) = reader.next_item() else { break };
        match item {
            Item::Event(ev) => {
                rep.events += 1;
                rep.input_bytes = ev.offset + (28 + ev.channel.len() + ev.data.len()) as u64;
                if ev.channel != in_ch {
                    continue;
                }
                rep.measurements += 1;
                last_ts = ev.timestamp;
                let before = node.stats().dropped;
                node.on_message(ev.data, &mut |buf| write(&mut rep, &mut writer, ev.timestamp, buf));
                if let Some(e) = node.fatal() {
                    return Err(e.to_string());
                }
                let after = node.stats().dropped;
                let mut new: [u64; 7] = std::array::from_fn(|i| after[i] - before[i]);
                // A sample held after a discontinuity and then found corrupt
                // is reported at its own offset.
                if node.dropped_held() {
                    new[DropReason::OutOfOrder as usize] -= 1;
                    if let Some((offset, eventnum)) = held.take() {
                        rep.note_drop(DroppedEvent { offset, eventnum, reason: DropReason::OutOfOrder.name() }, 1, quiet);
                    }
                }
                if let Some(r) = DropReason::ALL.iter().find(|r| new[**r as usize] > 0) {
                    let n = new.iter().sum();
                    rep.note_drop(DroppedEvent { offset: ev.offset, eventnum: ev.eventnum, reason: r.name() }, n, quiet);
                }
                if node.held_last() {
                    held = Some((ev.offset, ev.eventnum));
                } else if !node.holding() {
                    held = None;
                }
            }
            Item::Skipped(s) => {
                rep.skipped_regions += 1;
                rep.skipped_bytes += s.len;
                rep.input_bytes = s.offset + s.len;
                if rep.skipped.len() < LISTED {
                    rep.skipped.push(s);
                }
                if !quiet && rep.skipped.len() <= PRINTED {
                    eprintln!(
                        "impactobs-lcm: replay: skipped {} byte(s) of {} at offset {}: {}",
                        s.len,
                        input.display(),
                        s.offset,
                        s.reason.describe()
                    );
                }
            }
        }
    }
    if let Some(e) = reader.read_error() {
        rep.read_error = Some(e.to_string());
    }
    if rep.events == 0 && !rep.stopped {
        return Err(format!(
            "cannot read log {} (not an LCM log, or empty: no valid event in {} bytes)",
            input.display(),
            rep.input_bytes
        ));
    }
    if !rep.stopped {
        let before = node.stats().dropped;
        node.finish(&mut |buf| write(&mut rep, &mut writer, last_ts, buf));
        let after = node.stats().dropped;
        rep.dropped_events += after.iter().zip(&before).map(|(a, b)| a - b).sum::<u64>();
    }
    if let Err(e) = writer.finish() {
        rep.write_errors += 1;
        if !quiet {
            eprintln!("impactobs-lcm: replay: cannot flush {}: {}", output.display(), e);
        }
        rep.first_write_error.get_or_insert((writer.offset(), e.to_string()));
    }
    Ok(rep)
}
