//! The node's per-message path allocates nothing once running: decoding,
//! period measurement, decimation, gaps, drops and encoding reuse their
//! buffers (counted by a global allocator wrapper).

mod common;

use impactobs_core::model::Model;
use impactobs_core::observer::{ObserverConfig, ObserverKind};
use impactobs_lcm::node::{Decimate, Node};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        System.realloc(p, l, n)
    }
}

#[global_allocator]
static A: Counting = Counting;

#[test]
fn handling_messages_allocates_nothing() {
    let model = Model::thesis_oscillator();
    let msgs = common::oscillator_stream(&model, 5e-5, 4000);
    // Encoded up front, with gaps, garbage and an out-of-order repeat.
    let mut raw: Vec<Vec<u8>> = Vec::new();
    for (k, m) in msgs.iter().enumerate() {
        if (1000..1013).contains(&k) {
            continue;
        }
        raw.push(m.encode().unwrap());
        if k % 500 == 7 {
            raw.push(b"garbage".to_vec());
            raw.push(m.encode().unwrap());
        }
    }
    for (kind, dt, d) in [
        (ObserverKind::TanwaniFull, 1e-3, Decimate::Mean),
        (ObserverKind::BaumannLeine, 1e-3, Decimate::Last),
        (ObserverKind::TanwaniReduced, 5e-5, Decimate::Mean),
    ] {
        let mut n = Node::new(&model, &ObserverConfig::new(&model, kind, dt), d).unwrap();
        n.set_quiet(true);
        let mut published = 0u64;
        let mut publish = |_: &[u8]| {
            published += 1;
            true
        };
        // Warm-up: the first messages size the buffers.
        for r in &raw[..100] {
            n.on_message(r, &mut publish);
        }
        let before = ALLOCS.load(Ordering::Relaxed);
        for r in &raw[100..] {
            n.on_message(r, &mut publish);
        }
        n.finish(&mut publish);
        let after = ALLOCS.load(Ordering::Relaxed);
        assert_eq!(after - before, 0, "{} at dt {}: {} allocations while handling messages", kind, dt, after - before);
        assert!(published > 0 && n.stats().dropped_total() == 14 && n.stats().gaps == 1 && n.stats().missed == 13, "{} {:?}", published, n.stats().dropped);
    }

    // The live node's queue (in this one test: the counter is global):
    // once its pool holds `capacity` buffers, queueing, refusing (counted),
    // taking and recycling allocate nothing.
    let q = impactobs_lcm::live::MessageQueue::new(3);
    let m = raw[500].clone();
    let mut refused = 0u64;
    let round = |refused: &mut u64| {
        for _ in 0..3 {
            assert!(q.push(&m));
        }
        assert!(!q.push(&m), "a 4th message waits in a queue of 3");
        while !q.is_empty() {
            let (b, full) = q.pop().unwrap();
            assert_eq!(b, m);
            *refused += full;
            q.recycle(b);
        }
    };
    round(&mut refused);
    let before = ALLOCS.load(Ordering::Relaxed);
    for _ in 0..100 {
        round(&mut refused);
    }
    let after = ALLOCS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "{} allocations in the live queue", after - before);
    assert_eq!(refused + q.take_full(), 101);
}
