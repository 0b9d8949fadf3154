//! The marker texts a run's statuses make: where a labelled segment starts
//! and ends, where the platform stops and why, faults, pauses.
//!
//! Texts, one per marker, a word and a colon first so that a recording's
//! analysis can split them: `start: LABEL`, `end: LABEL`, `stop: REASON`,
//! `fault: …`, `pause`, `resume`, and `marker: TEXT` for those sent by other
//! parts of the program ([`crate::MarkerSender`]).

use engine::log::TickFlags;
use engine::signals::Signals;
use engine::status::{Phase, Status};
use std::sync::atomic::Ordering;

/// Turns successive statuses into marker texts.
#[derive(Debug, Default)]
pub struct MarkerTracker {
    seen: bool,
    label: u16,
    phase: Phase,
    fault: bool,
}

impl MarkerTracker {
    /// A tracker that has seen nothing.
    pub fn new() -> MarkerTracker {
        MarkerTracker::default()
    }

    /// The markers between the previous status and `s`, appended to `out`
    /// (ends before starts, a stop after the segment it ended). `labels`
    /// names the segments (called only when the segment changes);
    /// `signals`, when given, says why a stop happened.
    pub fn observe(
        &mut self,
        s: &Status,
        labels: &dyn Fn(u16) -> String,
        signals: Option<&Signals>,
        out: &mut Vec<String>,
    ) {
        if !self.seen {
            self.seen = true;
            self.phase = s.phase;
        }
        if s.label != self.label {
            if self.label != 0 {
                out.push(format!("end: {}", labels(self.label)));
            }
            if s.label != 0 {
                out.push(format!("start: {}", labels(s.label)));
            }
            self.label = s.label;
        }
        let fault = s.flags.intersects(TickFlags::FAULT);
        if fault && !self.fault {
            out.push("fault: the backend latched a fault (the run's summary says which)".into());
        }
        self.fault = fault;
        let was = self.phase;
        if s.phase != was {
            if s.phase.is_ending() && !was.is_ending() {
                out.push(format!("stop: {}", stop_reason(s, signals)));
            } else if s.phase == Phase::Paused {
                out.push("pause".into());
            } else if was == Phase::Paused {
                out.push("resume".into());
            }
            self.phase = s.phase;
        }
    }
}

/// Why the platform stopped, as far as the status and the run's signals say.
fn stop_reason(s: &Status, signals: Option<&Signals>) -> String {
    if s.flags.intersects(TickFlags::FAULT) {
        return "backend fault".into();
    }
    if let Some(g) = signals {
        if g.estop.load(Ordering::Relaxed) {
            return "emergency stop (damping)".into();
        }
        let n = g.terminate.load(Ordering::Relaxed);
        if n != 0 {
            return format!("{} received", engine::control::signal_name(n));
        }
        if g.interrupts.load(Ordering::Relaxed) > 0 {
            return "interrupted (Ctrl-C)".into();
        }
        if g.log_failed.load(Ordering::Relaxed) {
            return "the log could not be written".into();
        }
        if g.script_error.load(Ordering::Relaxed) {
            return "script error".into();
        }
    }
    if s.flags.intersects(TickFlags::REJECTED) {
        return "a setpoint beyond a limit was rejected".into();
    }
    match signals {
        Some(g) if g.stop.load(Ordering::Relaxed) => "stop requested".into(),
        Some(g) if g.producer_done.load(Ordering::Relaxed) => "end of the motion".into(),
        _ => "stopping".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use engine::names::NameTable;

    fn status(phase: Phase, label: u16, flags: TickFlags) -> Status {
        Status {
            phase,
            label,
            flags,
            ..Status::default()
        }
    }

    #[test]
    fn segments_stops_and_faults_become_markers() {
        let mut table = NameTable::default();
        let wave = table.intern("wave") as u16;
        let nod = table.intern("nod") as u16;
        let names = |id: u16| table.name(id as u32).to_string();
        let signals = Signals::default();
        let mut t = MarkerTracker::new();
        let mut out = Vec::new();
        t.observe(
            &status(Phase::Approach, 0, TickFlags::NONE),
            &names,
            Some(&signals),
            &mut out,
        );
        t.observe(
            &status(Phase::Track, wave, TickFlags::NONE),
            &names,
            Some(&signals),
            &mut out,
        );
        t.observe(
            &status(Phase::Track, wave, TickFlags::NONE),
            &names,
            Some(&signals),
            &mut out,
        );
        t.observe(
            &status(Phase::Paused, wave, TickFlags::NONE),
            &names,
            Some(&signals),
            &mut out,
        );
        t.observe(
            &status(Phase::Track, nod, TickFlags::NONE),
            &names,
            Some(&signals),
            &mut out,
        );
        signals.producer_done.store(true, Ordering::Relaxed);
        t.observe(
            &status(Phase::Hold, 0, TickFlags::NONE),
            &names,
            Some(&signals),
            &mut out,
        );
        t.observe(
            &status(Phase::Hold, 0, TickFlags::FAULT),
            &names,
            Some(&signals),
            &mut out,
        );
        t.observe(
            &status(Phase::Hold, 0, TickFlags::FAULT),
            &names,
            Some(&signals),
            &mut out,
        );
        assert_eq!(
            out,
            [
                "start: wave",
                "pause",
                "end: wave",
                "start: nod",
                "resume",
                "end: nod",
                "stop: end of the motion",
                "fault: the backend latched a fault (the run's summary says which)",
            ]
        );
    }

    #[test]
    fn a_stop_names_its_reason() {
        let table = NameTable::default();
        let names = |id: u16| table.name(id as u32).to_string();
        let signals = Signals::default();
        let mut out = Vec::new();
        let mut t = MarkerTracker::new();
        t.observe(
            &status(Phase::Track, 0, TickFlags::NONE),
            &names,
            Some(&signals),
            &mut out,
        );
        signals.interrupts.store(1, Ordering::Relaxed);
        t.observe(
            &status(Phase::Stopping, 0, TickFlags::NONE),
            &names,
            Some(&signals),
            &mut out,
        );
        // Stopping, then holding: one stop.
        t.observe(
            &status(Phase::Hold, 0, TickFlags::NONE),
            &names,
            Some(&signals),
            &mut out,
        );
        assert_eq!(out, ["stop: interrupted (Ctrl-C)"]);
        let mut t = MarkerTracker::new();
        out.clear();
        t.observe(
            &status(Phase::Track, 0, TickFlags::NONE),
            &names,
            None,
            &mut out,
        );
        t.observe(
            &status(Phase::Stopping, 0, TickFlags::REJECTED),
            &names,
            None,
            &mut out,
        );
        assert_eq!(out, ["stop: a setpoint beyond a limit was rejected"]);
    }
}
