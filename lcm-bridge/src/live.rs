//! The live node's message path. liblcm 1.3.1 drops messages from a full
//! subscription queue and counts them nowhere (they showed only as utime
//! gaps). So liblcm's callback here only copies each measurement into
//! the node's own bounded queue ([`MessageQueue`]: `--queue-capacity`
//! messages may wait), and a worker thread steps the observer on them and
//! publishes the estimates ([`Live`]). A message that finds the queue
//! full is dropped on arrival and counted
//! ([`DropReason::QueueFull`](crate::node::DropReason::QueueFull)), so
//! `received = used + unstepped + dropped` holds for every message liblcm
//! delivered. liblcm's own queue is set to [`LIBLCM_QUEUE`], which it
//! never reaches: the callback only copies.
//!
//! The worker's path allocates nothing: buffers are recycled (the
//! callback allocates while the pool grows to the capacity, and for
//! messages larger than any before). A panicking worker ends the run with
//! an error naming the panic ([`Live::stop`]); the node's counters stay
//! readable.

use crate::lcm::{self, Lcm, LcmError, SharedPublisher, SubscriptionId};
use crate::node::Node;
use std::collections::VecDeque;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;

/// liblcm's subscription queue for the live node: more than the node's
/// own queue can ever hold, so liblcm never drops silently.
pub const LIBLCM_QUEUE: i32 = i32::MAX;

/// Buffers larger than this (a hostile or wrong-type message; a
/// measurement_t is a few hundred bytes) are freed after use, not kept.
const KEEP_BYTES: usize = 64 << 10;
/// First size of a buffer.
const BUFFER_BYTES: usize = 256;

struct Inner {
    waiting: VecDeque<Vec<u8>>,
    /// Buffers not in use; its capacity is at least `buffers`.
    free: Vec<Vec<u8>>,
    /// Buffers made so far (waiting, free, or with the consumer).
    buffers: usize,
    /// Messages dropped because the queue was full, not yet taken.
    full: u64,
    closed: bool,
}

/// A bounded queue of raw messages that counts what it refuses (module doc).
pub struct MessageQueue {
    inner: Mutex<Inner>,
    ready: Condvar,
    capacity: usize,
}

impl MessageQueue {
    /// A queue on which at most `capacity` (at least 1) messages wait.
    pub fn new(capacity: usize) -> MessageQueue {
        let capacity = capacity.max(1);
        MessageQueue {
            inner: Mutex::new(Inner {
                waiting: VecDeque::with_capacity(capacity.min(1 << 12)),
                free: Vec::new(),
                buffers: 0,
                full: 0,
                closed: false,
            }),
            ready: Condvar::new(),
            capacity,
        }
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // Nothing under this lock can panic half-way through an update.
        self.inner.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Queues a copy of `data`; false (and counted) when the queue is full
    /// or closed.
    pub fn push(&self, data: &[u8]) -> bool {
        let mut q = self.lock();
        if q.closed || q.waiting.len() >= self.capacity {
            q.full = q.full.saturating_add(1);
            return false;
        }
        let mut buf = match q.free.pop() {
            Some(b) => b,
            None => {
                q.buffers += 1;
                let n = q.buffers;
                // The consumer returns buffers without growing `free`.
                q.free.reserve(n);
                Vec::with_capacity(BUFFER_BYTES.max(data.len()))
            }
        };
        buf.clear();
        buf.extend_from_slice(data);
        q.waiting.push_back(buf);
        drop(q);
        self.ready.notify_one();
        true
    }

    /// The next message and the number of messages refused since the last
    /// call; waits while the queue is empty. None once it is closed and
    /// empty.
    pub fn pop(&self) -> Option<(Vec<u8>, u64)> {
        let mut q = self.lock();
        loop {
            if let Some(b) = q.waiting.pop_front() {
                let full = std::mem::take(&mut q.full);
                return Some((b, full));
            }
            if q.closed {
                return None;
            }
            q = self.ready.wait(q).unwrap_or_else(PoisonError::into_inner);
        }
    }

    /// Gives a buffer from [`MessageQueue::pop`] back for reuse.
    pub fn recycle(&self, buf: Vec<u8>) {
        let mut q = self.lock();
        if buf.capacity() > KEEP_BYTES || q.free.len() >= q.free.capacity() {
            q.buffers -= 1;
            drop(q);
            drop(buf);
            return;
        }
        q.free.push(buf);
    }

    /// Messages refused and not yet reported by [`MessageQueue::pop`].
    pub fn take_full(&self) -> u64 {
        std::mem::take(&mut self.lock().full)
    }

    /// No more messages: [`MessageQueue::pop`] returns what waits, then None.
    pub fn close(&self) {
        self.lock().closed = true;
        self.ready.notify_all();
    }

    /// Messages waiting.
    pub fn len(&self) -> usize {
        self.lock().waiting.len()
    }

    /// No message waiting.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The live node: liblcm's callback feeding [`MessageQueue`], a worker
/// thread stepping `node` and publishing (module doc).
pub struct Live {
    queue: Arc<MessageQueue>,
    worker: Option<JoinHandle<()>>,
    node: Arc<Mutex<Node>>,
    /// The subscription on the measurement channel.
    pub subscription: SubscriptionId,
}

fn lock(node: &Mutex<Node>) -> MutexGuard<'_, Node> {
    node.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Subscribes to `in_channel` on `lcm` and starts the worker, which
/// publishes the estimates on `out_channel` of the same instance; at most
/// `capacity` messages wait for it.
pub fn start(lcm: &mut Lcm, node: &Arc<Mutex<Node>>, in_channel: &str, out_channel: &str, capacity: usize) -> Result<Live, LcmError> {
    let out_ch = lcm::channel(out_channel)?;
    lcm::channel(in_channel)?;
    let queue = Arc::new(MessageQueue::new(capacity));
    let q = Arc::clone(&queue);
    let sub = lcm.subscribe(&lcm::exact_channel_regex(in_channel), move |msg, _| {
        q.push(msg.data);
    })?;
    lcm.set_queue_capacity(sub, LIBLCM_QUEUE)?;
    let publisher: SharedPublisher = lcm.publisher();
    let (q, n) = (Arc::clone(&queue), Arc::clone(node));
    let worker = std::thread::Builder::new()
        .name("impactobs-observer".into())
        .spawn(move || {
            while let Some((buf, full)) = q.pop() {
                let mut node = lock(&n);
                node.count_queue_full(full);
                node.on_message(&buf, &mut |est| publisher.publish(&out_ch, est).is_ok());
                drop(node);
                q.recycle(buf);
            }
        })
        .map_err(|e| LcmError::Subscribe(format!("{} (cannot start the observer thread: {})", in_channel, e)))?;
    Ok(Live { queue, worker: Some(worker), node: Arc::clone(node), subscription: sub })
}

impl Live {
    /// The worker ended before [`Live::stop`]: it panicked.
    pub fn worker_ended(&self) -> bool {
        self.worker.as_ref().map_or(true, |w| w.is_finished())
    }

    /// Closes the queue, lets the worker step what waits, and counts the
    /// messages refused up to now. Err (with the panic's message) when
    /// the worker panicked. Call once no more messages are handled.
    pub fn stop(&mut self) -> Result<(), String> {
        self.queue.close();
        let res = match self.worker.take() {
            Some(w) => w.join().map_err(|p| {
                let why = p
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "no message".into());
                format!("internal error: the observer thread panicked ({}); the counters below are those up to the panic", why)
            }),
            None => Ok(()),
        };
        lock(&self.node).count_queue_full(self.queue.take_full());
        res
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        // Never leave the worker waiting on an open queue.
        self.queue.close();
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}
