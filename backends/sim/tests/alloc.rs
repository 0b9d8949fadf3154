//! Allocation in the simulator's steady state, with a counting global
//! allocator: `read` never allocates; `write` (which steps rapier) must not
//! grow the heap tick after tick.

use engine::backend::{Backend, BackendState, JointCommand};
use engine::robot::{RobotModel, NJ};
use sim::{SimBackend, SimConfig};

#[global_allocator]
static ALLOC: testkit::CountingAlloc = testkit::CountingAlloc;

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
    let ((), read) = testkit::count_allocations(|| {
        for _ in 0..1000 {
            sim.read(&mut s).unwrap();
        }
    });
    assert_eq!(read.count, 0, "read allocated");
    // write: the live heap must not grow.
    let n = 2000;
    let ((), write) = testkit::count_allocations(|| {
        for k in 500..500 + n {
            tick(&mut sim, &mut cmd, k);
        }
    });
    let grown = write.grown;
    let per_tick = write.count as f64 / n as f64;
    println!("steady state: {per_tick:.1} allocations per tick inside rapier's step, heap grew {grown} bytes over {n} ticks");
    assert!(grown <= 0, "the heap grew by {grown} bytes over {n} ticks");
}
