//! End-to-end tests of `mpscript serve --ros2` on the kinematic backend:
//! the node's topics read back, and its commands sent, by a node of the
//! same ROS 2 library in this process (RustDDS on loopback, a domain of
//! its own per test); the control token shared with a WebSocket client.

#![cfg(feature = "ros2")]

use ros2::msg::{
    DiagnosticStatus, Duration as RosDuration, FollowJointTrajectoryFeedback,
    FollowJointTrajectoryGoal, FollowJointTrajectoryResult, Header, JointState,
    MultiDofJointTrajectory, MultiDofJointTrajectoryPoint, PoseStamped, Time, Transform,
};
use ros2_client::action::{ActionClient, ActionClientQosPolicies, GoalId, GoalStatusEnum};
use ros2_client::qos::{History, WhenFull};
use ros2_client::{
    ActionTypeName, Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions,
    Publisher, QosProfile, ServiceMapping, Subscription,
};
use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use tungstenite::Message;

/// One 1 kHz loop at a time (their timings on two cores).
static TURNS: std::sync::Mutex<()> = std::sync::Mutex::new(());

struct Serve {
    _turn: std::sync::MutexGuard<'static, ()>,
    child: Child,
    addr: String,
    domain: u16,
    _lines: Receiver<String>,
}

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A domain no other test uses at the same time (0–232 are valid).
fn domain(k: u16) -> u16 {
    100 + (std::process::id() as u16 % 20) * 6 + k
}

fn serve(dir: &Path, domain: u16) -> Serve {
    let turn = TURNS.lock().unwrap_or_else(|e| e.into_inner());
    let mut child = Command::new(env!("CARGO_BIN_EXE_mpscript"))
        .args([
            "serve",
            "--backend",
            "kinematic",
            "--listen",
            "127.0.0.1:0",
            "--ros2",
        ])
        .arg("--log")
        .arg(dir.join("serve.csv"))
        .env("ROS_DOMAIN_ID", domain.to_string())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("mpscript runs");
    let (tx, lines) = channel();
    let stderr = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        for l in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(l);
        }
    });
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let Ok(l) = lines.recv_timeout(deadline.saturating_duration_since(Instant::now())) else {
            let _ = child.kill();
            let _ = child.wait();
            panic!("serve --ros2 did not say where it listens within 60 s");
        };
        if let Some(rest) = l.split("ws://").nth(1) {
            assert!(l.contains("ROS 2 node /mpscript on domain"), "{l}");
            return Serve {
                _turn: turn,
                child,
                addr: rest.split('/').next().unwrap().to_string(),
                domain,
                _lines: lines,
            };
        }
    }
}

/// A node of the test in the same domain.
struct Peer {
    context: Context,
    node: Node,
}

fn peer(domain: u16, name: &str) -> Peer {
    let context = Context::with_options(ContextOptions::new().domain_id(domain)).unwrap();
    let node = context
        .new_node(
            NodeName::new("/", name).unwrap(),
            NodeOptions::new().enable_rosout(false),
        )
        .unwrap();
    Peer { context, node }
}

fn best_effort() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_best_effort()
        .history(History::KeepLast { depth: 100 })
}

fn reliable() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .history(History::KeepLast { depth: 20 })
}

impl Peer {
    fn sub<T: 'static>(
        &mut self,
        ns: &str,
        base: &str,
        pkg: &str,
        ty: &str,
        qos: QosProfile,
    ) -> Subscription<T> {
        let t = self
            .node
            .create_topic(
                &Name::new(ns, base).unwrap(),
                MessageTypeName::new(pkg, ty),
                &qos,
            )
            .unwrap();
        self.node.create_subscription(&t, None).unwrap()
    }

    fn publisher<T: serde::Serialize>(
        &mut self,
        ns: &str,
        base: &str,
        pkg: &str,
        ty: &str,
        qos: QosProfile,
    ) -> Publisher<T> {
        let t = self
            .node
            .create_topic(
                &Name::new(ns, base).unwrap(),
                MessageTypeName::new(pkg, ty),
                &qos,
            )
            .unwrap();
        self.node.create_publisher(&t, None).unwrap()
    }
}

/// Take everything that arrived; the newest, if any.
fn newest<T: serde::de::DeserializeOwned + 'static>(s: &Subscription<T>) -> Option<T> {
    let mut last = None;
    while let Ok(Some((m, _))) = s.take() {
        last = Some(m);
    }
    last
}

fn wait_for<T>(what: &str, timeout: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let end = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < end, "within {timeout:?}: {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn value(st: &DiagnosticStatus, key: &str) -> String {
    st.value(key).unwrap_or("").to_string()
}

fn now_stamp() -> Time {
    Time::from_secs(
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap()
            .as_secs_f64(),
    )
}

fn ws_welcome(addr: &str) -> Value {
    let (mut ws, _) = tungstenite::connect(format!("ws://{addr}/control")).unwrap();
    ws.send(Message::text(
        json!({"op":"hello","client":"lab-pc","version":1}).to_string(),
    ))
    .unwrap();
    loop {
        if let Message::Text(t) = ws.read().unwrap() {
            let v: Value = serde_json::from_str(t.as_str()).unwrap();
            if v["op"] == "welcome" {
                return v;
            }
        }
    }
}

#[test]
fn the_node_publishes_state_and_a_pose_stream_takes_the_one_control_token() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), domain(0));
    let mut p = peer(s.domain, "lab_peer");
    let joints: Subscription<JointState> = p.sub(
        "/",
        "joint_states",
        "sensor_msgs",
        "JointState",
        best_effort(),
    );
    let pose: Subscription<PoseStamped> = p.sub(
        "/mpscript",
        "pose",
        "geometry_msgs",
        "PoseStamped",
        best_effort(),
    );
    let status: Subscription<DiagnosticStatus> = p.sub(
        "/mpscript",
        "status",
        "diagnostic_msgs",
        "DiagnosticStatus",
        reliable(),
    );
    let cmd: Publisher<PoseStamped> = p.publisher(
        "/mpscript",
        "pose_cmd",
        "geometry_msgs",
        "PoseStamped",
        reliable(),
    );

    let js = wait_for("a joint state", Duration::from_secs(20), || newest(&joints));
    assert_eq!(js.name.len(), 12);
    assert_eq!(js.name[0], "FL_HAA");
    assert_eq!(
        (js.position.len(), js.velocity.len(), js.effort.len()),
        (12, 12, 12)
    );
    // At home, standing: the knees are bent (the description's home angles).
    assert!(js.position.iter().any(|q| q.abs() > 0.1), "{js:?}");
    let home = wait_for("a measured pose", Duration::from_secs(5), || newest(&pose));
    assert_eq!(home.header.frame_id, "base");
    let st = wait_for("a status", Duration::from_secs(5), || newest(&status));
    assert_eq!(value(&st, "controller"), "", "{st:?}");
    assert_eq!(ws_welcome(&s.addr)["controller"], Value::Null);

    // Stream 5 mm up for a second: the node takes control.
    let mut up = home.clone();
    up.pose.position.z += 0.005;
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(1200) {
        up.header.stamp = now_stamp();
        cmd.publish(up.clone()).unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    // The WebSocket welcome names the holder as ~/status does.
    let w = ws_welcome(&s.addr);
    assert_eq!(w["controller"], "ros2:/mpscript", "{w}");
    let st = wait_for("a status naming the holder", Duration::from_secs(2), || {
        newest(&status).filter(|st| value(st, "controller") == "ros2:/mpscript")
    });
    assert!(
        value(&st, "forwarded").parse::<u64>().unwrap() > 10,
        "{st:?}"
    );
    let moved = wait_for("the platform to rise", Duration::from_secs(3), || {
        newest(&pose).filter(|m| m.pose.position.z - home.pose.position.z > 0.004)
    });
    assert!(moved.pose.position.z - home.pose.position.z < 0.0055);

    // Quiet: after a second the stream gives control up.
    let st = wait_for("control given up", Duration::from_secs(4), || {
        newest(&status).filter(|st| value(st, "controller").is_empty())
    });
    assert!(value(&st, "stale").parse::<u64>().unwrap() >= 1, "{st:?}");
    assert_eq!(ws_welcome(&s.addr)["controller"], Value::Null);
}

#[test]
fn a_websocket_controller_makes_ros2_commands_refused_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), domain(1));
    let mut p = peer(s.domain, "lab_peer");
    let pose: Subscription<PoseStamped> = p.sub(
        "/mpscript",
        "pose",
        "geometry_msgs",
        "PoseStamped",
        best_effort(),
    );
    let status: Subscription<DiagnosticStatus> = p.sub(
        "/mpscript",
        "status",
        "diagnostic_msgs",
        "DiagnosticStatus",
        reliable(),
    );
    let cmd: Publisher<PoseStamped> = p.publisher(
        "/mpscript",
        "pose_cmd",
        "geometry_msgs",
        "PoseStamped",
        reliable(),
    );
    let home = wait_for("a measured pose", Duration::from_secs(20), || newest(&pose));

    let (mut ws, _) = tungstenite::connect(format!("ws://{}/control", s.addr)).unwrap();
    for m in [
        json!({"op":"hello","client":"lab-pc","version":1}),
        json!({"op":"acquire","id":1}),
    ] {
        ws.send(Message::text(m.to_string())).unwrap();
    }
    wait_for("lab-pc named in ~/status", Duration::from_secs(5), || {
        newest(&status).filter(|st| value(st, "controller") == "lab-pc")
    });
    let mut up = home.clone();
    up.pose.position.z += 0.005;
    for _ in 0..50 {
        up.header = Header {
            stamp: now_stamp(),
            frame_id: "base".into(),
        };
        cmd.publish(up.clone()).unwrap();
        // The WebSocket client is not silent.
        ws.send(Message::text(json!({"op":"ping"}).to_string()))
            .unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    let st = wait_for("busy refusals counted", Duration::from_secs(3), || {
        newest(&status).filter(|st| value(st, "refused_busy") != "0")
    });
    assert_eq!(value(&st, "forwarded"), "0", "{st:?}");
    assert!(st.message.contains("another client"), "{st:?}");
    let now = newest(&pose).unwrap_or(home.clone());
    assert!((now.pose.position.z - home.pose.position.z).abs() < 0.0002);
}

#[test]
fn another_node_of_the_same_name_is_said_in_status_and_stops_the_commands() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), domain(2));
    let mut p = peer(s.domain, "lab_peer");
    let status: Subscription<DiagnosticStatus> = p.sub(
        "/mpscript",
        "status",
        "diagnostic_msgs",
        "DiagnosticStatus",
        reliable(),
    );
    wait_for("a status", Duration::from_secs(20), || newest(&status));
    // A second /mpscript: it writes the same ~/status.
    let mut twin = peer(s.domain, "mpscript");
    let twin_status: Publisher<DiagnosticStatus> = twin.publisher(
        "/mpscript",
        "status",
        "diagnostic_msgs",
        "DiagnosticStatus",
        reliable(),
    );
    // Margin: the node hears of the twin when discovery pairs the two
    // participants (1–3 s on a quiet machine); the other tests' participants
    // announce themselves meanwhile, so a loaded machine may take several
    // times that.
    let st = wait_for("the duplicate named", Duration::from_secs(40), || {
        let _ = twin_status.publish(DiagnosticStatus::default());
        newest(&status).filter(|st| st.level == DiagnosticStatus::ERROR)
    });
    assert!(st.message.contains("another node /mpscript"), "{st:?}");
}

type Trajectories = ActionClient<
    FollowJointTrajectoryGoal,
    FollowJointTrajectoryResult,
    FollowJointTrajectoryFeedback,
>;

const ACTION: &str = "rq/mpscript/follow_joint_trajectory/_action/";

impl Peer {
    /// A client of `~/follow_joint_trajectory`, once the node's goal and
    /// result services are discovered (a request sent before that is lost).
    fn trajectories(&mut self) -> Trajectories {
        let client = self
            .node
            .create_action_client(
                ServiceMapping::Enhanced,
                &Name::new("/mpscript", "follow_joint_trajectory").unwrap(),
                &ActionTypeName::new("control_msgs", "FollowJointTrajectory"),
                ActionClientQosPolicies {
                    goal_service: reliable(),
                    result_service: reliable(),
                    cancel_service: reliable(),
                    feedback_subscription: reliable(),
                    status_subscription: reliable(),
                },
            )
            .unwrap();
        let dp = self.context.domain_participant();
        wait_for(
            "the action's services discovered",
            Duration::from_secs(20),
            || {
                let readers: Vec<String> = dp
                    .discovered_readers()
                    .into_iter()
                    .map(|r| r.subscription_topic_data.topic_name().to_string())
                    .collect();
                [
                    "send_goalRequest",
                    "get_resultRequest",
                    "cancel_goalRequest",
                ]
                .iter()
                .all(|t| readers.iter().any(|r| *r == format!("{ACTION}{t}")))
                .then_some(())
            },
        );
        // Discovery is symmetric but not simultaneous: the node's readers
        // learn of this client's writers within a few hundred ms.
        std::thread::sleep(Duration::from_millis(1500));
        client
    }
}

/// A goal of the platform's pose in `base`: `(time from start s, z above
/// home m)` per point, x, y and the orientation at home.
fn goal_of(home: &PoseStamped, points: &[(f64, f64)]) -> FollowJointTrajectoryGoal {
    FollowJointTrajectoryGoal {
        multi_dof_trajectory: MultiDofJointTrajectory {
            header: Header {
                stamp: Time::default(),
                frame_id: "base".into(),
            },
            joint_names: vec!["platform".into()],
            points: points
                .iter()
                .map(|&(t, dz)| {
                    let mut translation = home.pose.position;
                    translation.z += dz;
                    MultiDofJointTrajectoryPoint {
                        transforms: vec![Transform {
                            translation,
                            rotation: home.pose.orientation,
                        }],
                        time_from_start: RosDuration::from_secs(t),
                        ..Default::default()
                    }
                })
                .collect(),
        },
        ..Default::default()
    }
}

/// Send `goal`; its id once the node answered that it has it.
fn send_goal(client: &Trajectories, goal: FollowJointTrajectoryGoal) -> GoalId {
    let (req, id) = client.send_goal(goal).unwrap();
    let r = wait_for("the goal's response", Duration::from_secs(10), || {
        client.receive_goal_response(req).ok().flatten()
    });
    assert!(r.accepted);
    id
}

/// Ask for the goal's result and wait for it.
fn result_of(
    client: &Trajectories,
    id: GoalId,
    timeout: Duration,
    mut meanwhile: impl FnMut(),
) -> (GoalStatusEnum, FollowJointTrajectoryResult) {
    let req = client.request_result(id).unwrap();
    wait_for("the goal's result", timeout, || {
        meanwhile();
        client.receive_result(req).ok().flatten()
    })
}

#[test]
fn a_trajectory_goal_plays_with_feedback_and_a_canceled_one_stops_the_platform() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), domain(3));
    let mut p = peer(s.domain, "lab_peer");
    let pose: Subscription<PoseStamped> = p.sub(
        "/mpscript",
        "pose",
        "geometry_msgs",
        "PoseStamped",
        best_effort(),
    );
    let status: Subscription<DiagnosticStatus> = p.sub(
        "/mpscript",
        "status",
        "diagnostic_msgs",
        "DiagnosticStatus",
        reliable(),
    );
    let home = wait_for("a measured pose", Duration::from_secs(20), || newest(&pose));
    let client = p.trajectories();

    // 5 mm up in a second, held half a second.
    let id = send_goal(&client, goal_of(&home, &[(1.0, 0.005), (1.5, 0.005)]));
    let mut feedback: Vec<FollowJointTrajectoryFeedback> = vec![];
    let mut top = home.pose.position.z;
    let (st, result) = result_of(&client, id, Duration::from_secs(20), || {
        while let Ok(Some(f)) = client.receive_feedback(id) {
            feedback.push(f);
        }
        while let Ok(Some((m, _))) = pose.take() {
            top = top.max(m.pose.position.z);
        }
    });
    assert_eq!(st, GoalStatusEnum::Succeeded, "{result:?}");
    assert_eq!(result.error_code, FollowJointTrajectoryResult::SUCCESSFUL);
    assert!(
        top - home.pose.position.z > 0.0045,
        "the platform rose {:.2} mm of 5",
        (top - home.pose.position.z) * 1e3
    );
    assert!(top - home.pose.position.z < 0.0055);
    assert!(!feedback.is_empty(), "feedback while it played");
    let f = feedback.last().unwrap();
    assert_eq!(f.multi_dof_joint_names, vec!["platform".to_string()]);
    assert_eq!(f.header.frame_id, "base");
    assert!(f.multi_dof_desired.time_from_start.secs() > 0.5, "{f:?}");
    let desired_z = f.multi_dof_desired.transforms[0].translation.z;
    assert!(desired_z - home.pose.position.z > 0.003, "{f:?}");
    // The goal gave control back at its end.
    wait_for(
        "the goal counted, control given back",
        Duration::from_secs(3),
        || {
            newest(&status).filter(|st| {
                value(st, "goals_succeeded") == "1" && value(st, "controller").is_empty()
            })
        },
    );

    // A long one (back down over 10 s), canceled: the platform stops.
    let id = send_goal(&client, goal_of(&home, &[(10.0, 0.0)]));
    std::thread::sleep(Duration::from_millis(1500));
    client.cancel_goal(id).unwrap();
    let (st, result) = result_of(&client, id, Duration::from_secs(10), || {});
    assert_eq!(st, GoalStatusEnum::Canceled, "{result:?}");
    let st = wait_for("stopped in ~/status", Duration::from_secs(3), || {
        newest(&status).filter(|st| value(st, "stopped") == "true")
    });
    assert_eq!(value(&st, "goals_canceled"), "1", "{st:?}");
    // Stopped part of the way down, and held there.
    let z0 = newest(&pose).unwrap().pose.position.z;
    std::thread::sleep(Duration::from_millis(500));
    let z1 = newest(&pose).unwrap().pose.position.z;
    assert!((z1 - z0).abs() < 0.0002, "held after the stop: {z0} → {z1}");
    assert!(
        z1 - home.pose.position.z > 0.001,
        "not played to its end: {z1}"
    );
}

#[test]
fn a_trajectory_goal_out_of_reach_is_refused_whole_and_nothing_moves() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), domain(4));
    let mut p = peer(s.domain, "lab_peer");
    let pose: Subscription<PoseStamped> = p.sub(
        "/mpscript",
        "pose",
        "geometry_msgs",
        "PoseStamped",
        best_effort(),
    );
    let status: Subscription<DiagnosticStatus> = p.sub(
        "/mpscript",
        "status",
        "diagnostic_msgs",
        "DiagnosticStatus",
        reliable(),
    );
    let home = wait_for("a measured pose", Duration::from_secs(20), || newest(&pose));
    let client = p.trajectories();

    // Up 5 mm, then 300 mm: the second point is out of reach, so none of
    // it plays.
    let id = send_goal(
        &client,
        goal_of(&home, &[(1.0, 0.005), (2.0, 0.005), (3.0, 0.3)]),
    );
    let mut highest = home.pose.position.z;
    let (st, result) = result_of(&client, id, Duration::from_secs(20), || {
        while let Ok(Some((m, _))) = pose.take() {
            highest = highest.max(m.pose.position.z);
        }
    });
    assert_eq!(st, GoalStatusEnum::Aborted, "{result:?}");
    assert_eq!(result.error_code, FollowJointTrajectoryResult::INVALID_GOAL);
    // The engine's sentence: when, what, and that nothing moved.
    assert!(
        result.error_string.contains("nothing moved") && result.error_string.contains("t = "),
        "{result:?}"
    );
    std::thread::sleep(Duration::from_millis(1000));
    while let Ok(Some((m, _))) = pose.take() {
        highest = highest.max(m.pose.position.z);
    }
    assert!(
        highest - home.pose.position.z < 0.0002,
        "nothing moved: {:.3} mm",
        (highest - home.pose.position.z) * 1e3
    );
    let st = wait_for("the refusal in ~/status", Duration::from_secs(3), || {
        newest(&status)
            .filter(|st| value(st, "refused_limit") == "1" && value(st, "controller").is_empty())
    });
    assert_eq!(value(&st, "goals_aborted"), "1", "{st:?}");
    assert!(
        value(&st, "last_refusal").contains("nothing moved"),
        "{st:?}"
    );
}

#[test]
fn a_second_commanding_publisher_is_refused_and_a_flood_is_counted() {
    let dir = tempfile::tempdir().unwrap();
    let s = serve(dir.path(), domain(5));
    let mut p = peer(s.domain, "lab_peer");
    let mut other = peer(s.domain, "other_peer");
    let pose: Subscription<PoseStamped> = p.sub(
        "/mpscript",
        "pose",
        "geometry_msgs",
        "PoseStamped",
        best_effort(),
    );
    let status: Subscription<DiagnosticStatus> = p.sub(
        "/mpscript",
        "status",
        "diagnostic_msgs",
        "DiagnosticStatus",
        reliable(),
    );
    let cmd: Publisher<PoseStamped> = p.publisher(
        "/mpscript",
        "pose_cmd",
        "geometry_msgs",
        "PoseStamped",
        reliable(),
    );
    let second: Publisher<PoseStamped> = other.publisher(
        "/mpscript",
        "pose_cmd",
        "geometry_msgs",
        "PoseStamped",
        reliable(),
    );
    let home = wait_for("a measured pose", Duration::from_secs(20), || newest(&pose));
    let at = |dz: f64| {
        let mut m = home.clone();
        m.pose.position.z += dz;
        m.header.stamp = now_stamp();
        m
    };
    // Discovery: the node's reader learns of both publishers.
    std::thread::sleep(Duration::from_millis(1500));

    // The first publisher's stream holds control; the second's poses
    // (10 mm up) are refused while it does.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(1000) {
        cmd.publish(at(0.003)).unwrap();
        if t0.elapsed() > Duration::from_millis(300) {
            second.publish(at(0.010)).unwrap();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let st = wait_for(
        "the second commander counted",
        Duration::from_secs(3),
        || newest(&status).filter(|st| value(st, "refused_second_commander") != "0"),
    );
    assert!(
        value(&st, "last_refusal").contains("one commanding node"),
        "{st:?}"
    );
    let top = wait_for("the first stream's pose", Duration::from_secs(3), || {
        newest(&pose).filter(|m| m.pose.position.z - home.pose.position.z > 0.0025)
    });
    assert!(
        top.pose.position.z - home.pose.position.z < 0.0035,
        "the second publisher moved nothing: {:?}",
        top.pose.position
    );

    // A flood: 3000 poses as fast as they go. The newest wins, the others
    // are counted as superseded; at most one a millisecond is forwarded.
    let before: u64 = value(&st, "forwarded").parse().unwrap();
    let t0 = Instant::now();
    for _ in 0..3000 {
        cmd.publish(at(0.004)).unwrap();
    }
    let flood = t0.elapsed();
    let st = wait_for("the flood counted", Duration::from_secs(3), || {
        newest(&status).filter(|st| value(st, "superseded") != "0")
    });
    let forwarded: u64 = value(&st, "forwarded").parse().unwrap();
    assert!(
        forwarded - before < 3000,
        "{} forwarded of 3000 in {flood:?}: {st:?}",
        forwarded - before
    );
    let held = wait_for("the flood's pose", Duration::from_secs(3), || {
        newest(&pose).filter(|m| (m.pose.position.z - home.pose.position.z - 0.004).abs() < 0.0003)
    });
    assert!(held.pose.position.z.is_finite());
}
