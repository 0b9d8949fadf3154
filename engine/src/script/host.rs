//! The Rhai host: [`build_engine`] registers the script API as one module per
//! concept (`pose`, `motion`, `play`) and sets every limit of the sandbox.
//!
//! Limits (all in [`ScriptConfig`]):
//! - operations between two `play`/`wait` calls, and per closure sample
//!   (counted in `on_progress`, which also watches the stop flag, so a stop
//!   request aborts a running script at its next operation);
//! - call depth, expression depth, modules;
//! - the script's data: with a heap meter ([`super::memory`]), its growth
//!   since the engine was built against [`ScriptConfig::max_memory`], checked
//!   at every operation and before each call that allocates a size set by a
//!   number; without one, Rhai's string/array/map sizes;
//! - no `eval`, no file, process or network access (Rhai has none unless a
//!   host registers it); imports only through the sandboxed resolver.

use super::error::LimitFigures;
use super::memory::{self, MemoryMeter};
use super::producer::{Producer, ProducerConfig, SharedTable};
use super::resolver::{SandboxResolver, Sources};
use super::{motion_mod, play_mod, pose_mod};
use crate::robot::RobotModel;
use rhai::{Dynamic, Engine, AST};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, OnceLock, Weak};

/// Stack of every thread that evaluates a script (bytes): the run's and the
/// prompt's script thread, and the dry run of `check` and the preflight, so
/// what the dry run evaluated the run can evaluate too. It holds the deepest
/// evaluation the limits allow ([`ScriptConfig::max_call_levels`] function
/// levels, [`super::value::MAX_MOTION_DEPTH`] motion levels,
/// [`super::resolver::MAX_IMPORT_DEPTH`] imports) with room to spare.
pub const SCRIPT_STACK: usize = 64 << 20;

/// Everything that configures a script host.
#[derive(Clone, Debug)]
pub struct ScriptConfig {
    /// Folders searched by `import`, in order: the script's folder, `stdlib/`,
    /// then `MPSCRIPT_PATH`.
    pub search_path: Vec<PathBuf>,
    /// Operations allowed between two `play`/`wait` calls (typical 5 000 000).
    pub max_ops_between_plays: u64,
    /// Operations allowed per closure sample (typical 100 000).
    pub max_ops_per_sample: u64,
    /// Function call depth (typical 64).
    pub max_call_levels: usize,
    /// Expression depth at global level and inside functions.
    pub max_expr_depths: (usize, usize),
    /// Longest string (characters).
    pub max_string_size: usize,
    /// Largest array (elements).
    pub max_array_size: usize,
    /// Largest map (entries).
    pub max_map_size: usize,
    /// The heap meter that bounds the script's data (default: the one
    /// installed with [`memory::set_memory_meter`]); with one, the three sizes
    /// above are not used.
    pub memory_meter: Option<MemoryMeter>,
    /// Bytes the script's data may grow by, read from the meter (typical 512 MiB).
    pub max_memory: usize,
    /// Most modules imported.
    pub max_modules: usize,
    /// Sampling and joins.
    pub producer: ProducerConfig,
    /// `jog`, `go_to` and `go_home`: their speed when no duration is given.
    pub jog: JogConfig,
    /// A robot to check the targets of `jog`, `go_to` and `go_home` against before
    /// anything moves (`None`: only the run's own checks apply).
    pub reach: Option<Arc<RobotModel>>,
}

/// How `jog`, `go_to` and `go_home` choose a duration when none is given.
#[derive(Clone, Debug)]
pub struct JogConfig {
    /// Linear speed (m/s, typical 0.02) and angular speed (rad/s, typical 10°/s).
    pub speed: (f64, f64),
    /// Shortest move (s, typical 0.3).
    pub min_duration: f64,
}

impl Default for JogConfig {
    fn default() -> Self {
        JogConfig {
            speed: (0.02, 10f64.to_radians()),
            min_duration: 0.3,
        }
    }
}

impl Default for ScriptConfig {
    fn default() -> Self {
        ScriptConfig {
            search_path: vec![default_stdlib()],
            max_ops_between_plays: 5_000_000,
            max_ops_per_sample: 100_000,
            max_call_levels: 64,
            max_expr_depths: (64, 64),
            max_string_size: 100_000,
            max_array_size: 100_000,
            max_map_size: 1_000,
            memory_meter: memory::memory_meter(),
            max_memory: 512 << 20,
            max_modules: 64,
            producer: ProducerConfig::default(),
            jog: JogConfig::default(),
            reach: None,
        }
    }
}

/// The `stdlib/` folder: `MPSCRIPT_STDLIB` if set, else the one shipped
/// beside the engine's sources.
pub fn default_stdlib() -> PathBuf {
    std::env::var_os("MPSCRIPT_STDLIB")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../stdlib")))
}

/// The folders of `MPSCRIPT_PATH`.
pub fn env_path() -> Vec<PathBuf> {
    std::env::var_os("MPSCRIPT_PATH")
        .map(|p| {
            std::env::split_paths(&p)
                .filter(|p| !p.as_os_str().is_empty())
                .collect()
        })
        .unwrap_or_default()
}

impl ScriptConfig {
    /// The search path for a script in `script_dir`: that folder, `stdlib/`,
    /// then `MPSCRIPT_PATH`.
    pub fn for_script_dir(script_dir: Option<PathBuf>) -> Self {
        let mut search_path: Vec<PathBuf> = script_dir.into_iter().collect();
        search_path.push(default_stdlib());
        search_path.extend(env_path());
        ScriptConfig {
            search_path,
            ..ScriptConfig::default()
        }
    }

    pub(crate) fn figures(&self) -> LimitFigures {
        LimitFigures {
            ops_between_plays: self.max_ops_between_plays,
            ops_per_sample: self.max_ops_per_sample,
            call_levels: self.max_call_levels,
            string: self.max_string_size,
            array: self.max_array_size,
            map: self.max_map_size,
            memory_mib: self.max_memory >> 20,
        }
    }
}

/// Operation budget and stop flag, read by `on_progress`.
#[derive(Debug)]
pub struct Guard {
    /// Raise to stop the script at its next operation.
    pub stop: Arc<AtomicBool>,
    in_closure: AtomicBool,
    reset: AtomicBool,
    base: AtomicU64,
    max_between: u64,
    max_sample: u64,
    meter: Option<MemoryMeter>,
    mem_base: AtomicUsize,
    max_memory: usize,
}

impl Guard {
    fn new(cfg: &ScriptConfig) -> Self {
        Guard {
            stop: Arc::new(AtomicBool::new(false)),
            in_closure: AtomicBool::new(false),
            reset: AtomicBool::new(true),
            base: AtomicU64::new(0),
            max_between: cfg.max_ops_between_plays,
            max_sample: cfg.max_ops_per_sample,
            meter: cfg.memory_meter,
            mem_base: AtomicUsize::new(cfg.memory_meter.map_or(0, |m| m())),
            max_memory: cfg.max_memory,
        }
    }

    /// Bytes the script's data may still grow by (`None`: no meter).
    pub fn memory_left(&self) -> Option<usize> {
        let m = self.meter?;
        let used = m().saturating_sub(self.mem_base.load(Ordering::Relaxed));
        Some(self.max_memory.saturating_sub(used))
    }

    /// Start a new operation budget (at each play/wait and each evaluation).
    pub fn renew(&self) {
        self.reset.store(true, Ordering::Relaxed);
    }

    /// Mark that a closure sample is (not) being evaluated; returns the
    /// previous mark (to restore after a closure evaluated inside another).
    pub(crate) fn set_in_closure(&self, on: bool) -> bool {
        self.in_closure.swap(on, Ordering::Relaxed)
    }

    /// Is a motion closure being evaluated (for one sample) right now?
    pub fn in_closure(&self) -> bool {
        self.in_closure.load(Ordering::Relaxed)
    }

    fn progress(&self, ops: u64) -> Option<Dynamic> {
        if self.stop.load(Ordering::Relaxed) {
            return Some("stop".into());
        }
        if self.memory_left() == Some(0) {
            return Some(memory::OVER_BUDGET.into());
        }
        if self.in_closure.load(Ordering::Relaxed) {
            return (ops > self.max_sample).then(|| "sample-ops".into());
        }
        if self.reset.swap(false, Ordering::Relaxed) {
            self.base.store(ops, Ordering::Relaxed);
        }
        let used = ops.saturating_sub(self.base.load(Ordering::Relaxed));
        (used > self.max_between).then(|| "ops".into())
    }
}

/// State shared by the registered functions and the [`super::Program`].
pub struct Session {
    /// Limits and the stop flag.
    pub guard: Guard,
    /// The sampler while a program runs.
    pub(crate) producer: Mutex<Option<Producer>>,
    /// Label table (id → name).
    pub labels: SharedTable,
    /// Script locations of `play` calls (id → `file:line:col`).
    pub origins: SharedTable,
    /// Source texts by name, for error messages.
    pub sources: Sources,
    /// The engine, for closures.
    pub(crate) engine: OnceLock<Weak<Engine>>,
    /// The AST closures are evaluated against.
    pub(crate) ast: Mutex<Option<Arc<AST>>>,
    /// Name of the main script (for locations).
    pub main_file: Mutex<String>,
    /// The configuration.
    pub config: ScriptConfig,
}

/// Build a sandboxed engine with the motion API registered.
pub fn build_engine(config: &ScriptConfig) -> (Arc<Engine>, Arc<Session>) {
    let session = Arc::new(Session {
        guard: Guard::new(config),
        producer: Mutex::new(None),
        labels: Arc::default(),
        origins: Arc::default(),
        sources: Arc::default(),
        engine: OnceLock::new(),
        ast: Mutex::new(None),
        main_file: Mutex::new(String::new()),
        config: config.clone(),
    });
    let mut engine = Engine::new();
    // With a meter the sizes are bounded by the memory budget: Rhai's own size
    // limits would rescan a whole array after each call on it (a loop of
    // pushes would cost the square of its length).
    let metered = config.memory_meter.is_some();
    let size = |n: usize| if metered { 0 } else { n };
    engine
        .set_max_operations(0)
        .set_max_call_levels(config.max_call_levels)
        .set_max_expr_depths(config.max_expr_depths.0, config.max_expr_depths.1)
        .set_max_string_size(size(config.max_string_size))
        .set_max_array_size(size(config.max_array_size))
        .set_max_map_size(size(config.max_map_size))
        .set_max_modules(config.max_modules)
        .set_max_variables(10_000)
        .set_max_functions(10_000);
    engine.disable_symbol("eval");
    let s = session.clone();
    engine.on_progress(move |ops| s.guard.progress(ops));
    engine.set_module_resolver(SandboxResolver::new(
        config.search_path.clone(),
        session.sources.clone(),
    ));
    pose_mod::register(&mut engine);
    motion_mod::register(&mut engine, &session);
    play_mod::register(&mut engine, &session);
    if metered {
        memory::register(&mut engine, &session);
    }
    let engine = Arc::new(engine);
    let _ = session.engine.set(Arc::downgrade(&engine));
    (engine, session)
}
