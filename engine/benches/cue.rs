//! A live cue's latency and smoothness:
//! `cargo bench -p mpscript-engine --bench cue`.
//!
//! 1. **Latency**: a sender thread sends Forza Sled packets to a
//!    [`LiveVehicle`] on 127.0.0.1 at 60 packets/s for 20 s; the script
//!    thread's loop of a live cue (take what arrived, keep the ring
//!    [`LIVE_LEAD`] setpoint deep, deeper by its [`Lead`] while the control
//!    thread keeps finding it empty, sleep 100 µs) steps a [`CueSource`]
//!    into the run's pose stream; a control thread takes one setpoint per
//!    millisecond of the wall clock. Measured per packet: its arrival (the
//!    socket thread's read) → the control thread taking the first setpoint
//!    made after the cue took it. Printed: p50, p99, max (µs), the
//!    underruns and the lead at the end. Wall-clock
//!    on a shared machine: the figures include the waits for a core.
//! 2. **No staircase**: the `slalom` maneuver at 60 samples/s through the
//!    cue at 1 kHz (no sockets): the setpoints' acceleration's 60 Hz
//!    component against its RMS, per moving axis (y, roll, yaw).

use cueing::forza::{encode, ForzaFormat, MOTORSPORT_LEN};
use cueing::maneuver::{Maneuver, ManeuverRun};
use cueing::{ClassicalWashout, Game, WashoutParams};
use engine::pose::State;
use engine::robot::RobotModel;
use engine::script::cue_mod::{LIVE_LEAD, LIVE_LEAD_MAX};
use engine::source::{CueSource, Lead, LiveVehicle};
use ringbuf::traits::{Consumer, Observer, Producer, Split};
use ringbuf::HeapRb;
use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const SECONDS: f64 = 20.0;

fn latency() {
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
    let control_done = Arc::new(AtomicBool::new(false));
    let underruns = Arc::new(AtomicU64::new(0));
    let control = {
        let control_done = control_done.clone();
        let underruns = underruns.clone();
        std::thread::spawn(move || {
            let mut lat = Vec::new();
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
                    Some(Some(at)) => {
                        lat.push(Instant::now().duration_since(at).as_secs_f64() * 1e6)
                    }
                    Some(None) => {}
                    None if k > 100 => {
                        underruns.fetch_add(1, Ordering::Relaxed);
                    }
                    None => {}
                }
            }
            lat
        })
    };
    let w = ClassicalWashout::new(WashoutParams::default(), 1000.0);
    let mut src = CueSource::new(Box::new(w), &limits, 1e-3, State::default());
    let mut arrived = Vec::new();
    let mut waiting: Option<Instant> = None;
    let mut lead = Lead::new(LIVE_LEAD, LIVE_LEAD_MAX);
    let start = Instant::now();
    while !done.load(Ordering::Relaxed) {
        lead.watch(
            underruns.load(Ordering::Relaxed),
            start.elapsed().as_secs_f64(),
        );
        live.poll_into(&mut arrived);
        for a in &arrived {
            src.offer(a.state);
            waiting.get_or_insert(a.at);
        }
        while prod.occupied_len() < lead.depth() {
            src.step();
            let tag = if src.took().is_some() {
                waiting.take()
            } else {
                None
            };
            let _ = prod.try_push(tag);
        }
        std::thread::sleep(Duration::from_micros(100));
    }
    std::thread::sleep(Duration::from_millis(50));
    control_done.store(true, Ordering::SeqCst);
    sender.join().unwrap();
    let mut lat = control.join().unwrap();
    lat.sort_by(f64::total_cmp);
    let q = |p: f64| lat[((lat.len() - 1) as f64 * p).round() as usize];
    println!(
        "cue latency, packet arrival → the control thread takes the first setpoint using it ({} packets at 60/s): p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs; {} underruns, the lead {} at the end",
        lat.len(),
        q(0.5),
        q(0.99),
        lat[lat.len() - 1],
        underruns.load(Ordering::Relaxed),
        lead.depth()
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
    latency();
}
