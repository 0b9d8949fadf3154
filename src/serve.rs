//! `mpscript serve`: the engine armed at home, driven and watched by other
//! programs over the remote-control protocol (docs/remote.md). The live
//! engine of the prompt without the prompt; the server is
//! `remote`. Ctrl-C, SIGTERM or SIGHUP end it: the platform
//! brakes to rest (and parks with `--park`), the log is completed, and the
//! run's and the server's summaries are printed.

use crate::backends::BackendArgs;
use crate::common::{ControlArgs, Failure, LoadArgs, RobotArgs};
use crate::live_engine;
use clap::Args;
use engine::live::ControlMsg;
use engine::run::{OperatorSignal, RunOptions};
use engine::source::{Source, TimedPoseSource};
use remote::Controller;
use std::path::PathBuf;
use std::time::Duration;

/// Arm the engine at home and serve the remote-control protocol.
#[derive(Args, Debug)]
pub struct ServeArgs {
    #[command(flatten)]
    pub backend: BackendArgs,
    /// Address of the protocol (`ws://ADDR/control`) and the live view
    /// (`http://ADDR/`). Not loopback: needs --token-file.
    #[arg(long, value_name = "ADDR", default_value = remote::DEFAULT_LISTEN)]
    pub listen: String,
    /// Take 64-byte UDP pose datagrams on ADDR (off unless given).
    #[arg(long, value_name = "ADDR")]
    pub udp: Option<String>,
    /// Allow datagrams from this address besides loopback (repeatable).
    #[arg(long, value_name = "IP", requires = "udp")]
    pub udp_allow: Vec<String>,
    /// A file whose first line is a secret (≥ 16 characters) every client
    /// sends in `hello`.
    #[arg(long, value_name = "FILE")]
    pub token_file: Option<PathBuf>,
    /// Log file (CSV); default `logs/serve-<unix time>.csv`.
    #[arg(long, value_name = "FILE")]
    pub log: Option<PathBuf>,
    /// Write no log.
    #[arg(long, conflicts_with = "log")]
    pub no_log: bool,
    #[command(flatten)]
    pub load: LoadArgs,
    /// Return home at a safe speed when the server ends.
    #[arg(long)]
    pub park: bool,
    #[command(flatten)]
    pub control: ControlArgs,
    #[command(flatten)]
    pub robot: RobotArgs,
    #[command(flatten)]
    pub lsl: crate::common::LslArgs,
    /// Also be a ROS 2 node (`/mpscript`, domain `ROS_DOMAIN_ID`):
    /// docs/ros2.md.
    #[arg(long)]
    pub ros2: bool,
    /// The ROS 2 node's namespace.
    #[arg(long, value_name = "NS", default_value = "/", requires = "ros2")]
    pub ros2_namespace: String,
}

fn default_log() -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    PathBuf::from("logs").join(format!("serve-{secs}.csv"))
}

pub fn run(args: &ServeArgs) -> Result<(), Failure> {
    if args.load.auto() {
        return Err(Failure::Setup(
            "--payload auto: `serve` checks every request with the payload's mass before it plays: give --payload KG".into(),
        ));
    }
    let model = args.load.model(args.robot.load()?)?;
    let token = match &args.token_file {
        Some(p) => Some(remote::read_token(p).map_err(|e| Failure::Setup(e.to_string()))?),
        None => None,
    };
    let ros2 = ros2_options(args.ros2, &args.ros2_namespace)?;
    let bound = live_engine::bind(
        &args.listen,
        args.udp.clone(),
        args.udp_allow.clone(),
        args.token_file.as_deref(),
    )?;

    let mut opts = RunOptions::new(&model);
    args.load.apply_gains(&model, &mut opts.control)?;
    args.control.apply(&model, &mut opts.control)?;
    opts.control.park = args.park;
    // What the timed-pose source declares: a quiet stream holds, never
    // ends the run; nothing dry-runs a stream ahead.
    TimedPoseSource::configure(&mut opts.control);
    opts.log_path = if args.no_log {
        None
    } else {
        let log = args.log.clone().unwrap_or_else(default_log);
        engine::log::check_log(&log).map_err(|e| Failure::Setup(e.to_string()))?;
        Some(log)
    };
    opts.markers = true;
    let pending = live_engine::prepare(&model, opts);
    let outlets = args.lsl.open()?;
    let live = pending.arm(&model, &args.backend)?;
    let lsl = crate::common::feed_lsl(outlets, &live.handle);
    let serving = live.serve(
        &model,
        bound,
        Controller::new(),
        live.events.clone(),
        lsl.as_ref(),
    )?;
    let (handle, control) = (&live.handle, &live.control);
    let server = &serving.server;
    let addr = server.local_addr();
    let udp = server.udp_addr();
    let node = start_ros2(ros2, &model, handle, addr, token)?;
    eprintln!(
        "mpscript serve on the {} backend: ws://{addr}/control (protocol), http://{addr}/ (live view){}{}; Ctrl-C ends",
        format!("{:?}", args.backend.backend).to_lowercase(),
        udp.map(|u| format!(", UDP poses on {u}"))
            .unwrap_or_default(),
        node.as_ref().map(|n| n.announce()).unwrap_or_default()
    );

    let (end_tx, end_rx) = crossbeam::channel::bounded::<Option<i32>>(1);
    let watch = handle
        .watch_signals(move |sig, _signals| {
            let _ = end_tx.try_send(match sig {
                OperatorSignal::Interrupt => None,
                OperatorSignal::Terminate(n) => Some(n),
            });
        })
        .map_err(|e| Failure::Setup(format!("cannot watch the process signals: {e}")))?;
    let signal = loop {
        if handle.finished() {
            break None;
        }
        match end_rx.recv_timeout(Duration::from_millis(50)) {
            Ok(s) => break s,
            Err(_) => continue,
        }
    };
    let live_engine::Serving { server, view } = serving;
    let summary_ros2 = node.map(|n| n.shutdown());
    let summary_remote = server.shutdown();
    handle.stop_producer();
    let _ = control.send(ControlMsg::Quit);
    if let Some(n) = signal {
        handle.terminate(n);
    }
    while !handle.finished() {
        std::thread::sleep(Duration::from_millis(10));
    }
    let live_engine::Live { handle, .. } = live;
    let summary = handle.join();
    drop(watch);
    drop(view);
    drop(lsl);
    println!("{summary}");
    println!("{summary_remote}");
    if let Some(s) = summary_ros2 {
        println!("{s}");
    }
    if let Some(e) = &summary.log_error {
        return Err(Failure::Setup(format!("the log is incomplete: {e}")));
    }
    if let Some(n) = signal {
        return Err(Failure::Terminated(n));
    }
    if !summary.reason.is_clean() {
        return Err(Failure::Setup(summary.reason.to_string()));
    }
    if summary.degraded() {
        return Err(Failure::Degraded(String::from(
            "the link to the robot was degraded",
        )));
    }
    Ok(())
}

/// The ROS 2 node's options, checked before anything starts.
#[cfg(feature = "ros2")]
pub(crate) type Ros2Options = Option<ros2::Ros2Options>;
#[cfg(not(feature = "ros2"))]
pub(crate) type Ros2Options = Option<()>;

/// `--ros2` and `--ros2-namespace NS` (of `serve` and `repl`), checked.
#[cfg(feature = "ros2")]
pub(crate) fn ros2_options(ros2: bool, namespace: &str) -> Result<Ros2Options, Failure> {
    if !ros2 {
        return Ok(None);
    }
    ros2::Ros2Options::from_env(namespace)
        .map(Some)
        .map_err(|e| Failure::Setup(e.to_string()))
}

#[cfg(not(feature = "ros2"))]
pub(crate) fn ros2_options(ros2: bool, _namespace: &str) -> Result<Ros2Options, Failure> {
    if ros2 {
        return Err(Failure::Setup(
            "--ros2: this mpscript was built without ROS 2: build it with `--features ros2`".into(),
        ));
    }
    Ok(None)
}

/// The running node, when `--ros2` asked for one.
pub(crate) struct Ros2Node {
    #[cfg(feature = "ros2")]
    handle: ros2::Ros2Handle,
    #[cfg(feature = "ros2")]
    domain: u16,
}

impl Ros2Node {
    /// `, ROS 2 node /mpscript on domain N`, for the line that says where
    /// the engine is served.
    pub(crate) fn announce(&self) -> String {
        #[cfg(feature = "ros2")]
        return format!(
            ", ROS 2 node {} on domain {}",
            self.handle.name(),
            self.domain
        );
        #[cfg(not(feature = "ros2"))]
        String::new()
    }

    /// End the node; what it saw.
    pub(crate) fn shutdown(self) -> String {
        #[cfg(feature = "ros2")]
        return self.handle.shutdown().to_string();
        #[cfg(not(feature = "ros2"))]
        String::new()
    }
}

/// Start the node (when `opts` asks for one) as a client of the
/// protocol's server on `server`, with its `token`.
#[cfg(feature = "ros2")]
pub(crate) fn start_ros2(
    opts: Ros2Options,
    model: &engine::robot::RobotModel,
    handle: &engine::run::RunHandle,
    server: std::net::SocketAddr,
    token: Option<String>,
) -> Result<Option<Ros2Node>, Failure> {
    let Some(opts) = opts else {
        return Ok(None);
    };
    // The node is a client of the server on its loopback side.
    let server = std::net::SocketAddr::new(
        if server.ip().is_unspecified() {
            std::net::Ipv4Addr::LOCALHOST.into()
        } else {
            server.ip()
        },
        server.port(),
    );
    let h = ros2::start(
        &opts,
        ros2::NodeLink {
            server,
            token,
            model: model.clone(),
            status: handle.status.clone(),
            probe: None,
        },
    )
    .map_err(|e| Failure::Setup(e.to_string()))?;
    Ok(Some(Ros2Node {
        handle: h,
        domain: opts.domain,
    }))
}

#[cfg(not(feature = "ros2"))]
pub(crate) fn start_ros2(
    _opts: Ros2Options,
    _model: &engine::robot::RobotModel,
    _handle: &engine::run::RunHandle,
    _server: std::net::SocketAddr,
    _token: Option<String>,
) -> Result<Option<Ros2Node>, Failure> {
    Ok(None)
}
