//! The fast sample loop allocates nothing: a counting global allocator.

use gantry_rs::sim::lanes::SingleLoop;
use gantry_rs::{Config, Simulator};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Counting = Counting;

#[test]
fn fast_loop_run_allocates_nothing() {
    let sim = Simulator::new(&Config::default()).unwrap();
    let sc = sim.scenarios(&["star"]).unwrap();
    let p = gantry_rs::presets::paper("GWO").unwrap();
    let cand = sim.candidate(&p).unwrap();
    let fl = SingleLoop::<3>::new(&sim.cfg, &sim.plant, [&cand]).unwrap();
    let before = ALLOCS.load(Ordering::SeqCst);
    let [m] = fl.run(&sc[0]);
    let after = ALLOCS.load(Ordering::SeqCst);
    assert_eq!(
        after - before,
        0,
        "10 001 samples, {} allocations",
        after - before
    );
    assert_eq!(m.samples, 10_001);
    // The reference loop, for contrast, allocates its per-run state.
    let before = ALLOCS.load(Ordering::SeqCst);
    sim.run(&p, &sc[0], None).unwrap();
    assert!(ALLOCS.load(Ordering::SeqCst) > before);
}
