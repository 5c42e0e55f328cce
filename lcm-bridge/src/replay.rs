//! Offline replay: a measurement log through the node into an estimate log.
//!
//! The input is read by [`LogReader`] (it skips damaged stretches and says
//! where), the output written by [`LogWriter`] (every failed write is
//! counted; the file is cut back to whole events). The input must be a
//! regular file (a device such as `/dev/zero` never ends). The output may
//! not be the input file (same device and inode, whatever the path), and
//! an existing output is replaced only when the replay ran through
//! ([`crate::outfile`]). Each estimate's event timestamp is that of the
//! input event that completed its observer step.
//!
//! Events on other channels are counted by name; those whose name is a
//! near miss of the measurement channel (other case, surrounding blanks or
//! NULs, or at most [`NEAR_MISS_EDITS`] edits) count as losses.

use crate::logfile::{Item, LogReader, LogWriter, Skipped};
use crate::node::{Node, PERIOD_SAMPLES};
use crate::outfile::{self, Pending};
use std::io::BufReader;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

/// A channel name this many edits (or fewer) from the measurement
/// channel's is a near miss (one edit per 8 characters of it, at most).
pub const NEAR_MISS_EDITS: usize = 2;
/// Other channels listed by name (all are counted).
const CHANNELS_LISTED: usize = 16;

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
    /// Events on other channels.
    pub other_channels: u64,
    /// The first `CHANNELS_LISTED` (16) other channel names, with their
    /// event counts and whether they are near misses of the measurement
    /// channel.
    pub channels: Vec<(String, u64, bool)>,
    /// Events on near-miss channel names (losses).
    pub near_misses: u64,
    /// Samples missing in utime gaps and stream restarts (the node's).
    pub missed_samples: u64,
    /// Stream restarts (the node's).
    pub restarts: u64,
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
        self.skipped_regions == 0
            && self.dropped_events == 0
            && self.write_errors == 0
            && self.read_error.is_none()
            && !self.stopped
            && self.near_misses == 0
            && self.missed_samples == 0
            && self.restarts == 0
    }

    fn note_channel(&mut self, ch: &[u8], in_ch: &[u8]) {
        self.other_channels += 1;
        let near = near_miss(ch, in_ch);
        if near {
            self.near_misses += 1;
        }
        let name = String::from_utf8_lossy(ch);
        if let Some(c) = self.channels.iter_mut().find(|c| c.0 == name) {
            c.1 += 1;
        } else if self.channels.len() < CHANNELS_LISTED {
            self.channels.push((name.into_owned(), 1, near));
        }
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
        if self.near_misses > 0 {
            let names: Vec<String> = self.channels.iter().filter(|c| c.2).map(|c| format!("{:?}", c.0)).collect();
            v.push(format!("{} event(s) on channel(s) {} that nearly match the measurement channel (not used)", self.near_misses, names.join(", ")));
        }
        if self.missed_samples > 0 {
            v.push(format!("{} sample(s) missing in utime gaps", self.missed_samples));
        }
        if self.restarts > 0 {
            v.push(format!("{} stream restart(s) (utime went back)", self.restarts));
        }
        if let Some(e) = &self.read_error {
            v.push(format!("reading the input failed: {}", e));
        }
        if self.stopped {
            v.push("stopped by a signal before the end of the input (nothing written to the output)".into());
        }
        v.join("; ")
    }

    /// The report as one JSON object (the --summary file).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::json!({
            "input_bytes": self.input_bytes,
            "events": self.events,
            "measurements": self.measurements,
            "other_channels": self.other_channels,
            "channels": self.channels.iter().map(|(n, c, near)| serde_json::json!({"name": n, "events": c, "near_miss": near})).collect::<Vec<_>>(),
            "near_misses": self.near_misses,
            "missed_samples": self.missed_samples,
            "restarts": self.restarts,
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
        if self.other_channels > 0 {
            let names: Vec<String> = self.channels.iter().map(|(n, c, near)| format!("{:?} {}{}", n, c, if *near { " (near miss)" } else { "" })).collect();
            s += &format!("replay: events on other channels: {} ({})\n", self.other_channels, names.join(", "));
        }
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

/// Whether channel `ch` nearly matches `want` (module doc).
pub fn near_miss(ch: &[u8], want: &[u8]) -> bool {
    let trim = |b: &[u8]| -> String {
        let s = String::from_utf8_lossy(b);
        s.trim_matches(|c: char| c.is_whitespace() || c == '\0').to_ascii_lowercase()
    };
    let (a, b) = (trim(ch), trim(want));
    a == b || strsim::levenshtein(&a, &b) <= NEAR_MISS_EDITS.min(b.len() / 8)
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
    let inf = outfile::open_regular(input, "log file")?;
    outfile::check_distinct(&[("--input", input)], &[("--output", output)])?;
    let (pending, outf) = Pending::create(output)?;
    let mut writer = LogWriter::new(outf).map_err(|e| format!("cannot write log {}: {}", output.display(), e))?;
    let mut reader = LogReader::new(BufReader::with_capacity(1 << 16, inf));
    let mut rep = ReplayReport::default();
    let in_ch = in_channel.as_bytes();
    let out_ch = out_channel.as_bytes();
    let mut last_ts = 0i64;
    // (offset, eventnum) of the last measurement events, for drops of
    // samples the node held (tags are offsets).
    const RECENT: usize = 2 * PERIOD_SAMPLES;
    let mut recent = [(u64::MAX, 0i64); RECENT];
    let mut n_meas = 0usize;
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
    let drain = |rep: &mut ReplayReport, node: &mut Node, recent: &[(u64, i64)]| {
        node.drain_drops(|d| {
            let eventnum = recent.iter().find(|r| r.0 == d.tag).map_or(-1, |r| r.1);
            rep.note_drop(DroppedEvent { offset: d.tag, eventnum, reason: d.reason.name() }, d.count, quiet);
        });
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
                    rep.note_channel(ev.channel, in_ch);
                    continue;
                }
                rep.measurements += 1;
                last_ts = ev.timestamp;
                recent[n_meas % RECENT] = (ev.offset, ev.eventnum);
                n_meas += 1;
                node.on_message_tagged(ev.data, ev.offset, &mut |buf| write(&mut rep, &mut writer, ev.timestamp, buf));
                drain(&mut rep, node, &recent);
                if let Some(e) = node.fatal() {
                    return Err(e.to_string());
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
    if rep.measurements == 0 && !rep.stopped {
        let nearest = rep.channels.iter().min_by_key(|c| strsim::levenshtein(&c.0, in_channel)).map(|c| c.0.clone()).unwrap_or_default();
        return Err(format!(
            "log {} has no event on the measurement channel {:?} ({} event(s) on other channels; nearest name {:?}; see --in)",
            input.display(),
            in_channel,
            rep.other_channels,
            nearest
        ));
    }
    if rep.stopped {
        // Not run through: the temporary is removed, an existing output kept.
        return Ok(rep);
    }
    node.finish(&mut |buf| write(&mut rep, &mut writer, last_ts, buf));
    drain(&mut rep, node, &recent);
    if let Some(e) = node.fatal() {
        return Err(e.to_string());
    }
    if let Err(e) = writer.finish() {
        rep.write_errors += 1;
        if !quiet {
            eprintln!("impactobs-lcm: replay: cannot flush {}: {}", output.display(), e);
        }
        rep.first_write_error.get_or_insert((writer.offset(), e.to_string()));
    }
    rep.missed_samples = node.stats().missed;
    rep.restarts = node.stats().restarts;
    drop(writer);
    pending.commit()?;
    Ok(rep)
}
