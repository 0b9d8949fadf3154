//! Shared helpers of the physics tests: poses to joint references through
//! the legs' own geometry, and a simulator at 1 kHz.

#![allow(dead_code)]

use engine::backend::{Backend, BackendState, JointCommand};
use engine::pose::Pose;
use engine::robot::{Joints, RobotModel, NJ};
use nalgebra::{Matrix3, SMatrix, Vector3};
use sim::{legs, SimBackend, SimConfig};

pub const PERIOD: f64 = 1e-3;

/// Joint angles for `pose`, on the home branch (from `guess`).
pub fn ik(model: &RobotModel, pose: &Pose, guess: &Joints) -> Joints {
    legs::solve_pose(model, pose, guess).expect("pose reachable")
}

/// `dq = Jq · [v; ω]` at `pose`: the platform twist (velocity of P's origin
/// and angular velocity, W) to joint velocities, from the leg Jacobians.
pub fn platform_jacobian(model: &RobotModel, pose: &Pose, q: &Joints) -> SMatrix<f64, 12, 6> {
    let mut jq = SMatrix::<f64, 12, 6>::zeros();
    for l in &model.legs {
        let i = 3 * l.name.index();
        let jl = legs::leg_jacobian(model, l.name, [q[i], q[i + 1], q[i + 2]]);
        let jinv = jl.try_inverse().expect("leg not singular");
        let r = pose.rotation() * l.ball_in_platform;
        // ball velocity = v + ω × r = [I, −[r]×] · [v; ω]
        let rx = Matrix3::new(0.0, -r.z, r.y, r.z, 0.0, -r.x, -r.y, r.x, 0.0);
        let mut m = SMatrix::<f64, 3, 6>::zeros();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::identity());
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-rx));
        jq.fixed_view_mut::<3, 6>(i, 0).copy_from(&(jinv * m));
    }
    jq
}

/// The embedded description with the paper's robot gains (`[gains.robot]`)
/// as its gains: the machine these tests measure.
pub fn paper_robot() -> RobotModel {
    let mut m = RobotModel::default_model();
    m.gains = m.gain_sets["robot"];
    m
}

/// A connected, armed simulator.
pub fn simulator(model: &RobotModel, config: SimConfig) -> SimBackend {
    let mut sim = SimBackend::new(model, config);
    sim.connect(PERIOD).unwrap();
    sim.arm().unwrap();
    sim
}

/// Hold `q` with the model's default gains.
pub fn hold(model: &RobotModel, q: Joints) -> JointCommand {
    let g = model.gains;
    JointCommand::track(q, [0.0; NJ], g.kp, g.kd, model.actuator.current_limit)
}

/// Joint references and velocity references of a pose trajectory at `t`.
pub fn references(
    model: &RobotModel,
    pose_at: &dyn Fn(f64) -> Pose,
    t: f64,
    guess: &Joints,
) -> (Joints, Joints) {
    let q = ik(model, &pose_at(t), guess);
    let e = 1e-5;
    let qp = ik(model, &pose_at(t + e), &q);
    let qm = ik(model, &pose_at(t - e), &q);
    let mut v = [0.0; NJ];
    for j in 0..NJ {
        v[j] = (qp[j] - qm[j]) / (2.0 * e);
    }
    (q, v)
}

/// Play a pose trajectory for `duration` s with the model's gains; call
/// `each` with the time, the target pose and the state after every tick.
pub fn play(
    sim: &mut SimBackend,
    pose_at: &dyn Fn(f64) -> Pose,
    duration: f64,
    mut each: impl FnMut(f64, &Pose, &BackendState),
) {
    let model = sim.model().clone();
    let g = model.gains;
    let mut guess = sim.start_joints();
    let mut s = BackendState::default();
    let n = (duration / PERIOD).round() as usize;
    for k in 0..n {
        let t = k as f64 * PERIOD;
        let (q, v) = references(&model, pose_at, t, &guess);
        guess = q;
        let cmd = JointCommand::track(q, v, g.kp, g.kd, model.actuator.current_limit);
        sim.write(&cmd).unwrap();
        sim.read(&mut s).unwrap();
        each(t + PERIOD, &pose_at(t + PERIOD), &s);
    }
}

/// Pose `offset` (m, rad) relative to home.
pub fn rel(model: &RobotModel, offset: [f64; 6]) -> Pose {
    Pose::from_relative(&model.home, offset)
}

/// Unit vector helper.
pub fn z() -> Vector3<f64> {
    Vector3::z()
}

/// Every tick of `motion`, sampled at 1 kHz into a stream, through a
/// controller of `model` in `mode` on `sim` (no tare dither: a motion that
/// holds home would get it, and it is no part of what these tests measure),
/// until the stream is played; the run must end cleanly.
pub fn controlled(
    model: &RobotModel,
    sim: &mut SimBackend,
    motion: &engine::motion::Motion,
    mode: engine::control::ControlMode,
) -> Vec<engine::log::TickRecord> {
    controlled_with(model, sim, motion, mode, 0, 0.0)
}

/// [`controlled`] with the command sent `lead_ticks` periods ahead and the
/// references wound up by a belt of `belt_stiffness` (0: none).
pub fn controlled_with(
    model: &RobotModel,
    sim: &mut SimBackend,
    motion: &engine::motion::Motion,
    mode: engine::control::ControlMode,
    lead_ticks: u32,
    belt_stiffness: f64,
) -> Vec<engine::log::TickRecord> {
    use engine::control::{ControlConfig, Controller};
    use engine::signals::Signals;
    use engine::stream::{pose_stream, Setpoint, SP_END};
    use ringbuf::traits::Producer;
    let n = (motion.duration() / PERIOD).round() as usize + 1;
    let (mut prod, mut cons) = pose_stream(n + 1);
    for k in 0..n {
        let t = k as f64 * PERIOD;
        let kin = motion.eval(t).unwrap();
        let sp = Setpoint {
            t,
            state: kin.state,
            flags: if k + 1 == n { SP_END } else { 0 },
            ..Setpoint::default()
        };
        assert!(prod.try_push(sp).is_ok());
    }
    let signals = Signals::default();
    signals
        .producer_done
        .store(true, std::sync::atomic::Ordering::Relaxed);
    let status = engine::status::StatusCell::default();
    let mut cfg = ControlConfig {
        mode,
        lead_ticks,
        belt_stiffness,
        ..ControlConfig::from_model(model)
    };
    cfg.tare.dither = [0.0; 6];
    let mut ctl = Controller::new(model, cfg);
    let mut out = Vec::with_capacity(n);
    while !ctl.done() && out.len() < n + 2000 {
        out.push(ctl.tick(sim, &mut cons, &signals, &status, 0.0));
    }
    assert_eq!(
        ctl.reason().map(|r| r.is_clean()),
        Some(true),
        "{:?}",
        ctl.reason()
    );
    out
}
