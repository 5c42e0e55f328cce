//! CSV text for `simulate`: rows of doubles in shortest round-trip form,
//! formatted on several threads and written in order.
//!
//! Rows collect in chunks. A full chunk goes to a short queue that the
//! formatter threads take from; when the queue is full, the thread that
//! produces the rows formats the chunk itself instead of waiting. So the
//! work spreads over the cores whatever the ratio of stepping to
//! formatting, no thread is oversubscribed onto a core it would have to
//! share, and nothing spins. Whoever finishes the chunk that the file
//! expects next writes it, then any later chunks already done. Buffers
//! are recycled, so a run allocates a handful of chunks whatever its
//! length.

use std::collections::{BTreeMap, VecDeque};
use std::io::{self, Write};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;

/// Rows per chunk (about 1 MB of text for 7 columns).
pub const CHUNK_ROWS: usize = 8192;
/// Chunks that may wait in the queue, per formatter thread.
const QUEUE_PER_FORMATTER: usize = 2;
/// Formatted chunks that may wait for an earlier one before the producer
/// stops to let the formatters catch up.
const MAX_PENDING: usize = 8;
/// At most this many formatter threads: beyond it the producer's own
/// stepping is the bound.
const MAX_FORMATTERS: usize = 3;

/// Writes rows of `columns` doubles as CSV lines to a `W`.
pub struct CsvPipeline<W: Write + Send + 'static> {
    /// Values in a full chunk (rows × columns).
    chunk_len: usize,
    chunk: Vec<f64>,
    sent: u64,
    /// Chunks the queue may hold: by the threads actually started, so that
    /// nothing is queued when none are.
    queue_len: usize,
    fmt: zmij::Buffer,
    shared: Arc<Shared<W>>,
    threads: Vec<JoinHandle<()>>,
    closed: bool,
}

struct Shared<W> {
    columns: usize,
    work: Mutex<Work>,
    work_ready: Condvar,
    out: Mutex<Out<W>>,
    written: Condvar,
    /// Text buffers to reuse (apart from `out`, which is held while writing).
    spare_text: Mutex<Vec<Vec<u8>>>,
}

struct Work {
    queue: VecDeque<(u64, Vec<f64>)>,
    closed: bool,
    spare: Vec<Vec<f64>>,
}

struct Out<W> {
    /// None once the pipeline is abandoned: formatted text is dropped.
    sink: Option<W>,
    /// Sequence number of the chunk the sink expects next.
    next: u64,
    pending: BTreeMap<u64, Vec<u8>>,
    error: Option<io::Error>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panicking formatter is reported through `Out::error`; the data
    // behind the lock stays consistent, so poisoning is not an error here.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Formatter threads for this machine: one per core beyond the producer's.
pub fn default_formatters() -> usize {
    std::thread::available_parallelism().map(|n| n.get() - 1).unwrap_or(1).min(MAX_FORMATTERS)
}

impl<W: Write + Send + 'static> CsvPipeline<W> {
    /// Writes `header` and starts `formatters` threads (0: the producer
    /// formats every chunk itself).
    pub fn start(mut sink: W, header: &str, columns: usize, chunk_rows: usize, formatters: usize) -> io::Result<Self> {
        assert!(columns > 0 && chunk_rows > 0);
        sink.write_all(header.as_bytes())?;
        let shared = Arc::new(Shared {
            columns,
            work: Mutex::new(Work { queue: VecDeque::new(), closed: false, spare: Vec::new() }),
            work_ready: Condvar::new(),
            out: Mutex::new(Out { sink: Some(sink), next: 0, pending: BTreeMap::new(), error: None }),
            written: Condvar::new(),
            spare_text: Mutex::new(Vec::new()),
        });
        let mut threads = Vec::with_capacity(formatters);
        for _ in 0..formatters {
            let s = Arc::clone(&shared);
            let spawned = std::thread::Builder::new().name("csv-format".into()).spawn(move || s.formatter());
            match spawned {
                Ok(t) => threads.push(t),
                // Fewer threads only means the producer formats more.
                Err(_) => break,
            }
        }
        Ok(CsvPipeline {
            chunk_len: chunk_rows * columns,
            chunk: Vec::with_capacity(chunk_rows * columns),
            sent: 0,
            queue_len: QUEUE_PER_FORMATTER * threads.len(),
            fmt: zmij::Buffer::new(),
            shared,
            threads,
            closed: false,
        })
    }

    /// Appends one row; an error is the first write error of the sink.
    #[inline]
    pub fn row(&mut self, row: &[f64]) -> io::Result<()> {
        debug_assert_eq!(row.len(), self.shared.columns);
        self.chunk.extend_from_slice(row);
        if self.chunk.len() >= self.chunk_len {
            self.send()?;
        }
        Ok(())
    }

    /// Queues the current chunk, or formats it here when the queue is full.
    fn send(&mut self) -> io::Result<()> {
        if self.chunk.is_empty() {
            return self.shared.check();
        }
        let seq = self.sent;
        self.sent += 1;
        {
            let mut work = lock(&self.shared.work);
            if work.queue.len() < self.queue_len {
                let next = work.spare.pop().unwrap_or_else(|| Vec::with_capacity(self.chunk.capacity()));
                work.queue.push_back((seq, std::mem::replace(&mut self.chunk, next)));
                drop(work);
                self.shared.work_ready.notify_one();
                return self.shared.check();
            }
        }
        let text = self.shared.format(&mut self.fmt, &self.chunk);
        self.chunk.clear();
        self.shared.deliver(seq, text);
        let mut out = lock(&self.shared.out);
        while out.pending.len() >= MAX_PENDING && out.error.is_none() {
            out = self.shared.written.wait(out).unwrap_or_else(|e| e.into_inner());
        }
        drop(out);
        self.shared.check()
    }

    /// Writes the remaining rows, stops the threads and returns the sink
    /// (flushed), or the first write error.
    pub fn finish(mut self) -> io::Result<W> {
        self.send()?;
        // Take queued chunks here rather than wait for the formatters.
        loop {
            let job = lock(&self.shared.work).queue.pop_front();
            let Some((seq, values)) = job else { break };
            self.shared.process(&mut self.fmt, seq, values);
        }
        self.close(false);
        let mut out = lock(&self.shared.out);
        if let Some(e) = out.error.take() {
            return Err(e);
        }
        if out.next != self.sent || !out.pending.is_empty() {
            return Err(io::Error::other(format!("CSV chunks lost: {} of {} written", out.next, self.sent)));
        }
        let mut sink = out.sink.take().ok_or_else(|| io::Error::other("CSV output already closed"))?;
        drop(out);
        sink.flush()?;
        Ok(sink)
    }

    /// Stops and joins the formatters; `discard` drops queued and later
    /// chunks (and the sink) instead of writing them.
    fn close(&mut self, discard: bool) {
        if self.closed {
            return;
        }
        self.closed = true;
        if discard {
            lock(&self.shared.out).sink = None;
        }
        {
            let mut work = lock(&self.shared.work);
            work.closed = true;
            if discard {
                work.queue.clear();
            }
        }
        self.shared.work_ready.notify_all();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl<W: Write + Send + 'static> Drop for CsvPipeline<W> {
    /// Dropped unfinished (the run failed): nothing more is written.
    fn drop(&mut self) {
        self.close(true);
    }
}

/// Sets the pipeline's error if a formatter thread unwinds, so that the
/// producer stops instead of waiting for a chunk that will never come.
struct PanicGuard<'a, W>(&'a Shared<W>);

impl<W> Drop for PanicGuard<'_, W> {
    fn drop(&mut self) {
        if std::thread::panicking() {
            let mut out = lock(&self.0.out);
            out.error.get_or_insert_with(|| io::Error::other("a CSV formatter thread panicked"));
            drop(out);
            self.0.written.notify_all();
        }
    }
}

impl<W: Write> Shared<W> {
    fn formatter(&self) {
        let _guard = PanicGuard(self);
        let mut fmt = zmij::Buffer::new();
        loop {
            let (seq, values) = {
                let mut work = lock(&self.work);
                loop {
                    if let Some(job) = work.queue.pop_front() {
                        break job;
                    }
                    if work.closed {
                        return;
                    }
                    work = self.work_ready.wait(work).unwrap_or_else(|e| e.into_inner());
                }
            };
            self.process(&mut fmt, seq, values);
        }
    }

    /// Formats a queued chunk, returns its buffer for reuse and delivers
    /// the text.
    fn process(&self, fmt: &mut zmij::Buffer, seq: u64, mut values: Vec<f64>) {
        let text = self.format(fmt, &values);
        values.clear();
        lock(&self.work).spare.push(values);
        self.deliver(seq, text);
    }

    /// The CSV lines of `values` (whole rows of `columns`).
    fn format(&self, fmt: &mut zmij::Buffer, values: &[f64]) -> Vec<u8> {
        let mut text = lock(&self.spare_text).pop().unwrap_or_else(|| Vec::with_capacity(values.len() * 25));
        text.clear();
        for row in values.chunks_exact(self.columns) {
            // 25 bytes per number: 24 at most from zmij, and a separator.
            text.reserve(25 * self.columns);
            let (last, init) = row.split_last().expect("columns > 0");
            for &x in init {
                put_number(&mut text, fmt.format(x).as_bytes(), b',');
            }
            put_number(&mut text, fmt.format(*last).as_bytes(), b'\n');
        }
        text
    }

    /// Hands over the text of chunk `seq`: written now if it is the next
    /// one (with the later chunks waiting for it), kept until then if not.
    fn deliver(&self, seq: u64, text: Vec<u8>) {
        let mut out = lock(&self.out);
        let out = &mut *out;
        if out.error.is_some() || out.sink.is_none() {
            lock(&self.spare_text).push(text);
        } else if seq != out.next {
            out.pending.insert(seq, text);
        } else {
            let mut text = text;
            loop {
                let r = out.sink.as_mut().map_or(Ok(()), |s| s.write_all(&text));
                text.clear();
                lock(&self.spare_text).push(text);
                out.next += 1;
                if let Err(e) = r {
                    out.error = Some(e);
                    out.pending.clear();
                    break;
                }
                match out.pending.remove(&out.next) {
                    Some(t) => text = t,
                    None => break,
                }
            }
        }
        self.written.notify_all();
    }

    /// The first write error, if any (a copy: the original is returned by
    /// `finish`).
    fn check(&self) -> io::Result<()> {
        match &lock(&self.out).error {
            Some(e) => Err(io::Error::new(e.kind(), e.to_string())),
            None => Ok(()),
        }
    }
}

/// Appends `s` (at most 24 bytes, one formatted double) and `sep` to
/// `text`, which has room for 25 more bytes. Overlapping fixed-size
/// copies instead of a memcpy call per number: the call was a sixth of
/// the CSV time.
#[inline(always)]
fn put_number(text: &mut Vec<u8>, s: &[u8], sep: u8) {
    let n = s.len();
    assert!(n <= 24 && text.capacity() - text.len() >= 25);
    let len = text.len();
    // SAFETY: capacity for n + 1 bytes checked above; every byte in
    // len..len+n+1 is written before set_len.
    unsafe {
        let dst = text.as_mut_ptr().add(len);
        if n >= 8 {
            let word = |a: usize| u64::from_ne_bytes(s[a..a + 8].try_into().unwrap());
            if n > 16 {
                std::ptr::write_unaligned(dst.add(8) as *mut u64, word(8));
            }
            std::ptr::write_unaligned(dst as *mut u64, word(0));
            std::ptr::write_unaligned(dst.add(n - 8) as *mut u64, word(n - 8));
        } else if n >= 4 {
            let word = |a: usize| u32::from_ne_bytes(s[a..a + 4].try_into().unwrap());
            std::ptr::write_unaligned(dst as *mut u32, word(0));
            std::ptr::write_unaligned(dst.add(n - 4) as *mut u32, word(n - 4));
        } else if n > 0 {
            *dst = s[0];
            *dst.add(n / 2) = s[n / 2];
            *dst.add(n - 1) = s[n - 1];
        }
        *dst.add(n) = sep;
        text.set_len(len + n + 1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Doubles of every magnitude and sign, zeros, subnormals, and the
    /// lengths zmij writes (1 to 24 bytes).
    fn values(count: usize) -> Vec<f64> {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        (0..count)
            .map(|i| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                match i % 5 {
                    0 => f64::from_bits(state),
                    1 => (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5,
                    2 => (i / 5) as f64 * 1e-4,
                    3 => 0.0,
                    _ => -((state % 1000) as f64),
                }
            })
            .filter(|x| x.is_finite())
            .collect()
    }

    /// One row after another on this thread, with the standard library's
    /// shortest round-trip formatting: the independent reference.
    fn reference(header: &str, values: &[f64], columns: usize) -> String {
        let mut s = header.to_string();
        for row in values.chunks_exact(columns) {
            let line: Vec<String> = row.iter().map(|x| format!("{:?}", x)).collect();
            s.push_str(&line.join(","));
            s.push('\n');
        }
        s
    }

    /// zmij and `{:?}` agree on digits but not always on notation
    /// (1e16 vs 1e16): compare the parsed bits, line by line.
    fn same_doubles(a: &str, b: &str) {
        let (la, lb): (Vec<&str>, Vec<&str>) = (a.lines().collect(), b.lines().collect());
        assert_eq!(la.len(), lb.len(), "line count");
        assert_eq!(la[0], lb[0], "header");
        for (k, (x, y)) in la.iter().zip(&lb).enumerate().skip(1) {
            let px: Vec<u64> = x.split(',').map(|v| v.parse::<f64>().unwrap().to_bits()).collect();
            let py: Vec<u64> = y.split(',').map(|v| v.parse::<f64>().unwrap().to_bits()).collect();
            assert_eq!(px, py, "line {k}: {x} vs {y}");
        }
    }

    #[test]
    fn every_chunk_arrives_once_and_in_order_whatever_the_thread_count() {
        let columns = 7;
        let v = values(7 * 5003);
        let v = &v[..v.len() / columns * columns];
        let expect = reference("a,b\n", v, columns);
        for formatters in [0, 1, 2, 3] {
            for chunk_rows in [1, 7, 64, 10_000] {
                let mut p = CsvPipeline::start(Vec::new(), "a,b\n", columns, chunk_rows, formatters).unwrap();
                for row in v.chunks_exact(columns) {
                    p.row(row).unwrap();
                }
                let text = String::from_utf8(p.finish().unwrap()).unwrap();
                same_doubles(&text, &expect);
                // And byte for byte what one zmij buffer writes in order.
                let mut b = zmij::Buffer::new();
                let mut seq = String::from("a,b\n");
                for row in v.chunks_exact(columns) {
                    for (i, &x) in row.iter().enumerate() {
                        seq.push_str(if i == 0 { "" } else { "," });
                        seq.push_str(b.format(x));
                    }
                    seq.push('\n');
                }
                assert_eq!(text, seq, "{formatters} formatters, {chunk_rows}-row chunks");
            }
        }
    }

    /// A sink that fails after `ok` bytes.
    struct Failing {
        ok: usize,
        seen: usize,
    }

    impl Write for Failing {
        fn write(&mut self, b: &[u8]) -> io::Result<usize> {
            if self.seen + b.len() > self.ok {
                return Err(io::Error::new(io::ErrorKind::StorageFull, "disk full"));
            }
            self.seen += b.len();
            Ok(b.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_write_error_reaches_the_producer_and_finish() {
        for formatters in [0, 1, 2] {
            let mut p = CsvPipeline::start(Failing { ok: 10_000, seen: 0 }, "h\n", 3, 16, formatters).unwrap();
            let mut first = None;
            for k in 0..100_000 {
                if let Err(e) = p.row(&[k as f64, 0.5, -1.0]) {
                    first = Some(e);
                    break;
                }
            }
            let e = first.expect("row() reports the error before 100 000 rows");
            assert_eq!(e.kind(), io::ErrorKind::StorageFull, "{formatters} formatters");
            assert_eq!(p.finish().err().map(|e| e.kind()), Some(io::ErrorKind::StorageFull));
        }
    }

    #[test]
    fn dropping_unfinished_stops_the_threads_and_writes_nothing_more() {
        let written = Arc::new(Mutex::new(Vec::new()));
        struct Recorder(Arc<Mutex<Vec<u8>>>);
        impl Write for Recorder {
            fn write(&mut self, b: &[u8]) -> io::Result<usize> {
                self.0.lock().unwrap().extend_from_slice(b);
                Ok(b.len())
            }
            fn flush(&mut self) -> io::Result<()> {
                Ok(())
            }
        }
        let mut p = CsvPipeline::start(Recorder(Arc::clone(&written)), "h\n", 2, 4, 2).unwrap();
        for k in 0..1000 {
            p.row(&[k as f64, 1.0]).unwrap();
        }
        drop(p);
        let len = written.lock().unwrap().len();
        let text = String::from_utf8(written.lock().unwrap().clone()).unwrap();
        // What was written is a prefix of the rows, whole chunks only.
        assert!(text.starts_with("h\n"));
        assert_eq!(text.lines().skip(1).count() % 4, 0, "{text}");
        for (k, line) in text.lines().skip(1).enumerate() {
            assert_eq!(line, format!("{:?},1.0", k as f64));
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
        assert_eq!(written.lock().unwrap().len(), len, "a thread wrote after the drop");
    }
}
