//! How frames and time reach the client and the fake board: the
//! [`Transport`] trait (one Ethernet frame at a time, non-blocking) and the
//! [`Clock`] trait (monotonic time, sleeping for the blocking setup phases).
//!
//! Implementations: the raw socket ([`crate::link::RawSocket`]) with the
//! [`MonotonicClock`] for real links, and [`Lockstep`], an in-process link
//! that embeds a [`FakeBoard`] and a virtual clock: sleeping advances the
//! board tick by tick, so a test of a whole session runs deterministically
//! and faster than real time.
//!
//! # Real-time
//! `send`, `recv` and `now_us` are called from the 1 kHz thread: the raw
//! socket and the monotonic clock neither allocate, lock nor block. The
//! in-process [`Lockstep`] takes a mutex (it is a test fixture, shared with
//! the test driving it).

use crate::fake_board::FakeBoard;
use crate::protocol::MAX_FRAME;
use std::collections::VecDeque;
use std::fmt;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// A link error on the real-time path: small and `Copy`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkError {
    /// The OS refused the operation (`errno`).
    Os { errno: i32 },
    /// The other end is gone.
    Closed,
}

impl fmt::Display for LinkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            LinkError::Os { errno } => write!(
                f,
                "network error: {}",
                std::io::Error::from_raw_os_error(errno)
            ),
            LinkError::Closed => write!(f, "the link is closed"),
        }
    }
}

impl std::error::Error for LinkError {}

/// One Ethernet frame at a time, never blocking.
pub trait Transport: Send {
    /// Send one whole frame. A full queue may drop it silently, as a wire does.
    ///
    /// # Real-time
    fn send(&mut self, frame: &[u8]) -> Result<(), LinkError>;

    /// Copy the next received frame into `buf`, returning its length, or
    /// `None` when nothing is waiting. Longer frames are truncated to `buf`.
    ///
    /// # Real-time
    fn recv(&mut self, buf: &mut [u8; MAX_FRAME]) -> Result<Option<usize>, LinkError>;

    /// The MAC address frames are sent from.
    fn mac(&self) -> [u8; 6];

    /// Also deliver the frames this host sends on the link, where the
    /// transport gets them at all (a raw socket bound to one EtherType does
    /// not: the kernel hands outgoing frames only to all-protocol sockets);
    /// the session tells its own apart by session id.
    fn watch_outgoing(&mut self, _on: bool) {}

    /// A second, independent sender on the same link, for a keep-alive
    /// thread; `None` where that makes no sense (a virtual-time link).
    fn sender(&self) -> Option<Box<dyn Transport>> {
        None
    }
}

/// Monotonic time, and sleeping for the blocking (non-real-time) phases.
pub trait Clock: Send {
    /// Microseconds since an arbitrary origin.
    ///
    /// # Real-time
    fn now_us(&self) -> u64;

    /// Block for `us` microseconds. Never called on the 1 kHz path.
    fn sleep_us(&mut self, us: u64);
}

/// The OS monotonic clock.
#[derive(Clone, Copy, Debug)]
pub struct MonotonicClock {
    origin: Instant,
}

impl MonotonicClock {
    pub fn new() -> Self {
        MonotonicClock {
            origin: Instant::now(),
        }
    }
}

impl Default for MonotonicClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for MonotonicClock {
    fn now_us(&self) -> u64 {
        self.origin.elapsed().as_micros() as u64
    }

    fn sleep_us(&mut self, us: u64) {
        std::thread::sleep(Duration::from_micros(us));
    }
}

/// A frame in flight, fixed size.
#[derive(Clone, Copy)]
struct Frame {
    len: usize,
    bytes: [u8; MAX_FRAME],
}

struct LockstepInner {
    board: FakeBoard,
    /// Virtual time (µs) and the time of the board's next tick.
    now_us: u64,
    next_tick_us: u64,
    to_pc: VecDeque<Frame>,
    /// Frames the test injects, delivered to the PC before the board's.
    injected: VecDeque<Frame>,
}

/// The most frames held for the PC; older ones are dropped, as a socket's
/// receive buffer would.
const QUEUE: usize = 256;

/// An in-process link to an embedded [`FakeBoard`] on a virtual clock.
///
/// Cloning gives another handle on the same link: the client owns one (as
/// its [`Transport`] and [`Clock`]), the test keeps one to advance time,
/// inject frames and faults, and look at the board.
#[derive(Clone)]
pub struct Lockstep {
    inner: Arc<Mutex<LockstepInner>>,
}

impl Lockstep {
    /// A link to `board`, at virtual time 0.
    pub fn new(board: FakeBoard) -> Lockstep {
        Lockstep {
            inner: Arc::new(Mutex::new(LockstepInner {
                board,
                now_us: 0,
                next_tick_us: 1000,
                to_pc: VecDeque::with_capacity(QUEUE),
                injected: VecDeque::with_capacity(QUEUE),
            })),
        }
    }

    fn lock(&self) -> MutexGuard<'_, LockstepInner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Work on the board (faults, inspection).
    pub fn with_board<R>(&self, f: impl FnOnce(&mut FakeBoard) -> R) -> R {
        f(&mut self.lock().board)
    }

    /// Advance virtual time by `us`, ticking the board every 1 ms.
    pub fn advance_us(&self, us: u64) {
        let mut g = self.lock();
        let end = g.now_us + us;
        while g.next_tick_us <= end {
            g.now_us = g.next_tick_us;
            g.next_tick_us += 1000;
            let inner = &mut *g;
            let to_pc = &mut inner.to_pc;
            inner.board.tick(&mut |f: &[u8]| {
                if to_pc.len() == QUEUE {
                    to_pc.pop_front();
                }
                let mut fr = Frame {
                    len: f.len().min(MAX_FRAME),
                    bytes: [0; MAX_FRAME],
                };
                fr.bytes[..fr.len].copy_from_slice(&f[..fr.len]);
                to_pc.push_back(fr);
            });
        }
        g.now_us = end;
    }

    /// Deliver `frame` to the PC side as if it came off the wire.
    pub fn inject_to_pc(&self, frame: &[u8]) {
        let mut fr = Frame {
            len: frame.len().min(MAX_FRAME),
            bytes: [0; MAX_FRAME],
        };
        fr.bytes[..fr.len].copy_from_slice(&frame[..fr.len]);
        self.lock().injected.push_back(fr);
    }

    /// Deliver `frame` to the board as if another host sent it (a second
    /// client, a spoofer).
    pub fn send_to_board(&self, frame: &[u8]) {
        self.lock().board.receive(frame);
    }

    /// Virtual time (µs).
    pub fn now(&self) -> u64 {
        self.lock().now_us
    }
}

impl Transport for Lockstep {
    fn send(&mut self, frame: &[u8]) -> Result<(), LinkError> {
        self.lock().board.receive(frame);
        Ok(())
    }

    fn recv(&mut self, buf: &mut [u8; MAX_FRAME]) -> Result<Option<usize>, LinkError> {
        let mut g = self.lock();
        let f = match g.injected.pop_front() {
            Some(f) => Some(f),
            None => g.to_pc.pop_front(),
        };
        Ok(f.map(|f| {
            buf[..f.len].copy_from_slice(&f.bytes[..f.len]);
            f.len
        }))
    }

    fn mac(&self) -> [u8; 6] {
        [0x02, 0x00, 0x00, 0x00, 0x00, 0x01]
    }
}

impl Clock for Lockstep {
    fn now_us(&self) -> u64 {
        self.now()
    }

    fn sleep_us(&mut self, us: u64) {
        self.advance_us(us);
    }
}
