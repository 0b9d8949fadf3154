//! What every subcommand shares: the `--robot` option and error → exit code
//! (0 ok, 1 violation, 2 usage or setup, 3 completed but degraded, 130 Ctrl-C).

use clap::Args;
use engine::control::{ControlConfig, ControlMode};
use engine::robot::RobotModel;
use std::path::PathBuf;
use std::process::ExitCode;

/// `--robot FILE`: the robot description (default: the embedded one).
#[derive(Args, Debug, Clone)]
pub struct RobotArgs {
    /// Robot description file (TOML); default: the embedded Solo-12 platform.
    #[arg(long, value_name = "FILE", global = true)]
    pub robot: Option<PathBuf>,
}

impl RobotArgs {
    /// Load and validate the robot description.
    pub fn load(&self) -> Result<RobotModel, Failure> {
        match &self.robot {
            Some(p) => RobotModel::from_file(p).map_err(|e| Failure::Setup(e.to_string())),
            None => Ok(RobotModel::default_model()),
        }
    }
}

/// Deepest pose stream `--ring` takes (setpoints): 10 s of motion queued
/// ahead of the platform at 1 kHz.
pub const MAX_RING: usize = 10_000;

/// `run`'s pose stream (setpoints): the whole script is known, so its
/// thread runs up to 2 s ahead of the platform and a stretch of heavy
/// computation between two plays does not starve the 1 kHz loop. (The
/// prompt's is 20: what it queues is what a `stop` lets finish.)
pub const RUN_RING: usize = 2000;

/// `--ring N`: a pose stream depth from 1 to [`MAX_RING`] setpoints.
pub fn ring_depth(s: &str) -> Result<usize, String> {
    let n: usize = s
        .parse()
        .map_err(|_| format!("`{s}` is not a number of setpoints"))?;
    if (1..=MAX_RING).contains(&n) {
        Ok(n)
    } else {
        Err(format!(
            "{n} setpoints: the pose stream holds 1 to {MAX_RING} (each is 1 ms of motion; `run`'s default is {RUN_RING}, the prompt's 20)"
        ))
    }
}

/// How much of a script's motion `check` and `run`'s preflight check
/// before anything moves (s): the first 10 minutes. What lies beyond is
/// checked live by `run`'s look-ahead.
pub const HORIZON: f64 = 600.0;

/// `--horizon SECONDS`: a positive, finite number of seconds of motion.
pub fn horizon(s: &str) -> Result<f64, String> {
    let h: f64 = s
        .parse()
        .map_err(|_| format!("`{s}` is not a number of seconds"))?;
    if h.is_finite() && h > 0.0 {
        Ok(h)
    } else {
        Err(format!(
            "{s} s: the horizon is a positive number of seconds of motion (default {HORIZON} s)"
        ))
    }
}

/// How a subcommand failed: decides the exit code.
#[derive(Debug)]
pub enum Failure {
    /// The script or the run found a violation (exit 1); the message was printed.
    Violation(String),
    /// Usage or setup error, or an error in the script wherever it is found
    /// (exit 2); an empty message was printed already.
    Setup(String),
    /// The run completed but its result is degraded (exit 3): the tracking
    /// verdict failed, or the link's quality was degraded.
    Degraded(String),
    /// Stopped by Ctrl-C (exit 130, as a shell reports SIGINT).
    Interrupted,
    /// Stopped smoothly on SIGTERM or SIGHUP (exit 128 + the signal: 143, 129).
    Terminated(i32),
}

/// Print a failure and turn it into the process exit code.
pub fn exit(result: Result<(), Failure>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Violation(m)) => {
            if !m.is_empty() {
                eprintln!("error: {m}");
            }
            ExitCode::from(1)
        }
        Err(Failure::Setup(m)) => {
            if !m.is_empty() {
                eprintln!("error: {m}");
            }
            ExitCode::from(2)
        }
        Err(Failure::Degraded(m)) => {
            if !m.is_empty() {
                eprintln!("error: {m}");
            }
            ExitCode::from(3)
        }
        Err(Failure::Interrupted) => ExitCode::from(130),
        Err(Failure::Terminated(signal)) => ExitCode::from((128 + signal).clamp(0, 255) as u8),
    }
}

/// `--payload KG` and `--gains NAME`: what the platform carries and the
/// gains it runs with (`run` and `check` alike).
#[derive(Args, Debug, Clone)]
pub struct LoadArgs {
    /// Payload mass on the platform (kg); default: the robot description's
    /// `[payload] mass`, at most its `[limits] payload_max`. `run` also
    /// takes `auto`: the tare's estimate from the gravity currents of the
    /// home hold at the start (the description's mass until then).
    #[arg(long, value_name = "KG|auto", allow_negative_numbers = true, value_parser = payload_arg)]
    pub payload: Option<PayloadArg>,
    /// Gain set of the robot description (`[gains.NAME]`).
    #[arg(long, value_name = "NAME")]
    pub gains: Option<String>,
}

/// `--payload`: a mass, or `auto`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PayloadArg {
    /// kg
    Kg(f64),
    /// The tare's estimate at the start of the run.
    Auto,
}

fn payload_arg(s: &str) -> Result<PayloadArg, String> {
    if s == "auto" {
        return Ok(PayloadArg::Auto);
    }
    s.parse::<f64>().map(PayloadArg::Kg).map_err(|_| {
        format!("`{s}` is no mass: give kg (e.g. 1.2), or `auto` for the tare's estimate at the start of a run")
    })
}

impl LoadArgs {
    /// `--payload auto`.
    pub fn auto(&self) -> bool {
        self.payload == Some(PayloadArg::Auto)
    }

    /// `model` with the payload of `--payload`: a finite mass from 0 to the
    /// description's `payload_max` (`auto`: the description's, until the
    /// tare).
    pub fn model(&self, model: RobotModel) -> Result<RobotModel, Failure> {
        let Some(PayloadArg::Kg(kg)) = self.payload else {
            return Ok(model);
        };
        let max = model.limits.payload_max;
        if !(kg.is_finite() && kg >= 0.0) {
            return Err(Failure::Setup(format!(
                "--payload {kg}: give a mass in kg, from 0 to {max} (`[limits] payload_max` of the robot description)"
            )));
        }
        if kg > max {
            return Err(Failure::Setup(format!(
                "--payload {kg}: heavier than the {max} kg the robot description allows (`[limits] payload_max`): give a mass in kg, from 0 to {max}"
            )));
        }
        Ok(model.with_payload(kg))
    }

    /// Set the gains (and the current limit a gain set's torque limit gives)
    /// of `--gains` into `cfg`.
    pub fn apply_gains(&self, model: &RobotModel, cfg: &mut ControlConfig) -> Result<(), Failure> {
        let Some(name) = &self.gains else {
            return Ok(());
        };
        let g = model.gain_sets.get(name).ok_or_else(|| {
            Failure::Setup(format!(
                "--gains {name}: no such gain set (have: {})",
                model
                    .gain_sets
                    .keys()
                    .cloned()
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })?;
        cfg.kp = g.kp;
        cfg.kd = g.kd;
        if let Some(t) = g.torque_limit {
            cfg.i_max = t / model.actuator.torque_per_amp();
        }
        Ok(())
    }
}

/// `--control pd|gravity|full`: what the controller adds to the drivers' PD.
#[derive(Args, Debug, Clone)]
pub struct ControlArgs {
    /// Controller mode: `pd` (the drivers' PD alone, the paper's), `gravity`
    /// (plus gravity compensation) or `full` (plus the closed chain's inverse
    /// dynamics); default: the robot description's `[control] mode`.
    #[arg(long, value_name = "MODE")]
    pub control: Option<String>,
    /// Send the joint reference and the feed-forward this many control
    /// periods ahead of the commanded motion, to make up the command path's
    /// latency (the robot's: 1; docs/simulator.md). Default 0.
    #[arg(long, value_name = "TICKS")]
    pub lead_ticks: Option<u32>,
    /// Wind the joint references up by a belt of this stiffness (N·m/rad at
    /// the joint) under the feed-forward's torque, so that the joint, not
    /// the motor, reaches them (docs/simulator.md). Default: rigid.
    #[arg(long, value_name = "NM_PER_RAD")]
    pub belt_stiffness: Option<f64>,
}

impl ControlArgs {
    /// Set the mode of `cfg`, then check that the controller can hold the
    /// platform and payload of `model` at home: before anything is armed.
    pub fn apply(&self, model: &RobotModel, cfg: &mut ControlConfig) -> Result<(), Failure> {
        self.apply_mode(cfg)?;
        cfg.check_hold(model).map_err(|e| {
            Failure::Setup(format!(
                "cannot arm with --control {}: {e}; nothing moved",
                cfg.mode
            ))
        })
    }

    /// Set the mode of `cfg` (without the hold check).
    pub fn apply_mode(&self, cfg: &mut ControlConfig) -> Result<(), Failure> {
        if let Some(name) = &self.control {
            cfg.mode = ControlMode::parse(name)
                .map_err(|e| Failure::Setup(format!("--control {name}: {e}")))?;
        }
        if let Some(n) = self.lead_ticks {
            if n > engine::robot::MAX_LATENCY_TICKS {
                return Err(Failure::Setup(format!(
                    "--lead-ticks {n}: give 0 to {} control periods (the robot's latency is 1)",
                    engine::robot::MAX_LATENCY_TICKS
                )));
            }
            cfg.lead_ticks = n;
        }
        if let Some(k) = self.belt_stiffness {
            if !(k.is_finite() && k > 0.0) {
                return Err(Failure::Setup(format!(
                    "--belt-stiffness {k}: give a stiffness > 0 in N·m/rad (the hardware profile's is 150)"
                )));
            }
            cfg.belt_stiffness = k;
        }
        Ok(())
    }
}

/// `--view [ADDR]`: the live 3D page of the run.
#[derive(Args, Debug, Clone, Default)]
pub struct ViewArgs {
    /// Serve a live 3D view of the platform at ADDR (default 127.0.0.1:8600):
    /// open http://ADDR/ in a browser. Read-only; loopback only unless --view-remote.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = view::DEFAULT_ADDR)]
    pub view: Option<String>,
    /// Allow --view on an address other than loopback (the page is then visible from the network).
    #[arg(long, requires = "view")]
    pub view_remote: bool,
}

impl ViewArgs {
    /// Bind the view's port, before anything moves (a port in use is a setup error).
    pub fn bind(&self) -> Result<Option<view::ViewServer>, Failure> {
        let Some(addr) = &self.view else {
            return Ok(None);
        };
        view::ViewServer::bind(addr, self.view_remote)
            .map(Some)
            .map_err(|e| Failure::Setup(e.to_string()))
    }
}

/// Start serving a bound view of a run, and say where.
pub fn serve_view(
    server: Option<view::ViewServer>,
    model: &engine::robot::RobotModel,
    handle: &engine::run::RunHandle,
) -> Option<view::ViewHandle> {
    let server = server?;
    let addr = server.local_addr();
    let view = server.serve(model, handle.status.clone(), handle.labels.clone());
    eprintln!("view: http://{addr}/");
    Some(view)
}

/// `--lsl`: the run as Lab Streaming Layer streams.
#[derive(Args, Debug, Clone, Default)]
pub struct LslArgs {
    /// Publish the run as Lab Streaming Layer streams (observe-only):
    /// mpscript-pose, mpscript-target, mpscript-joints (250 Hz) and
    /// mpscript-markers, stamped on LSL's clock (docs/lsl.md).
    #[arg(long)]
    pub lsl: bool,
}

impl LslArgs {
    /// Refuse `--lsl` with the virtual clock (`--fast`), whose time is no
    /// moment on LSL's clock: before anything is checked or opened.
    pub fn check(&self, fast: bool) -> Result<(), Failure> {
        if self.lsl && fast {
            return Err(Failure::Setup(
                "--lsl with --fast: the virtual clock's time is no moment on LSL's clock \
                 (a recording could not line it up): drop one of them"
                    .into(),
            ));
        }
        Ok(())
    }

    /// Open the outlets, before anything moves (a network that refuses them
    /// is a setup error).
    pub fn open(&self) -> Result<Option<lsl::Outlets>, Failure> {
        if !self.lsl {
            return Ok(None);
        }
        lsl::Outlets::open()
            .map(Some)
            .map_err(|e| Failure::Setup(e.to_string()))
    }
}

/// Start feeding open LSL outlets from a run, and say so.
pub fn feed_lsl(
    outlets: Option<lsl::Outlets>,
    handle: &engine::run::RunHandle,
) -> Option<lsl::LslHandle> {
    let outlets = outlets?;
    let lsl = outlets.feed(
        handle.status.clone(),
        handle.labels.clone(),
        Some(handle.signals().clone()),
    );
    eprintln!("lsl: streams mpscript-pose, mpscript-target, mpscript-joints, mpscript-markers");
    Some(lsl)
}
