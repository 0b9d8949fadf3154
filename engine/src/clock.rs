//! Time for the control loop, injected: a [`WallClock`] that paces ticks at
//! absolute deadlines, and a [`VirtualClock`] that runs them as fast as the
//! backend allows (`--fast`). The same tick code runs under both.
//!
//! The wall clock sleeps with `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`
//! until shortly before the deadline, then spins for the last stretch, so the
//! wake-up jitter of the kernel is absorbed by the spin. [`realtime_setup`]
//! asks for SCHED_FIFO, a pinned core and locked memory, and reports what was
//! granted.

use nix::sys::time::TimeSpec;
use nix::time::{clock_gettime, clock_nanosleep, ClockId, ClockNanosleepFlags};

/// A source of tick deadlines.
pub trait Clock: Send {
    /// Start counting: the first deadline is now.
    fn start(&mut self);

    /// Wait for the next tick's deadline. Returns how late the tick starts
    /// against its deadline (s, ≥ 0 for the wall clock; 0 for a virtual clock).
    ///
    /// # Real-time
    /// No allocation, lock or formatting; blocks only until the deadline.
    fn wait_next(&mut self) -> f64;

    /// Seconds since `start` (wall or virtual).
    fn elapsed(&self) -> f64;

    /// Whether ticks are paced by real time.
    fn is_wall(&self) -> bool;

    /// While `on`, wait for the deadline asleep, without the final spin: the
    /// next tick may start late by the kernel's wake-up (an idle prompt's
    /// loop uses no CPU between its ticks). Default: ignored.
    ///
    /// # Real-time
    fn relax(&mut self, _on: bool) {}
}

/// The monotonic clock now (ns, `CLOCK_MONOTONIC`): the wall clock's
/// deadlines and the take clock's stamps ([`crate::stream::TakeClock`]).
///
/// # Real-time
/// A clock read (the vDSO, no system call).
pub fn now_ns() -> i64 {
    let t = clock_gettime(ClockId::CLOCK_MONOTONIC).expect("CLOCK_MONOTONIC is always there");
    t.tv_sec() * 1_000_000_000 + t.tv_nsec()
}

/// Paces ticks every `period` at absolute deadlines.
pub struct WallClock {
    period_ns: i64,
    spin_ns: i64,
    relaxed: bool,
    start_ns: i64,
    next_ns: i64,
}

impl WallClock {
    /// A clock of `period` seconds that spins the last `spin` seconds before each deadline.
    pub fn new(period: f64, spin: f64) -> Self {
        WallClock {
            period_ns: (period * 1e9).round() as i64,
            spin_ns: (spin * 1e9).round() as i64,
            relaxed: false,
            start_ns: 0,
            next_ns: 0,
        }
    }
}

impl Clock for WallClock {
    fn start(&mut self) {
        self.start_ns = now_ns();
        self.next_ns = self.start_ns;
    }

    fn wait_next(&mut self) -> f64 {
        let deadline = self.next_ns;
        let wake = if self.relaxed {
            deadline
        } else {
            deadline - self.spin_ns
        };
        if now_ns() < wake {
            let ts = TimeSpec::new(wake / 1_000_000_000, wake % 1_000_000_000);
            // EINTR only shortens the sleep; the spin below finishes the wait.
            let _ = clock_nanosleep(
                ClockId::CLOCK_MONOTONIC,
                ClockNanosleepFlags::TIMER_ABSTIME,
                &ts,
            );
        }
        let mut now = now_ns();
        while now < deadline {
            std::hint::spin_loop();
            now = now_ns();
        }
        let late = now - deadline;
        // Keep the absolute schedule; after a long stall (more than 10 periods
        // behind) start afresh instead of racing through the backlog.
        self.next_ns = if late > 10 * self.period_ns {
            now + self.period_ns
        } else {
            deadline + self.period_ns
        };
        late as f64 * 1e-9
    }

    fn elapsed(&self) -> f64 {
        (now_ns() - self.start_ns) as f64 * 1e-9
    }

    fn is_wall(&self) -> bool {
        true
    }

    fn relax(&mut self, on: bool) {
        self.relaxed = on;
    }
}

/// Runs ticks back to back; time advances by one period per tick.
pub struct VirtualClock {
    period: f64,
    ticks: u64,
}

impl VirtualClock {
    pub fn new(period: f64) -> Self {
        VirtualClock { period, ticks: 0 }
    }
}

impl Clock for VirtualClock {
    fn start(&mut self) {
        self.ticks = 0;
    }

    fn wait_next(&mut self) -> f64 {
        self.ticks += 1;
        0.0
    }

    fn elapsed(&self) -> f64 {
        self.ticks as f64 * self.period
    }

    fn is_wall(&self) -> bool {
        false
    }
}

/// What the operating system granted the control thread.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RealtimeGrant {
    /// SCHED_FIFO priority obtained.
    pub fifo: bool,
    /// Pinned to this core.
    pub core: Option<usize>,
    /// Memory locked (`mlockall`).
    pub mlock: bool,
    /// The control core kept awake ([`KeepAwake`]).
    pub awake: bool,
    /// The process's other threads moved off the control core (and the
    /// threads they start after it stay off: they inherit the mask).
    pub alone: bool,
}

impl RealtimeGrant {
    /// One line for the user: what was and was not granted, and how to get it.
    pub fn describe(&self) -> String {
        let yes_no = |b: bool| if b { "yes" } else { "no" };
        let mut s = format!(
            "real-time: SCHED_FIFO {}, core pinning {}, mlockall {}",
            yes_no(self.fifo),
            self.core
                .map(|c| format!("core {c}"))
                .unwrap_or_else(|| "no".into()),
            yes_no(self.mlock)
        );
        if self.alone {
            s.push_str(", the core to itself");
        }
        if self.awake {
            s.push_str(", core kept awake");
        }
        if !self.fifo || !self.mlock {
            s.push_str(" (grant CAP_SYS_NICE and CAP_IPC_LOCK, or run as root, for all three)");
        }
        s
    }
}

/// Ask for real-time scheduling on the calling thread: SCHED_FIFO at
/// priority 80, pinned to the last core, all memory locked. Degrades
/// gracefully: whatever is refused is reported, nothing fails.
pub fn realtime_setup(want_fifo: bool) -> RealtimeGrant {
    let mut grant = realtime_thread_setup(want_fifo);
    grant.mlock = lock_memory();
    grant
}

/// The calling thread's part of [`realtime_setup`]: SCHED_FIFO at priority
/// 80 and the last core; memory is left as it is (`mlock` false).
pub fn realtime_thread_setup(want_fifo: bool) -> RealtimeGrant {
    use thread_priority::{
        set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy,
        ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
    };
    let mut grant = RealtimeGrant::default();
    if want_fifo {
        if let Ok(p) = ThreadPriorityValue::try_from(80u8) {
            grant.fifo = set_thread_priority_and_policy(
                thread_native_id(),
                ThreadPriority::Crossplatform(p),
                ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
            )
            .is_ok();
        }
    }
    // The cores the process could use when it first asked: a later control
    // thread (a second run in one process) starts from a thread already kept
    // off the control core, whose own mask no longer shows it.
    static CORES: std::sync::OnceLock<Option<Vec<core_affinity::CoreId>>> =
        std::sync::OnceLock::new();
    if let Some(cores) = CORES.get_or_init(core_affinity::get_core_ids) {
        if let Some(last) = cores.last() {
            if core_affinity::set_for_current(*last) {
                grant.core = Some(last.id);
                grant.alone = keep_others_off(cores, last.id);
            }
        }
    }
    grant
}

/// Move every other thread of the process off `core`, onto the rest of
/// `cores` (the calling thread's before it was pinned); `false` when there
/// is no other core or a thread refused.
///
/// A thread on the control core does not only wait for the SCHED_FIFO loop
/// to yield: the kernel's work for its system calls (a socket's softirq on
/// loopback, where the sender's core delivers the packet) runs there
/// without preemption. (With `bench remote`'s clients at 1 kHz the p99
/// did not measurably change either way on a 2-core VM: docs/remote.md,
/// *Numbers*.) Threads those threads start later inherit their mask, so they stay off
/// too; the calling thread keeps its own.
fn keep_others_off(cores: &[core_affinity::CoreId], core: usize) -> bool {
    use nix::sched::{sched_setaffinity, CpuSet};
    use nix::unistd::{gettid, Pid};
    let mut rest = CpuSet::new();
    let mut any = false;
    for c in cores.iter().filter(|c| c.id != core) {
        any |= rest.set(c.id).is_ok();
    }
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return false;
    };
    let me = gettid().as_raw();
    let mut ok = any;
    for tid in tasks
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<i32>().ok())
    {
        if tid != me {
            // A thread that ended meanwhile is no longer in the way.
            ok &= sched_setaffinity(Pid::from_raw(tid), &rest).is_ok()
                || !std::path::Path::new(&format!("/proc/self/task/{tid}")).exists();
        }
    }
    ok
}

/// Ask for SCHED_FIFO at `priority` on the calling thread (threads it
/// spawns inherit it); `false` when refused. For a thread that mostly sleeps
/// but must keep time, as a backend's blocking set-up does.
pub fn fifo_thread(priority: u8) -> bool {
    use thread_priority::{
        set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy,
        ThreadPriority, ThreadPriorityValue, ThreadSchedulePolicy,
    };
    ThreadPriorityValue::try_from(priority).is_ok_and(|p| {
        set_thread_priority_and_policy(
            thread_native_id(),
            ThreadPriority::Crossplatform(p),
            ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
        )
        .is_ok()
    })
}

/// Lock the whole process's memory, present and future (`mlockall`); `false`
/// when refused. Slow: every mapped page is faulted in (35 to 50 ms for a
/// run, mostly the script thread's stack, on a 2-core machine), and on a
/// SCHED_FIFO thread that time is taken from its core whole — whatever else
/// waits there (a thread keeping a board's 20 ms timeout from striking, say)
/// does not run meanwhile. Call it from an ordinary thread, before anything
/// depends on keeping time.
pub fn lock_memory() -> bool {
    use nix::sys::mman::{mlockall, MlockAllFlags};
    mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE).is_ok()
}

/// Keeps one core from going idle: a `SCHED_IDLE` thread pinned to it spins
/// whenever nothing else wants the core. In a virtual machine whose idle
/// vCPU halts (an exit to the hypervisor, which may then run something else
/// on the physical CPU), the control thread's timer then wakes a running
/// vCPU instead of a halted one. Anything else on the core preempts the
/// spinner at once; the cost is the core shown 100 % busy.
pub struct KeepAwake {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    paused: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl KeepAwake {
    /// Start the spinner on `core` (the control thread's, from
    /// [`RealtimeGrant::core`]); `None` when the core or the policy is refused.
    pub fn start(core: usize) -> Option<KeepAwake> {
        use std::sync::atomic::{AtomicBool, Ordering};
        use thread_priority::{
            set_thread_priority_and_policy, thread_native_id, NormalThreadSchedulePolicy,
            ThreadPriority, ThreadSchedulePolicy,
        };
        let core = core_affinity::CoreId { id: core };
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let paused = std::sync::Arc::new(AtomicBool::new(false));
        let (tx, rx) = std::sync::mpsc::channel();
        let (flag, resting) = (stop.clone(), paused.clone());
        let thread = std::thread::Builder::new()
            .name("mpscript-awake".into())
            .spawn(move || {
                let ok = core_affinity::set_for_current(core)
                    && set_thread_priority_and_policy(
                        thread_native_id(),
                        ThreadPriority::Min,
                        ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Idle),
                    )
                    .is_ok();
                let _ = tx.send(ok);
                if ok {
                    while !flag.load(Ordering::Relaxed) {
                        if resting.load(Ordering::Relaxed) {
                            std::thread::sleep(std::time::Duration::from_millis(1));
                        } else {
                            std::hint::spin_loop();
                        }
                    }
                }
            })
            .ok()?;
        if rx.recv().unwrap_or(false) {
            Some(KeepAwake {
                stop,
                paused,
                thread: Some(thread),
            })
        } else {
            let _ = thread.join();
            None
        }
    }
}

impl KeepAwake {
    /// Sleep instead of spinning while `on` (the platform rests at an idle
    /// prompt: nothing needs the core awake).
    ///
    /// # Real-time
    pub fn pause(&self, on: bool) {
        self.paused.store(on, std::sync::atomic::Ordering::Relaxed);
    }
}

impl Drop for KeepAwake {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// What a [`stall_probe`] saw: times the probing thread did not run while
/// it was spinning (interrupts, the hypervisor running another guest on this
/// vCPU, kernel work): the floor of any loop's lateness on this machine.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StallReport {
    /// Time spent spinning (s): the part of the run that was watched.
    pub watched: f64,
    /// Gaps of at least 100 µs, 500 µs and 1 ms.
    pub gaps_100us: u64,
    pub gaps_500us: u64,
    pub gaps_1ms: u64,
    /// Longest gap (s).
    pub max_gap: f64,
}

/// Watch for stalls on the calling thread for `seconds`: each millisecond,
/// spin `busy` s reading the monotonic clock, recording every gap between
/// two reads, then sleep the rest (so a SCHED_FIFO thread stays under the
/// kernel's real-time throttling, 95 % by default).
pub fn stall_probe(seconds: f64, busy: f64) -> StallReport {
    let mut r = StallReport::default();
    let end = now_ns() + (seconds * 1e9) as i64;
    let busy_ns = (busy.clamp(0.0, 1e-3) * 1e9) as i64;
    let mut next = now_ns();
    while next < end {
        let stop = next + busy_ns;
        let mut prev = now_ns();
        let start = prev;
        while prev < stop {
            let now = now_ns();
            let gap = now - prev;
            if gap >= 100_000 {
                r.gaps_100us += 1;
                r.gaps_500us += u64::from(gap >= 500_000);
                r.gaps_1ms += u64::from(gap >= 1_000_000);
                r.max_gap = r.max_gap.max(gap as f64 * 1e-9);
            }
            prev = now;
        }
        r.watched += (prev - start) as f64 * 1e-9;
        next += 1_000_000;
        let ts = TimeSpec::new(next / 1_000_000_000, next % 1_000_000_000);
        let _ = clock_nanosleep(
            ClockId::CLOCK_MONOTONIC,
            ClockNanosleepFlags::TIMER_ABSTIME,
            &ts,
        );
        next = next.max(now_ns());
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stall_probe_watches_what_it_spins() {
        let r = stall_probe(0.05, 5e-4);
        // 50 periods of 0.5 ms spinning: at most 25 ms watched (plus the
        // last read's overrun), and some of it even when a loaded machine
        // preempts the thread for most periods (a period whose spin starts
        // late still reads the clock at least once).
        assert!(r.watched > 0.0 && r.watched < 0.030, "{r:?}");
        assert!(r.gaps_1ms <= r.gaps_500us && r.gaps_500us <= r.gaps_100us);
    }

    #[test]
    fn virtual_clock_counts_ticks() {
        let mut c = VirtualClock::new(1e-3);
        c.start();
        for _ in 0..250 {
            assert_eq!(c.wait_next(), 0.0);
        }
        assert!((c.elapsed() - 0.25).abs() < 1e-12);
        assert!(!c.is_wall());
    }

    #[test]
    fn wall_clock_keeps_absolute_deadlines() {
        // 50 ticks of 2 ms take at least 98 ms (the first is immediate) and
        // every tick starts at or after its deadline. The reference instant
        // is read before the clock starts: a preemption between the two
        // (a loaded machine) then only lengthens the measured time.
        let mut c = WallClock::new(2e-3, 2e-4);
        let t0 = std::time::Instant::now();
        c.start();
        for _ in 0..50 {
            let late = c.wait_next();
            assert!(late >= 0.0);
        }
        assert!(t0.elapsed().as_secs_f64() >= 0.098);
    }
}
