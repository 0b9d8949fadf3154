//! The look-ahead's cost per setpoint:
//! `cargo bench -p mpscript-engine --bench lookahead`.
//!
//! [`LookAhead::check`] of one setpoint of B1 (the paper's 6-DoF sine
//! sequence: 2 Hz, ±20 mm or ±10° on one axis at a time, 1 kHz samples)
//! with a 1.2 kg payload: every pose limit, the velocity, acceleration and
//! jerk by backward differences, the joint speed, and (`budget`) the
//! motor-current budget, one inverse dynamics. Timed in the benchmark
//! thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`), which leaves out the time
//! the thread waits for a core on a loaded machine. The target is 10 µs: 1 %
//! of the script thread's budget at 1 kHz.

use criterion::{criterion_group, criterion_main, Criterion};
use engine::robot::RobotModel;
use engine::script::budget::BudgetConfig;
use engine::script::lookahead::LookAhead;
use engine::stream::Setpoint;
use rustix::time::{clock_gettime, ClockId};
use std::f64::consts::TAU;
use std::hint::black_box;
use std::time::Duration;

fn cpu_now() -> Duration {
    let t = clock_gettime(ClockId::ThreadCPUTime);
    Duration::new(t.tv_sec as u64, t.tv_nsec as u32)
}

/// Sample `k` of B1: each axis in turn, 2 s of a 2 Hz sine from rest
/// (`amp · (1 − cos ωt)`).
fn b1(k: u64) -> Setpoint {
    let t = k as f64 * 1e-3;
    let axis = (k / 2000 % 6) as usize;
    let amp = if axis < 3 { 0.010 } else { 5f64.to_radians() };
    let w = TAU * 2.0;
    let (s, c) = (w * t).sin_cos();
    let mut sp = Setpoint {
        t,
        ..Setpoint::default()
    };
    sp.state.p[axis] = amp * (1.0 - c);
    sp.state.v[axis] = amp * w * s;
    sp.state.a[axis] = amp * w * w * c;
    sp
}

/// `iters` setpoints of B1 through `look`, in thread CPU time (the
/// setpoints are made outside the timed stretch).
fn checks(look: &mut LookAhead, next: &mut u64, iters: u64) -> Duration {
    const CHUNK: u64 = 1000;
    let mut total = Duration::ZERO;
    let mut done = 0;
    while done < iters {
        let n = CHUNK.min(iters - done);
        let sps: Vec<Setpoint> = (*next..*next + n).map(b1).collect();
        let start = cpu_now();
        for sp in &sps {
            black_box(look.check(black_box(sp)).expect("B1 is within every limit"));
        }
        total += cpu_now() - start;
        *next += n;
        done += n;
    }
    total
}

fn bench(c: &mut Criterion) {
    let model = RobotModel::default_model().with_payload(1.2);
    let mut g = c.benchmark_group("lookahead");
    g.sample_size(20);
    for (name, budget) in [
        ("setpoint", None),
        ("setpoint_budget", Some(BudgetConfig::from_model(&model))),
    ] {
        let mut look = LookAhead::new(&model, budget).expect("home is reachable");
        let mut next = 0;
        g.bench_function(name, |b| b.iter_custom(|n| checks(&mut look, &mut next, n)));
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = bench
}
criterion_main!(benches);
