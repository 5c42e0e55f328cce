//! A small safe wrapper over liblcm: create with a provider URL, publish,
//! subscribe with a Rust closure, handle (with timeout), file descriptor.
//!
//! Callbacks run inside [`Lcm::handle`] on the calling thread. They are
//! called through a C trampoline that catches panics: a panicking
//! callback is not called again and the `handle` that saw it returns
//! [`LcmError::CallbackPanicked`].
//!
//! [`Lcm::publisher`] gives a [`SharedPublisher`] that other threads may
//! publish with (lcm.h: all LCM functions are internally synchronized and
//! thread-safe); the instance lives until the last of them is dropped.

use crate::sys;
use std::ffi::{c_char, c_void, CStr, CString};
use std::fmt;
use std::mem::ManuallyDrop;
use std::os::fd::RawFd;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Arc;

#[derive(Clone, Debug, PartialEq, Eq)]
/// What a liblcm call reported.
pub enum LcmError {
    /// liblcm could not create an instance for the URL.
    Create(String),
    /// Channel name with a NUL byte or longer than liblcm allows.
    BadChannel(String),
    /// `lcm_publish` failed or the message is too large (on the channel named).
    Publish(String),
    /// `lcm_subscribe` or `lcm_unsubscribe` failed (on the channel named).
    Subscribe(String),
    /// `lcm_handle` failed (for the file provider: end of the log).
    Handle,
    /// A subscription callback panicked; it has been disabled.
    CallbackPanicked(String),
}

impl fmt::Display for LcmError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LcmError::Create(u) => write!(f, "cannot create LCM instance for `{}`", u),
            LcmError::BadChannel(c) => write!(
                f,
                "bad channel name `{}` (no NUL bytes, at most {} bytes)",
                c,
                sys::LCM_MAX_CHANNEL_NAME_LENGTH
            ),
            LcmError::Publish(c) => write!(f, "publishing on `{}` failed", c),
            LcmError::Subscribe(c) => write!(f, "subscribing to `{}` failed", c),
            LcmError::Handle => write!(f, "lcm_handle failed"),
            LcmError::CallbackPanicked(c) => write!(f, "the handler of channel `{}` panicked and was disabled", c),
        }
    }
}

impl std::error::Error for LcmError {}

/// A received message, valid for the duration of the callback.
pub struct Message<'a> {
    /// Channel it arrived on.
    pub channel: &'a str,
    /// The encoded message.
    pub data: &'a [u8],
    /// Receive time (µs since the epoch) as liblcm reports it.
    pub recv_utime: i64,
}

/// Publishing from inside a callback (on the instance that received).
pub struct Publisher {
    raw: *mut sys::lcm_t,
}

impl Publisher {
    /// Publishes `data` on `channel` from inside a callback.
    pub fn publish(&self, channel: &CStr, data: &[u8]) -> Result<(), LcmError> {
        publish_raw(self.raw, channel, data)
    }
}

/// A channel name prepared once for allocation-free publishing.
pub fn channel(name: &str) -> Result<CString, LcmError> {
    if name.len() > sys::LCM_MAX_CHANNEL_NAME_LENGTH as usize || name.is_empty() {
        return Err(LcmError::BadChannel(name.to_string()));
    }
    CString::new(name).map_err(|_| LcmError::BadChannel(name.to_string()))
}

/// liblcm subscribes with a regular expression; this one matches `name` only.
pub fn exact_channel_regex(name: &str) -> String {
    name.chars()
        .map(|c| if c.is_ascii_alphanumeric() || c == '_' { c.to_string() } else { format!("\\{}", c) })
        .collect()
}

fn publish_raw(raw: *mut sys::lcm_t, channel: &CStr, data: &[u8]) -> Result<(), LcmError> {
    let len = u32::try_from(data.len()).map_err(|_| LcmError::Publish(channel.to_string_lossy().into_owned()))?;
    // SAFETY: raw is a live lcm_t; channel and data outlive the call.
    let rc = unsafe { sys::lcm_publish(raw, channel.as_ptr(), data.as_ptr() as *const c_void, len) };
    if rc != 0 {
        return Err(LcmError::Publish(channel.to_string_lossy().into_owned()));
    }
    Ok(())
}

/// One `lcm_t`, destroyed when the [`Lcm`] and every [`SharedPublisher`]
/// of it are gone.
struct Raw(*mut sys::lcm_t);

// SAFETY: lcm.h: "All LCM functions are internally synchronized and
// thread-safe"; callbacks run only inside `Lcm::handle` (&mut Lcm).
unsafe impl Send for Raw {}
unsafe impl Sync for Raw {}

impl Drop for Raw {
    fn drop(&mut self) {
        // SAFETY: the last owner. Subscriptions still registered are freed
        // here, before their states (Lcm::drop); none is called after.
        unsafe { sys::lcm_destroy(self.0) };
    }
}

/// Publishing from any thread, on the instance it came from
/// ([`Lcm::publisher`]); keeps that instance alive.
#[derive(Clone)]
pub struct SharedPublisher {
    raw: Arc<Raw>,
}

impl SharedPublisher {
    /// Publishes `data` on `channel` (allocation-free with a prepared channel).
    pub fn publish(&self, channel: &CStr, data: &[u8]) -> Result<(), LcmError> {
        publish_raw(self.raw.0, channel, data)
    }
}

type Callback = Box<dyn FnMut(&Message, &Publisher) + Send>;

struct SubState {
    channel: String,
    callback: Callback,
    panicked: bool,
    reported: bool,
}

/// Identifies a subscription of one [`Lcm`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SubscriptionId(usize);

/// One liblcm instance (`lcm_t`) and its subscriptions.
pub struct Lcm {
    raw: *mut sys::lcm_t,
    /// Owns `raw` (shared with the [`SharedPublisher`]s).
    owner: ManuallyDrop<Arc<Raw>>,
    subs: Vec<Option<(*mut sys::lcm_subscription_t, Box<SubState>)>>,
}

// SAFETY: liblcm instances may move between threads; all callbacks are Send
// and run only inside `handle`, which takes &mut self.
unsafe impl Send for Lcm {}

extern "C" fn trampoline(rbuf: *const sys::lcm_recv_buf_t, channel: *const c_char, user: *mut c_void) {
    // SAFETY: `user` is the Box<SubState> registered with this subscription;
    // it lives until after lcm_unsubscribe/lcm_destroy. liblcm passes valid
    // rbuf and channel pointers for the duration of the call.
    let state = unsafe { &mut *(user as *mut SubState) };
    if state.panicked || rbuf.is_null() {
        return;
    }
    let rb = unsafe { &*rbuf };
    let data: &[u8] = if rb.data.is_null() || rb.data_size == 0 {
        &[]
    } else {
        unsafe { std::slice::from_raw_parts(rb.data as *const u8, rb.data_size as usize) }
    };
    let ch = if channel.is_null() { "" } else { unsafe { CStr::from_ptr(channel) }.to_str().unwrap_or("") };
    let msg = Message { channel: ch, data, recv_utime: rb.recv_utime };
    let publisher = Publisher { raw: rb.lcm };
    let cb = &mut state.callback;
    if catch_unwind(AssertUnwindSafe(|| cb(&msg, &publisher))).is_err() {
        state.panicked = true;
    }
}

impl Lcm {
    /// `url`: e.g. `udpm://239.255.76.67:7667?ttl=0`, `memq://`,
    /// `file:///path/log?mode=r&speed=0`, `file:///path/log?mode=w`.
    /// An empty URL means liblcm's default (LCM_DEFAULT_URL or udpm).
    pub fn new(url: &str) -> Result<Lcm, LcmError> {
        let c = CString::new(url).map_err(|_| LcmError::Create(url.to_string()))?;
        // SAFETY: c is a valid C string; NULL selects the default provider.
        let raw = unsafe { sys::lcm_create(if url.is_empty() { std::ptr::null() } else { c.as_ptr() }) };
        if raw.is_null() {
            return Err(LcmError::Create(url.to_string()));
        }
        Ok(Lcm { raw, owner: ManuallyDrop::new(Arc::new(Raw(raw))), subs: Vec::new() })
    }

    /// Publishes `data` on `channel`.
    pub fn publish(&self, channel: &CStr, data: &[u8]) -> Result<(), LcmError> {
        publish_raw(self.raw, channel, data)
    }

    /// A publisher for other threads (module doc).
    pub fn publisher(&self) -> SharedPublisher {
        SharedPublisher { raw: Arc::clone(&*self.owner) }
    }

    /// Convenience form that allocates the channel name.
    pub fn publish_str(&self, name: &str, data: &[u8]) -> Result<(), LcmError> {
        self.publish(&channel(name)?, data)
    }

    /// Subscribe `callback` to a channel (a regular expression for liblcm).
    pub fn subscribe<F>(&mut self, channel_re: &str, callback: F) -> Result<SubscriptionId, LcmError>
    where
        F: FnMut(&Message, &Publisher) + Send + 'static,
    {
        let c = CString::new(channel_re).map_err(|_| LcmError::BadChannel(channel_re.to_string()))?;
        let mut state = Box::new(SubState {
            channel: channel_re.to_string(),
            callback: Box::new(callback),
            panicked: false,
            reported: false,
        });
        let user = &mut *state as *mut SubState as *mut c_void;
        // SAFETY: the boxed state stays at a fixed address while subscribed.
        let sub = unsafe { sys::lcm_subscribe(self.raw, c.as_ptr(), Some(trampoline), user) };
        if sub.is_null() {
            return Err(LcmError::Subscribe(channel_re.to_string()));
        }
        self.subs.push(Some((sub, state)));
        Ok(SubscriptionId(self.subs.len() - 1))
    }

    /// Messages liblcm queues for this subscription before dropping (default 30).
    pub fn set_queue_capacity(&mut self, id: SubscriptionId, n: i32) -> Result<(), LcmError> {
        let Some(Some((sub, st))) = self.subs.get(id.0) else {
            return Err(LcmError::Subscribe(format!("subscription #{}", id.0)));
        };
        // SAFETY: sub is a live subscription of self.raw.
        if unsafe { sys::lcm_subscription_set_queue_capacity(*sub, n) } != 0 {
            return Err(LcmError::Subscribe(st.channel.clone()));
        }
        Ok(())
    }

    /// Ends a subscription made by `subscribe`.
    pub fn unsubscribe(&mut self, id: SubscriptionId) -> Result<(), LcmError> {
        let Some(slot) = self.subs.get_mut(id.0) else {
            return Err(LcmError::Subscribe(format!("subscription #{}", id.0)));
        };
        if let Some((sub, st)) = slot.take() {
            // SAFETY: sub belongs to self.raw; st is dropped only afterwards.
            if unsafe { sys::lcm_unsubscribe(self.raw, sub) } != 0 {
                *slot = Some((sub, st));
                return Err(LcmError::Subscribe("unsubscribe".into()));
            }
        }
        Ok(())
    }

    /// Wait for and dispatch one message.
    pub fn handle(&mut self) -> Result<(), LcmError> {
        // SAFETY: self.raw is live; callbacks are the trampoline.
        let rc = unsafe { sys::lcm_handle(self.raw) };
        self.check_panics()?;
        if rc != 0 {
            return Err(LcmError::Handle);
        }
        Ok(())
    }

    /// Dispatch one message if one arrives within `timeout_ms` (negative:
    /// wait forever). Ok(false) on timeout or when a signal interrupted
    /// the wait, so callers can check their stop flag.
    pub fn handle_timeout(&mut self, timeout_ms: i32) -> Result<bool, LcmError> {
        let mut pfd = libc::pollfd { fd: self.fileno(), events: libc::POLLIN, revents: 0 };
        // SAFETY: one valid pollfd.
        let rc = unsafe { libc::poll(&mut pfd, 1, timeout_ms) };
        if rc < 0 {
            if std::io::Error::last_os_error().kind() == std::io::ErrorKind::Interrupted {
                return Ok(false);
            }
            return Err(LcmError::Handle);
        }
        if rc == 0 {
            return Ok(false);
        }
        self.handle()?;
        Ok(true)
    }

    /// File descriptor that becomes readable when a message is ready.
    pub fn fileno(&self) -> RawFd {
        // SAFETY: self.raw is live.
        unsafe { sys::lcm_get_fileno(self.raw) }
    }

    fn check_panics(&mut self) -> Result<(), LcmError> {
        for (_, st) in self.subs.iter_mut().flatten() {
            if st.panicked && !st.reported {
                st.reported = true;
                return Err(LcmError::CallbackPanicked(st.channel.clone()));
            }
        }
        Ok(())
    }
}

impl Drop for Lcm {
    fn drop(&mut self) {
        if Arc::strong_count(&*self.owner) > 1 {
            // A SharedPublisher keeps the instance: end the subscriptions
            // before their states go (no callback runs after this, as
            // only `handle` dispatches).
            for (sub, _) in self.subs.iter().flatten() {
                // SAFETY: sub is a live subscription of self.raw.
                unsafe { sys::lcm_unsubscribe(self.raw, *sub) };
            }
        }
        // Otherwise dropping `owner` destroys the instance first (which
        // frees the subscriptions), then the states go.
        // SAFETY: `owner` is not used after this.
        unsafe { ManuallyDrop::drop(&mut self.owner) };
        self.subs.clear();
    }
}
