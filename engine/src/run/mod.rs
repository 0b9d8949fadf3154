//! A run: the three threads and their contracts.
//!
//! ```text
//!  script thread ──Setpoint ring (SPSC, ≈20 ms)──▶ control thread (1 kHz) ──TickRecord ring──▶ logger thread ──▶ CSV
//!  (ScriptBody)       backpressure when full          the staged tick (control::Stage)     summary statistics
//!       ▲                                                   │  ▲               ▲
//!       │                      Signals (atomics; jog cell) ◀── RunControl ◀── CLI / REPL
//!       └── the live engine's ControlMsg ◀── REPL ──reads── StatusCell ◀─────┘ (seqlock, never blocks)
//! ```
//!
//! [`start`] connects and arms the backend, then spawns the threads and
//! returns a [`RunHandle`]: the REPL keeps it and drives the live engine
//! ([`crate::live`], whose producer owns its control channel);
//! `mpscript run` waits on [`RunHandle::join`] for the [`RunSummary`].
//!
//! - [`pace`]: [`RunClock`], the wall clock or the virtual one (`--fast`),
//!   and all that a run does differently under them;
//! - [`handle`]: [`RunHandle`] and [`RunControl`], whose methods pause,
//!   resume, stop, estop and jog the run;
//! - `logger`: the logger thread; [`summary`]: [`RunSummary`], the end of a run.

mod handle;
mod logger;
pub mod pace;
pub mod summary;

pub use handle::{OperatorSignal, RunControl, RunHandle, SignalWatch};
pub use pace::RunClock;
pub use summary::{link_verdict, RunSummary};

use crate::backend::{Backend, BackendError};
use crate::clock::{fifo_thread, lock_memory, realtime_thread_setup, KeepAwake, RealtimeGrant};
use crate::control::{ControlConfig, Controller, StopReason};
use crate::log::stats::FeedForwardStats;
use crate::log::{Markers, TickRecord};
use crate::names::SharedTable;
use crate::robot::RobotModel;
use crate::signals::Signals;
use crate::source::RingSink;
use crate::status::StatusCell;
use crate::stream::pose_stream;
use crate::verdict::SegmentTally;
use crossbeam::channel::unbounded;
use handle::ControlOutcome;
use logger::Logger;
use ringbuf::traits::Split;
use ringbuf::HeapRb;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Label names by id (id 0 = no label). Appended by the script thread, read by the logger.
pub type Labels = SharedTable;

/// Intern `name` in `labels`, returning its id.
pub fn intern_label(labels: &Labels, name: &str) -> u16 {
    let id = labels.lock().expect("label table").intern(name);
    id.min(u16::MAX as u32) as u16
}

/// Stack of the producer's thread (bytes): 64 MiB, the deepest evaluation
/// of a script the script host's limits allow, with room to spare
/// (`script::host::SCRIPT_STACK`).
pub const PRODUCER_STACK: usize = 64 << 20;

/// What the script thread gets.
pub struct ProducerContext {
    pub sink: RingSink,
    pub labels: Labels,
    pub signals: Arc<Signals>,
}

/// The script thread's body: produce setpoints until done. An `Err` is the
/// script's error (with its location); the run then stops smoothly.
pub type ScriptBody = Box<dyn FnOnce(ProducerContext) -> Result<(), ProducerError> + Send>;

/// Why a producer ended before its motion did (a script's own error): the
/// run stops smoothly and its summary shows the message.
pub type ProducerError = Box<dyn std::error::Error + Send + Sync>;

/// How to run.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub control: ControlConfig,
    /// Pose stream depth in setpoints (≈ ms of latency at 1 kHz).
    pub ring_depth: usize,
    /// Virtual clock: as fast as the backend allows.
    pub fast: bool,
    /// Ask for SCHED_FIFO, core pinning and mlockall (wall clock only).
    pub realtime: bool,
    /// How long before each deadline the wall clock stops sleeping and spins
    /// (s). Typical 0.5 ms: a virtual machine's timer wake-up can be late by
    /// more than 200 µs, which a longer spin absorbs.
    pub spin: f64,
    /// With `realtime`, keep the control core from idling between ticks
    /// ([`KeepAwake`]): on a virtual machine whose idle vCPU halts, 3 to 20
    /// times fewer late ticks (docs/engine.md).
    pub keep_awake: bool,
    /// At rest with nothing to play (an idle prompt, `serve` with no
    /// client moving it), wait for each deadline asleep, and let the kept
    /// awake core idle: those ticks may start late by the kernel's wake-up
    /// (tens of µs) without harm. `false` keeps the loop spinning as when
    /// it moves (`bench remote` measures what clients cost the loop so).
    pub rest_asleep: bool,
    /// Where to write the CSV log.
    pub log_path: Option<PathBuf>,
    /// Record ring depth (ticks buffered for the logger).
    pub record_depth: usize,
    /// Label table of the producer (a script's own), else a new one.
    pub labels: Option<Labels>,
    /// Script-location table of the producer, for error messages.
    pub origins: Option<SharedTable>,
    /// The log has a `marker` column that [`RunHandle::markers`] writes to.
    pub markers: bool,
    /// The log has the `veh_*` columns, written from this track (a cued
    /// run: the script's cue records into it, [`crate::log::vehicle`]).
    pub vehicle: Option<crate::log::VehicleTrack>,
    /// The producer's own stop flag (a script's: it aborts a busy
    /// evaluation), raised by every stop of the run ([`RunControl`]).
    pub producer_stop: Option<Arc<AtomicBool>>,
}

impl RunOptions {
    pub fn new(model: &RobotModel) -> Self {
        RunOptions {
            control: ControlConfig::from_model(model),
            ring_depth: 20,
            fast: false,
            realtime: true,
            spin: 5e-4,
            keep_awake: true,
            rest_asleep: true,
            log_path: None,
            record_depth: 8192,
            labels: None,
            origins: None,
            markers: false,
            vehicle: None,
            producer_stop: None,
        }
    }
}

/// SCHED_FIFO priority of the backend's blocking set-up: below the control
/// thread's 80, above every ordinary thread.
const SETUP_PRIORITY: u8 = 70;

/// Connect and arm `backend`, then start the script, control and logger threads.
pub fn start(
    model: &RobotModel,
    mut backend: Box<dyn Backend>,
    opts: RunOptions,
    producer: ScriptBody,
) -> Result<RunHandle, BackendError> {
    let period = opts.control.period;
    // Memory is locked here, on this ordinary thread, before the backend is
    // armed: `mlockall` takes tens of ms, which on the SCHED_FIFO control
    // thread (its first act once the backend is armed) were taken whole
    // from its core — starving, on a 2-core machine, the Solo backend's hold
    // thread into the master board's 20 ms timeout, or a fake board's
    // process into the 50 ms link-loss detection.
    let realtime = opts.realtime && !opts.fast;
    let mlock = realtime && lock_memory();
    // The blocking set-up keeps time too: a board's own timeout (the Solo's
    // master board goes limp after 20 ms without a command) runs from the
    // first command of the arming on, and an ordinary thread of a loaded
    // 2-core machine can wait longer than that for its core. So connect and
    // arm run on a thread of their own at SCHED_FIFO below the control
    // thread's (when permitted); a thread the backend starts to hold the
    // robot until the first tick inherits it.
    std::thread::scope(|s| {
        s.spawn(|| {
            if realtime {
                fifo_thread(SETUP_PRIORITY);
            }
            backend.connect(period)?;
            backend.arm()
        })
        .join()
        .unwrap_or_else(|_| Err(BackendError::new("the arming thread panicked")))
    })?;
    let backend_name = backend.name();
    let signals = Arc::new(Signals::default());
    let status = Arc::new(StatusCell::default());
    let labels = opts.labels.clone().unwrap_or_default();
    let (sp_prod, mut sp_cons) = pose_stream(RunClock::ring_depth(opts.fast, opts.ring_depth));
    let (mut rec_prod, rec_cons) = HeapRb::<TickRecord>::new(opts.record_depth.max(16)).split();

    let script_thread = {
        let ctx = ProducerContext {
            sink: RingSink::new(sp_prod, signals.clone(), opts.fast),
            labels: labels.clone(),
            signals: signals.clone(),
        };
        let signals = signals.clone();
        std::thread::Builder::new()
            .name("mpscript-script".into())
            .stack_size(PRODUCER_STACK)
            .spawn(move || {
                let r = producer(ctx);
                // A script error ends the run where the script failed: the
                // setpoints before it (buffered ahead) are played, then the
                // control loop stops smoothly (`ScriptError`).
                if r.is_err() {
                    signals.script_error.store(true, Ordering::SeqCst);
                }
                signals.producer_done.store(true, Ordering::SeqCst);
                r
            })
            .expect("spawn the script thread")
    };

    let (side_logs, side_rx) = unbounded();
    let markers = {
        let signals = signals.clone();
        Markers::new(Arc::new(move || signals.ticks.load(Ordering::Relaxed)))
    };
    let logger_thread = {
        let marks = opts.markers.then(|| markers.clone());
        let signals = signals.clone();
        let labels = labels.clone();
        let path = opts.log_path.clone();
        let fast = opts.fast;
        let ff = FeedForwardStats {
            mode: opts.control.mode,
            i_max: opts.control.i_max,
            ..FeedForwardStats::default()
        };
        let logger = Logger {
            records: rec_cons,
            path,
            labels,
            signals: signals.clone(),
            fast,
            side_requests: side_rx,
            feedforward: ff,
            tally: SegmentTally::new(model.limits.tracking),
            link_limits: model.link,
            markers: marks,
            vehicle: opts.vehicle.clone(),
        };
        std::thread::Builder::new()
            .name("mpscript-log".into())
            .spawn(move || {
                let outcome = logger.run();
                signals.log_done.store(true, Ordering::SeqCst);
                outcome
            })
            .expect("spawn the logger thread")
    };

    let control_thread = {
        let signals = signals.clone();
        let status = status.clone();
        let model = model.clone();
        let opts = opts.clone();
        std::thread::Builder::new()
            .name("mpscript-control".into())
            .spawn(move || {
                let mut grant = if realtime {
                    RealtimeGrant {
                        mlock,
                        ..realtime_thread_setup(true)
                    }
                } else {
                    RealtimeGrant::default()
                };
                // Dropped with this thread, at the end of the loop.
                let awake = if opts.keep_awake && realtime {
                    let k = grant.core.and_then(KeepAwake::start);
                    grant.awake = k.is_some();
                    k
                } else {
                    None
                };
                // A virtual clock's wait for a stalled producer gives up
                // after this much wall time.
                let watchdog = Duration::from_secs_f64(model.limits.underrun_timeout.max(1.0));
                let mut clock = RunClock::new(opts.fast, period, opts.spin, watchdog);
                let mut ctl = Controller::new(&model, opts.control);
                let mut dropped = 0u64;
                clock.start();
                loop {
                    let late = clock.wait_next();
                    if ctl.wants_setpoint() {
                        clock.await_setpoints(&sp_cons, 1, &signals.producer_done);
                    }
                    if let Some(n) = ctl.wants_lookahead() {
                        // The tare's look down the stream sees what a real-time
                        // run's script, running ahead, has produced by then.
                        clock.await_setpoints(&sp_cons, n, &signals.producer_done);
                    }
                    let rec = ctl.tick(backend.as_mut(), &mut sp_cons, &signals, &status, late);
                    // An idle prompt's platform at rest: sleep between ticks.
                    let asleep = opts.rest_asleep && ctl.resting();
                    clock.relax(asleep);
                    if let Some(k) = &awake {
                        k.pause(asleep);
                    }
                    if !clock.hand_over(&mut rec_prod, rec) {
                        dropped += 1;
                    }
                    if ctl.done() {
                        break;
                    }
                }
                backend.disarm();
                signals.control_done.store(true, Ordering::SeqCst);
                ControlOutcome {
                    reason: ctl.reason().unwrap_or(StopReason::EndOfScript),
                    counters: ctl.counters,
                    stages: ctl.stages,
                    dropped,
                    grant,
                }
            })
            .expect("spawn the control thread")
    };

    Ok(RunHandle {
        control: handle::RunControl {
            signals,
            producer_stop: opts.producer_stop,
        },
        status,
        labels,
        backend_name,
        wall: !opts.fast,
        log_path: opts.log_path,
        side_logs,
        origins: opts.origins,
        link_limits: model.link,
        control_thread,
        script_thread,
        logger_thread,
        markers,
    })
}
