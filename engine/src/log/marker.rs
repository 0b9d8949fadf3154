//! Markers: text another program writes into the run log at the current
//! tick (`mpscript serve`'s `marker`), in the log's last column, `marker`
//! (a group of the column table, [`super::columns::MARKER_COLUMN`]; the
//! reader puts the markers in [`super::read::RunLog::markers`]).
//!
//! A run started with [`crate::run::RunOptions::markers`] has the
//! column; [`Markers::mark`] stamps a text with the control thread's tick
//! count and the logger thread writes it in that tick's row (several in
//! one tick are joined by ` | `). Never touched by the control thread.

pub use super::columns::MARKER_COLUMN;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// The markers of a run: written by anyone, read by the logger.
#[derive(Clone)]
pub struct Markers {
    queue: Arc<Mutex<VecDeque<(u64, String)>>>,
    waiting: Arc<AtomicUsize>,
    /// The control thread's tick count now.
    tick: Arc<dyn Fn() -> u64 + Send + Sync>,
}

impl Markers {
    /// Markers stamped with the tick `tick` reads.
    pub(crate) fn new(tick: Arc<dyn Fn() -> u64 + Send + Sync>) -> Self {
        Markers {
            queue: Arc::default(),
            waiting: Arc::default(),
            tick,
        }
    }

    /// Write `text` at the current tick (its line breaks become spaces).
    pub fn mark(&self, text: &str) {
        let tick = (self.tick)();
        let text = text.replace(['\n', '\r'], " ");
        let mut q = self.queue.lock().unwrap_or_else(|e| e.into_inner());
        q.push_back((tick, text));
        self.waiting.store(q.len(), Ordering::Release);
    }

    /// The markers due by `tick`, joined, if any.
    pub(crate) fn take_until(&self, tick: u64) -> Option<String> {
        if self.waiting.load(Ordering::Acquire) == 0 {
            return None;
        }
        let mut q = self.queue.lock().unwrap_or_else(|e| e.into_inner());
        let mut out: Option<String> = None;
        while q.front().is_some_and(|m| m.0 <= tick) {
            let (_, text) = q.pop_front()?;
            match out.as_mut() {
                Some(o) => {
                    o.push_str(" | ");
                    o.push_str(&text);
                }
                None => out = Some(text),
            }
        }
        self.waiting.store(q.len(), Ordering::Release);
        out
    }

    /// Whatever is left (the run ended before its tick was logged).
    pub(crate) fn take_all(&self) -> Option<String> {
        self.take_until(u64::MAX)
    }
}
