//! A status snapshot of the running engine, written by the control thread
//! every tick and readable from any thread without blocking it.
//!
//! It is a seqlock over atomics: the writer bumps a sequence number to odd,
//! stores the fields, and bumps it to even; a reader retries until it sees the
//! same even number before and after copying. No locks, no allocation, no
//! `unsafe`.

use crate::log::TickFlags;
use crate::robot::{Joints, NJ};
use std::sync::atomic::{AtomicU64, Ordering};

/// What the control thread is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum Phase {
    /// Not started yet.
    #[default]
    Idle = 0,
    /// Moving smoothly from the initial state to the first pose.
    Approach = 1,
    /// Following the pose stream.
    Track = 2,
    /// Ramping to rest.
    Stopping = 3,
    /// Returning home (`--park`).
    Park = 4,
    /// At rest, holding.
    Hold = 5,
    /// Safe mode: damping only.
    Safe = 6,
    /// Finished.
    Done = 7,
    /// Following the pose stream, paused by the operator (at rest, the
    /// stream waiting).
    Paused = 8,
}

impl Phase {
    fn from_u8(v: u8) -> Phase {
        match v {
            1 => Phase::Approach,
            2 => Phase::Track,
            3 => Phase::Stopping,
            4 => Phase::Park,
            5 => Phase::Hold,
            6 => Phase::Safe,
            7 => Phase::Done,
            8 => Phase::Paused,
            _ => Phase::Idle,
        }
    }

    /// Whether the run is stopping or has stopped (the script is no
    /// longer followed).
    pub fn is_ending(self) -> bool {
        matches!(
            self,
            Phase::Stopping | Phase::Park | Phase::Hold | Phase::Safe | Phase::Done
        )
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        [
            "idle", "approach", "track", "stopping", "park", "hold", "safe", "done", "paused",
        ][self as usize]
    }
}

/// One consistent copy of the engine's status.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Status {
    pub tick: u64,
    /// s since the start of the run.
    pub t: f64,
    pub phase: Phase,
    /// Script target, relative to home (m, rad).
    pub target: [f64; 6],
    /// Commanded setpoint after the safety filter (m, rad).
    pub setpoint: [f64; 6],
    /// FK estimate (m, rad).
    pub estimate: [f64; 6],
    /// True pose when the backend knows it (m, rad), else zeros.
    pub true_pose: [f64; 6],
    pub has_true: bool,
    /// Motor currents (A).
    pub current: Joints,
    /// Measured joint positions (rad).
    pub q: Joints,
    /// Setpoints waiting in the pose stream.
    pub queued: u64,
    pub underruns: u64,
    pub rejected: u64,
    pub clamps: u64,
    pub deadline_misses: u64,
    /// Worst period error so far (s).
    pub worst_late: f64,
    /// Worst tick compute time so far (s).
    pub worst_compute: f64,
    /// The last tick's record flags.
    pub flags: TickFlags,
    /// The setpoint's segment label id (0 = none; names in the run's label table).
    pub label: u16,
}

const N_F64: usize = 1 + 6 * 4 + NJ * 2 + 2;
const N_U64: usize = 1 + 1 + 1 + 5 + 1;

/// The shared cell. Create one, give the writer side to the control thread
/// (`&StatusCell` or `Arc`), read from anywhere.
pub struct StatusCell {
    seq: AtomicU64,
    f: [AtomicU64; N_F64],
    u: [AtomicU64; N_U64],
}

impl Default for StatusCell {
    fn default() -> Self {
        StatusCell {
            seq: AtomicU64::new(0),
            f: std::array::from_fn(|_| AtomicU64::new(0)),
            u: std::array::from_fn(|_| AtomicU64::new(0)),
        }
    }
}

impl StatusCell {
    /// Publish a new status. Only one thread may write.
    ///
    /// # Real-time
    /// A few dozen atomic stores; no allocation, lock or blocking.
    pub fn write(&self, s: &Status) {
        let seq = self.seq.load(Ordering::Relaxed);
        self.seq.store(seq.wrapping_add(1), Ordering::Relaxed);
        std::sync::atomic::fence(Ordering::Release);
        let mut i = 0;
        let mut put = |v: f64| {
            self.f[i].store(v.to_bits(), Ordering::Relaxed);
            i += 1;
        };
        put(s.t);
        for a in [&s.target, &s.setpoint, &s.estimate, &s.true_pose] {
            for v in a {
                put(*v);
            }
        }
        for v in s.current.iter().chain(s.q.iter()) {
            put(*v);
        }
        put(s.worst_late);
        put(s.worst_compute);
        let u = [
            s.tick,
            s.phase as u64 | (s.has_true as u64) << 8,
            s.queued,
            s.underruns,
            s.rejected,
            s.clamps,
            s.deadline_misses,
            s.flags.bits() as u64,
            s.label as u64,
        ];
        for (cell, v) in self.u.iter().zip(u) {
            cell.store(v, Ordering::Relaxed);
        }
        self.seq.store(seq.wrapping_add(2), Ordering::Release);
    }

    /// A consistent copy of the latest status.
    pub fn read(&self) -> Status {
        loop {
            let before = self.seq.load(Ordering::Acquire);
            if before % 2 == 1 {
                std::hint::spin_loop();
                continue;
            }
            let f: [f64; N_F64] =
                std::array::from_fn(|i| f64::from_bits(self.f[i].load(Ordering::Relaxed)));
            let u: [u64; N_U64] = std::array::from_fn(|i| self.u[i].load(Ordering::Relaxed));
            std::sync::atomic::fence(Ordering::Acquire);
            if self.seq.load(Ordering::Relaxed) != before {
                continue;
            }
            let six = |k: usize| -> [f64; 6] { std::array::from_fn(|i| f[1 + 6 * k + i]) };
            let base = 1 + 24;
            return Status {
                tick: u[0],
                t: f[0],
                phase: Phase::from_u8((u[1] & 0xff) as u8),
                has_true: (u[1] >> 8) & 1 == 1,
                target: six(0),
                setpoint: six(1),
                estimate: six(2),
                true_pose: six(3),
                current: std::array::from_fn(|i| f[base + i]),
                q: std::array::from_fn(|i| f[base + NJ + i]),
                worst_late: f[base + 2 * NJ],
                worst_compute: f[base + 2 * NJ + 1],
                queued: u[2],
                underruns: u[3],
                rejected: u[4],
                clamps: u[5],
                deadline_misses: u[6],
                flags: TickFlags::from_bits(u[7] as u32),
                label: u[8] as u16,
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn round_trip() {
        let cell = StatusCell::default();
        let s = Status {
            tick: 42,
            t: 0.042,
            phase: Phase::Track,
            target: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            estimate: [0.5; 6],
            has_true: true,
            current: std::array::from_fn(|i| i as f64),
            q: [0.25; NJ],
            underruns: 3,
            worst_late: 1e-5,
            flags: TickFlags::from_bits(0b101),
            label: 3,
            ..Status::default()
        };
        cell.write(&s);
        assert_eq!(cell.read(), s);
    }

    #[test]
    fn readers_never_see_a_torn_snapshot() {
        let cell = Arc::new(StatusCell::default());
        let w = cell.clone();
        let writer = std::thread::spawn(move || {
            for k in 0..20_000u64 {
                let x = k as f64;
                w.write(&Status {
                    tick: k,
                    t: x,
                    target: [x; 6],
                    current: [x; NJ],
                    ..Status::default()
                });
            }
        });
        let mut reads = 0;
        while !writer.is_finished() || reads < 100 {
            let s = cell.read();
            assert!(s.target.iter().all(|v| *v == s.t));
            assert!(s.current.iter().all(|v| *v == s.t));
            assert_eq!(s.tick as f64, s.t);
            reads += 1;
        }
        writer.join().unwrap();
    }
}
