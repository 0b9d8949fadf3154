//! A live run's handle: [`RunHandle`] (join, side logs, markers, process
//! signals) and [`RunControl`], its methods that stop, pause and steer it.

use super::logger::{LogOutcome, SideRequest};
use super::summary::RunSummary;
use super::{Labels, ProducerError};
use crate::clock::RealtimeGrant;
use crate::control::{Counters, StageTimes, StopReason};
use crate::log::writer::SideLogError;
use crate::log::{Markers, SideLog};
use crate::names::SharedTable;
use crate::robot::LinkLimits;
use crate::signals::Signals;
use crate::status::StatusCell;
use crossbeam::channel::Sender;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// A live run.
pub struct RunHandle {
    pub(super) control: RunControl,
    pub status: Arc<StatusCell>,
    pub labels: Labels,
    pub(super) backend_name: &'static str,
    pub(super) wall: bool,
    pub(super) log_path: Option<PathBuf>,
    pub(super) origins: Option<SharedTable>,
    pub(super) control_thread: std::thread::JoinHandle<ControlOutcome>,
    pub(super) script_thread: std::thread::JoinHandle<Result<(), ProducerError>>,
    pub(super) logger_thread: std::thread::JoinHandle<LogOutcome>,
    pub(super) side_logs: Sender<SideRequest>,
    pub(super) markers: Markers,
    pub(super) link_limits: LinkLimits,
}

/// A process signal sent to a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OperatorSignal {
    /// SIGINT: Ctrl-C.
    Interrupt,
    /// SIGTERM or SIGHUP (its number): the process is asked to end.
    Terminate(i32),
}

/// The signal watch of [`RunHandle::watch_signals`]; dropping it restores
/// the default handling.
pub struct SignalWatch {
    handle: signal_hook::iterator::Handle,
}

impl Drop for SignalWatch {
    fn drop(&mut self) {
        self.handle.close();
    }
}

/// What stops, pauses and steers a run, from any thread: the methods of
/// [`RunHandle::control`]. Each stop also ends the producer's work (a
/// script busy in a long evaluation is aborted by its stop flag).
#[derive(Clone)]
pub struct RunControl {
    pub(super) signals: Arc<Signals>,
    /// The producer's own stop flag ([`RunOptions::producer_stop`]).
    pub(super) producer_stop: Option<Arc<AtomicBool>>,
}

impl RunControl {
    /// Pause: the control loop stops taking setpoints and brakes to rest
    /// (the stream waits where it was).
    pub fn pause(&self) {
        self.signals.paused.store(true, Ordering::SeqCst);
    }

    /// Resume the stream where the pause left it.
    pub fn resume(&self) {
        self.signals.paused.store(false, Ordering::SeqCst);
    }

    /// A smooth stop: the motion brakes to rest and the run ends.
    pub fn stop(&self) {
        self.signals.stop.store(true, Ordering::SeqCst);
        self.stop_producer();
    }

    /// The immediate safe stop (damping); the run ends.
    pub fn estop(&self) {
        self.signals.estop.store(true, Ordering::SeqCst);
        self.stop_producer();
    }

    /// Ctrl-C: the first a smooth stop, the second an immediate safe stop.
    /// Returns how many have come.
    pub fn interrupt(&self) -> u32 {
        self.stop_producer();
        self.signals.interrupt()
    }

    /// SIGTERM or SIGHUP (its number): a smooth stop, as a first Ctrl-C.
    pub fn terminate(&self, signal: i32) {
        self.stop_producer();
        self.signals.terminate(signal);
    }

    /// End the producer's work now: a script busy in a long evaluation is
    /// aborted; the run goes on (a prompt's next line plays).
    pub fn stop_producer(&self) {
        if let Some(f) = &self.producer_stop {
            f.store(true, Ordering::SeqCst);
        }
    }

    /// The operator's continuous-jog velocity (m/s, rad/s per axis),
    /// followed while the producer is idle ([`crate::jog`]).
    pub fn jog(&self, v: [f64; 6]) {
        self.signals.jog.command(v);
    }

    /// The feed override: the live engine plays the motion playing now and
    /// every following one at the speed factor `k` (1 = as written), the
    /// one playing reaching it on a ramp ([`crate::source::feed`]); a move
    /// checked after this call is checked at `k`. `false` (nothing changed)
    /// unless `k` is finite and positive. A script run's producer plays at
    /// the factor it was started with and does not read it.
    pub fn feed(&self, k: f64) -> bool {
        self.signals.feed.set(k)
    }

    /// The feed override now ([`feed`](Self::feed)).
    pub fn feed_factor(&self) -> f64 {
        self.signals.feed.get()
    }

    /// Whether a smooth stop was asked for (by [`stop`](Self::stop), the
    /// link, a failed log).
    pub fn stopping(&self) -> bool {
        self.signals.stop.load(Ordering::Relaxed)
    }

    /// Whether the immediate safe stop was asked for.
    pub fn estopped(&self) -> bool {
        self.signals.estop.load(Ordering::SeqCst)
    }

    /// Whether the logger has written and flushed the whole log.
    pub fn log_done(&self) -> bool {
        self.signals.log_done.load(Ordering::SeqCst)
    }

    /// The tare of the home hold, once measured (or missed).
    pub fn tare(&self) -> crate::tare::TareState {
        self.signals.tare.get()
    }
}

/// The handle steers its run as [`RunControl`] does.
impl RunHandle {
    /// [`RunControl::pause`].
    pub fn pause(&self) {
        self.control.pause()
    }

    /// [`RunControl::resume`].
    pub fn resume(&self) {
        self.control.resume()
    }

    /// [`RunControl::stop`].
    pub fn stop(&self) {
        self.control.stop()
    }

    /// [`RunControl::estop`].
    pub fn estop(&self) {
        self.control.estop()
    }

    /// [`RunControl::interrupt`].
    pub fn interrupt(&self) -> u32 {
        self.control.interrupt()
    }

    /// [`RunControl::terminate`].
    pub fn terminate(&self, signal: i32) {
        self.control.terminate(signal)
    }

    /// [`RunControl::stop_producer`].
    pub fn stop_producer(&self) {
        self.control.stop_producer()
    }

    /// [`RunControl::jog`].
    pub fn jog(&self, v: [f64; 6]) {
        self.control.jog(v)
    }

    /// [`RunControl::feed`].
    pub fn feed(&self, k: f64) -> bool {
        self.control.feed(k)
    }

    /// [`RunControl::feed_factor`].
    pub fn feed_factor(&self) -> f64 {
        self.control.feed_factor()
    }

    /// [`RunControl::stopping`].
    pub fn stopping(&self) -> bool {
        self.control.stopping()
    }

    /// [`RunControl::estopped`].
    pub fn estopped(&self) -> bool {
        self.control.estopped()
    }

    /// [`RunControl::log_done`].
    pub fn log_done(&self) -> bool {
        self.control.log_done()
    }

    /// [`RunControl::tare`].
    pub fn tare(&self) -> crate::tare::TareState {
        self.control.tare()
    }
}

/// What the control thread ends with.
pub(super) struct ControlOutcome {
    pub(super) reason: StopReason,
    pub(super) counters: Counters,
    pub(super) stages: StageTimes,
    pub(super) dropped: u64,
    pub(super) grant: RealtimeGrant,
}

impl RunHandle {
    /// The run's markers: written into the log's `marker` column at the
    /// current tick (a run started with [`RunOptions::markers`]).
    pub fn markers(&self) -> Markers {
        self.markers.clone()
    }

    /// The script-location table of the run, if the producer gave one.
    pub fn origins(&self) -> Option<SharedTable> {
        self.origins.clone()
    }

    /// Start writing a second log to `path` from the next tick on (closing
    /// one already open); waits until the file is open.
    pub fn start_side_log(&self, path: &Path) -> Result<(), SideLogError> {
        let (tx, rx) = crossbeam::channel::bounded(1);
        self.side_logs
            .send(SideRequest::Start(path.to_path_buf(), tx))
            .map_err(|_| SideLogError::LoggerStopped)?;
        rx.recv_timeout(Duration::from_secs(5))
            .map_err(|_| SideLogError::NoAnswer)?
    }

    /// Close the second log; `None` when none was open.
    pub fn stop_side_log(&self) -> Option<SideLog> {
        let (tx, rx) = crossbeam::channel::bounded(1);
        self.side_logs.send(SideRequest::Stop(tx)).ok()?;
        rx.recv_timeout(Duration::from_secs(5)).ok().flatten()
    }

    /// Whether the control loop has finished.
    pub fn finished(&self) -> bool {
        self.control.signals.control_done.load(Ordering::Relaxed)
    }

    /// What stops, pauses and steers the run; a copy can go to another thread.
    pub fn control(&self) -> RunControl {
        self.control.clone()
    }

    /// The run's signals, to observe (the view, the LSL outlets); the
    /// run is steered through [`RunHandle::control`]'s methods.
    pub fn signals(&self) -> &Arc<Signals> {
        &self.control.signals
    }

    /// Turn the process signals an operator or the system sends (SIGINT,
    /// SIGTERM, SIGHUP) into calls of `on`, on a thread of their own, for as
    /// long as the returned watch lives. Without a watch these signals
    /// would kill the process mid-motion: no stop ramp, no summary, the log
    /// cut. `on` decides what each one means for this run (typically
    /// [`RunControl::interrupt`] and [`RunControl::terminate`]).
    pub fn watch_signals(
        &self,
        mut on: impl FnMut(OperatorSignal, &RunControl) + Send + 'static,
    ) -> std::io::Result<SignalWatch> {
        use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
        let mut sigs = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP])?;
        let handle = sigs.handle();
        let control = self.control.clone();
        std::thread::Builder::new()
            .name("mpscript-signals".into())
            .spawn(move || {
                for sig in sigs.forever() {
                    let s = if sig == SIGINT {
                        OperatorSignal::Interrupt
                    } else {
                        OperatorSignal::Terminate(sig)
                    };
                    on(s, &control);
                }
            })?;
        Ok(SignalWatch { handle })
    }

    /// Wait for the end of the run.
    pub fn join(self) -> RunSummary {
        let ctl = self.control_thread.join().expect("control thread");
        let script = self
            .script_thread
            .join()
            .unwrap_or_else(|_| Err("the script thread panicked".into()));
        let log = self.logger_thread.join().expect("logger thread");
        RunSummary {
            backend: self.backend_name,
            reason: ctl.reason,
            script_error: script.err().map(|e| e.to_string()),
            duration: log.figures.duration,
            ticks: ctl.counters.ticks,
            counters: ctl.counters,
            stages: ctl.stages,
            rmse_estimate: log.figures.rmse_estimate,
            rmse_true: log.figures.rmse_true,
            peak_current: log.figures.peak_current,
            feedforward: log.figures.feedforward,
            timing: log.figures.timing,
            dropped_records: ctl.dropped,
            log_path: self.log_path,
            log_error: log.error,
            tare: self.control.tare(),
            link: log.link,
            verdict: log.verdict,
            link_limits: self.link_limits,
            grant: ctl.grant,
            wall_clock: self.wall,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn control() -> (RunControl, Arc<AtomicBool>) {
        let flag = Arc::new(AtomicBool::new(false));
        let c = RunControl {
            signals: Arc::new(Signals::default()),
            producer_stop: Some(flag.clone()),
        };
        (c, flag)
    }

    #[test]
    fn every_stop_ends_the_producers_work_and_says_what_it_is() {
        let (c, flag) = control();
        c.stop();
        assert!(flag.load(Ordering::SeqCst) && c.stopping() && !c.estopped());

        let (c, flag) = control();
        c.estop();
        assert!(flag.load(Ordering::SeqCst) && c.estopped() && !c.stopping());

        let (c, flag) = control();
        assert_eq!((c.interrupt(), c.interrupt()), (1, 2));
        assert!(flag.load(Ordering::SeqCst));

        let (c, flag) = control();
        c.terminate(15);
        c.terminate(1);
        assert!(flag.load(Ordering::SeqCst));
        assert_eq!(
            c.signals.terminate.load(Ordering::SeqCst),
            15,
            "the first signal is kept"
        );
    }

    #[test]
    fn the_feed_is_set_through_the_control_and_a_bad_factor_is_refused() {
        let (c, flag) = control();
        assert_eq!(c.feed_factor(), 1.0);
        assert!(c.clone().feed(0.5));
        assert_eq!(c.signals.feed.get(), 0.5, "one cell for every copy");
        assert!(!c.feed(0.0) && !c.feed(f64::NAN));
        assert_eq!(c.feed_factor(), 0.5);
        assert!(!flag.load(Ordering::SeqCst) && !c.stopping(), "no stop");
    }

    #[test]
    fn a_pause_is_no_stop_and_resume_ends_it() {
        let (c, flag) = control();
        c.pause();
        assert!(c.signals.paused.load(Ordering::SeqCst));
        assert!(!flag.load(Ordering::SeqCst) && !c.stopping());
        c.resume();
        assert!(!c.signals.paused.load(Ordering::SeqCst));
        c.stop_producer();
        assert!(
            flag.load(Ordering::SeqCst) && !c.stopping(),
            "the run goes on"
        );
    }
}
