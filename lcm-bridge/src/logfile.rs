//! LCM log files (the lcm-logger format) read and written in Rust, for
//! `replay`: a reader that survives damage and says what it skipped, and a
//! writer that reports every failed write.
//!
//! An event is: sync word 0xEDA1DA01, event number (i64), timestamp (i64,
//! µs), channel length (i32), data length (i32), all big-endian, then the
//! channel name and the data. liblcm's reader gives up at the first bad
//! sync word; this one scans on for the next plausible event header.
//!
//! A header at offset p is *plausible* when its sync word is right, the
//! channel is 1–63 bytes (liblcm's limit) and the data at most
//! `LCM_MAX_MESSAGE_SIZE`, and the event ends inside the file. It is
//! *accepted* when, in addition, the event is followed by a sync word or
//! the end of the file — or, when it is not (the next event is damaged),
//! when no other plausible header starts inside it (a damaged length
//! would otherwise swallow the events after it). What lies between
//! accepted events is reported as skipped, with its offset and length.
//!
//! The reader only holds what it has read (the buffer grows with the
//! bytes actually in the file, never with a length the file claims).

use crate::sys;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};

/// Sync word that starts every event of an LCM log.
pub const SYNC: u32 = 0xEDA1_DA01;
const HEADER: usize = 4 + 8 + 8 + 4 + 4;
const MAX_CHANNEL: usize = sys::LCM_MAX_CHANNEL_NAME_LENGTH as usize;
const MAX_DATA: usize = sys::LCM_MAX_MESSAGE_SIZE as usize;
const CHUNK: usize = 64 * 1024;

/// One event, borrowed from the reader's buffer.
#[derive(Debug)]
pub struct EventRef<'a> {
    /// Byte offset of its sync word in the file.
    pub offset: u64,
    /// Event number from its header.
    pub eventnum: i64,
    /// µs since the epoch, from its header.
    pub timestamp: i64,
    /// Channel name bytes.
    pub channel: &'a [u8],
    /// The encoded message.
    pub data: &'a [u8],
}

/// Why a stretch of the log was skipped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SkipReason {
    /// No plausible event header (damaged sync word or header, or junk).
    NoHeader,
    /// A plausible header whose lengths run into the next event.
    BadLength,
    /// The log ends inside an event (e.g. a recorder killed mid-write).
    TruncatedTail,
}

impl SkipReason {
    /// The reason in words, for reports.
    pub fn describe(self) -> &'static str {
        match self {
            SkipReason::NoHeader => "no valid event header (damaged sync word or header)",
            SkipReason::BadLength => "event whose length runs into the next event (damaged length)",
            SkipReason::TruncatedTail => "the log ends inside an event",
        }
    }
}

/// A skipped stretch of the log.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Skipped {
    /// Byte offset of the stretch in the file.
    pub offset: u64,
    /// Its length in bytes.
    pub len: u64,
    /// Why it was skipped.
    pub reason: SkipReason,
}

/// What the reader yields next.
pub enum Item<'a> {
    /// An event.
    Event(EventRef<'a>),
    /// A stretch of the log that held no readable event.
    Skipped(Skipped),
}

/// Reads an LCM log event by event, skipping damaged stretches.
pub struct LogReader<R: Read> {
    r: R,
    buf: Vec<u8>,
    /// Start of the unconsumed bytes in `buf`.
    pos: usize,
    /// File offset of `buf[0]`.
    base: u64,
    eof: bool,
    read_error: Option<std::io::Error>,
}

fn be_i32(b: &[u8]) -> i32 {
    i32::from_be_bytes(b[..4].try_into().unwrap())
}

fn be_i64(b: &[u8]) -> i64 {
    i64::from_be_bytes(b[..8].try_into().unwrap())
}

impl<R: Read> LogReader<R> {
    /// A reader at the start of `r`.
    pub fn new(r: R) -> LogReader<R> {
        LogReader { r, buf: Vec::new(), pos: 0, base: 0, eof: false, read_error: None }
    }

    /// The read error that ended the log early, if any (the reader treats
    /// it as the end of the file).
    pub fn read_error(&self) -> Option<&std::io::Error> {
        self.read_error.as_ref()
    }

    /// Make `buf[at..at + n]` available if the file has it; false at EOF.
    fn fill(&mut self, at: usize, n: usize) -> bool {
        while self.buf.len() < at + n {
            if self.eof {
                return false;
            }
            let want = (at + n - self.buf.len()).max(CHUNK);
            match (&mut self.r).take(want as u64).read_to_end(&mut self.buf) {
                Ok(0) => self.eof = true,
                Ok(_) => {}
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    self.read_error = Some(e);
                    self.eof = true;
                }
            }
        }
        true
    }

    /// Drop consumed bytes once they are most of the buffer.
    fn compact(&mut self) {
        if self.pos > CHUNK && self.pos * 2 > self.buf.len() {
            self.buf.drain(..self.pos);
            self.base += self.pos as u64;
            self.pos = 0;
        }
    }

    fn sync_at(&mut self, at: usize) -> bool {
        self.fill(at, 4) && u32::from_be_bytes(self.buf[at..at + 4].try_into().unwrap()) == SYNC
    }

    /// Total event length if a plausible header starts at `at`.
    fn plausible_at(&mut self, at: usize) -> Option<usize> {
        if !self.sync_at(at) || !self.fill(at, HEADER) {
            return None;
        }
        let ch = be_i32(&self.buf[at + 20..]);
        let dl = be_i32(&self.buf[at + 24..]);
        if ch < 1 || ch as usize > MAX_CHANNEL || dl < 0 || dl as usize > MAX_DATA {
            return None;
        }
        let total = HEADER + ch as usize + dl as usize;
        self.fill(at, total).then_some(total)
    }

    /// Total event length if the event at `at` is accepted (module doc).
    fn accepted_at(&mut self, at: usize) -> Option<usize> {
        let total = self.plausible_at(at)?;
        let end = at + total;
        if self.sync_at(end) || !self.fill(end, 1) {
            return Some(total);
        }
        for inner in at + 1..end {
            if self.buf[inner] == 0xED && self.plausible_at(inner).is_some() {
                return None;
            }
        }
        Some(total)
    }

    /// The next event, or the next skipped stretch; None at the end.
    pub fn next_item(&mut self) -> Option<Item<'_>> {
        self.compact();
        let start = self.pos;
        if !self.fill(start, 1) {
            return None;
        }
        if let Some(total) = self.accepted_at(start) {
            self.pos = start + total;
            let b = &self.buf[start..start + total];
            let ch = be_i32(&b[20..]) as usize;
            return Some(Item::Event(EventRef {
                offset: self.base + start as u64,
                eventnum: be_i64(&b[4..]),
                timestamp: be_i64(&b[12..]),
                channel: &b[HEADER..HEADER + ch],
                data: &b[HEADER + ch..],
            }));
        }
        // A sane header (sync word, lengths in range) that was not accepted
        // has a damaged length, unless the log ends inside its event.
        let sane = self.sync_at(start) && self.fill(start, HEADER) && {
            let ch = be_i32(&self.buf[start + 20..]);
            let dl = be_i32(&self.buf[start + 24..]);
            (1..=MAX_CHANNEL as i32).contains(&ch) && (0..=MAX_DATA as i32).contains(&dl)
        };
        let tail_reason = if sane || (self.sync_at(start) && !self.fill(start, HEADER)) { SkipReason::TruncatedTail } else { SkipReason::NoHeader };
        let reason = if sane { SkipReason::BadLength } else { SkipReason::NoHeader };
        let offset = self.base + start as u64;
        // Scan forward, dropping what is behind the scan point as we go.
        let mut at = start + 1;
        loop {
            if !self.fill(at, 1) {
                let len = self.base + self.buf.len() as u64 - offset;
                self.pos = self.buf.len();
                return Some(Item::Skipped(Skipped { offset, len, reason: tail_reason }));
            }
            if self.buf[at] == 0xED && self.accepted_at(at).is_some() {
                self.pos = at;
                let len = self.base + at as u64 - offset;
                return Some(Item::Skipped(Skipped { offset, len, reason }));
            }
            at += 1;
            if at - self.pos > 2 * CHUNK {
                // Keep the buffer bounded while scanning junk.
                let keep = at - 1;
                self.buf.drain(..keep);
                self.base += keep as u64;
                at -= keep;
                self.pos = 0;
            }
        }
    }
}

/// Writes events in the lcm-logger format; each event is one write, so a
/// failed write is known to belong to that event. After a failed write the
/// file is cut back to the last whole event (where the file allows it), so
/// that it stays a valid log.
pub struct LogWriter {
    f: File,
    regular: bool,
    pos: u64,
    eventnum: i64,
    buf: Vec<u8>,
}

impl LogWriter {
    /// A writer at the start of `f` (event numbers from 0).
    pub fn new(f: File) -> std::io::Result<LogWriter> {
        let regular = f.metadata()?.is_file();
        Ok(LogWriter { f, regular, pos: 0, eventnum: 0, buf: Vec::new() })
    }

    /// Bytes written so far (the offset of the next event).
    pub fn offset(&self) -> u64 {
        self.pos
    }

    /// Appends one event; refuses an empty or over-long channel and an over-long message.
    pub fn write_event(&mut self, timestamp: i64, channel: &[u8], data: &[u8]) -> std::io::Result<()> {
        if channel.is_empty() || channel.len() > MAX_CHANNEL || data.len() > MAX_DATA {
            return Err(std::io::Error::new(std::io::ErrorKind::InvalidInput, "channel or data too long for an LCM log"));
        }
        self.buf.clear();
        self.buf.extend_from_slice(&SYNC.to_be_bytes());
        self.buf.extend_from_slice(&self.eventnum.to_be_bytes());
        self.buf.extend_from_slice(&timestamp.to_be_bytes());
        self.buf.extend_from_slice(&(channel.len() as i32).to_be_bytes());
        self.buf.extend_from_slice(&(data.len() as i32).to_be_bytes());
        self.buf.extend_from_slice(channel);
        self.buf.extend_from_slice(data);
        match self.f.write_all(&self.buf) {
            Ok(()) => {
                self.pos += self.buf.len() as u64;
                self.eventnum += 1;
                Ok(())
            }
            Err(e) => {
                if self.regular {
                    let _ = self.f.set_len(self.pos);
                    let _ = self.f.seek(SeekFrom::Start(self.pos));
                }
                Err(e)
            }
        }
    }

    /// Flush to the device (regular files; others have nothing to sync).
    pub fn finish(&mut self) -> std::io::Result<()> {
        self.f.flush()?;
        if self.regular {
            self.f.sync_all()?;
        }
        Ok(())
    }
}
