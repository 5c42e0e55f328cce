//! Logging through the importer's callback, with the categories declared in
//! modelDescription.xml.
//!
//! Rules: messages that come with a non-OK status (categories
//! logStatusWarning/Discard/Error/Fatal) are always sent, unless the
//! importer called `fmi2SetDebugLogging(.., fmi2True, n > 0, list)` with a
//! list that leaves them out. Debug categories (logEvents, logCalls) are
//! sent only while debug logging is on (`loggingOn` at instantiation or
//! `fmi2SetDebugLogging`) and the category is enabled; `loggingOn` with
//! no list enables every category. `logAll` stands for all of them.

use crate::ffi::*;
use std::ffi::CString;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Category {
    Events = 0,
    Calls = 1,
    StatusWarning = 2,
    StatusDiscard = 3,
    StatusError = 4,
    StatusFatal = 5,
}

impl Category {
    pub const ALL: [Category; 6] = [
        Category::Events,
        Category::Calls,
        Category::StatusWarning,
        Category::StatusDiscard,
        Category::StatusError,
        Category::StatusFatal,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Category::Events => "logEvents",
            Category::Calls => "logCalls",
            Category::StatusWarning => "logStatusWarning",
            Category::StatusDiscard => "logStatusDiscard",
            Category::StatusError => "logStatusError",
            Category::StatusFatal => "logStatusFatal",
        }
    }

    fn bit(self) -> u32 {
        1 << (self as u32)
    }

    fn is_status(self) -> bool {
        !matches!(self, Category::Events | Category::Calls)
    }

    /// The category of a message that comes with `status`.
    pub fn for_status(status: fmi2Status) -> Category {
        match status {
            fmi2Warning => Category::StatusWarning,
            fmi2Discard => Category::StatusDiscard,
            fmi2Fatal => Category::StatusFatal,
            _ => Category::StatusError,
        }
    }
}

const ALL_BITS: u32 = (1 << 6) - 1;
const STATUS_BITS: u32 = ALL_BITS & !(1 << Category::Events as u32) & !(1 << Category::Calls as u32);

pub struct Logger {
    callback: fmi2CallbackLogger,
    /// The FMI 3.0 logMessage callback (instances made by fmi3Instantiate*).
    callback3: crate::fmi3::ffi::fmi3LogMessageCallback,
    env: fmi2ComponentEnvironment,
    name: CString,
    /// Debug logging on (fmi2SetDebugLogging / loggingOn).
    debug: bool,
    enabled: u32,
}

impl Logger {
    pub fn new(callbacks: Option<&fmi2CallbackFunctions>, name: &str, logging_on: bool) -> Logger {
        Logger {
            callback: callbacks.and_then(|c| c.logger),
            callback3: None,
            env: callbacks.map(|c| c.componentEnvironment).unwrap_or(std::ptr::null_mut()),
            name: CString::new(name.replace('\0', "")).unwrap_or_default(),
            debug: logging_on,
            enabled: ALL_BITS,
        }
    }

    /// A logger that sends to an FMI 3.0 logMessage callback.
    pub fn new_fmi3(callback: crate::fmi3::ffi::fmi3LogMessageCallback, env: fmi2ComponentEnvironment, name: &str, logging_on: bool) -> Logger {
        Logger { callback3: callback, env, ..Logger::new(None, name, logging_on) }
    }

    pub fn enabled(&self, cat: Category) -> bool {
        if (self.callback.is_none() && self.callback3.is_none()) || self.enabled & cat.bit() == 0 {
            return false;
        }
        cat.is_status() || self.debug
    }

    /// Sends `msg` if `cat` is enabled. Never panics.
    pub fn log(&self, status: fmi2Status, cat: Category, msg: &str) {
        if !self.enabled(cat) {
            return;
        }
        let text = CString::new(msg.replace('\0', " ")).unwrap_or_default();
        let category = CString::new(cat.name()).unwrap_or_default();
        if let Some(cb3) = self.callback3 {
            // SAFETY: the importer's callback, with NUL-terminated strings
            // that live across the call (FMI 3.0 passes no format string).
            unsafe { cb3(self.env, status, category.as_ptr(), text.as_ptr()) };
            return;
        }
        let Some(cb) = self.callback else { return };
        // The message goes through "%s" so a '%' in it is never a format directive.
        unsafe { cb(self.env, self.name.as_ptr(), status, category.as_ptr(), c"%s".as_ptr(), text.as_ptr()) };
    }

    /// A message that comes with a non-OK `status`.
    pub fn status(&self, status: fmi2Status, msg: &str) {
        self.log(status, Category::for_status(status), msg);
    }

    /// fmi2SetDebugLogging. Unknown category names are an error and change nothing.
    pub fn set_debug_logging(&mut self, on: bool, names: &[&str]) -> Result<(), String> {
        let mut bits = 0u32;
        for &name in names {
            if name == "logAll" {
                bits = ALL_BITS;
                continue;
            }
            match Category::ALL.iter().find(|c| c.name() == name) {
                Some(c) => bits |= c.bit(),
                None => {
                    let known: Vec<&str> = Category::ALL.iter().map(|c| c.name()).chain(["logAll"]).collect();
                    return Err(format!("unknown log category `{}` (known: {})", name, known.join(", ")));
                }
            }
        }
        match (on, names.is_empty()) {
            (true, true) => {
                self.debug = true;
                self.enabled = ALL_BITS;
            }
            (true, false) => {
                self.debug = true;
                self.enabled = bits;
            }
            (false, true) => {
                self.debug = false;
                self.enabled = ALL_BITS;
            }
            (false, false) => {
                self.enabled &= !bits;
                if self.enabled & !STATUS_BITS == 0 {
                    self.debug = false;
                }
            }
        }
        Ok(())
    }
}
