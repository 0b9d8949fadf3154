//! `mpscript repl`: a prompt that drives a live engine.
//!
//! The prompt runs on the main thread and only sends control messages; the
//! script thread (`engine::live`) owns the Rhai program and feeds the pose
//! stream; the continuous jog goes straight to the control thread
//! (`engine::jog`). Engine messages are printed above the prompt with
//! rustyline's external printer.

use crate::backends::BackendArgs;
use crate::common::{ControlArgs, Failure, RobotArgs};
use clap::Args;
use crossbeam::channel::{unbounded, Receiver};
use engine::control::StopReason;
use engine::kinematics;
use engine::live::command::{self, Command, WORDS};
use engine::live::{self, ControlMsg, LiveEvent, LiveSink};
use engine::pose::Pose;
use engine::pose::AXES;
use engine::run::{self, OperatorSignal, RunHandle, RunOptions};
use engine::script::budget::BudgetConfig;
use engine::script::check::{check_program_until, limit_name};
use engine::script::recipes::{self, RecipeModule};
use engine::script::Program;
use engine::script::ScriptConfig;
use engine::source::Source;
use engine::units::format_pose;
use remote::Controller;
use rustyline::completion::Completer;
use rustyline::error::ReadlineError;
use rustyline::history::DefaultHistory;
use rustyline::validate::{ValidationContext, ValidationResult, Validator};
use rustyline::{CompletionType, Config, Editor, ExternalPrinter, Helper, Highlighter, Hinter};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// The prompt's name where control is shown (`welcome`, `state`, `busy`).
const PROMPT: &str = "the prompt";

/// Start a live engine and a prompt to jog the platform.
#[derive(Args, Debug)]
pub struct ReplArgs {
    #[command(flatten)]
    pub backend: BackendArgs,
    /// Log file (CSV); default `logs/repl-<unix time>.csv`.
    #[arg(long, value_name = "FILE")]
    pub log: Option<PathBuf>,
    /// Return home at a safe speed when leaving.
    #[arg(long)]
    pub park: bool,
    /// Pose stream depth in setpoints (the buffer while a motion plays).
    #[arg(long, default_value_t = 20, value_name = "N", value_parser = crate::common::ring_depth)]
    pub ring: usize,
    #[command(flatten)]
    pub control: ControlArgs,
    #[command(flatten)]
    pub robot: RobotArgs,
    #[command(flatten)]
    pub view: crate::common::ViewArgs,
    #[command(flatten)]
    pub lsl: crate::common::LslArgs,
    #[command(flatten)]
    pub listen: crate::live_engine::ListenArgs,
    /// Also be a ROS 2 node (`/mpscript`, domain `ROS_DOMAIN_ID`) sharing
    /// the prompt's engine and its control (docs/ros2.md); serves the
    /// protocol on loopback for it when --listen is not given.
    #[arg(long)]
    pub ros2: bool,
    /// The ROS 2 node's namespace.
    #[arg(long, value_name = "NS", default_value = "/", requires = "ros2")]
    pub ros2_namespace: String,
}

/// Completion of commands, axes and API functions; `{` blocks continue on
/// the next line.
#[derive(Helper, Hinter, Highlighter)]
struct ReplHelper {
    /// API function names.
    names: Vec<String>,
    /// Recipe modules on the search path.
    recipes: Vec<RecipeModule>,
    /// Variables, functions and `alias::recipe` names from the session's lines.
    session: Vec<String>,
}

impl ReplHelper {
    fn new(names: Vec<String>, recipes: Vec<RecipeModule>) -> Self {
        let mut session = Vec::new();
        for m in &recipes {
            session.push(format!("\"{}\"", m.name));
        }
        ReplHelper {
            names,
            recipes,
            session,
        }
    }

    /// Remember what a line defines: `let`/`const` variables, `fn`
    /// functions, and the recipes of `import "module" as alias`.
    fn learn(&mut self, line: &str) {
        let ident = |w: &str| {
            let w = w.trim_matches(|c: char| !(c.is_alphanumeric() || c == '_'));
            (!w.is_empty()).then(|| w.to_string())
        };
        let words: Vec<&str> = line.split_whitespace().collect();
        for (i, w) in words.iter().enumerate() {
            let next = words.get(i + 1).copied();
            match *w {
                "let" | "const" | "fn" => {
                    let name = next.and_then(|n| ident(n.split('(').next().unwrap_or(n)));
                    self.session.extend(name);
                }
                "import" => {
                    let module = next.map(|m| m.trim_matches(|c| c == '"' || c == ';'));
                    let alias = (words.get(i + 2) == Some(&"as"))
                        .then(|| words.get(i + 3).and_then(|a| ident(a)))
                        .flatten();
                    if let (Some(module), Some(alias)) = (module, alias) {
                        if let Some(m) = self.recipes.iter().find(|m| m.name == module) {
                            for r in &m.recipes {
                                self.session.push(format!("{alias}::{}", r.name));
                            }
                        }
                    }
                }
                _ => {}
            }
        }
        self.session.sort();
        self.session.dedup();
    }
}

impl Completer for ReplHelper {
    type Candidate = String;

    fn complete(
        &self,
        line: &str,
        pos: usize,
        _ctx: &rustyline::Context<'_>,
    ) -> rustyline::Result<(usize, Vec<String>)> {
        let head = &line[..pos];
        let start = head
            .rfind(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':' || c == '"'))
            .map_or(0, |i| i + 1);
        let word = &head[start..];
        let first = head[..start].trim().is_empty();
        let mut out: Vec<String> = if first {
            WORDS.iter().map(|w| format!("{w} ")).collect()
        } else if head.trim_start().starts_with("jog ") {
            AXES.iter()
                .map(|w| format!("{w} "))
                .chain(["over ".into(), "now".into(), "speed ".into()])
                .collect()
        } else if head.trim_start().starts_with("log ") {
            let mut out: Vec<String> = vec!["start ".into(), "stop".into()];
            out.retain(|c| c.starts_with(word));
            return Ok((start, out));
        } else {
            Vec::new()
        };
        // A verb that is also a short command (`jog`, `home`) completes as the command first.
        out.extend(
            self.names
                .iter()
                .filter(|n| !(first && WORDS.contains(&n.as_str())))
                .cloned(),
        );
        out.extend(self.session.iter().cloned());
        out.retain(|c| c.starts_with(word));
        out.sort();
        out.dedup();
        Ok((start, out))
    }
}

impl Validator for ReplHelper {
    fn validate(&self, ctx: &mut ValidationContext<'_>) -> rustyline::Result<ValidationResult> {
        // An unclosed `{` (outside strings) continues on the next line.
        let mut depth = 0i32;
        let mut quote: Option<char> = None;
        let mut escaped = false;
        for c in ctx.input().chars() {
            match quote {
                Some(q) => {
                    if escaped {
                        escaped = false;
                    } else if c == '\\' {
                        escaped = true;
                    } else if c == q {
                        quote = None;
                    }
                }
                None => match c {
                    '"' | '`' | '\'' => quote = Some(c),
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    _ => {}
                },
            }
        }
        Ok(if depth > 0 {
            ValidationResult::Incomplete
        } else {
            ValidationResult::Valid(None)
        })
    }
}

fn default_log() -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    PathBuf::from("logs").join(format!("repl-{secs}.csv"))
}

/// `$XDG_DATA_HOME/mpscript/history`, else `~/.local/share/mpscript/history`.
fn history_path() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_DATA_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/share")))?;
    Some(base.join("mpscript").join("history"))
}

/// Function names of the script API (for completion and `help functions`).
fn api_names(program: &engine::script::Program) -> (Vec<String>, Vec<String>) {
    let sigs: Vec<String> = program
        .engine()
        .gen_fn_signatures(false)
        .into_iter()
        .filter(|s| !s.contains("::") && !s.starts_with("get$") && !s.starts_with("set$"))
        .collect();
    let mut sigs = sigs;
    sigs.sort();
    sigs.dedup();
    let mut names: Vec<String> = sigs
        .iter()
        .filter_map(|s| s.split('(').next())
        .filter(|n| n.chars().next().is_some_and(|c| c.is_alphabetic()))
        .map(str::to_string)
        .collect();
    names.sort();
    names.dedup();
    (names, sigs)
}

struct Prompt {
    handle: RunHandle,
    /// The live engine's control channel.
    control: crossbeam::channel::Sender<ControlMsg>,
    timing: bool,
    model: engine::robot::RobotModel,
    /// The motor-current budget of the session's controller: `run FILE`
    /// dry-runs the file through it before anything moves.
    budget: BudgetConfig,
    signatures: Vec<String>,
    /// The API's documented functions and the recipe modules: `help NAME`.
    docs: Vec<engine::script::host::ApiDoc>,
    recipes: Vec<recipes::RecipeModule>,
    /// Continuous jog speed (m/s, rad/s).
    jog_speed: (f64, f64),
    /// While the continuous jog runs, engine messages go to `jog_notes`.
    jog_active: Arc<AtomicBool>,
    jog_notes: Receiver<String>,
    /// Who holds control, shared with the remote clients of `--listen`
    /// (without it the prompt's alone), and the prompt's id in it.
    controller: Controller,
    me: u64,
    listening: bool,
}

impl Prompt {
    fn send(&self, msg: ControlMsg) {
        let _ = self.control.send(msg);
    }

    /// A motion command takes control for the prompt while no remote
    /// client holds it; `false` (said why) when one does.
    fn take_control(&self) -> bool {
        let t = self.handle.status.read().t;
        match self.controller.take(self.me, PROMPT, t) {
            Ok(()) => true,
            Err(busy) => {
                println!(
                    "error: {} has control: the platform moves for it; `stop` stops it, and the prompt may move once it has released control",
                    busy.holder
                );
                false
            }
        }
    }

    /// Smooth motion stop: abort a busy script, then tell the script thread.
    fn stop(&self) {
        self.handle.stop_producer();
        self.send(ControlMsg::Stop);
    }

    /// Queue a motion, or with `now` replace the running one by it (blending
    /// out of its state; the queue is emptied).
    fn motion(&self, msg: ControlMsg, now: bool) {
        self.sent();
        if now {
            self.handle.stop_producer();
            self.send(ControlMsg::Now(Box::new(msg)));
        } else {
            self.send(msg);
        }
    }

    /// The continuous jog mode, until Esc.
    fn jog_mode(&mut self) {
        // Manual control: whatever plays stops first (silently when nothing does).
        self.stop();
        self.handle.resume();
        self.jog_active.store(true, Ordering::SeqCst);
        let r = crate::keyjog::run(
            &self.handle,
            &self.control,
            &mut self.jog_speed,
            &self.jog_notes,
        );
        self.jog_active.store(false, Ordering::SeqCst);
        match r {
            Ok(()) => println!("left the continuous jog"),
            Err(e) => println!("error: the continuous jog needs a terminal: {e}"),
        }
    }

    /// `run FILE`'s dry run: the file from home through IK, every limit
    /// and the current budget, as `mpscript check` does it, over its first
    /// [`HORIZON`](crate::common::HORIZON) seconds (an open-ended file's
    /// later setpoints are checked live, as every setpoint at the prompt
    /// is). `false` (said why) when it breaks one: then nothing is sent and
    /// nothing moves. A script error is left to the live engine, which says
    /// it in its own words (the file may use what the session defined).
    fn preflight(&self, path: &std::path::Path, src: &str) -> bool {
        let name = path.display().to_string();
        let cfg = ScriptConfig::for_script_dir(Some(script_dir(path))).for_robot(&self.model);
        let Ok(mut p) = Program::compile(&name, src, cfg) else {
            return true;
        };
        let horizon = crate::common::HORIZON;
        match check_program_until(&mut p, &self.model, Some(self.budget), false, horizon) {
            Ok(r) => match r.violation {
                Some(v) => {
                    println!(
                        "error: run {name}: refused: {}; the platform did not move",
                        v.message
                    );
                    false
                }
                None => {
                    if let Some(h) = r.horizon {
                        println!(
                            "run {name}: open-ended: the first {h:.3} s checked, within every limit; the rest is checked live"
                        );
                    }
                    true
                }
            },
            Err(_) => true,
        }
    }

    /// `help NAME` beyond the commands: a function of the API (every
    /// overload with its doc), a recipe module or one of its recipes.
    fn help_on(&self, name: &str) -> String {
        let recipe_line = |m: &recipes::RecipeModule, r: &recipes::Recipe| {
            let example = match &r.example {
                Some(e) => format!("\n    e.g. {}::{e}", m.name),
                None => String::new(),
            };
            format!(
                "{}::{}({})\n    {}{example}",
                m.name,
                r.name,
                r.params.join(", "),
                r.doc
            )
        };
        if let Some((module, recipe)) = name.split_once("::") {
            if let Some(m) = self.recipes.iter().find(|m| m.name == module) {
                if let Some(r) = m.recipes.iter().find(|r| r.name == recipe) {
                    return format!(
                        "{}\n(import \"{}\" as {};)",
                        recipe_line(m, r),
                        m.name,
                        m.name
                    );
                }
            }
        }
        if let Some(m) = self.recipes.iter().find(|m| m.name == name) {
            let mut out = format!(
                "{}: {}\nimport \"{}\" as {};",
                m.name, m.doc, m.name, m.name
            );
            for r in &m.recipes {
                out.push('\n');
                out.push_str(&recipe_line(m, r));
            }
            return out;
        }
        let found: Vec<String> = self
            .docs
            .iter()
            .filter(|d| d.name == name)
            .map(|d| format!("{}\n    {}", d.signature, d.doc))
            .collect();
        if !found.is_empty() {
            return found.join("\n");
        }
        let known = command::WORDS
            .iter()
            .map(|w| w.to_string())
            .chain(self.docs.iter().map(|d| d.name.clone()))
            .chain(self.recipes.iter().map(|m| m.name.clone()))
            .chain(self.recipes.iter().flat_map(|m| {
                m.recipes
                    .iter()
                    .map(move |r| format!("{}::{}", m.name, r.name))
            }))
            .collect::<Vec<_>>();
        let hint = engine::script::value::closest(name, known.iter().map(String::as_str))
            .map(|c| format!(": did you mean `help {c}`?"))
            .unwrap_or_else(|| ": try help, help script, help functions".into());
        format!("no help on `{name}`{hint}")
    }

    fn sent(&self) {
        if self.timing {
            let s = self.handle.status.read();
            println!("sent at tick {} (t = {:.3} s)", s.tick, s.t);
        }
    }

    fn pose(&self) {
        let s = self.handle.status.read();
        println!("target    {}", format_pose(&s.target));
        println!("setpoint  {}", format_pose(&s.setpoint));
        println!("estimate  {}", format_pose(&s.estimate));
        if s.has_true {
            println!("true      {}", format_pose(&s.true_pose));
        }
    }

    fn status(&self) {
        let s = self.handle.status.read();
        println!(
            "phase {}  t {:.3} s  tick {}  queued {}",
            s.phase.name(),
            s.t,
            s.tick,
            s.queued
        );
        if self.listening {
            match self.controller.holder_name() {
                Some(h) => println!("control: {h}"),
                None => println!("control: nobody (a motion command takes it for the prompt, a client's `acquire` for the client)"),
            }
        }
        for (leg, name) in ["FL", "FR", "HL", "HR"].iter().enumerate() {
            let i = &s.current[3 * leg..3 * leg + 3];
            println!(
                "current {name}  HAA {:6.2} A  HFE {:6.2} A  KFE {:6.2} A",
                i[0], i[1], i[2]
            );
        }
        let pose = Pose::from_relative(&self.model.home, s.setpoint);
        match kinematics::check(&self.model, &pose) {
            Ok(_) => {
                let (line, closest) = room_lines(&self.model, &s.setpoint);
                println!("{line}");
                println!("{closest}");
            }
            Err(e) => println!("closest limit: the setpoint is out of reach: {e}"),
        }
        println!(
            "loop: worst lateness {:.1} µs, worst tick compute {:.1} µs, {} deadline misses",
            s.worst_late * 1e6,
            s.worst_compute * 1e6,
            s.deadline_misses
        );
        println!(
            "events: {} underruns, {} clamped ticks, {} rejected setpoints",
            s.underruns, s.clamps, s.rejected
        );
    }

    /// Handle one line; `false` to leave.
    fn line(&mut self, line: &str) -> bool {
        let cmd = match command::parse(line) {
            Ok(c) => c,
            Err(e) => {
                println!("error: {e}");
                return true;
            }
        };
        let moves = matches!(
            cmd,
            Command::Script(_)
                | Command::Jog { .. }
                | Command::Goto { .. }
                | Command::JogMode
                | Command::Speed(_)
                | Command::Resume
                | Command::Run { .. }
        );
        if moves && !self.take_control() {
            return true;
        }
        match cmd {
            Command::Empty => {}
            Command::Release => {
                let t = self.handle.status.read().t;
                if self.controller.release(self.me, t, "released") {
                    println!("released control: the platform holds; a client may `acquire` it");
                } else {
                    match self.controller.holder_name() {
                        Some(h) => println!("the prompt does not have control: {h} has it"),
                        None => println!("the prompt does not have control: nobody has it"),
                    }
                }
            }
            Command::Script(src) => {
                self.sent();
                self.send(ControlMsg::Eval(src));
            }
            Command::Jog { delta, pace, now } => self.motion(ControlMsg::Jog { delta, pace }, now),
            Command::Goto { target, pace, now } => {
                self.motion(ControlMsg::Goto { target, pace }, now)
            }
            Command::JogMode => self.jog_mode(),
            Command::JogSpeed(lin, ang) => {
                // The range `+` / `-` allow: the angular figure keeps its ratio.
                let (lo, hi) = crate::keyjog::SPEED_RANGE;
                let k = lin.clamp(lo, hi) / lin;
                self.jog_speed = (lin * k, ang * k);
                if k != 1.0 {
                    println!(
                        "jog speed: {:.1} mm/s is outside the jog's {:.1}–{:.0} mm/s",
                        lin * 1e3,
                        lo * 1e3,
                        hi * 1e3
                    );
                }
                println!(
                    "continuous jog at {}",
                    crate::keyjog::speed_text(self.jog_speed)
                );
            }
            Command::LogStart(path) => match self.handle.start_side_log(&path) {
                Ok(()) => println!("logging to {} too; `log stop` closes it", path.display()),
                Err(e) => println!("error: log start: {e}"),
            },
            Command::LogStop => match self.handle.stop_side_log() {
                Some(l) => println!(
                    "log {}: {} rows, t = {:.3} … {:.3} s",
                    l.path.display(),
                    l.rows,
                    l.from_t,
                    l.to_t
                ),
                None => println!("no log was started (`log start FILE`)"),
            },
            Command::Stop => self.stop(),
            Command::Pause => {
                self.handle.pause();
                println!("paused: braking to rest; `resume` goes on");
            }
            Command::Resume => {
                self.handle.resume();
                println!("resumed");
            }
            Command::Estop => {
                self.handle.estop();
                println!("emergency stop: safe mode (damping); this engine ends");
                return false;
            }
            Command::Speed(k) => {
                self.handle.feed(k);
                println!(
                    "speed {:.0}%: the motion playing now ramps to it over {} s, the following ones start at it",
                    k * 100.0,
                    engine::source::feed::FEED_RAMP_SECONDS
                );
            }
            Command::Pose => self.pose(),
            Command::Status => self.status(),
            Command::Run { path, now } => {
                match engine::files::read_text(&path, engine::files::MAX_SCRIPT_BYTES) {
                    Ok(src) if !self.preflight(&path, &src) => {}
                    Ok(src) => self.motion(
                        ControlMsg::Replace {
                            source: src,
                            name: path.display().to_string(),
                            dir: Some(script_dir(&path)),
                        },
                        now,
                    ),
                    Err(e) => println!("error: cannot read {}: {e}", path.display()),
                }
            }
            Command::Help(Some(t)) if t == "functions" => {
                for s in &self.signatures {
                    println!("  {s}");
                }
            }
            Command::Help(t) => match command::help(t.as_deref()) {
                Some(h) => println!("{h}"),
                None => println!("{}", self.help_on(t.as_deref().unwrap_or_default())),
            },
            Command::Timing(on) => self.timing = on,
            Command::Exit => return false,
        }
        true
    }
}

/// `status`'s room to move: how far each axis can go each way from `at`
/// (one axis at a time) before a limit binds, and the closest limit: the
/// end with the least of the travel it has from home.
fn room_lines(model: &engine::robot::RobotModel, at: &[f64; 6]) -> (String, String) {
    let room = kinematics::room(model, at);
    let home = kinematics::room(model, &[0.0; 6]);
    let value = |axis: usize, v: f64| if axis < 3 { v * 1e3 } else { v.to_degrees() };
    let unit = |axis: usize| if axis < 3 { "mm" } else { "deg" };
    let mut line = String::from("room to move (one axis at a time):");
    let mut closest = (f64::INFINITY, 0, 0);
    for axis in 0..6 {
        let [lo, hi] = room.travel[axis];
        line.push_str(&format!(
            " {} -{:.1}/+{:.1} {}",
            engine::pose::AXES[axis],
            value(axis, lo),
            value(axis, hi),
            unit(axis)
        ));
        for k in 0..2 {
            let fraction = room.travel[axis][k] / home.travel[axis][k].max(1e-12);
            if fraction < closest.0 - 1e-9 {
                closest = (fraction, axis, k);
            }
        }
    }
    let (_, axis, k) = closest;
    let binds = room.binds[axis][k]
        .as_ref()
        .and_then(kinematics::limit_of)
        .map(|l| format!(", then the {}", limit_name(l)))
        .unwrap_or_default();
    let sign = if k == 0 { '-' } else { '+' };
    let closest = format!(
        "closest limit: {} {sign}{:.2} {} away{binds}",
        engine::pose::AXES[axis],
        value(axis, room.travel[axis][k]),
        unit(axis)
    );
    (line, closest)
}

/// The folder a script file is in (`.` for a bare file name): its imports
/// are searched there first.
fn script_dir(path: &std::path::Path) -> std::path::PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => ".".into(),
    }
}

/// Print engine events above the prompt until the channel closes (to
/// `jog_notes` while the continuous jog owns the terminal).
fn printer_thread(
    events: Receiver<LiveEvent>,
    mut printer: Option<impl ExternalPrinter + Send + 'static>,
    jog_active: Arc<AtomicBool>,
    jog_notes: crossbeam::channel::Sender<String>,
    server: Option<crossbeam::channel::Sender<LiveEvent>>,
) {
    std::thread::spawn(move || {
        for ev in events {
            // The remote clients of `--listen` hear the same events.
            if let Some(s) = &server {
                let _ = s.send(ev.clone());
            }
            let text = ev.to_string();
            if jog_active.load(Ordering::SeqCst) {
                let _ = jog_notes.send(text);
                continue;
            }
            match printer.as_mut() {
                Some(p) => {
                    // The line's own end: between two prompts (the terminal
                    // out of raw mode) the printer writes the text as it is,
                    // and the next prompt would draw over an unended line.
                    if p.print(format!("{text}\n")).is_err() {
                        println!("{text}");
                    }
                }
                None => println!("{text}"),
            }
        }
    });
}

/// How a session's prompt ended.
enum Ending {
    /// `exit`, Ctrl-D, a failed terminal: the user is done.
    Left,
    /// The engine stopped by itself (an estop, a fault): the prompt may re-arm.
    EngineStopped,
}

/// The log of the `n`-th arming of a session (the first keeps the name).
fn numbered_log(log: &std::path::Path, n: u32) -> PathBuf {
    if n <= 1 {
        return log.to_path_buf();
    }
    let stem = log
        .file_stem()
        .map(|s| s.to_string_lossy())
        .unwrap_or_default();
    let name = match log.extension() {
        Some(e) => format!("{stem}-{n}.{}", e.to_string_lossy()),
        None => format!("{stem}-{n}"),
    };
    log.with_file_name(name)
}

pub fn run(args: &ReplArgs) -> Result<(), Failure> {
    let model = args.robot.load()?;
    let log = args.log.clone().unwrap_or_else(default_log);
    // What `help` and completion know: the same for every arming.
    let program = live::interactive_program(None, Some(&model));
    let (names, signatures) = api_names(&program);
    let search = ScriptConfig::for_script_dir(std::env::current_dir().ok()).search_path;
    let api = Api {
        signatures,
        docs: engine::script::host::api_docs(program.engine()),
        recipes: recipes::list(&search),
    };
    let mut rl: Editor<ReplHelper, DefaultHistory> = Editor::with_config(
        Config::builder()
            .auto_add_history(false)
            .completion_type(CompletionType::List)
            .build(),
    )
    .map_err(|e| Failure::Setup(format!("cannot open the terminal: {e}")))?;
    rl.set_helper(Some(ReplHelper::new(names, api.recipes.clone())));
    let history = history_path();
    if let Some(h) = &history {
        let _ = rl.load_history(h);
    }
    let mut arming = 1;
    let result = loop {
        let (summary, ending) =
            match session(args, &model, &api, &numbered_log(&log, arming), &mut rl) {
                Ok(r) => r,
                Err(e) => break Err(e),
            };
        println!("{summary}");
        if let Some(e) = &summary.log_error {
            break Err(Failure::Setup(format!("the log is incomplete: {e}")));
        }
        if matches!(ending, Ending::EngineStopped) && rearm(&mut rl) {
            arming += 1;
            continue;
        }
        // Exit codes as `mpscript run`: an estop is 130, a fault 2, a limit
        // the engine had to enforce 1.
        break match summary.reason {
            StopReason::EndOfScript | StopReason::Requested | StopReason::Interrupted => Ok(()),
            StopReason::EmergencyStop => Err(Failure::Interrupted),
            StopReason::Terminated { signal } => Err(Failure::Terminated(signal)),
            StopReason::Fault(_) => Err(Failure::Setup(summary.reason.to_string())),
            _ => Err(Failure::Violation(summary.reason.to_string())),
        };
    };
    if let Some(h) = &history {
        if let Some(dir) = h.parent() {
            let _ = std::fs::create_dir_all(dir);
        }
        if let Err(e) = rl.save_history(h) {
            eprintln!("warning: cannot save the history to {}: {e}", h.display());
        }
    }
    result
}

/// After the engine stopped (an estop, a fault): `arm` starts a new engine
/// in the same prompt (`true`), `exit` or Ctrl-D leaves.
fn rearm(rl: &mut Editor<ReplHelper, DefaultHistory>) -> bool {
    println!("the engine is stopped: `arm` starts it again (the platform is approached from where it rests), `exit` or Ctrl-D leaves");
    loop {
        match rl.readline("stopped> ") {
            Ok(line) => match line.trim() {
                "arm" => return true,
                "exit" | "quit" => return false,
                "" => {}
                other => println!(
                    "the engine is stopped: `{other}` needs it; type `arm` first (or `exit`)"
                ),
            },
            Err(ReadlineError::Interrupted) => {}
            Err(_) => return false,
        }
    }
}

/// The script API and the recipe modules, as `help` and completion show them.
struct Api {
    signatures: Vec<String>,
    docs: Vec<engine::script::host::ApiDoc>,
    recipes: Vec<RecipeModule>,
}

/// One arming of the prompt: a live engine on a fresh backend, logging to
/// `log`, until the user leaves or the engine stops.
fn session(
    args: &ReplArgs,
    model: &engine::robot::RobotModel,
    api: &Api,
    log: &std::path::Path,
    rl: &mut Editor<ReplHelper, DefaultHistory>,
) -> Result<(run::RunSummary, Ending), Failure> {
    let model = model.clone();
    let ros2 = crate::serve::ros2_options(args.ros2, &args.ros2_namespace)?;
    // The node is a client of the protocol's server: without --listen, one
    // on loopback serves it.
    let bound = match args.listen.bind()? {
        None if ros2.is_some() => Some(crate::live_engine::bind(
            "127.0.0.1:0",
            None,
            Vec::new(),
            None,
        )?),
        b => b,
    };
    let token = match &args.listen.token_file {
        Some(p) => Some(remote::read_token(p).map_err(|e| Failure::Setup(e.to_string()))?),
        None => None,
    };
    let mut opts = RunOptions::new(&model);
    args.control.apply(&model, &mut opts.control)?;
    opts.ring_depth = args.ring.max(2);
    opts.control.park = args.park;
    engine::log::check_log(log).map_err(|e| Failure::Setup(e.to_string()))?;
    let opts_log = log.to_path_buf();
    opts.log_path = Some(log.to_path_buf());
    // A session: an underrun holds and rejoins, never ends it.
    LiveSink::configure(&mut opts.control);
    opts.markers = bound.is_some();
    let pending = crate::live_engine::prepare(&model, opts);

    let view = args.view.bind()?;
    let outlets = args.lsl.open()?;
    let live = pending.arm(&model, &args.backend)?;
    let _view = crate::common::serve_view(view, &model, &live.handle);
    let lsl = crate::common::feed_lsl(outlets, &live.handle);
    let controller = Controller::new();
    let me = controller.register();
    let (server_events, serving) = match bound {
        Some(bound) => {
            let (tx, rx) = unbounded();
            let serving = live.serve(&model, bound, controller.clone(), rx, lsl.as_ref())?;
            if args.listen.listen.is_some() {
                crate::live_engine::say_where(&serving.server);
            }
            (Some(tx), Some(serving))
        }
        None => (None, None),
    };
    let node = match &serving {
        Some(s) => {
            crate::serve::start_ros2(ros2, &model, &live.handle, s.server.local_addr(), token)?
        }
        None => None,
    };
    if let Some(n) = &node {
        println!("{}", n.announce().trim_start_matches(", "));
    }
    let crate::live_engine::Live {
        handle,
        control,
        stop_flag: _,
        events: ev_rx,
        budget,
        ..
    } = live;
    let jog_active = Arc::new(AtomicBool::new(false));
    let (notes_tx, jog_notes) = unbounded();
    printer_thread(
        ev_rx,
        rl.create_external_printer().ok(),
        jog_active.clone(),
        notes_tx,
        server_events,
    );

    // Ctrl-C outside the line editor (which reads it as a key) is a motion
    // stop too. SIGTERM and SIGHUP (a closed terminal) end the session as
    // `exit` does: the platform brakes to rest, the log is completed, and the
    // process ends with 128 + the signal.
    let watch = {
        let control = control.clone();
        let log = opts_log.clone();
        handle
            .watch_signals(move |sig, run| {
                run.stop_producer();
                match sig {
                    OperatorSignal::Interrupt => {
                        let _ = control.send(ControlMsg::Stop);
                    }
                    OperatorSignal::Terminate(n) => {
                        let _ = control.send(ControlMsg::Quit);
                        run.terminate(n);
                        // The prompt may be waiting for a line that never comes.
                        while !run.log_done() {
                            std::thread::sleep(Duration::from_millis(5));
                        }
                        eprintln!(
                            "\n{}: the session stopped smoothly; log: {}",
                            engine::control::signal_name(n),
                            log.display()
                        );
                        std::process::exit(128 + n);
                    }
                }
            })
            .map_err(|e| Failure::Setup(format!("cannot watch the process signals: {e}")))?
    };

    println!(
        "mpscript repl on the {} backend: `help` for commands, Ctrl-C stops the motion, Ctrl-D leaves",
        format!("{:?}", args.backend.backend).to_lowercase()
    );
    let mut prompt = Prompt {
        handle,
        control,
        timing: false,
        model,
        budget,
        signatures: api.signatures.clone(),
        docs: api.docs.clone(),
        recipes: api.recipes.clone(),
        jog_speed: engine::script::JogConfig::default().speed,
        jog_active,
        jog_notes,
        listening: serving.is_some(),
        controller,
        me,
    };
    let ending = loop {
        if prompt.handle.finished() {
            println!("the engine has stopped");
            break Ending::EngineStopped;
        }
        match rl.readline("mp> ") {
            Ok(line) => {
                if !line.trim().is_empty() {
                    let _ = rl.add_history_entry(line.as_str());
                }
                if let Some(h) = rl.helper_mut() {
                    h.learn(&line);
                }
                if !prompt.line(&line) {
                    break if prompt.handle.estopped() {
                        Ending::EngineStopped
                    } else {
                        Ending::Left
                    };
                }
            }
            Err(ReadlineError::Interrupted) => {
                println!("stop (Ctrl-C): braking smoothly; Ctrl-D or `exit` leaves");
                prompt.stop();
            }
            Err(ReadlineError::Eof) => break Ending::Left,
            Err(e) => {
                eprintln!("error: the terminal failed: {e}");
                break Ending::Left;
            }
        }
    };
    prompt.handle.stop_producer();
    prompt.send(ControlMsg::Quit);
    while !prompt.handle.finished() {
        std::thread::sleep(Duration::from_millis(10));
    }
    let node_summary = node.map(|n| n.shutdown());
    let remote = serving.map(|s| {
        let summary = s.server.shutdown();
        drop(s.view);
        summary
    });
    let summary = prompt.handle.join();
    drop(watch);
    drop(lsl);
    if let Some(r) = remote {
        println!("{r}");
    }
    if let Some(n) = node_summary {
        println!("{n}");
    }
    Ok((summary, ending))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn complete(h: &ReplHelper, line: &str) -> Vec<String> {
        let history = DefaultHistory::new();
        let ctx = rustyline::Context::new(&history);
        let (start, c) = h.complete(line, line.len(), &ctx).unwrap();
        assert!(start <= line.len());
        c
    }

    #[test]
    fn a_rearmed_engine_logs_beside_the_first() {
        let log = std::path::Path::new("logs/repl-1.csv");
        assert_eq!(numbered_log(log, 1), log);
        assert_eq!(numbered_log(log, 3), PathBuf::from("logs/repl-1-3.csv"));
        assert_eq!(
            numbered_log(std::path::Path::new("a"), 2),
            PathBuf::from("a-2")
        );
    }

    #[test]
    fn completes_commands_axes_and_api_functions() {
        let program = live::interactive_program(None, None);
        let (names, sigs) = api_names(&program);
        assert!(sigs.iter().any(|s| s.starts_with("move_to(")));
        let search = ScriptConfig::for_script_dir(None).search_path;
        let mut h = ReplHelper::new(names, recipes::list(&search));
        assert_eq!(complete(&h, "jo"), vec!["jog "]);
        // Recipe modules, their recipes once imported, and session variables.
        assert!(complete(&h, "import \"pa").contains(&"\"paper\"".to_string()));
        h.learn("import \"paper\" as p; let amplitude_z = 5; fn wiggle(a) { a }");
        assert!(complete(&h, "play(p::b").contains(&"p::b1".to_string()));
        assert_eq!(complete(&h, "amplitude_"), vec!["amplitude_z"]);
        assert_eq!(complete(&h, "play(wig"), vec!["wiggle"]);
        assert_eq!(complete(&h, "jog ro"), vec!["roll "]);
        assert!(complete(&h, "jog sp").contains(&"speed ".to_string()));
        assert_eq!(complete(&h, "log st"), vec!["start ", "stop"]);
        assert!(complete(&h, "go_").contains(&"go_to".to_string()));
        assert!(complete(&h, "play(move_").contains(&"move_to".to_string()));
        assert!(complete(&h, "play(sin").contains(&"sine".to_string()));
        assert!(complete(&h, "zzz").is_empty());
    }
}
