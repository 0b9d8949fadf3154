//! A live cue's latency and smoothness:
//! `cargo bench -p mpscript-engine --bench cue`.
//!
//! 1. **Latency**, for the classical washout (at the control rate, lead
//!    [`LIVE_LEAD`]) and the optimal cueing (at [`OPTIMAL_HZ`], lead
//!    [`LIVE_LEAD_OPTIMAL`]): a sender thread sends Forza Sled packets to
//!    a [`LiveVehicle`] on 127.0.0.1 at 60 packets/s for 20 s; the script
//!    thread's loop of a live cue (`play_live` in
//!    `engine/src/script/cue_mod.rs`: take what arrived, push each
//!    setpoint when [`push_due_in`] says, `lead` queued at each take,
//!    sleep until then or 100 µs) steps a [`CueSource`] into a ring; a
//!    control thread takes one setpoint per millisecond of the wall clock
//!    (sleeping until 300 µs before each deadline, then spinning) and
//!    stamps each take on a [`TakeClock`], as the engine's does; as in a
//!    real-time run, when permitted, the control thread runs at SCHED_FIFO
//!    80 on the last core and the classical cue's loop at [`LIVE_PRIORITY`]. Measured
//!    per packet: its arrival (the socket thread's read) → the control
//!    thread taking the first setpoint made after the cue took it. Printed:
//!    p50, p99, max (µs) and the ticks that found the ring empty
//!    (underruns). Wall-clock on a shared machine: the figures include the
//!    waits for a core.
//! 2. **No staircase**: the `slalom` maneuver at 60 samples/s through the
//!    cue at 1 kHz (no sockets): the setpoints' acceleration's 60 Hz
//!    component against its RMS, per moving axis (y, roll, yaw).

use cueing::forza::{encode, ForzaFormat, MOTORSPORT_LEN};
use cueing::maneuver::{Maneuver, ManeuverRun};
use cueing::{
    ClassicalWashout, Cueing, EngineLimits, Game, OptimalCueing, OptimalParams, WashoutParams,
};
use engine::clock::now_ns;
use engine::pose::State;
use engine::robot::RobotModel;
use engine::script::cue_mod::{LIVE_LEAD, LIVE_LEAD_OPTIMAL, OPTIMAL_HZ};
use engine::source::{CueSource, LiveVehicle};
use engine::stream::{push_due_in, TakeClock, LIVE_PRIORITY};
use ringbuf::traits::{Consumer, Observer, Producer, Split};
use ringbuf::HeapRb;
use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const SECONDS: f64 = 20.0;
const PERIOD: f64 = 1e-3;

fn latency(name: &str, algo: Box<dyn Cueing>, lead: usize) {
    let limits = RobotModel::default_model().limits;
    let live = LiveVehicle::bind(Game::Forza, "127.0.0.1", 0, None).expect("a free port");
    let to = live.local_addr();
    let done = Arc::new(AtomicBool::new(false));
    let sender = {
        let done = done.clone();
        std::thread::spawn(move || {
            let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
            let mut car = ManeuverRun::new(Maneuver::Slalom);
            let mut buf = [0u8; MOTORSPORT_LEN];
            let start = Instant::now();
            let n = (SECONDS * 60.0) as u32;
            for k in 0..n {
                let mut s = car.step(1.0 / 60.0);
                s.t = k as f64 / 60.0;
                let len = encode(&s, ForzaFormat::Sled, &mut buf);
                let _ = tx.send_to(&buf[..len], to);
                let due = start + Duration::from_secs_f64((k + 1) as f64 / 60.0);
                if let Some(w) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(w);
                }
            }
            done.store(true, Ordering::SeqCst);
        })
    };
    // The ring carries, per setpoint, the arrival of the packet it is the
    // first to use (if it is).
    let (mut prod, mut cons) = HeapRb::<Option<Instant>>::new(64).split();
    let takes = Arc::new(TakeClock::default());
    let control_done = Arc::new(AtomicBool::new(false));
    let control = {
        let control_done = control_done.clone();
        let takes = takes.clone();
        std::thread::spawn(move || {
            // As the engine's control thread, when permitted.
            let grant = engine::clock::realtime_thread_setup(true);
            let mut lat = Vec::new();
            let mut underruns = 0u64;
            let mut started = false;
            let start = Instant::now();
            let mut k = 0u64;
            while !control_done.load(Ordering::Relaxed) {
                k += 1;
                let due = start + Duration::from_micros(k * 1000);
                while Instant::now() < due {
                    if let Some(w) = due.checked_duration_since(Instant::now()) {
                        if w > Duration::from_micros(300) {
                            std::thread::sleep(w - Duration::from_micros(300));
                        }
                    }
                }
                match cons.try_pop() {
                    Some(tag) => {
                        takes.took();
                        started = true;
                        if let Some(at) = tag {
                            lat.push(Instant::now().duration_since(at).as_secs_f64() * 1e6);
                        }
                    }
                    None if started => underruns += 1,
                    None => {}
                }
            }
            (lat, underruns, k, grant.fifo)
        })
    };
    // As the engine's live classical cue in a real-time run, when permitted
    // (the optimal's solves stay ordinary).
    let raised = lead == LIVE_LEAD && engine::clock::fifo_thread(LIVE_PRIORITY);
    let mut src = CueSource::new(algo, &limits, PERIOD, State::default());
    let mut arrived = Vec::new();
    let mut waiting: Option<Instant> = None;
    let mut pushed = 0u64;
    while !done.load(Ordering::Relaxed) {
        live.poll_into(&mut arrived);
        for a in &arrived {
            src.offer(a.state);
            waiting.get_or_insert(a.at);
        }
        let mut next_in = None;
        loop {
            let (q, now) = (prod.occupied_len(), now_ns());
            let due = match takes.last(pushed, now) {
                Some(t) => {
                    let d = push_due_in(&t, pushed, lead, PERIOD, now);
                    next_in = Some(d);
                    q <= lead && d <= 0.0
                }
                None => q < lead,
            };
            if !due {
                break;
            }
            src.step();
            let tag = if src.took().is_some() {
                waiting.take()
            } else {
                None
            };
            let _ = prod.try_push(tag);
            pushed += 1;
        }
        let nap = next_in.map_or(100e-6, |d| d.clamp(0.0, 100e-6));
        std::thread::sleep(Duration::from_secs_f64(nap));
    }
    if raised {
        engine::clock::normal_thread();
    }
    std::thread::sleep(Duration::from_millis(50));
    control_done.store(true, Ordering::SeqCst);
    sender.join().unwrap();
    let (mut lat, underruns, ticks, fifo) = control.join().unwrap();
    lat.sort_by(f64::total_cmp);
    let q = |p: f64| lat[((lat.len() - 1) as f64 * p).round() as usize];
    println!(
        "cue latency, {name} (lead {lead}), packet arrival → the control thread takes the first setpoint using it ({} packets at 60/s): p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs; underruns {underruns} of {ticks} ticks; SCHED_FIFO control {fifo}, cue {raised}",
        lat.len(),
        q(0.5),
        q(0.99),
        lat[lat.len() - 1]
    );
}

fn amplitude_at(x: &[f64], f: f64) -> f64 {
    let (mut c, mut s) = (0.0, 0.0);
    for (k, v) in x.iter().enumerate() {
        let ph = std::f64::consts::TAU * f * k as f64 * 1e-3;
        c += v * ph.cos();
        s += v * ph.sin();
    }
    2.0 * (c * c + s * s).sqrt() / x.len() as f64
}

fn staircase() {
    let limits = RobotModel::default_model().limits;
    let w = ClassicalWashout::new(WashoutParams::default(), 1000.0);
    let mut src = CueSource::new(Box::new(w), &limits, 1e-3, State::default());
    let mut car = ManeuverRun::new(Maneuver::Slalom);
    let mut acc: [Vec<f64>; 6] = Default::default();
    let mut next = 0.0;
    for k in 0..20_000usize {
        let t = k as f64 * 1e-3;
        if t + 1e-9 >= next {
            let mut s = car.step(1.0 / 60.0);
            s.t = next;
            src.offer(s);
            next += 1.0 / 60.0;
        }
        let st = src.step().state;
        if k >= 2000 {
            for (series, a) in acc.iter_mut().zip(st.a) {
                series.push(a);
            }
        }
    }
    for (i, name) in [(1, "y"), (3, "roll"), (5, "yaw")] {
        let a = &acc[i];
        let rms = (a.iter().map(|v| v * v).sum::<f64>() / a.len() as f64).sqrt();
        println!(
            "60 samples/s slalom, {name}: acceleration at 60 Hz {:.3} % of its RMS",
            100.0 * amplitude_at(a, 60.0) / rms
        );
    }
}

fn main() {
    // `cargo test --benches` runs this with `--bench` absent: only measure
    // when benchmarking.
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    staircase();
    let limits = RobotModel::default_model().limits;
    let classical = ClassicalWashout::new(WashoutParams::default(), 1000.0);
    latency("classical", Box::new(classical), LIVE_LEAD);
    let p = OptimalParams {
        limits: EngineLimits {
            velocity: limits.velocity,
            acceleration: limits.acceleration,
        },
        ..OptimalParams::default()
    };
    let optimal = OptimalCueing::new(p, OPTIMAL_HZ).expect("the optimal cueing's defaults");
    latency("optimal", Box::new(optimal), LIVE_LEAD_OPTIMAL);
}
