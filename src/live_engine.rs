//! The live engine `serve` and `repl` share: the interactive program on
//! the script thread, armed on a backend ([`prepare`] → [`Pending::arm`]),
//! and `--listen`'s remote-control server on it ([`Live::serve`]), which
//! `run --listen` also starts, read-only, on a script's run.

use crate::backends::{self, BackendArgs};
use crate::common::Failure;
use clap::Args;
use crossbeam::channel::{unbounded, Receiver, Sender};
use engine::live::{self, ControlMsg, LiveConfig, LiveEvent, StreamProbe};
use engine::robot::RobotModel;
use engine::run::{self, RunHandle, RunOptions, ScriptBody};
use engine::script::budget::BudgetConfig;
use remote::{Bound, Controller, EngineLink, ServeHandle, ServeOptions, StopFn};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// The live engine, not yet armed: its program and control channel.
pub struct Pending {
    opts: RunOptions,
    producer: ScriptBody,
    control: Sender<ControlMsg>,
    stop_flag: Arc<AtomicBool>,
    events: Receiver<LiveEvent>,
    budget: BudgetConfig,
    probe: Option<Arc<StreamProbe>>,
}

/// The interactive program (imports from the working folder) and its
/// script thread, for a run with `opts` (the caller's log, ring, park and
/// source options; the tables of the log are set here).
pub fn prepare(model: &RobotModel, opts: RunOptions) -> Pending {
    prepare_probed(model, opts, None)
}

/// [`prepare`], with `probe` measuring streamed poses' way to the control
/// thread (`mpscript bench remote`).
pub fn prepare_probed(
    model: &RobotModel,
    mut opts: RunOptions,
    probe: Option<Arc<StreamProbe>>,
) -> Pending {
    let program = live::interactive_program(std::env::current_dir().ok(), Some(model));
    let stop_flag = program.stop_flag();
    opts.labels = Some(program.labels());
    opts.origins = Some(program.origins());
    opts.producer_stop = Some(stop_flag.clone());
    let budget = BudgetConfig::new(model, &opts.control);
    let cfg = LiveConfig {
        period: opts.control.period,
        budget: Some(budget),
        probe: probe.clone(),
        ..LiveConfig::default()
    };
    let (ev_tx, events) = unbounded();
    let (producer, control) = live::producer(model.clone(), cfg, program, ev_tx);
    Pending {
        opts,
        producer,
        control,
        stop_flag,
        events,
        budget,
        probe,
    }
}

impl Pending {
    /// Arm the backend and start the run's threads.
    pub fn arm(self, model: &RobotModel, backend: &BackendArgs) -> Result<Live, Failure> {
        let b = backends::make(backend, model)?;
        self.arm_on(model, b)
    }

    /// [`Pending::arm`] on a backend already made.
    pub fn arm_on(
        self,
        model: &RobotModel,
        b: Box<dyn engine::backend::Backend>,
    ) -> Result<Live, Failure> {
        let handle = run::start(model, b, self.opts, self.producer)
            .map_err(|e| Failure::Setup(format!("cannot arm the backend: {e}")))?;
        Ok(Live {
            handle,
            control: self.control,
            stop_flag: self.stop_flag,
            events: self.events,
            budget: self.budget,
            probe: self.probe,
        })
    }
}

/// A live engine running.
pub struct Live {
    pub handle: RunHandle,
    /// The script thread's control channel.
    pub control: Sender<ControlMsg>,
    /// The live program's stop flag: raised before a `Stop` is sent.
    pub stop_flag: Arc<AtomicBool>,
    /// What the script thread tells (the prompt prints it, the server
    /// passes it to its clients).
    pub events: Receiver<LiveEvent>,
    /// The motor-current budget requests are dry-run against.
    pub budget: BudgetConfig,
    pub probe: Option<Arc<StreamProbe>>,
}

/// The remote-control server on a run, with the live view it serves at
/// `GET /`; dropped in this order.
pub struct Serving {
    pub server: ServeHandle,
    pub view: view::ViewHandle,
}

impl Live {
    /// Serve the protocol on `bound`: control shared through `controller`
    /// (with the prompt, for `repl --listen`), the script thread's events
    /// from `events`.
    pub fn serve(
        &self,
        model: &RobotModel,
        bound: Bound,
        controller: Controller,
        events: Receiver<LiveEvent>,
        lsl: Option<&lsl::LslHandle>,
    ) -> Result<Serving, Failure> {
        serve(
            model,
            &self.handle,
            bound,
            Link {
                control: Some(self.control.clone()),
                stop_flag: self.stop_flag.clone(),
                events,
                controller,
                budget: Some(self.budget),
                on_stop: None,
                probe: self.probe.clone(),
            },
            lsl,
        )
    }
}

/// What differs between a live engine's server and a script run's.
pub struct Link {
    pub control: Option<Sender<ControlMsg>>,
    pub stop_flag: Arc<AtomicBool>,
    pub events: Receiver<LiveEvent>,
    pub controller: Controller,
    pub budget: Option<BudgetConfig>,
    pub on_stop: Option<StopFn>,
    pub probe: Option<Arc<StreamProbe>>,
}

/// Serve the protocol on `bound` for the run `handle`, with its live view
/// on the same port (every request but `/control`) and the markers
/// written into the log (and sent to LSL).
pub fn serve(
    model: &RobotModel,
    handle: &RunHandle,
    bound: Bound,
    link: Link,
    lsl: Option<&lsl::LslHandle>,
) -> Result<Serving, Failure> {
    let view = view::View::start(model, handle.status.clone(), handle.labels.clone());
    let lsl_markers = lsl.map(|l| l.markers());
    let markers = handle.markers();
    let server = bound.serve(EngineLink {
        model: model.clone(),
        control: link.control,
        controller: link.controller,
        on_stop: link.on_stop,
        stop_flag: link.stop_flag,
        events: link.events,
        status: handle.status.clone(),
        labels: handle.labels.clone(),
        budget: link.budget,
        probe: link.probe,
        view: Some(view.view()),
        mark: Some(Box::new(move |text: &str| {
            markers.mark(text);
            if let Some(m) = &lsl_markers {
                m.send(text);
            }
        })),
    });
    Ok(Serving { server, view })
}

/// `--listen ADDR` of `repl` and `run`: the remote-control protocol beside them.
#[derive(Args, Debug, Clone, Default)]
pub struct ListenArgs {
    /// Serve the remote-control protocol (`ws://ADDR/control`, docs/remote.md)
    /// and the live view (`http://ADDR/`) on ADDR (default 127.0.0.1:8610).
    /// Not loopback: needs --token-file.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = remote::DEFAULT_LISTEN)]
    pub listen: Option<String>,
    /// A file whose first line is a secret (≥ 16 characters) every client
    /// sends in `hello`.
    #[arg(long, value_name = "FILE", requires = "listen")]
    pub token_file: Option<PathBuf>,
}

impl ListenArgs {
    /// Bind the port before anything moves (a port in use, a remote
    /// address without a token: setup errors).
    pub fn bind(&self) -> Result<Option<Bound>, Failure> {
        let Some(listen) = &self.listen else {
            return Ok(None);
        };
        bind(listen, None, Vec::new(), self.token_file.as_deref()).map(Some)
    }
}

/// Bind the protocol's ports, the token read from `token_file`.
pub fn bind(
    listen: &str,
    udp: Option<String>,
    udp_allow: Vec<String>,
    token_file: Option<&std::path::Path>,
) -> Result<Bound, Failure> {
    let token = match token_file {
        Some(p) => Some(remote::read_token(p).map_err(|e| Failure::Setup(e.to_string()))?),
        None => None,
    };
    Bound::bind(&ServeOptions {
        listen: listen.to_string(),
        udp,
        udp_allow,
        token,
    })
    .map_err(|e| Failure::Setup(e.to_string()))
}

/// The line that says where the protocol is served.
pub fn say_where(server: &ServeHandle) {
    let addr = server.local_addr();
    eprintln!("remote control: ws://{addr}/control (protocol), http://{addr}/ (live view)");
}
