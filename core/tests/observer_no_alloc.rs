//! One observer step allocates nothing (counting global allocator, armed
//! only on the measuring thread), including steps with impacts, sustained
//! contact and the Lemke fallback of the contact solver.

use impactobs_core::experiment::{run_plant, PlantConfig};
use impactobs_core::observer::{build, ObserverConfig, ObserverKind};
use impactobs_core::Model;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);
thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if ARMED.with(|a| a.get()) {
            ALLOCS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if ARMED.with(|a| a.get()) {
            ALLOCS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn observer_steps_do_not_allocate() {
    let model = Model::thesis_oscillator();
    let rec = run_plant(&model, &PlantConfig::chapter7(3.0, 11)).unwrap();
    let contacts = (0..rec.len()).filter(|&k| rec.contact(k)[0]).count();
    assert!(contacts > 20);
    for kind in [ObserverKind::Simulation, ObserverKind::BaumannLeine, ObserverKind::TanwaniReduced, ObserverKind::TanwaniFull] {
        let mut obs = build(&model, &ObserverConfig::new(&model, kind, rec.dt)).unwrap();
        let before = ALLOCS.load(Ordering::SeqCst);
        ARMED.with(|a| a.set(true));
        let mut checksum = 0.0;
        for k in 0..rec.len() {
            obs.step(&rec.sample(k)).unwrap();
            checksum += obs.u_hat()[1];
        }
        ARMED.with(|a| a.set(false));
        let n = ALLOCS.load(Ordering::SeqCst) - before;
        assert!(checksum.is_finite());
        assert_eq!(n, 0, "{}: {} allocations in {} steps", kind, n, rec.len());
    }
}
