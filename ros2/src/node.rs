//! The ROS 2 node: one thread that waits in `poll` for commands, service
//! requests and the server's answers, and publishes the state every 4 ms.
//!
//! Each pass of the loop:
//! 1. take `~/pose_cmd` and `~/twist_cmd` (every sample that arrived;
//!    the newest valid one waits to be forwarded), check frame, numbers,
//!    quaternion, stamp and commander ([`crate::convert`]);
//! 2. take service requests (`~/acquire`, `~/release`, `~/stop`,
//!    `~/recover`) and forward them as protocol requests; take the
//!    trajectory action's goals (forwarded whole as the protocol's
//!    `trajectory`, which the server dry-runs before anything moves),
//!    cancel requests (a stop) and result requests;
//! 3. read the server's answers: replies to the services, the goal's
//!    `accepted`, `done` or refusal, errors, events, the 10 Hz `state`
//!    that names the controller;
//! 4. forward the waiting pose or twist (at most one a millisecond, the
//!    protocol's rate), acquiring control first when nobody holds it;
//!    release it after a second of quiet;
//! 5. at each 4 ms deadline, publish `/joint_states`, `/tf`, `~/pose`,
//!    `~/target`; every 40 ms the playing goal's feedback; every tenth of
//!    a second `~/status` and `/diagnostics`.

use crate::convert::{self, Refusal, BASE_FRAME, PLATFORM_FRAME, ROBOT_FRAME};
use crate::link::{Link, LinkError};
use crate::msg::{
    DiagnosticArray, DiagnosticStatus, Duration as RosDuration, FollowJointTrajectoryFeedback,
    FollowJointTrajectoryGoal, FollowJointTrajectoryResult, Header, JointState, KeyValue,
    MultiDofJointTrajectoryPoint, PoseStamped, TfMessage, Time, TransformStamped, TriggerRequest,
    TriggerResponse, TwistStamped,
};
use engine::pose::Coords;
use engine::robot::{RobotModel, JOINT_NAMES, NJ};
use engine::status::StatusCell;
use ros2_client::action::{
    ActionServer, ActionServerQosPolicies, CancelGoalResponse, GetResultResponse, GoalId, GoalInfo,
    GoalStatusEnum, SendGoalResponse,
};
use ros2_client::action_msgs::{CancelGoalResponseEnum, GoalStatus, GoalStatusArray};
use ros2_client::dds::rustdds::mio1::{Events, Interest, Poll, Token};
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{
    ActionTypeName, Context, ContextOptions, Gid, MessageTypeName, Name, Node, NodeName,
    NodeOptions, Publisher, QosProfile, RmwRequestId, Server, ServiceMapping, ServiceTypeName,
    Subscription,
};
use serde_json::json;
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// The node's default name.
pub const NODE_NAME: &str = "mpscript";
/// Period of `/joint_states`, `/tf`, `~/pose` and `~/target` (250 Hz).
pub const STATE_PERIOD: Duration = Duration::from_millis(4);
/// `~/status` and `/diagnostics` go out every this many state periods (10 Hz).
pub const STATUS_EVERY: u64 = 25;
/// A stream quiet for this long gives control up (the protocol's rule for
/// a silent controller).
pub const QUIET_RELEASE: Duration = Duration::from_secs(1);
/// At most one forwarded command a millisecond (the protocol's 1000/s).
pub const FORWARD_GAP: Duration = Duration::from_millis(1);
/// The playing goal's feedback goes out every this many state periods (25 Hz).
pub const FEEDBACK_EVERY: u64 = 10;
/// The action's name, private to the node (`~/follow_joint_trajectory`).
pub const ACTION_NAME: &str = "follow_joint_trajectory";
/// Ended goals whose results are kept for a late `get_result`.
const KEPT_RESULTS: usize = 16;

/// What starting the node can fail with.
#[derive(Debug, thiserror::Error)]
pub enum Ros2Error {
    #[error("ROS_DOMAIN_ID {0:?} is not a domain id: give an integer 0–232")]
    Domain(String),
    #[error("--ros2-namespace {0:?} is not a ROS 2 namespace: give one like /lab or /")]
    Namespace(String),
    #[error("cannot start the ROS 2 node: {0}")]
    Dds(String),
    #[error(transparent)]
    Link(#[from] LinkError),
}

/// Where the node lives in the graph.
#[derive(Clone, Debug)]
pub struct Ros2Options {
    /// The node's namespace (`/` by default).
    pub namespace: String,
    /// The DDS domain (`ROS_DOMAIN_ID`, 0 by default).
    pub domain: u16,
}

impl Ros2Options {
    /// The namespace given and the domain from `ROS_DOMAIN_ID`, as every
    /// ROS 2 program takes it.
    pub fn from_env(namespace: &str) -> Result<Ros2Options, Ros2Error> {
        let domain = match std::env::var("ROS_DOMAIN_ID") {
            Ok(s) if !s.trim().is_empty() => parse_domain(&s)?,
            _ => 0,
        };
        NodeName::new(namespace, NODE_NAME)
            .map_err(|_| Ros2Error::Namespace(namespace.to_string()))?;
        Ok(Ros2Options {
            namespace: namespace.to_string(),
            domain,
        })
    }
}

/// A `ROS_DOMAIN_ID` value (0–232, the range whose ports fit).
pub fn parse_domain(s: &str) -> Result<u16, Ros2Error> {
    match s.trim().parse::<u16>() {
        Ok(d) if d <= 232 => Ok(d),
        _ => Err(Ros2Error::Domain(s.to_string())),
    }
}

/// What the node needs from the process it runs in.
pub struct NodeLink {
    /// The remote-control server (loopback) whose control token the node shares.
    pub server: SocketAddr,
    /// Its token, when it asks for one.
    pub token: Option<String>,
    pub model: RobotModel,
    /// The run's status cell (the measured state).
    pub status: Arc<StatusCell>,
    /// Stamped as each pose is forwarded, in the pass that took it
    /// (`mpscript bench ros2`: arrival → the first setpoint using it);
    /// the server is then given none.
    pub probe: Option<Arc<engine::live::StreamProbe>>,
}

/// Counts of what the node saw.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Ros2Summary {
    /// The node's fully qualified name.
    pub name: String,
    /// Commands taken and forwarded.
    pub forwarded: u64,
    /// Commands replaced by a newer one before they were forwarded (a
    /// flood: the newest wins).
    pub superseded: u64,
    /// Commands refused, per [`Refusal::KEYS`].
    pub refused: [u64; Refusal::KEYS.len()],
    /// State messages published (each of `/joint_states` and `/tf`).
    pub states: u64,
    /// Stale timeouts the server counted (last seen).
    pub stale: u64,
    /// Trajectory goals played to their end.
    pub goals_succeeded: u64,
    /// Trajectory goals refused (checks or the dry run) or cut short.
    pub goals_aborted: u64,
    /// Trajectory goals canceled (a stop).
    pub goals_canceled: u64,
}

impl Ros2Summary {
    /// Every refusal, summed.
    pub fn refused_total(&self) -> u64 {
        self.refused.iter().sum()
    }
}

impl std::fmt::Display for Ros2Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "ros2 node {}: {} commands forwarded, {} superseded, {} refused",
            self.name,
            self.forwarded,
            self.superseded,
            self.refused_total()
        )?;
        let parts: Vec<String> = Refusal::KEYS
            .iter()
            .zip(self.refused)
            .filter(|(_, n)| *n > 0)
            .map(|(k, n)| format!("{k} {n}"))
            .collect();
        if !parts.is_empty() {
            write!(f, " ({})", parts.join(", "))?;
        }
        write!(f, "; {} states published", self.states)?;
        let goals = self.goals_succeeded + self.goals_aborted + self.goals_canceled;
        if goals > 0 {
            write!(
                f,
                "; trajectory goals: {} played, {} aborted, {} canceled",
                self.goals_succeeded, self.goals_aborted, self.goals_canceled
            )?;
        }
        Ok(())
    }
}

/// The running node.
pub struct Ros2Handle {
    quit: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    summary: Arc<Mutex<Ros2Summary>>,
    name: String,
}

impl Ros2Handle {
    /// The node's fully qualified name (`/mpscript`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// What the node saw so far.
    pub fn summary(&self) -> Ros2Summary {
        self.summary.lock().map(|s| s.clone()).unwrap_or_default()
    }

    /// End the node (giving control back if it holds it) and say what it saw.
    pub fn shutdown(mut self) -> Ros2Summary {
        self.quit.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        self.summary()
    }
}

impl Drop for Ros2Handle {
    fn drop(&mut self) {
        self.quit.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn dds<E: std::fmt::Debug>(e: E) -> Ros2Error {
    Ros2Error::Dds(format!("{e:?}"))
}

/// QoS of the high-rate state (the sensor-data profile).
fn state_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_best_effort()
        .history(History::KeepLast { depth: 5 })
}

/// QoS of `~/status`, `/diagnostics` and the services.
fn reliable_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(1)))
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// QoS of `/tf_static`: late joiners get the mounting.
fn static_qos() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Wait(Duration::from_millis(10)))
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

/// QoS the command subscriptions request: best-effort (a reliable reader
/// would not match a best-effort publisher; a best-effort reader matches
/// both), keeping the last 64: every sample of a burst is taken, so the
/// newest wins and the others are counted (`superseded`), not dropped
/// unseen by the reader's history.
fn command_qos() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_best_effort()
        .history(History::KeepLast { depth: 64 })
}

/// Wall-clock seconds since the Unix epoch.
fn wall() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// A name inside the node's namespace (`/joint_states`) or private to it
/// (`~/pose_cmd` is `private = true`).
fn name(ns: &str, private: bool, base: &str) -> Result<Name, Ros2Error> {
    let root = ns.trim_end_matches('/');
    let space = if private {
        format!("{root}/{NODE_NAME}")
    } else if root.is_empty() {
        "/".to_string()
    } else {
        root.to_string()
    };
    Name::new(&space, base).map_err(dds)
}

/// Which service a pending protocol request answers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Service {
    Acquire,
    Release,
    Stop,
    Recover,
}

/// Who the node believes holds control through it.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Hold {
    /// The node does not hold control.
    None,
    /// A stream took control: its publisher and its newest command.
    Stream { gid: Gid, last: Instant },
    /// `~/acquire` took control: held until `~/release` (the first
    /// stream's publisher becomes the commander).
    Service { gid: Option<Gid> },
    /// A trajectory goal took control: held until it ends.
    Goal,
}

/// A command waiting to be forwarded.
#[derive(Clone, Copy, Debug)]
enum Command {
    Pose { t: f64, rel: Coords },
    Twist(Coords),
}

struct Servers {
    acquire: Server<TriggerRequest, TriggerResponse>,
    release: Server<TriggerRequest, TriggerResponse>,
    stop: Server<TriggerRequest, TriggerResponse>,
    recover: Server<TriggerRequest, TriggerResponse>,
}

/// The trajectory action's server.
type TrajectoryServer = ActionServer<
    FollowJointTrajectoryGoal,
    FollowJointTrajectoryResult,
    FollowJointTrajectoryFeedback,
>;

/// The goal being checked or played (one at a time).
struct Goal {
    id: GoalId,
    /// When the node accepted it (the action's stamp).
    accepted: ros2_client::builtin_interfaces::Time,
    /// The protocol request's id.
    req: u64,
    status: GoalStatusEnum,
    /// When the server said it plays.
    started: Option<Instant>,
    /// A cancel asked for (the platform was stopped).
    cancel: bool,
    /// The node took control for this goal (and gives it back at its end).
    acquired: bool,
    /// `get_result` requests waiting for its end.
    waiting: Vec<RmwRequestId>,
}

struct Publishers {
    joints: Publisher<JointState>,
    tf: Publisher<TfMessage>,
    pose: Publisher<PoseStamped>,
    target: Publisher<PoseStamped>,
    status: Publisher<DiagnosticStatus>,
    diagnostics: Publisher<DiagnosticArray>,
}

struct NodeLoop {
    // Kept alive: the DDS participant and node own every entity.
    context: Context,
    _node: Node,
    _tf_static: Publisher<TfMessage>,
    /// The node's fully qualified name.
    fqn: String,
    /// The DDS name of `~/status`: another writer on it is another node
    /// of this name.
    status_topic: String,
    model: RobotModel,
    status: Arc<StatusCell>,
    probe: Option<Arc<engine::live::StreamProbe>>,
    link: Link,
    poll: Poll,
    pose_cmd: Subscription<PoseStamped>,
    twist_cmd: Subscription<TwistStamped>,
    servers: Servers,
    publishers: Publishers,
    action: TrajectoryServer,
    goal: Option<Goal>,
    /// Ended goals: id, accepted, status and result, newest last.
    ended: Vec<(
        GoalId,
        ros2_client::builtin_interfaces::Time,
        GoalStatusEnum,
        FollowJointTrajectoryResult,
    )>,
    hold: Hold,
    pending: Option<(Gid, Command)>,
    last_forward: Instant,
    last_ping: Instant,
    /// Requests waiting for the server's answer: protocol id → service.
    asked: BTreeMap<u64, (Service, RmwRequestId)>,
    /// `~/stop` requests waiting for the `stopped` event.
    stops: Vec<RmwRequestId>,
    next_id: u64,
    /// From the server's 10 Hz `state` (and events).
    phase: String,
    controller: Option<String>,
    stopped: bool,
    /// Another node of this name in the domain (its participant).
    duplicate: Option<String>,
    /// The newest refusal's sentence and when the log was last told.
    last_refusal: Option<(Refusal, String)>,
    last_marker: Option<Instant>,
    unmarked: u64,
    summary: Arc<Mutex<Ros2Summary>>,
    /// The previous published joint positions and their engine time.
    prev_q: Option<([f64; NJ], f64)>,
    joint_names: Vec<String>,
}

/// Start the node: join the domain, connect to the server, create every
/// topic and service, and run its thread.
pub fn start(opts: &Ros2Options, link: NodeLink) -> Result<Ros2Handle, Ros2Error> {
    let node_name = NodeName::new(&opts.namespace, NODE_NAME)
        .map_err(|_| Ros2Error::Namespace(opts.namespace.clone()))?;
    let fqn = node_name.fully_qualified_name();
    let ws = Link::connect(link.server, &format!("ros2:{fqn}"), link.token.as_deref())?;
    let context =
        Context::with_options(ContextOptions::new().domain_id(opts.domain)).map_err(dds)?;
    let mut node = context
        .new_node(node_name, NodeOptions::new().enable_rosout(false))
        .map_err(dds)?;
    let ns = opts.namespace.as_str();

    let topic = |node: &mut Node,
                 private: bool,
                 base: &str,
                 pkg: &str,
                 ty: &str,
                 qos: &QosProfile|
     -> Result<_, Ros2Error> {
        node.create_topic(
            &name(ns, private, base)?,
            MessageTypeName::new(pkg, ty),
            qos,
        )
        .map_err(dds)
    };
    let t = topic(
        &mut node,
        true,
        "pose_cmd",
        "geometry_msgs",
        "PoseStamped",
        &command_qos(),
    )?;
    let pose_cmd = node
        .create_subscription::<PoseStamped>(&t, None)
        .map_err(dds)?;
    let t = topic(
        &mut node,
        true,
        "twist_cmd",
        "geometry_msgs",
        "TwistStamped",
        &command_qos(),
    )?;
    let twist_cmd = node
        .create_subscription::<TwistStamped>(&t, None)
        .map_err(dds)?;

    let t = topic(
        &mut node,
        false,
        "joint_states",
        "sensor_msgs",
        "JointState",
        &state_qos(),
    )?;
    let joints = node.create_publisher(&t, None).map_err(dds)?;
    let t = topic(
        &mut node,
        false,
        "tf",
        "tf2_msgs",
        "TFMessage",
        &state_qos(),
    )?;
    let tf = node.create_publisher(&t, None).map_err(dds)?;
    let t = topic(
        &mut node,
        false,
        "tf_static",
        "tf2_msgs",
        "TFMessage",
        &static_qos(),
    )?;
    let tf_static: Publisher<TfMessage> = node.create_publisher(&t, None).map_err(dds)?;
    let t = topic(
        &mut node,
        true,
        "pose",
        "geometry_msgs",
        "PoseStamped",
        &state_qos(),
    )?;
    let pose = node.create_publisher(&t, None).map_err(dds)?;
    let t = topic(
        &mut node,
        true,
        "target",
        "geometry_msgs",
        "PoseStamped",
        &state_qos(),
    )?;
    let target = node.create_publisher(&t, None).map_err(dds)?;
    let status_name = name(ns, true, "status")?;
    let status_topic =
        status_name.to_dds_name("rt", &NodeName::new("/", NODE_NAME).map_err(dds)?, "");
    let t = node
        .create_topic(
            &status_name,
            MessageTypeName::new("diagnostic_msgs", "DiagnosticStatus"),
            &reliable_qos(),
        )
        .map_err(dds)?;
    let status_pub = node.create_publisher(&t, None).map_err(dds)?;
    let t = topic(
        &mut node,
        false,
        "diagnostics",
        "diagnostic_msgs",
        "DiagnosticArray",
        &reliable_qos(),
    )?;
    let diagnostics = node.create_publisher(&t, None).map_err(dds)?;

    let mut server = |base: &str| -> Result<Server<TriggerRequest, TriggerResponse>, Ros2Error> {
        node.create_server(
            ServiceMapping::Enhanced,
            &name(ns, true, base)?,
            &ServiceTypeName::new("std_srvs", "Trigger"),
            reliable_qos(),
            reliable_qos(),
        )
        .map_err(dds)
    };
    let servers = Servers {
        acquire: server("acquire")?,
        release: server("release")?,
        stop: server("stop")?,
        recover: server("recover")?,
    };
    // QoS as rcl_action's defaults: reliable services and feedback, the
    // status transient-local for late joiners.
    let action: TrajectoryServer = node
        .create_action_server(
            ServiceMapping::Enhanced,
            &name(ns, true, ACTION_NAME)?,
            &ActionTypeName::new("control_msgs", "FollowJointTrajectory"),
            ActionServerQosPolicies {
                goal_service: reliable_qos(),
                result_service: reliable_qos(),
                cancel_service: reliable_qos(),
                feedback_publisher: reliable_qos(),
                status_publisher: static_qos(),
            },
        )
        .map_err(dds)?;

    // The mounting, once, for late joiners too.
    let mount = convert::iso_pose(&link.model.mount);
    let _ = tf_static.publish(TfMessage {
        transforms: vec![TransformStamped {
            header: Header {
                stamp: Time::from_secs(wall()),
                frame_id: BASE_FRAME.into(),
            },
            child_frame_id: ROBOT_FRAME.into(),
            transform: convert::transform(&mount),
        }],
    });

    let poll = Poll::new().map_err(dds)?;
    let mut lp = NodeLoop {
        context,
        _node: node,
        _tf_static: tf_static,
        fqn: fqn.clone(),
        status_topic,
        model: link.model,
        status: link.status,
        probe: link.probe,
        phase: ws.welcome["phase"].as_str().unwrap_or("").to_string(),
        controller: ws.welcome["controller"].as_str().map(String::from),
        link: ws,
        poll,
        pose_cmd,
        twist_cmd,
        servers,
        action,
        goal: None,
        ended: Vec::new(),
        publishers: Publishers {
            joints,
            tf,
            pose,
            target,
            status: status_pub,
            diagnostics,
        },
        hold: Hold::None,
        pending: None,
        last_forward: Instant::now(),
        last_ping: Instant::now(),
        asked: BTreeMap::new(),
        stops: Vec::new(),
        next_id: 1,
        stopped: false,
        duplicate: None,
        last_refusal: None,
        last_marker: None,
        unmarked: 0,
        summary: Arc::new(Mutex::new(Ros2Summary {
            name: fqn.clone(),
            ..Ros2Summary::default()
        })),
        prev_q: None,
        joint_names: JOINT_NAMES.iter().map(|s| s.to_string()).collect(),
    };
    lp.register()?;
    lp.link.send(&json!({"op": "subscribe", "rate": 10}))?;
    let quit = Arc::new(AtomicBool::new(false));
    let summary = lp.summary.clone();
    let q = quit.clone();
    let thread = std::thread::Builder::new()
        .name("ros2-node".into())
        .spawn(move || lp.run(&q))
        .map_err(|e| Ros2Error::Dds(e.to_string()))?;
    Ok(Ros2Handle {
        quit,
        thread: Some(thread),
        summary,
        name: fqn,
    })
}

impl NodeLoop {
    fn register(&mut self) -> Result<(), Ros2Error> {
        let r = self.poll.registry();
        r.register(&mut self.pose_cmd, Token(1), Interest::READABLE)
            .map_err(dds)?;
        r.register(&mut self.twist_cmd, Token(2), Interest::READABLE)
            .map_err(dds)?;
        r.register(&mut self.servers.acquire, Token(3), Interest::READABLE)
            .map_err(dds)?;
        r.register(&mut self.servers.release, Token(4), Interest::READABLE)
            .map_err(dds)?;
        r.register(&mut self.servers.stop, Token(5), Interest::READABLE)
            .map_err(dds)?;
        r.register(&mut self.servers.recover, Token(6), Interest::READABLE)
            .map_err(dds)?;
        r.register(self.action.goal_server(), Token(7), Interest::READABLE)
            .map_err(dds)?;
        r.register(self.action.cancel_server(), Token(8), Interest::READABLE)
            .map_err(dds)?;
        r.register(self.action.result_server(), Token(9), Interest::READABLE)
            .map_err(dds)?;
        Ok(())
    }

    fn run(mut self, quit: &AtomicBool) {
        let mut events = Events::with_capacity(64);
        let mut next = Instant::now();
        let mut n: u64 = 0;
        let mut next_graph = Instant::now() + Duration::from_millis(500);
        while !quit.load(Ordering::SeqCst) {
            let now = Instant::now();
            let mut timeout = next.saturating_duration_since(now);
            if self.pending.is_some() {
                timeout =
                    timeout.min((self.last_forward + FORWARD_GAP).saturating_duration_since(now));
            }
            // The server's answers are read at least every 2 ms.
            let _ = self
                .poll
                .poll(&mut events, Some(timeout.min(Duration::from_millis(2))));
            self.take_commands();
            self.take_services();
            self.take_goals();
            if self.read_link().is_err() {
                // The server is gone: the process is ending.
                break;
            }
            self.forward();
            self.keep_control();
            let _ = self.link.flush();
            let now = Instant::now();
            if now >= next {
                self.publish_state();
                n += 1;
                if n % FEEDBACK_EVERY == 0 {
                    self.publish_feedback();
                }
                if n % STATUS_EVERY == 0 {
                    self.publish_status();
                }
                next += STATE_PERIOD;
                if next + STATE_PERIOD < now {
                    // Far behind (a suspended process): start again from now.
                    next = now + STATE_PERIOD;
                }
            }
            if now >= next_graph {
                self.check_graph();
                next_graph = now + Duration::from_secs(1);
            }
        }
        if self.goal.is_some() {
            self.end_goal(
                GoalStatusEnum::Aborted,
                FollowJointTrajectoryResult::INVALID_GOAL,
                "the node ended: the trajectory was not played to its end".into(),
            );
        }
        if self.hold != Hold::None {
            let _ = self.link.send(&json!({"op": "release"}));
            let _ = self.link.flush();
        }
    }

    fn count<F: FnOnce(&mut Ros2Summary)>(&self, f: F) {
        if let Ok(mut s) = self.summary.lock() {
            f(&mut s);
        }
    }

    /// A refused command: counted, said in `~/status`, and written into
    /// the run's log as a marker at most once a second.
    fn refuse(&mut self, r: Refusal, detail: Option<String>) {
        self.count(|s| s.refused[r.index()] += 1);
        let text = match detail {
            Some(d) => format!("{r}: {d}"),
            None => r.to_string(),
        };
        self.last_refusal = Some((r, text.clone()));
        self.unmarked += 1;
        if self
            .last_marker
            .is_none_or(|t| t.elapsed() >= Duration::from_secs(1))
        {
            let n = std::mem::take(&mut self.unmarked);
            let _ = self.link.send(&json!({
                "op": "marker",
                "text": format!("{}: command refused ({n} since the last note): {text}", self.fqn),
            }));
            self.last_marker = Some(Instant::now());
        }
    }

    /// Checks every command shares: another node of this name, the
    /// stopped platform, the commander.
    fn admit(&mut self, gid: Gid) -> Result<(), Refusal> {
        if self.duplicate.is_some() {
            return Err(Refusal::Duplicate);
        }
        if self.stopped {
            return Err(Refusal::Stopped);
        }
        if self.goal.is_some() {
            // A trajectory goal is checked or playing: it is the commander,
            // under its own hold or an `~/acquire`'s.
            return Err(Refusal::SecondCommander);
        }
        match self.hold {
            Hold::Stream { gid: g, .. } | Hold::Service { gid: Some(g) } if g != gid => {
                Err(Refusal::SecondCommander)
            }
            // A trajectory goal is playing: it is the commander.
            Hold::Goal => Err(Refusal::SecondCommander),
            Hold::None => match &self.controller {
                Some(c) if !c.starts_with("ros2:") => Err(Refusal::Busy),
                _ => Ok(()),
            },
            _ => Ok(()),
        }
    }

    fn queue(&mut self, gid: Gid, c: Command) {
        if self.pending.replace((gid, c)).is_some() {
            self.count(|s| s.superseded += 1);
        }
    }

    fn take_commands(&mut self) {
        loop {
            match self.pose_cmd.take() {
                Ok(Some((m, info))) => {
                    let gid = info.publisher_gid();
                    let verdict = convert::pose_cmd(&self.model, &m)
                        .and_then(|rel| {
                            convert::check_stamp(m.header.stamp.secs(), wall()).map(|_| rel)
                        })
                        .and_then(|rel| self.admit(gid).map(|_| rel));
                    match verdict {
                        Ok(rel) => {
                            let t = if m.header.stamp.is_zero() {
                                wall()
                            } else {
                                m.header.stamp.secs()
                            };
                            self.queue(gid, Command::Pose { t, rel });
                        }
                        Err(r) => self.refuse(r, None),
                    }
                }
                Ok(None) => break,
                Err(_) => break,
            }
        }
        loop {
            match self.twist_cmd.take() {
                Ok(Some((m, info))) => {
                    let gid = info.publisher_gid();
                    let verdict = convert::twist_cmd(&self.model, &m.header.frame_id, &m.twist)
                        .and_then(|v| {
                            convert::check_stamp(m.header.stamp.secs(), wall()).map(|_| v)
                        })
                        .and_then(|v| self.admit(gid).map(|_| v));
                    match verdict {
                        Ok(v) => self.queue(gid, Command::Twist(v)),
                        Err(r) => self.refuse(r, None),
                    }
                }
                Ok(None) => break,
                Err(_) => break,
            }
        }
    }

    fn ask(&mut self, op: &str, service: Service, req: RmwRequestId) {
        let id = self.next_id;
        self.next_id += 1;
        self.asked.insert(id, (service, req));
        let _ = self.link.send(&json!({"op": op, "id": id}));
    }

    fn answer(&self, service: Service, req: RmwRequestId, success: bool, message: String) {
        let server = match service {
            Service::Acquire => &self.servers.acquire,
            Service::Release => &self.servers.release,
            Service::Stop => &self.servers.stop,
            Service::Recover => &self.servers.recover,
        };
        let _ = server.send_response(req, TriggerResponse { success, message });
    }

    fn take_services(&mut self) {
        while let Ok(Some((req, _))) = self.servers.acquire.receive_request() {
            self.ask("acquire", Service::Acquire, req);
        }
        while let Ok(Some((req, _))) = self.servers.release.receive_request() {
            self.ask("release", Service::Release, req);
        }
        while let Ok(Some((req, _))) = self.servers.stop.receive_request() {
            self.stops.push(req);
            let _ = self.link.send(&json!({"op": "stop"}));
        }
        while let Ok(Some((req, _))) = self.servers.recover.receive_request() {
            // `recover` is the controller's: take control first when free.
            if self.hold == Hold::None {
                let _ = self.link.send(&json!({"op": "acquire"}));
                self.hold = Hold::Service { gid: None };
            }
            self.ask("recover", Service::Recover, req);
        }
    }

    fn read_link(&mut self) -> Result<(), LinkError> {
        for m in self.link.take()? {
            let op = m["op"].as_str().unwrap_or("");
            if self.goal_reply(op, &m) {
                continue;
            }
            let reply = m["id"].as_u64().and_then(|id| self.asked.remove(&id));
            match (op, reply) {
                ("state", _) => {
                    self.phase = m["phase"].as_str().unwrap_or("").to_string();
                    self.controller = m["controller"].as_str().map(String::from);
                    let stale = m["stale"].as_u64().unwrap_or(0);
                    self.count(|s| s.stale = stale);
                    if !self
                        .controller
                        .as_deref()
                        .is_some_and(|c| c.starts_with("ros2:"))
                    {
                        // The server took control back (silence, or the
                        // connection): the node holds nothing.
                        if self.hold != Hold::None && self.asked.is_empty() && self.goal.is_none() {
                            self.hold = Hold::None;
                        }
                    }
                }
                ("acquired", Some((s, req))) => {
                    self.hold = Hold::Service { gid: None };
                    self.answer(s, req, true, "control acquired".into());
                }
                ("released", Some((s, req))) => {
                    self.hold = Hold::None;
                    self.answer(s, req, true, "control released: the platform holds".into());
                }
                ("recovered", Some((s, req))) => {
                    self.stopped = false;
                    self.answer(s, req, true, "recovered: motion is allowed again".into());
                }
                ("error", Some((s, req))) => {
                    let why = m["message"].as_str().unwrap_or("").to_string();
                    if s == Service::Acquire || s == Service::Recover {
                        self.hold = Hold::None;
                    }
                    self.answer(s, req, false, why);
                }
                ("error", None) => {
                    let why = m["message"].as_str().unwrap_or("").to_string();
                    match m["code"].as_str().unwrap_or("") {
                        "busy" | "not_in_control" => {
                            self.hold = Hold::None;
                            self.refuse(Refusal::Busy, Some(why));
                        }
                        "stopped" => {
                            self.stopped = true;
                            self.refuse(Refusal::Stopped, None);
                        }
                        "limit" => self.refuse(Refusal::Limit, Some(why)),
                        _ => {}
                    }
                }
                ("event", _) => match m["kind"].as_str().unwrap_or("") {
                    "stopped" => {
                        self.stopped = true;
                        let why = m["message"].as_str().unwrap_or("stopped").to_string();
                        self.goal_stopped(&why);
                        for req in std::mem::take(&mut self.stops) {
                            self.answer(Service::Stop, req, true, why.clone());
                        }
                    }
                    "control_lost" | "fault" => {
                        let why = m["message"].as_str().unwrap_or("").to_string();
                        if self.goal.is_some() {
                            self.end_goal(
                                GoalStatusEnum::Aborted,
                                FollowJointTrajectoryResult::INVALID_GOAL,
                                format!("the trajectory was cut short: {why}"),
                            );
                        }
                        if m["kind"] == "control_lost" {
                            self.hold = Hold::None;
                        }
                    }
                    _ => {}
                },
                _ => {}
            }
        }
        Ok(())
    }

    fn forward(&mut self) {
        if self.last_forward.elapsed() < FORWARD_GAP {
            return;
        }
        let Some((gid, c)) = self.pending.take() else {
            return;
        };
        match self.hold {
            Hold::None => {
                let _ = self.link.send(&json!({"op": "acquire"}));
                self.hold = Hold::Stream {
                    gid,
                    last: Instant::now(),
                };
            }
            Hold::Stream { .. } => {
                self.hold = Hold::Stream {
                    gid,
                    last: Instant::now(),
                }
            }
            Hold::Service { gid: None } => self.hold = Hold::Service { gid: Some(gid) },
            Hold::Service { .. } => {}
            // Refused by `admit` while a goal plays.
            Hold::Goal => return,
        }
        if let (Some(p), Command::Pose { .. }) = (&self.probe, c) {
            p.arrived();
        }
        let msg = match c {
            Command::Pose { t, rel } => json!({
                "op": "pose",
                "pose": remote::protocol::pose_json(&rel),
                "t": t,
            }),
            Command::Twist(v) => json!({"op": "twist", "vel": remote::protocol::pose_json(&v)}),
        };
        let _ = self.link.send(&msg);
        self.last_forward = Instant::now();
        self.last_ping = self.last_forward;
        self.count(|s| s.forwarded += 1);
    }

    /// A quiet stream gives control up; a held `~/acquire` keeps it alive.
    fn keep_control(&mut self) {
        match self.hold {
            Hold::Stream { last, .. } if last.elapsed() >= QUIET_RELEASE => {
                let _ = self.link.send(&json!({"op": "release"}));
                self.hold = Hold::None;
            }
            Hold::Service { .. } | Hold::Goal
                if self.last_ping.elapsed() >= Duration::from_millis(300) =>
            {
                let _ = self.link.send(&json!({"op": "ping"}));
                self.last_ping = Instant::now();
            }
            _ => {}
        }
    }

    /// Another participant writing this node's `~/status` is another node
    /// of the same name.
    fn check_graph(&mut self) {
        let own = self.publishers.status.guid().prefix;
        let dp = self.context.domain_participant();
        let other = dp
            .discovered_writers()
            .into_iter()
            .find(|w| {
                w.publication_topic_data.topic_name == self.status_topic
                    && w.publication_topic_data.key.prefix != own
            })
            .map(|w| format!("{:?}", w.publication_topic_data.key.prefix));
        if other.is_some() && self.duplicate.is_none() {
            let _ = self.link.send(&json!({
                "op": "marker",
                "text": format!("{}: another node of this name is in the domain: its commands are refused", self.fqn),
            }));
        }
        self.duplicate = other;
    }

    /// Goals, cancel requests and result requests of the trajectory action.
    fn take_goals(&mut self) {
        while let Ok(Some((req, sg))) = self.action.receive_goal() {
            let accepted = ros2_client::builtin_interfaces::Time::now();
            // Every goal is accepted by the action protocol and judged
            // next: a refused one ends aborted at once with the sentence
            // as its result (a rejection carries no message).
            let _ = self.action.send_goal_response(
                req,
                SendGoalResponse {
                    accepted: true,
                    stamp: accepted,
                },
            );
            self.start_goal(sg.goal_id, accepted, &sg.goal);
        }
        while let Ok(Some((req, _))) = self.action.receive_cancel_request() {
            // One goal at a time: a cancel request is for the goal playing.
            let response = match self.goal.as_mut() {
                Some(g) => {
                    if !g.cancel {
                        g.cancel = true;
                        g.status = GoalStatusEnum::Canceling;
                        let _ = self.link.send(&json!({"op": "stop"}));
                    }
                    CancelGoalResponse {
                        return_code: CancelGoalResponseEnum::None,
                        goals_canceling: vec![GoalInfo {
                            goal_id: g.id,
                            stamp: g.accepted,
                        }],
                    }
                }
                None => CancelGoalResponse {
                    return_code: if self.ended.is_empty() {
                        CancelGoalResponseEnum::UnknownGoal
                    } else {
                        CancelGoalResponseEnum::GoalTerminated
                    },
                    goals_canceling: vec![],
                },
            };
            let _ = self.action.send_cancel_response(req, response);
            self.publish_goal_statuses();
        }
        while let Ok(Some((req, r))) = self.action.receive_result_request() {
            if let Some(g) = self.goal.as_mut().filter(|g| g.id == r.goal_id) {
                g.waiting.push(req);
                continue;
            }
            let (status, result) = match self.ended.iter().find(|e| e.0 == r.goal_id) {
                Some((_, _, status, result)) => (*status, result.clone()),
                None => (
                    GoalStatusEnum::Unknown,
                    FollowJointTrajectoryResult {
                        error_code: FollowJointTrajectoryResult::INVALID_GOAL,
                        error_string: "no such goal: send the goal first".into(),
                    },
                ),
            };
            let _ = self
                .action
                .send_result(req, GetResultResponse { status, result });
        }
    }

    /// Check a goal and forward it as the protocol's `trajectory` (the
    /// server dry-runs it whole before anything moves).
    fn start_goal(
        &mut self,
        id: GoalId,
        accepted: ros2_client::builtin_interfaces::Time,
        goal: &FollowJointTrajectoryGoal,
    ) {
        let mut g = Goal {
            id,
            accepted,
            req: 0,
            status: GoalStatusEnum::Accepted,
            started: None,
            cancel: false,
            acquired: false,
            waiting: Vec::new(),
        };
        if self.goal.is_some() {
            // The new goal ends at once; the one playing goes on.
            let text = "another trajectory goal is playing: cancel it first (a cancel stops the platform), or wait for its result".to_string();
            self.refuse(Refusal::Goal, Some(text.clone()));
            self.count(|s| s.goals_aborted += 1);
            self.keep_ended(
                &g,
                GoalStatusEnum::Aborted,
                FollowJointTrajectoryResult {
                    error_code: FollowJointTrajectoryResult::INVALID_GOAL,
                    error_string: text,
                },
            );
            self.publish_goal_statuses();
            return;
        }
        let from = self.status.read().target;
        let checked = convert::trajectory_rows(&self.model, goal, &from, wall()).and_then(|rows| {
            let busy = |reason: Refusal| convert::GoalRefusal {
                reason,
                message: reason.to_string(),
            };
            if self.duplicate.is_some() {
                return Err(busy(Refusal::Duplicate));
            }
            if self.stopped {
                return Err(busy(Refusal::Stopped));
            }
            match (&self.hold, &self.controller) {
                (Hold::Stream { .. }, _) => Err(busy(Refusal::SecondCommander)),
                (Hold::None, Some(c)) if !c.starts_with("ros2:") => Err(busy(Refusal::Busy)),
                _ => Ok(rows),
            }
        });
        let rows = match checked {
            Ok(rows) => rows,
            Err(r) => {
                let code = r.error_code();
                self.goal = Some(g);
                self.refuse(r.reason, Some(r.message.clone()));
                self.end_goal(GoalStatusEnum::Aborted, code, r.message);
                return;
            }
        };
        if self.hold == Hold::None {
            let _ = self.link.send(&json!({"op": "acquire"}));
            self.hold = Hold::Goal;
            g.acquired = true;
        }
        g.req = self.next_id;
        self.next_id += 1;
        let _ = self
            .link
            .send(&json!({"op": "trajectory", "id": g.req, "rows": rows}));
        self.last_ping = Instant::now();
        self.goal = Some(g);
        self.publish_goal_statuses();
    }

    /// The server's answer to the goal's `trajectory`, if `m` is one.
    fn goal_reply(&mut self, op: &str, m: &serde_json::Value) -> bool {
        let Some(g) = self.goal.as_mut() else {
            return false;
        };
        if g.req == 0 || m["id"].as_u64() != Some(g.req) {
            return false;
        }
        match op {
            "accepted" => {
                if g.status == GoalStatusEnum::Accepted {
                    g.status = GoalStatusEnum::Executing;
                }
                g.started = Some(Instant::now());
                self.publish_goal_statuses();
            }
            "done" => {
                let played = g.started.map(|t| t.elapsed().as_secs_f64()).unwrap_or(0.0);
                self.end_goal(
                    GoalStatusEnum::Succeeded,
                    FollowJointTrajectoryResult::SUCCESSFUL,
                    format!("played in {played:.3} s"),
                );
            }
            "error" => {
                let why = m["message"].as_str().unwrap_or("").to_string();
                let reason = match m["code"].as_str().unwrap_or("") {
                    "limit" => Refusal::Limit,
                    "stopped" => Refusal::Stopped,
                    "busy" | "not_in_control" => Refusal::Busy,
                    _ => Refusal::Goal,
                };
                self.refuse(reason, Some(why.clone()));
                self.end_goal(
                    GoalStatusEnum::Aborted,
                    FollowJointTrajectoryResult::INVALID_GOAL,
                    why,
                );
            }
            _ => return false,
        }
        true
    }

    /// The platform stopped: the goal ends, canceled when a cancel asked
    /// for the stop.
    fn goal_stopped(&mut self, why: &str) {
        let Some(g) = self.goal.as_ref() else {
            return;
        };
        if g.cancel {
            self.end_goal(
                GoalStatusEnum::Canceled,
                FollowJointTrajectoryResult::SUCCESSFUL,
                format!("canceled: {why}"),
            );
        } else {
            self.end_goal(
                GoalStatusEnum::Aborted,
                FollowJointTrajectoryResult::INVALID_GOAL,
                format!("the trajectory was cut short: {why}"),
            );
        }
    }

    /// End the goal: its result to every waiting `get_result`, control
    /// given back when the goal took it.
    fn end_goal(&mut self, status: GoalStatusEnum, error_code: i32, error_string: String) {
        let Some(g) = self.goal.take() else {
            return;
        };
        let result = FollowJointTrajectoryResult {
            error_code,
            error_string,
        };
        for req in &g.waiting {
            let _ = self.action.send_result(
                *req,
                GetResultResponse {
                    status,
                    result: result.clone(),
                },
            );
        }
        match status {
            GoalStatusEnum::Succeeded => self.count(|s| s.goals_succeeded += 1),
            GoalStatusEnum::Canceled => self.count(|s| s.goals_canceled += 1),
            _ => self.count(|s| s.goals_aborted += 1),
        }
        if g.acquired && self.hold == Hold::Goal {
            let _ = self.link.send(&json!({"op": "release"}));
            self.hold = Hold::None;
        }
        self.keep_ended(&g, status, result);
        self.publish_goal_statuses();
    }

    fn keep_ended(
        &mut self,
        g: &Goal,
        status: GoalStatusEnum,
        result: FollowJointTrajectoryResult,
    ) {
        if self.ended.len() >= KEPT_RESULTS {
            self.ended.remove(0);
        }
        self.ended.push((g.id, g.accepted, status, result));
    }

    fn publish_goal_statuses(&self) {
        let mut status_list: Vec<GoalStatus> = self
            .ended
            .iter()
            .map(|(id, stamp, status, _)| GoalStatus {
                goal_info: GoalInfo {
                    goal_id: *id,
                    stamp: *stamp,
                },
                status: *status,
            })
            .collect();
        if let Some(g) = &self.goal {
            status_list.push(GoalStatus {
                goal_info: GoalInfo {
                    goal_id: g.id,
                    stamp: g.accepted,
                },
                status: g.status,
            });
        }
        let _ = self
            .action
            .send_goal_statuses(GoalStatusArray { status_list });
    }

    /// The playing goal's feedback: the platform's target (desired) and
    /// measured (actual) pose in `base`, and their difference.
    fn publish_feedback(&self) {
        let Some(g) = self.goal.as_ref() else {
            return;
        };
        let Some(started) = g.started else {
            return;
        };
        let s = self.status.read();
        let desired = convert::absolute(&self.model, &s.target);
        let actual = convert::absolute(&self.model, &s.estimate);
        let t = RosDuration::from_secs(started.elapsed().as_secs_f64());
        let point = |p: &crate::msg::Pose| MultiDofJointTrajectoryPoint {
            transforms: vec![convert::transform(p)],
            time_from_start: t,
            ..Default::default()
        };
        let error = convert::pose_error(&desired, &actual);
        let _ = self.action.send_feedback(
            g.id,
            FollowJointTrajectoryFeedback {
                header: self.header(Time::from_secs(wall()), BASE_FRAME),
                multi_dof_joint_names: vec![convert::PLATFORM_JOINT.into()],
                multi_dof_desired: point(&desired),
                multi_dof_actual: point(&actual),
                multi_dof_error: point(&error),
                ..Default::default()
            },
        );
    }

    fn header(&self, stamp: Time, frame: &str) -> Header {
        Header {
            stamp,
            frame_id: frame.into(),
        }
    }

    fn publish_state(&mut self) {
        let s = self.status.read();
        let stamp = Time::from_secs(wall());
        let velocity = match self.prev_q {
            Some((q0, t0)) if s.t > t0 => (0..NJ).map(|i| (s.q[i] - q0[i]) / (s.t - t0)).collect(),
            _ => vec![0.0; NJ],
        };
        self.prev_q = Some((s.q, s.t));
        let js = JointState {
            header: self.header(stamp, ""),
            name: self.joint_names.clone(),
            position: s.q.to_vec(),
            velocity,
            effort: s.current.to_vec(),
        };
        let measured = convert::absolute(&self.model, &s.estimate);
        let target = convert::absolute(&self.model, &s.target);
        let p = &self.publishers;
        let _ = p.joints.publish(js);
        let _ = p.tf.publish(TfMessage {
            transforms: vec![TransformStamped {
                header: self.header(stamp, BASE_FRAME),
                child_frame_id: PLATFORM_FRAME.into(),
                transform: convert::transform(&measured),
            }],
        });
        let _ = p.pose.publish(PoseStamped {
            header: self.header(stamp, BASE_FRAME),
            pose: measured,
        });
        let _ = p.target.publish(PoseStamped {
            header: self.header(stamp, BASE_FRAME),
            pose: target,
        });
        self.count(|s| s.states += 1);
    }

    fn publish_status(&mut self) {
        let sum = self.summary();
        let kv = |k: &str, v: String| KeyValue {
            key: k.into(),
            value: v,
        };
        let holder = match self.hold {
            Hold::Stream { .. } | Hold::Service { .. } | Hold::Goal => format!("ros2:{}", self.fqn),
            Hold::None => self.controller.clone().unwrap_or_default(),
        };
        // The engine's time beside this machine's clock: a reader maps
        // the log's ticks onto its own clock with them.
        let engine_t = self.status.read().t;
        let now = wall();
        let mut values = vec![
            kv("t", format!("{engine_t:.6}")),
            kv("wall", format!("{now:.6}")),
            kv("phase", self.phase.clone()),
            kv("controller", holder.clone()),
            kv("stale", sum.stale.to_string()),
            kv("stopped", self.stopped.to_string()),
            kv("forwarded", sum.forwarded.to_string()),
            kv("superseded", sum.superseded.to_string()),
            kv("refused", sum.refused_total().to_string()),
            kv(
                "goal",
                match self.goal.as_ref().map(|g| g.status) {
                    Some(GoalStatusEnum::Accepted) => "accepted",
                    Some(GoalStatusEnum::Executing) => "executing",
                    Some(GoalStatusEnum::Canceling) => "canceling",
                    _ => "",
                }
                .into(),
            ),
            kv("goals_succeeded", sum.goals_succeeded.to_string()),
            kv("goals_aborted", sum.goals_aborted.to_string()),
            kv("goals_canceled", sum.goals_canceled.to_string()),
        ];
        for (k, n) in Refusal::KEYS.iter().zip(sum.refused) {
            values.push(kv(&format!("refused_{k}"), n.to_string()));
        }
        let (level, message) = if let Some(d) = &self.duplicate {
            (
                DiagnosticStatus::ERROR,
                format!("another node {} is in the domain (participant {d}): commands are refused until it leaves", self.fqn),
            )
        } else if self.stopped {
            (
                DiagnosticStatus::WARN,
                "stopped: call ~/recover to move again".to_string(),
            )
        } else if let Some((_, text)) = &self.last_refusal {
            (DiagnosticStatus::WARN, format!("last refusal: {text}"))
        } else {
            (
                DiagnosticStatus::OK,
                match holder.as_str() {
                    "" => "nobody holds control".to_string(),
                    h => format!("{h} holds control"),
                },
            )
        };
        if let Some((_, text)) = &self.last_refusal {
            values.push(kv("last_refusal", text.clone()));
        }
        let st = DiagnosticStatus {
            level,
            name: self.fqn.clone(),
            message,
            hardware_id: self.model.name.clone(),
            values,
        };
        let stamp = Time::from_secs(now);
        let p = &self.publishers;
        let _ = p.status.publish(st.clone());
        let _ = p.diagnostics.publish(DiagnosticArray {
            header: self.header(stamp, ""),
            status: vec![st],
        });
    }

    fn summary(&self) -> Ros2Summary {
        self.summary.lock().map(|s| s.clone()).unwrap_or_default()
    }
}
