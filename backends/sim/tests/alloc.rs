//! Allocation in the simulator's steady state, with a counting global
//! allocator: `read` never allocates; `write` (which steps rapier) must not
//! grow the heap tick after tick.

use engine::backend::{Backend, BackendState, JointCommand};
use engine::robot::{RobotModel, NJ};
use sim::{SimBackend, SimConfig};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};

struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);
static LIVE: AtomicI64 = AtomicI64::new(0);

// SAFETY: forwards every call to the system allocator unchanged; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        LIVE.fetch_add(layout.size() as i64, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size() as i64, Ordering::Relaxed);
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        LIVE.fetch_add(new_size as i64 - layout.size() as i64, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn steady_state_does_not_grow_and_read_never_allocates() {
    let model = RobotModel::default_model().with_payload(1.2);
    let mut sim = SimBackend::new(&model, SimConfig::default());
    sim.connect(1e-3).unwrap();
    sim.arm().unwrap();
    let q0 = sim.start_joints();
    let mut cmd = JointCommand::track(q0, [0.0; NJ], model.gains.kp, model.gains.kd, 12.0);
    let mut s = BackendState::default();
    let tick = |sim: &mut SimBackend, cmd: &mut JointCommand, k: usize| {
        // Keep the joints moving: a small sine on every reference.
        let a = 0.02 * (k as f64 * 0.0126).sin();
        for (c, q) in cmd.q.iter_mut().zip(q0) {
            *c = q + a;
        }
        sim.write(cmd).unwrap();
    };
    for k in 0..500 {
        tick(&mut sim, &mut cmd, k);
    }
    // read: never.
    let before = ALLOCS.load(Ordering::Relaxed);
    for _ in 0..1000 {
        sim.read(&mut s).unwrap();
    }
    assert_eq!(ALLOCS.load(Ordering::Relaxed), before, "read allocated");
    // write: the live heap must not grow.
    let live0 = LIVE.load(Ordering::Relaxed);
    let allocs0 = ALLOCS.load(Ordering::Relaxed);
    let n = 2000;
    for k in 500..500 + n {
        tick(&mut sim, &mut cmd, k);
    }
    let grown = LIVE.load(Ordering::Relaxed) - live0;
    let per_tick = (ALLOCS.load(Ordering::Relaxed) - allocs0) as f64 / n as f64;
    println!("steady state: {per_tick:.1} allocations per tick inside rapier's step, heap grew {grown} bytes over {n} ticks");
    assert!(grown <= 0, "the heap grew by {grown} bytes over {n} ticks");
}
