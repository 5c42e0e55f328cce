//! liblcm's event-log API (the format lcm-logger writes and lcm-logplayer
//! reads), for reading and writing logs without an LCM instance.

use crate::sys;
use std::ffi::{c_void, CStr, CString};
use std::path::Path;

/// One logged message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Event {
    /// Event number as written in the log.
    pub eventnum: i64,
    /// µs since the epoch.
    pub timestamp: i64,
    /// Channel name.
    pub channel: String,
    /// The encoded message.
    pub data: Vec<u8>,
}

/// An LCM log file opened through liblcm's eventlog API.
pub struct EventLog {
    raw: *mut sys::lcm_eventlog_t,
}

// SAFETY: the log is a FILE* owned by this value alone.
unsafe impl Send for EventLog {}

impl EventLog {
    fn open_mode(path: &Path, mode: &str) -> std::io::Result<EventLog> {
        let p = CString::new(path.as_os_str().as_encoded_bytes())
            .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidInput, "path contains NUL"))?;
        let m = CString::new(mode).unwrap();
        // SAFETY: valid C strings.
        let raw = unsafe { sys::lcm_eventlog_create(p.as_ptr(), m.as_ptr()) };
        if raw.is_null() {
            let e = std::io::Error::last_os_error();
            return Err(std::io::Error::new(e.kind(), format!("cannot open log {}: {}", path.display(), e)));
        }
        Ok(EventLog { raw })
    }

    /// Opens a log for reading.
    pub fn open(path: impl AsRef<Path>) -> std::io::Result<EventLog> {
        Self::open_mode(path.as_ref(), "r")
    }

    /// Creates (or truncates) a log for writing.
    pub fn create(path: impl AsRef<Path>) -> std::io::Result<EventLog> {
        Self::open_mode(path.as_ref(), "w")
    }

    /// The next event, or None at the end of the log (or at a corrupt tail).
    pub fn read_next(&mut self) -> Option<Event> {
        // SAFETY: self.raw is open for reading; the event is freed below.
        let ev = unsafe { sys::lcm_eventlog_read_next_event(self.raw) };
        if ev.is_null() {
            return None;
        }
        let e = unsafe { &*ev };
        let channel = if e.channel.is_null() {
            String::new()
        } else {
            unsafe { CStr::from_ptr(e.channel) }.to_string_lossy().into_owned()
        };
        let data = if e.data.is_null() || e.datalen <= 0 {
            Vec::new()
        } else {
            unsafe { std::slice::from_raw_parts(e.data as *const u8, e.datalen as usize) }.to_vec()
        };
        let out = Event { eventnum: e.eventnum, timestamp: e.timestamp, channel, data };
        unsafe { sys::lcm_eventlog_free_event(ev) };
        Some(out)
    }

    /// Append an event (its eventnum is assigned by liblcm).
    pub fn write(&mut self, timestamp: i64, channel: &str, data: &[u8]) -> std::io::Result<()> {
        let ch = CString::new(channel)
            .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidInput, "channel contains NUL"))?;
        let mut ev = sys::lcm_eventlog_event_t {
            eventnum: 0,
            timestamp,
            channellen: channel.len() as i32,
            datalen: data.len() as i32,
            channel: ch.as_ptr() as *mut _,
            data: data.as_ptr() as *mut c_void,
        };
        // SAFETY: ev points at live buffers; liblcm only reads them.
        if unsafe { sys::lcm_eventlog_write_event(self.raw, &mut ev) } != 0 {
            return Err(std::io::Error::other("lcm_eventlog_write_event failed"));
        }
        Ok(())
    }

    /// All events of a log.
    pub fn read_all(path: impl AsRef<Path>) -> std::io::Result<Vec<Event>> {
        let mut log = EventLog::open(path)?;
        let mut v = Vec::new();
        while let Some(e) = log.read_next() {
            v.push(e);
        }
        Ok(v)
    }
}

impl Drop for EventLog {
    fn drop(&mut self) {
        // SAFETY: closes the FILE* once.
        unsafe { sys::lcm_eventlog_destroy(self.raw) };
    }
}
