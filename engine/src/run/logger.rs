//! The logger thread: drains the control thread's records into the CSV log
//! (and a side log the prompt opens), keeps the run's statistics and the
//! verdict of each labelled segment, and acts on the link's quality.

use super::summary::link_verdict;
use super::Labels;
use crate::backend::{LinkQuality, LinkStats};
use crate::log::stats::{FeedForwardStats, RunFigures, RunStats};
use crate::log::writer::{CsvLog, SideLogError, SideWriter};
use crate::log::{Markers, SideLog, TickRecord};
use crate::robot::LinkLimits;
use crate::signals::Signals;
use crate::units::coords_from_si;
use crate::verdict::{SegmentTally, Verdict};
use crossbeam::channel::{Receiver, Sender};
use ringbuf::traits::{Consumer, Observer};
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

/// Requests to the logger thread.
pub(super) enum SideRequest {
    /// Open a side log at the next record; answers once it is open.
    Start(PathBuf, Sender<Result<(), SideLogError>>),
    /// Close the side log; answers with what it holds.
    Stop(Sender<Option<SideLog>>),
}

/// What the logger thread ends with.
pub(super) struct LogOutcome {
    pub(super) figures: RunFigures,
    pub(super) link: Option<LinkStats>,
    pub(super) verdict: Verdict,
    pub(super) error: Option<String>,
}

/// The logger thread's whole state, given once at spawn.
pub(super) struct Logger {
    /// The control thread's records.
    pub(super) records: ringbuf::HeapCons<TickRecord>,
    /// Where the CSV log goes (`None`: no log, statistics only).
    pub(super) path: Option<PathBuf>,
    pub(super) labels: Labels,
    pub(super) signals: Arc<Signals>,
    /// Under the virtual clock (the log's wall-time columns are left out).
    pub(super) fast: bool,
    pub(super) side_requests: Receiver<SideRequest>,
    pub(super) feedforward: FeedForwardStats,
    pub(super) tally: SegmentTally,
    pub(super) link_limits: LinkLimits,
    /// The log's `marker` column's source, when it has one.
    pub(super) markers: Option<Markers>,
    /// The log's `veh_*` columns' source, in a cued run.
    pub(super) vehicle: Option<crate::log::VehicleTrack>,
}

/// The files being written and what was learnt so far.
struct Writing {
    quality: LinkQuality,
    csv: Option<CsvLog>,
    side: Option<SideWriter>,
    side_pending: Option<(PathBuf, Sender<Result<(), SideLogError>>)>,
    error: Option<String>,
    names: Vec<String>,
    has_link: bool,
    link: Option<LinkStats>,
    stats: RunStats,
}

impl Logger {
    /// Write until the control loop has finished and every record is written.
    pub(super) fn run(mut self) -> LogOutcome {
        let mut w = Writing {
            quality: LinkQuality::Good,
            csv: None,
            side: None,
            side_pending: None,
            error: None,
            names: Vec::new(),
            has_link: false,
            link: None,
            stats: RunStats::new(self.feedforward),
        };
        loop {
            let done = self.signals.control_done.load(Ordering::Acquire);
            let mut got = false;
            while let Ok(req) = self.side_requests.try_recv() {
                w.side_request(req);
            }
            while let Some(r) = self.records.try_pop() {
                got = true;
                self.record(&mut w, &r, done);
            }
            if done && !got && self.records.is_empty() {
                break;
            }
            if !got {
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        if let Some(mut c) = w.csv.take() {
            if let Err(e) = c.writer.flush() {
                w.error = Some(format!("flushing the log failed: {e}"));
            }
        }
        w.close_side();
        LogOutcome {
            figures: w.stats.finish(),
            link: w.link,
            verdict: self.tally.finish(),
            error: w.error,
        }
    }

    /// One record: into the log and the side log, the statistics, the
    /// segment's tally, the link's verdict.
    fn record(&mut self, w: &mut Writing, r: &TickRecord, done: bool) {
        w.open_pending_side(r);
        if w.csv.is_none() && w.error.is_none() {
            if let Some(p) = &self.path {
                w.has_link = r.has_link;
                match CsvLog::open_cued(p, r, self.markers.is_some(), self.vehicle.is_some()) {
                    Ok(c) => w.csv = Some(c),
                    Err(e) => {
                        eprintln!("\nerror: {e}; stopping smoothly");
                        self.signals.log_failed.store(true, Ordering::SeqCst);
                        self.signals.stop.store(true, Ordering::SeqCst);
                        w.error = Some(e.to_string());
                    }
                }
            }
        }
        let label_id = r.label as usize;
        if label_id >= w.names.len() {
            w.names = self.labels.lock().expect("label table").names().to_vec();
        }
        let label = w.names.get(label_id).map(String::as_str).unwrap_or("");
        if let Some(c) = w.csv.as_mut() {
            let marker = self.markers.as_ref().and_then(|m| {
                if done && self.records.is_empty() {
                    m.take_all()
                } else {
                    m.take_until(r.tick)
                }
            });
            // The approach plays toward the first setpoint, not from the
            // vehicle: its rows have no sample.
            let veh = self
                .vehicle
                .as_ref()
                .filter(|_| !r.flags.intersects(crate::log::TickFlags::APPROACH))
                .and_then(|v| v.take_until(r.taken));
            if let Err(e) = c.row_cued(r, label, self.fast, veh, marker.as_deref()) {
                let e = format!("writing the log failed at t = {:.3} s: {e}", r.t);
                // Said at once, and the motion stops smoothly: a run
                // that cannot be reviewed must not go on.
                eprintln!(
                    "\nerror: {e}; stopping smoothly (free some space, or choose another --log)"
                );
                self.signals.log_failed.store(true, Ordering::SeqCst);
                self.signals.stop.store(true, Ordering::SeqCst);
                w.error = Some(e);
                w.csv = None;
            }
        }
        if let Some(s) = w.side.as_mut() {
            if s.csv.row(r, label, self.fast).is_err() {
                w.side = None;
            } else {
                s.log.rows += 1;
                s.log.to_t = r.t;
            }
        }
        w.stats.add(r);
        let (target, estimate) = (coords_from_si(r.target), coords_from_si(r.estimate));
        self.tally
            .add(r.label as u32, label, r.t, &target, &estimate, r.flags);
        if r.has_link {
            self.link(w, r);
        }
    }

    /// The backend judges its link; the run acts on the verdict: a
    /// warning, or a smooth stop (the same as a requested one).
    fn link(&self, w: &mut Writing, r: &TickRecord) {
        w.link = Some(r.link);
        if r.link.quality <= w.quality {
            return;
        }
        w.quality = r.link.quality;
        if w.quality == LinkQuality::Stop {
            self.signals.stop.store(true, Ordering::SeqCst);
        }
        eprintln!(
            "\nwarning at t = {:.3} s: the link to the robot is {}{}",
            r.t,
            link_verdict(&r.link, &self.link_limits),
            if w.quality == LinkQuality::Stop {
                "; stopping smoothly"
            } else {
                ""
            }
        );
    }
}

impl Writing {
    /// Open or close the side log, as asked.
    fn side_request(&mut self, req: SideRequest) {
        match req {
            SideRequest::Start(path, reply) => {
                self.close_side();
                if let Some((_, old)) = self.side_pending.replace((path, reply)) {
                    let _ = old.send(Err(SideLogError::Replaced));
                }
            }
            SideRequest::Stop(reply) => {
                if let Some((_, old)) = self.side_pending.take() {
                    let _ = old.send(Err(SideLogError::NoRow));
                }
                let _ = reply.send(self.close_side());
            }
        }
    }

    /// A side log asked for opens at this record.
    fn open_pending_side(&mut self, r: &TickRecord) {
        let Some((path, reply)) = self.side_pending.take() else {
            return;
        };
        match CsvLog::open(&path, r) {
            Ok(c) => {
                self.side = Some(SideWriter {
                    csv: c,
                    log: SideLog {
                        path,
                        rows: 0,
                        from_t: r.t,
                        to_t: r.t,
                    },
                });
                let _ = reply.send(Ok(()));
            }
            Err(e) => {
                let _ = reply.send(Err(e.into()));
            }
        }
    }

    /// Close the side log: what it holds.
    fn close_side(&mut self) -> Option<SideLog> {
        let mut w = self.side.take()?;
        // A failed flush leaves fewer rows than counted: say so in the answer.
        if w.csv.writer.flush().is_err() {
            w.log.rows = 0;
        }
        Some(w.log)
    }
}
