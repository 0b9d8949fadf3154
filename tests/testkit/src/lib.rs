//! Test support shared by every crate of the workspace (a dev-dependency
//! only):
//!
//! - [`prerequisite`]: a test whose prerequisite is missing (not root, no
//!   tmux, no Chromium) says `SKIPPED` where it can be seen — and fails when
//!   `CI=true`, so a missing tool never passes as a test that ran;
//! - [`CountingAlloc`] and [`count_allocations`]: a global allocator that
//!   counts the allocations of one thread while a closure runs, for the
//!   tests that prove a real-time path allocation-free;
//! - [`BusyLoops`]: threads spinning for a while, a busy host for the
//!   wall-clock tests that must hold on one.
//!
//! ```
//! // In a test: skip (or fail under CI) when a tool is missing.
//! if let Err(why) = testkit::prerequisite("my_test", testkit::have("sh")) {
//!     return; // `why` was printed as a SKIPPED line
//! }
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::io::Write;
use std::sync::atomic::Ordering;

/// Whether the tests run under continuous integration (`CI=true`).
pub fn ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// `Ok` when `ready` is; otherwise a missing prerequisite of `test`: under
/// `CI=true` a panic (the run fails), else a `SKIPPED test: why` line written
/// straight to the terminal's stderr (past the test harness's capture, so it
/// shows among the results) and `Err(why)`: the caller returns.
pub fn prerequisite(test: &str, ready: Result<(), String>) -> Result<(), String> {
    let Err(why) = ready else {
        return Ok(());
    };
    if ci() {
        panic!("{test}: prerequisite missing under CI=true: {why}");
    }
    let _ = writeln!(std::io::stderr().lock(), "SKIPPED {test}: {why}");
    Err(why)
}

/// `Ok` when `program` is on the `PATH`, else why not.
pub fn have(program: &str) -> Result<(), String> {
    let found = std::env::var_os("PATH")
        .is_some_and(|paths| std::env::split_paths(&paths).any(|dir| dir.join(program).is_file()));
    if found {
        Ok(())
    } else {
        Err(format!(
            "{program} is not installed (./test.sh installs it when run as root)"
        ))
    }
}

/// `Ok` when running as root, else why it is needed.
pub fn root(for_what: &str) -> Result<(), String> {
    // The effective uid, from /proc (no libc call needed).
    let uid = std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("Uid:"))
                .and_then(|l| l.split_whitespace().nth(2).map(str::to_string))
        })
        .unwrap_or_default();
    if uid == "0" {
        Ok(())
    } else {
        Err(format!("{for_what} needs root"))
    }
}

// Per thread, counters included: tests run in parallel threads of one
// process, and one counting beside another (rapier's step allocates) must
// not add to its counts.
thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static GROWN: Cell<i64> = const { Cell::new(0) };
}

fn counted() -> bool {
    COUNTING.try_with(Cell::get).unwrap_or(false)
}

/// Add to this thread's counts (while it counts).
fn tally(allocations: u64, grown: i64) {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + allocations));
    let _ = GROWN.try_with(|c| c.set(c.get() + grown));
}

/// A global allocator that forwards to the system's and counts the
/// allocations (and reallocations) of the thread inside
/// [`count_allocations`], and by how much they grew its heap. Install it in
/// the test file:
///
/// ```ignore
/// #[global_allocator]
/// static ALLOC: testkit::CountingAlloc = testkit::CountingAlloc;
/// ```
pub struct CountingAlloc;

// SAFETY: every call forwards the caller's pointer and layout unchanged to
// the system allocator; the counters are const thread-local `Cell`s,
// none of which allocates.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if counted() {
            tally(1, layout.size() as i64);
        }
        // SAFETY: forwarding the caller's layout to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if counted() {
            tally(0, -(layout.size() as i64));
        }
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if counted() {
            tally(1, new_size as i64 - layout.size() as i64);
        }
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// What [`count_allocations`] saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Allocations {
    /// Allocations and reallocations made by the closure's thread.
    pub count: u64,
    /// Bytes by which they grew the heap (allocated minus freed; negative
    /// when the closure freed more than it took).
    pub grown: i64,
}

/// Run `f` on this thread and count its allocations. Panics first if
/// [`CountingAlloc`] is not the global allocator (a counter that cannot
/// count would pass every test).
pub fn count_allocations<R>(f: impl FnOnce() -> R) -> (R, Allocations) {
    fn measure(f: &mut dyn FnMut()) -> Allocations {
        ALLOCATIONS.with(|c| c.set(0));
        GROWN.with(|c| c.set(0));
        COUNTING.with(|c| c.set(true));
        f();
        COUNTING.with(|c| c.set(false));
        Allocations {
            count: ALLOCATIONS.with(|c| c.replace(0)),
            grown: GROWN.with(|c| c.replace(0)),
        }
    }
    let probe = measure(&mut || drop(std::hint::black_box(Box::new([0u8; 64]))));
    assert_eq!(
        probe,
        Allocations { count: 1, grown: 0 },
        "the counting allocator is not installed: add `#[global_allocator] static ALLOC: testkit::CountingAlloc = testkit::CountingAlloc;`"
    );
    let mut f = Some(f);
    let mut out = None;
    let seen = measure(&mut || out = Some((f.take().expect("called once"))()));
    (out.expect("ran"), seen)
}

/// The tare's mass and window from the summary's `tare:` line
/// ("payload 1.000 kg from the gravity currents at home (t = 0.50–1.00 s, …").
pub fn tare_of(stdout: &str) -> (f64, f64) {
    let line = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("tare:"))
        .unwrap_or_else(|| panic!("no tare line in\n{stdout}"));
    let mass = line
        .split("payload ")
        .nth(1)
        .and_then(|s| s.split(" kg").next())
        .unwrap_or_else(|| panic!("no estimate in {line}"))
        .parse::<f64>()
        .unwrap();
    let to = line
        .split('–')
        .nth(1)
        .and_then(|s| s.split(" s").next())
        .unwrap()
        .parse::<f64>()
        .unwrap();
    (mass, to)
}

/// `n` threads spinning until dropped (`max` at most, should the test
/// forget): a busy host beside a wall-clock test.
pub struct BusyLoops {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl BusyLoops {
    pub fn start(n: usize, max: std::time::Duration) -> BusyLoops {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let threads = (0..n)
            .map(|k| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let t0 = std::time::Instant::now();
                    let mut x = k as u64 + 1;
                    while !stop.load(Ordering::Relaxed) && t0.elapsed() < max {
                        for _ in 0..10_000 {
                            x = std::hint::black_box(x.wrapping_mul(6364136223846793005) + 1);
                        }
                    }
                })
            })
            .collect();
        BusyLoops { stop, threads }
    }
}

impl Drop for BusyLoops {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
