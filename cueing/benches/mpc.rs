//! The optimal cueing's update, timed: four condensed programs (surge +
//! pitch, sway + roll, heave, yaw) solved by Clarabel, plus the classical
//! washout beside them (the safety state machine and the fallback), on the
//! lap maneuver's packets.
//!
//! - criterion: the mean time per update, mid-lap;
//! - then the distribution over a whole lap (4000 updates at 100 Hz): p50,
//!   p99 and the largest wall time per update, the mean CPU time of the
//!   thread per update (`/proc/thread-self/schedstat`: on a loaded machine
//!   the wall time includes waiting for a core), and the fallbacks; once
//!   holding the newest sample, once planning toward the drive ahead.
//!
//! The solver's time limit is lifted here, so that every program is timed
//! to its solution.
//!
//! `cargo bench -p mpscript-cueing --bench mpc` (docs/cueing.md).

use criterion::Criterion;
use cueing::evaluate::{samples, Settings};
use cueing::maneuver::{Maneuver, ManeuverRun};
use cueing::preview::Preview;
use cueing::{OptimalCueing, OptimalParams, VehicleState};
use std::time::{Duration, Instant};

const RATE: f64 = 100.0;

/// The lap's packets at 60/s, one per update that has one.
struct Packets {
    car: ManeuverRun,
    i: u64,
    next: f64,
}

impl Packets {
    fn new() -> Self {
        Self {
            car: ManeuverRun::new(Maneuver::Lap),
            i: 0,
            next: 0.0,
        }
    }
    fn next(&mut self) -> Option<VehicleState> {
        let t = self.i as f64 / RATE;
        self.i += 1;
        (t + 1e-9 >= self.next).then(|| {
            self.next += 1.0 / 60.0;
            self.car.step(1.0 / 60.0)
        })
    }
}

fn params() -> OptimalParams {
    OptimalParams {
        solver_time_limit_s: f64::INFINITY,
        ..OptimalParams::default()
    }
}

/// This thread's time on a core so far (ns), where the kernel tells it.
fn cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

fn bench(c: &mut Criterion) {
    let mut cue = OptimalCueing::new(params(), RATE).expect("valid parameters");
    let mut packets = Packets::new();
    // Into the lap: braking into the first corner.
    for _ in 0..(5.0 * RATE) as usize {
        cue.step(packets.next().as_ref());
    }
    c.bench_function("optimal cueing update (4 programs, 100 Hz, lap)", |b| {
        b.iter(|| cue.step(packets.next().as_ref()))
    });
    assert_eq!(cue.fallbacks(), 0, "no program failed");
}

/// Every update of a whole lap, timed one by one: holding the newest
/// sample (a live cue), or planning toward the drive ahead (a recorded
/// one).
fn distribution(ahead: bool) {
    let mut cue = OptimalCueing::new(params(), RATE).expect("valid parameters");
    if ahead {
        let s = Settings::default();
        cue = cue.with_preview(Preview::new(samples(Maneuver::Lap, &s)));
    }
    let mut packets = Packets::new();
    let n = (Maneuver::Lap.duration_s() * RATE) as usize;
    let mut times: Vec<Duration> = Vec::with_capacity(n);
    let cpu0 = cpu_ns();
    for _ in 0..n {
        let s = packets.next();
        let t0 = Instant::now();
        std::hint::black_box(cue.step(s.as_ref()));
        times.push(t0.elapsed());
    }
    let cpu = cpu_ns()
        .zip(cpu0)
        .map(|(b, a)| format!("{:?}", Duration::from_nanos((b - a) / n as u64)))
        .unwrap_or_else(|| "unknown".into());
    times.sort();
    let at = |q: f64| times[((n - 1) as f64 * q) as usize];
    println!(
        "optimal cueing{}, one lap ({n} updates): wall p50 {:?}, p99 {:?}, max {:?}; CPU mean {cpu}; {} solved, {} fallbacks",
        if ahead { " with the drive ahead" } else { "" },
        at(0.5),
        at(0.99),
        times[n - 1],
        cue.solves(),
        cue.fallbacks()
    );
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    bench(&mut c);
    distribution(false);
    distribution(true);
    c.final_summary();
}
