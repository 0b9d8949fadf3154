//! The robot description: one TOML file with every figure of the machine,
//! parsed in two phases — raw serde structs ([`RawRobot`]), then one
//! validation into a ready [`RobotModel`] with precomputed geometry.
//!
//! The default description is embedded in the binary
//! ([`RobotModel::default_model`]); `--robot FILE` loads another
//! ([`RobotModel::from_file`]). A bad file gets a [`RobotError`] naming the
//! key and what is wrong.
//!
//! Joint vectors ([`Joints`]) use the robot's own joint names, order and sign
//! convention (`FL_HAA, FL_HFE, FL_KFE, FR_HAA, …, HR_KFE`), as its URDF and
//! driver do; platform corners are a separate naming of the ball joints.
//!
//! ```
//! use engine::robot::{RobotModel, Leg};
//! let model = RobotModel::default_model();
//! assert_eq!(model.leg(Leg::HL).corner, Leg::FL); // mounted 180° about y
//! assert!((model.actuator.torque_per_amp() - 0.225).abs() < 1e-12);
//! ```

use crate::pose::Pose;
use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

/// Number of actuated joints.
pub const NJ: usize = 12;

/// A value per joint, in the robot's joint order ([`JOINT_NAMES`]).
pub type Joints = [f64; NJ];

/// The robot's joint names, in joint-vector order.
pub const JOINT_NAMES: [&str; NJ] = [
    "FL_HAA", "FL_HFE", "FL_KFE", "FR_HAA", "FR_HFE", "FR_KFE", "HL_HAA", "HL_HFE", "HL_KFE",
    "HR_HAA", "HR_HFE", "HR_KFE",
];

/// The embedded default robot description.
pub const DEFAULT_DESCRIPTION: &str = include_str!("../robot/solo12-platform.toml");

/// A leg (robot naming) or a platform corner (platform naming): front/hind, left/right.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Deserialize)]
pub enum Leg {
    FL,
    FR,
    HL,
    HR,
}

impl Leg {
    /// All four, in joint-vector order.
    pub const ALL: [Leg; 4] = [Leg::FL, Leg::FR, Leg::HL, Leg::HR];

    /// Index 0..4 in joint-vector order.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The name, `"FL"` etc.
    pub fn name(self) -> &'static str {
        ["FL", "FR", "HL", "HR"][self as usize]
    }

    /// Parse `"FL"`, `"fr"`, ….
    pub fn parse(s: &str) -> Option<Leg> {
        match s.to_ascii_uppercase().as_str() {
            "FL" => Some(Leg::FL),
            "FR" => Some(Leg::FR),
            "HL" => Some(Leg::HL),
            "HR" => Some(Leg::HR),
            _ => None,
        }
    }
}

impl fmt::Display for Leg {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The three joints of a leg.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum JointKind {
    /// Hip abduction/adduction.
    Haa,
    /// Hip flexion/extension.
    Hfe,
    /// Knee flexion/extension.
    Kfe,
}

impl JointKind {
    /// All three, in joint-vector order.
    pub const ALL: [JointKind; 3] = [JointKind::Haa, JointKind::Hfe, JointKind::Kfe];

    /// `"HAA"`, `"HFE"` or `"KFE"`.
    pub fn name(self) -> &'static str {
        ["HAA", "HFE", "KFE"][self as usize]
    }
}

/// One joint: a leg and a kind. Index `3·leg + kind` in a [`Joints`] vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Joint {
    pub leg: Leg,
    pub kind: JointKind,
}

impl Joint {
    /// The joint at vector index `i` (0..12).
    pub fn from_index(i: usize) -> Joint {
        Joint {
            leg: Leg::ALL[i / 3],
            kind: JointKind::ALL[i % 3],
        }
    }

    /// Index in a [`Joints`] vector.
    pub fn index(self) -> usize {
        3 * self.leg.index() + self.kind as usize
    }

    /// `"FL_HAA"` etc.
    pub fn name(self) -> &'static str {
        JOINT_NAMES[self.index()]
    }
}

impl fmt::Display for Joint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

// ---------------------------------------------------------------------------
// Phase 1: the raw file.

/// The description file as written (phase 1).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRobot {
    pub name: String,
    pub gravity: f64,
    pub mounting: RawMounting,
    pub home: RawHome,
    pub legs: Vec<RawLeg>,
    pub branch: RawBranch,
    pub reference_home: BTreeMap<String, [f64; 3]>,
    pub joint_limits: RawJointLimits,
    pub platform: RawPlatform,
    pub ball_joint: RawBallJoint,
    pub payload: RawPayload,
    pub links: RawLinks,
    pub actuator: RawActuator,
    pub gains: RawGains,
    /// `[control]`: optional, every key has a default.
    #[serde(default)]
    pub control: RawControl,
    pub limits: RawLimits,
    pub link: RawLinkLimits,
}

/// `[link]`: what a run tolerates of the wire to the hardware.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLinkLimits {
    pub window: f64,
    pub warn_loss: f64,
    pub stop_loss: f64,
    pub warn_latency_ticks: u32,
    pub sequence_window: u32,
}

/// `[control]` as written.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct RawControl {
    pub mode: Option<String>,
    pub feedforward_share: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawMounting {
    pub rotation_axis: [f64; 3],
    pub rotation_deg: f64,
    pub offset: [f64; 3],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawHome {
    pub pose: [f64; 6],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLeg {
    pub name: String,
    pub corner: String,
    pub haa_position: [f64; 3],
    pub haa_axis: [f64; 3],
    pub hfe_offset: [f64; 3],
    pub hfe_axis: [f64; 3],
    pub kfe_offset: [f64; 3],
    pub kfe_axis: [f64; 3],
    pub foot_offset: [f64; 3],
    pub mirror: [f64; 2],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBranch {
    pub knee_sign: BTreeMap<String, f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawJointLimits {
    pub haa: [f64; 2],
    pub hfe: [f64; 2],
    pub kfe: [f64; 2],
    pub speed: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPlatform {
    pub mass: f64,
    pub com: [f64; 3],
    pub inertia: [f64; 3],
    pub bounding_box: [f64; 3],
    pub imu_position: [f64; 3],
    pub ball_joints: BTreeMap<String, [f64; 3]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBallJoint {
    pub max_pivot_deg: f64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPayload {
    pub mass: f64,
    pub com: [f64; 3],
    pub size: [f64; 3],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLink {
    pub mass: f64,
    pub com: [f64; 3],
    pub inertia: [f64; 6],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLinks {
    pub shoulder: RawLink,
    pub upper_leg: RawLink,
    pub lower_leg: RawLink,
    pub foot: RawLink,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawActuator {
    pub kt: f64,
    pub gear: f64,
    pub current_limit: f64,
    pub safety_damping: f64,
    pub driver_rate_hz: f64,
    pub encoder_counts_per_turn: f64,
}

#[derive(Debug, Deserialize)]
pub struct RawGains {
    pub default: String,
    #[serde(flatten)]
    pub sets: BTreeMap<String, RawGainSet>,
}

#[derive(Debug, Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
pub struct RawGainSet {
    pub kp: f64,
    pub kd: f64,
    pub torque_limit: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLimits {
    pub workspace_min: [f64; 6],
    pub workspace_max: [f64; 6],
    pub velocity: [f64; 6],
    pub acceleration: [f64; 6],
    pub stop_acceleration: [f64; 6],
    pub stop_jerk: [f64; 6],
    pub jerk: [f64; 6],
    pub park_speed: [f64; 6],
    pub jog_velocity: [f64; 6],
    pub jog_acceleration: [f64; 6],
    pub jog_jerk: [f64; 6],
    pub jog_lease: f64,
    pub underrun_timeout: f64,
    pub max_lag: f64,
    pub tracking_warn: crate::verdict::RawThreshold,
    pub tracking_fail: crate::verdict::RawThreshold,
    pub tracking_min_amplitude: [f64; 2],
    pub current_margin: f64,
    pub payload_max: f64,
}

// ---------------------------------------------------------------------------
// Phase 2: the validated model.

/// One leg, validated, with its geometry in both the robot frame and W.
#[derive(Clone, Debug)]
pub struct LegModel {
    /// The robot's name for the leg.
    pub name: Leg,
    /// The platform corner its foot holds.
    pub corner: Leg,
    /// HAA joint position in the robot frame (m).
    pub haa_position: Vector3<f64>,
    pub haa_axis: Unit<Vector3<f64>>,
    /// HFE position relative to HAA, robot frame, all joints at zero (m).
    pub hfe_offset: Vector3<f64>,
    pub hfe_axis: Unit<Vector3<f64>>,
    /// KFE position relative to HFE (m).
    pub kfe_offset: Vector3<f64>,
    pub kfe_axis: Unit<Vector3<f64>>,
    /// Ball-joint centre relative to KFE (m).
    pub foot_offset: Vector3<f64>,
    /// Mirror signs `[sx, sy]` applied to the FL link inertias.
    pub mirror: [f64; 2],
    /// The ball-joint centre of its corner, in P (m).
    pub ball_in_platform: Vector3<f64>,
    /// Sign of KFE on the home branch.
    pub knee_sign: f64,
    /// The reference home joint angles `[HAA, HFE, KFE]` (rad).
    pub reference_home: [f64; 3],
    /// HAA position in W (m).
    pub haa_world: Vector3<f64>,
    /// The exact home solution `[HAA, HFE, KFE]` of the closed-form IK (rad).
    pub home_joints: [f64; 3],
    /// The ball joint's bearing axis, fixed in the lower leg, expressed in the
    /// robot frame at zero joint angles: the platform normal at home carried
    /// into the lower-leg frame, so the pivot angle is 0 at home.
    pub bearing_axis: Vector3<f64>,
    /// The leg's axes, offsets and link lengths as the closed-form IK uses
    /// them, derived from the fields above at validation (edit the
    /// description, not these derived fields).
    pub geometry: crate::kinematics::inverse::LegGeometry,
}

/// Mass properties of a rigid body, in the frame of its link.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertial {
    /// kg
    pub mass: f64,
    /// Centre of mass (m).
    pub com: Vector3<f64>,
    /// Inertia about the COM (kg·m²).
    pub inertia: Matrix3<f64>,
}

impl Inertial {
    fn from_raw(r: &RawLink) -> Inertial {
        let [ixx, iyy, izz, ixy, ixz, iyz] = r.inertia;
        Inertial {
            mass: r.mass,
            com: Vector3::from(r.com),
            inertia: Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz),
        }
    }

    /// Mirrored through the planes x = 0 (if `sx < 0`) and y = 0 (if `sy < 0`).
    pub fn mirrored(&self, sx: f64, sy: f64) -> Inertial {
        let s = Vector3::new(sx.signum(), sy.signum(), 1.0);
        let mut i = self.inertia;
        for r in 0..3 {
            for c in 0..3 {
                i[(r, c)] *= s[r] * s[c];
            }
        }
        Inertial {
            mass: self.mass,
            com: self.com.component_mul(&s),
            inertia: i,
        }
    }
}

/// The four links of a leg (robot FL leg; mirror for the others).
#[derive(Clone, Copy, Debug)]
pub struct LinkInertials {
    pub shoulder: Inertial,
    pub upper_leg: Inertial,
    pub lower_leg: Inertial,
    pub foot: Inertial,
}

/// The platform.
#[derive(Clone, Debug)]
pub struct PlatformModel {
    /// kg, without payload.
    pub mass: f64,
    /// m, in P.
    pub com: Vector3<f64>,
    /// Principal inertia about the COM, axes of P (kg·m²).
    pub inertia: Vector3<f64>,
    /// m
    pub bounding_box: Vector3<f64>,
    /// IMU mount point in P (m).
    pub imu_position: Vector3<f64>,
    /// Ball-joint centres in P by corner, in [`Leg::ALL`] order (m).
    pub ball_joints: [Vector3<f64>; 4],
}

/// A payload block on top of the platform.
#[derive(Clone, Copy, Debug)]
pub struct PayloadModel {
    /// kg (0 = none).
    pub mass: f64,
    /// m, in P.
    pub com: Vector3<f64>,
    /// Block extent (m), for its inertia.
    pub size: Vector3<f64>,
}

impl PayloadModel {
    /// Inertia of the solid block about its own COM (kg·m²).
    pub fn inertia(&self) -> Vector3<f64> {
        let [a, b, c] = [self.size.x, self.size.y, self.size.z];
        self.mass / 12.0 * Vector3::new(b * b + c * c, a * a + c * c, a * a + b * b)
    }
}

/// Motor and transmission constants.
#[derive(Clone, Copy, Debug)]
pub struct Actuator {
    /// Motor torque constant (N·m/A), typically 0.025.
    pub kt: f64,
    /// Gear ratio, typically 9.
    pub gear: f64,
    /// Current limit (A), typically 12.
    pub current_limit: f64,
    /// Safe-mode damping at the joint (N·m·s/rad), typically 0.2.
    pub safety_damping: f64,
    /// Driver PD+ loop rate (Hz), typically 10 000.
    pub driver_rate_hz: f64,
    /// Encoder counts per motor turn.
    pub encoder_counts_per_turn: f64,
}

impl Actuator {
    /// Joint torque per ampere (N·m/A): `kt · gear`.
    pub fn torque_per_amp(&self) -> f64 {
        self.kt * self.gear
    }
}

/// Joint-side PD gains.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains {
    /// N·m/rad
    pub kp: f64,
    /// N·m·s/rad
    pub kd: f64,
    /// Optional torque limit (N·m), else the current limit applies.
    pub torque_limit: Option<f64>,
}

/// What the controller adds to the drivers' PD: the `--control` modes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ControlMode {
    /// The drivers' PD alone (the paper's controller): no feed-forward current.
    Pd,
    /// PD plus the gravity torques of the commanded pose.
    Gravity,
    /// PD plus the closed chain's inverse dynamics of the commanded motion
    /// (pose, rates and accelerations): gravity, inertia, Coriolis.
    #[default]
    Full,
}

impl ControlMode {
    /// Every mode, as `--control` and `[control] mode` spell them.
    pub const ALL: [ControlMode; 3] = [ControlMode::Pd, ControlMode::Gravity, ControlMode::Full];

    /// The mode's name: `pd`, `gravity` or `full`.
    pub fn name(self) -> &'static str {
        match self {
            ControlMode::Pd => "pd",
            ControlMode::Gravity => "gravity",
            ControlMode::Full => "full",
        }
    }

    /// The mode named `name`; the error lists the names there are.
    pub fn parse(name: &str) -> Result<ControlMode, String> {
        ControlMode::ALL
            .into_iter()
            .find(|m| m.name() == name)
            .ok_or_else(|| format!("`{name}` is no control mode: give pd, gravity or full"))
    }
}

impl fmt::Display for ControlMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// `[control]`: the controller's mode and the bound of its feed-forward.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlModel {
    /// Default mode of `run` and `repl` (`--control` overrides it). Default `full`.
    pub mode: ControlMode,
    /// Largest share of the current limit the feed-forward current alone may
    /// take on any joint (0 < share ≤ 1; default 0.75): the rest is headroom
    /// for the feedback. B1 at 1.2 kg needs about 0.12, B3 at 0.3 kg about 0.2.
    pub feedforward_share: f64,
}

impl Default for ControlModel {
    fn default() -> Self {
        ControlModel {
            mode: ControlMode::Full,
            feedforward_share: 0.75,
        }
    }
}

/// Pose-space safety limits, relative to home, per axis `[x, y, z, roll, pitch, yaw]`.
#[derive(Clone, Copy, Debug)]
pub struct PoseLimits {
    pub workspace_min: [f64; 6],
    pub workspace_max: [f64; 6],
    /// m/s, rad/s
    pub velocity: [f64; 6],
    /// m/s², rad/s²
    pub acceleration: [f64; 6],
    /// Deceleration of the stop ramp (m/s², rad/s²).
    pub stop_acceleration: [f64; 6],
    /// Jerk of the stop ramp (m/s³, rad/s³).
    pub stop_jerk: [f64; 6],
    /// Largest jerk a commanded pose may have (m/s³, rad/s³): the safety
    /// filter's output and the dry run are bounded by it.
    pub jerk: [f64; 6],
    /// Speed of `--park` back home (m/s, rad/s).
    pub park_speed: [f64; 6],
    /// Continuous jog (the prompt's `jog` mode): fastest commanded velocity
    /// (m/s, rad/s), and the acceleration (m/s², rad/s²) and jerk (m/s³,
    /// rad/s³) of speeding up and slowing down.
    pub jog_velocity: [f64; 6],
    pub jog_acceleration: [f64; 6],
    pub jog_jerk: [f64; 6],
    /// s: how long one jog velocity command holds without a refresh.
    pub jog_lease: f64,
    /// s: longest tolerated empty pose stream.
    pub underrun_timeout: f64,
    /// s: largest tolerated total of underruns over a run (the motion's delay).
    pub max_lag: f64,
    /// Thresholds of the tracking verdict per labelled segment.
    pub tracking: crate::verdict::TrackingLimits,
    /// Share of the current limit the dry run keeps free (0 to < 1,
    /// typically 0.1): a motion whose feed-forward current needs more than
    /// `(1 − current_margin) · i_max` on a joint is refused.
    pub current_margin: f64,
    /// Heaviest payload a run or a dry run accepts (kg), typically 5.
    pub payload_max: f64,
}

/// The validated robot: what every part of mpscript reads its figures from.
#[derive(Clone, Debug)]
pub struct RobotModel {
    pub name: String,
    /// Robot frame → W.
    pub mount: Isometry3<f64>,
    /// Home pose of P in W.
    pub home: Pose,
    /// Legs in robot order FL, FR, HL, HR.
    pub legs: [LegModel; 4],
    /// Per-joint lower and upper limits (rad).
    pub joint_min: Joints,
    pub joint_max: Joints,
    /// rad/s
    pub joint_speed_max: f64,
    pub platform: PlatformModel,
    pub payload: PayloadModel,
    /// Largest ball-joint pivot angle (rad).
    pub max_pivot: f64,
    pub links: LinkInertials,
    pub actuator: Actuator,
    /// The gains runs use unless told otherwise.
    pub gains: Gains,
    /// Every named gain set of the file.
    pub gain_sets: BTreeMap<String, Gains>,
    /// `[control]`: the controller's mode and feed-forward bound.
    pub control: ControlModel,
    pub limits: PoseLimits,
    /// Gravitational acceleration along −z of W (m/s²), typically 9.81.
    pub gravity: f64,
    /// Link-quality thresholds of a backend on a wire.
    pub link: LinkLimits,
}

/// `[link]`: what a run tolerates of the wire to the hardware (master board).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinkLimits {
    /// Losses are counted over any window this long (s), typically 1.
    pub window: f64,
    /// Fraction of the commands or of the sensor packets lost in a window
    /// above which the run warns and is degraded (exit status 3), 0.01.
    pub warn_loss: f64,
    /// The fraction above which the run stops smoothly (exit status 3), 0.2.
    pub stop_loss: f64,
    /// Commands in flight (sent, not yet reported applied) above which the
    /// run warns and is degraded, 10.
    pub warn_latency_ticks: u32,
    /// Plausibility window of the packet indices: a packet whose index is
    /// more than this ahead of the last one (or not ahead at all) is stray,
    /// not a loss, 100 (more than the 50 packets a link may miss before it
    /// counts as lost).
    pub sequence_window: u32,
}

/// What is wrong with a robot description.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotError {
    /// Where the description came from (file path or "embedded").
    pub source: String,
    /// The offending key, dotted (`legs[2].haa_axis`), or empty for a parse error.
    pub key: String,
    /// What is wrong and what to change.
    pub message: String,
}

impl fmt::Display for RobotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "robot description {}: {}", self.source, self.message)
        } else {
            write!(
                f,
                "robot description {}: key `{}`: {}",
                self.source, self.key, self.message
            )
        }
    }
}

impl std::error::Error for RobotError {}

struct Checker<'a> {
    source: &'a str,
}

impl Checker<'_> {
    fn err(&self, key: impl Into<String>, message: impl Into<String>) -> RobotError {
        RobotError {
            source: self.source.to_string(),
            key: key.into(),
            message: message.into(),
        }
    }

    fn finite(&self, key: &str, v: &[f64]) -> Result<(), RobotError> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(())
        } else {
            Err(self.err(key, "must be a finite number"))
        }
    }

    fn positive(&self, key: &str, v: f64) -> Result<f64, RobotError> {
        self.finite(key, &[v])?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.err(key, format!("must be positive, got {v}")))
        }
    }

    fn non_negative(&self, key: &str, v: f64) -> Result<f64, RobotError> {
        self.finite(key, &[v])?;
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(self.err(key, format!("must not be negative, got {v}")))
        }
    }

    fn unit(&self, key: &str, v: [f64; 3]) -> Result<Unit<Vector3<f64>>, RobotError> {
        self.finite(key, &v)?;
        let v = Vector3::from(v);
        let n = v.norm();
        if (n - 1.0).abs() > 1e-9 {
            return Err(self.err(
                key,
                format!("must be a unit vector, its norm is {n:.6}: divide it by its norm"),
            ));
        }
        Ok(Unit::new_normalize(v))
    }

    fn leg_name(&self, key: &str, s: &str) -> Result<Leg, RobotError> {
        Leg::parse(s)
            .ok_or_else(|| self.err(key, format!("`{s}` is not a leg: use FL, FR, HL or HR")))
    }

    fn range(&self, key: &str, r: [f64; 2]) -> Result<[f64; 2], RobotError> {
        self.finite(key, &r)?;
        if r[0] < r[1] {
            Ok(r)
        } else {
            Err(self.err(
                key,
                format!("lower limit {} must be below upper {}", r[0], r[1]),
            ))
        }
    }

    fn inertial(&self, key: &str, r: &RawLink) -> Result<Inertial, RobotError> {
        self.positive(&format!("{key}.mass"), r.mass)?;
        self.finite(&format!("{key}.com"), &r.com)?;
        self.finite(&format!("{key}.inertia"), &r.inertia)?;
        for (i, v) in r.inertia[..3].iter().enumerate() {
            if *v <= 0.0 {
                return Err(self.err(
                    format!("{key}.inertia"),
                    format!("principal moment {i} must be positive, got {v}"),
                ));
            }
        }
        let inertial = Inertial::from_raw(r);
        let eig = inertial.inertia.symmetric_eigenvalues();
        if eig.iter().any(|e| *e <= 0.0) {
            return Err(self.err(
                format!("{key}.inertia"),
                "is not positive definite: check the products of inertia",
            ));
        }
        Ok(inertial)
    }
}

/// Physical consistency of every mass property of the description, beyond
/// the per-key checks of [`RobotModel::validate`]: the platform's principal
/// moments and every link's inertia tensor must be those of a real body —
/// positive definite and obeying the triangle inequality (each principal
/// moment at most the sum of the other two) — and masses non-negative
/// (the platform's positive).
fn check_mass_properties(raw: &RawRobot, c: &Checker<'_>) -> Result<(), RobotError> {
    let triangle = |key: &str, m: [f64; 3]| -> Result<(), RobotError> {
        for i in 0..3 {
            let (a, b) = (m[(i + 1) % 3], m[(i + 2) % 3]);
            if m[i] > (a + b) * (1.0 + 1e-9) {
                return Err(c.err(
                    key,
                    format!(
                        "principal moment {:.6e} kg·m² exceeds the sum {:.6e} of the other two, \
                         which no rigid body has (triangle inequality): check the moments of inertia",
                        m[i],
                        a + b
                    ),
                ));
            }
        }
        Ok(())
    };
    let p = &raw.platform;
    c.positive("platform.mass", p.mass)?;
    for (i, v) in p.inertia.iter().enumerate() {
        c.positive(&format!("platform.inertia[{i}]"), *v)?;
    }
    triangle("platform.inertia", p.inertia)?;
    c.non_negative("payload.mass", raw.payload.mass)?;
    for (name, l) in [
        ("shoulder", &raw.links.shoulder),
        ("upper_leg", &raw.links.upper_leg),
        ("lower_leg", &raw.links.lower_leg),
        ("foot", &raw.links.foot),
    ] {
        let key = format!("links.{name}.inertia");
        c.non_negative(&format!("links.{name}.mass"), l.mass)?;
        c.finite(&key, &l.inertia)?;
        let tensor = Inertial::from_raw(l).inertia;
        let eig = tensor.symmetric_eigenvalues();
        if eig.iter().any(|e| *e <= 0.0) {
            return Err(c.err(
                key,
                format!(
                    "is not positive definite (principal moments {:.3e}, {:.3e}, {:.3e} kg·m²): \
                     check the signs and sizes of the products of inertia",
                    eig[0], eig[1], eig[2]
                ),
            ));
        }
        triangle(&key, [eig[0], eig[1], eig[2]])?;
    }
    Ok(())
}

impl RobotModel {
    /// The embedded default description, validated.
    pub fn default_model() -> RobotModel {
        RobotModel::from_toml_str(DEFAULT_DESCRIPTION, "embedded")
            .expect("the embedded robot description is valid")
    }

    /// Load and validate a description file.
    pub fn from_file(path: &Path) -> Result<RobotModel, RobotError> {
        let source = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| RobotError {
            source: source.clone(),
            key: String::new(),
            message: format!("cannot read it: {e}"),
        })?;
        RobotModel::from_toml_str(&text, &source)
    }

    /// Parse and validate description text; `source` names it in errors.
    pub fn from_toml_str(text: &str, source: &str) -> Result<RobotModel, RobotError> {
        let raw: RawRobot = toml::from_str(text).map_err(|e| RobotError {
            source: source.to_string(),
            key: String::new(),
            message: e.to_string().trim_end().to_string(),
        })?;
        RobotModel::validate(&raw, source)
    }

    /// Phase 2: check every figure and precompute the geometry.
    pub fn validate(raw: &RawRobot, source: &str) -> Result<RobotModel, RobotError> {
        let c = Checker { source };
        check_mass_properties(raw, &c)?;
        let axis = c.unit("mounting.rotation_axis", raw.mounting.rotation_axis)?;
        c.finite("mounting.rotation_deg", &[raw.mounting.rotation_deg])?;
        c.finite("mounting.offset", &raw.mounting.offset)?;
        let mount = Isometry3::from_parts(
            Translation3::from(Vector3::from(raw.mounting.offset)),
            UnitQuaternion::from_axis_angle(&axis, raw.mounting.rotation_deg.to_radians()),
        );
        c.finite("home.pose", &raw.home.pose)?;
        let home = Pose::from_coords(raw.home.pose);

        let mut balls = [Vector3::zeros(); 4];
        let mut seen_ball = [false; 4];
        for (k, v) in &raw.platform.ball_joints {
            let key = format!("platform.ball_joints.{k}");
            let corner = c.leg_name(&key, k)?;
            c.finite(&key, v)?;
            balls[corner.index()] = Vector3::from(*v);
            seen_ball[corner.index()] = true;
        }
        if let Some(i) = seen_ball.iter().position(|s| !s) {
            return Err(c.err(
                format!("platform.ball_joints.{}", Leg::ALL[i]),
                "missing: give the ball-joint centre of every corner",
            ));
        }

        if raw.legs.len() != 4 {
            return Err(c.err(
                "legs",
                format!("needs exactly 4 [[legs]] tables, found {}", raw.legs.len()),
            ));
        }
        let mut legs: [Option<LegModel>; 4] = [None, None, None, None];
        let mut corner_taken = [false; 4];
        for (i, l) in raw.legs.iter().enumerate() {
            let key = |f: &str| format!("legs[{i}].{f}");
            let name = c.leg_name(&key("name"), &l.name)?;
            if legs[name.index()].is_some() {
                return Err(c.err(key("name"), format!("leg {name} is described twice")));
            }
            let corner = c.leg_name(&key("corner"), &l.corner)?;
            if corner_taken[corner.index()] {
                return Err(c.err(
                    key("corner"),
                    format!("corner {corner} is already held by another leg"),
                ));
            }
            corner_taken[corner.index()] = true;
            for (f, v) in [
                ("haa_position", l.haa_position),
                ("hfe_offset", l.hfe_offset),
                ("kfe_offset", l.kfe_offset),
                ("foot_offset", l.foot_offset),
            ] {
                c.finite(&key(f), &v)?;
            }
            let haa_axis = c.unit(&key("haa_axis"), l.haa_axis)?;
            let hfe_axis = c.unit(&key("hfe_axis"), l.hfe_axis)?;
            let kfe_axis = c.unit(&key("kfe_axis"), l.kfe_axis)?;
            if haa_axis.dot(&hfe_axis).abs() > 1e-9 {
                return Err(c.err(
                    key("hfe_axis"),
                    "must be perpendicular to haa_axis (the closed-form IK needs it)",
                ));
            }
            if (kfe_axis.dot(&hfe_axis) - 1.0).abs() > 1e-9 {
                return Err(c.err(
                    key("kfe_axis"),
                    "must equal hfe_axis (the knee and hip flexion axes are parallel)",
                ));
            }
            for (j, s) in l.mirror.iter().enumerate() {
                if s.abs() != 1.0 {
                    return Err(c.err(key("mirror"), format!("entry {j} must be 1 or -1, got {s}")));
                }
            }
            let knee_sign = *raw.branch.knee_sign.get(name.name()).ok_or_else(|| {
                c.err(
                    format!("branch.knee_sign.{name}"),
                    "missing: give the knee sign (+1 or -1) of the home branch",
                )
            })?;
            if knee_sign.abs() != 1.0 {
                return Err(c.err(
                    format!("branch.knee_sign.{name}"),
                    format!("must be 1 or -1, got {knee_sign}"),
                ));
            }
            let reference_home = *raw.reference_home.get(name.name()).ok_or_else(|| {
                c.err(
                    format!("reference_home.{name}"),
                    "missing: give the reference home angles [HAA, HFE, KFE]",
                )
            })?;
            c.finite(&format!("reference_home.{name}"), &reference_home)?;
            let haa_position = Vector3::from(l.haa_position);
            legs[name.index()] = Some(LegModel {
                name,
                corner,
                haa_position,
                haa_axis,
                hfe_offset: Vector3::from(l.hfe_offset),
                hfe_axis,
                kfe_offset: Vector3::from(l.kfe_offset),
                kfe_axis,
                foot_offset: Vector3::from(l.foot_offset),
                mirror: l.mirror,
                ball_in_platform: balls[corner.index()],
                knee_sign,
                reference_home,
                haa_world: (mount * nalgebra::Point3::from(haa_position)).coords,
                home_joints: [0.0; 3],
                bearing_axis: Vector3::z(),
                geometry: Default::default(),
            });
        }
        // Every leg named once (checked above) and there are four: all present.
        let mut legs = legs.map(|l| l.expect("four distinct legs"));
        for leg in legs.iter_mut() {
            leg.geometry = crate::kinematics::inverse::LegGeometry::of(leg);
            let (q, bearing) = crate::kinematics::inverse::home_leg(&mount, &home, leg)
                .map_err(|e| c.err("home.pose", format!("the home pose is unreachable: {e}")))?;
            leg.home_joints = q;
            leg.bearing_axis = bearing;
        }

        let jl = &raw.joint_limits;
        let haa = c.range("joint_limits.haa", jl.haa)?;
        let hfe = c.range("joint_limits.hfe", jl.hfe)?;
        let kfe = c.range("joint_limits.kfe", jl.kfe)?;
        let joint_speed_max = c.positive("joint_limits.speed", jl.speed)?;
        let mut joint_min = [0.0; NJ];
        let mut joint_max = [0.0; NJ];
        for leg in 0..4 {
            for (k, r) in [haa, hfe, kfe].iter().enumerate() {
                joint_min[3 * leg + k] = r[0];
                joint_max[3 * leg + k] = r[1];
            }
        }

        let p = &raw.platform;
        c.positive("platform.mass", p.mass)?;
        c.finite("platform.com", &p.com)?;
        for (i, v) in p.inertia.iter().enumerate() {
            c.positive(&format!("platform.inertia[{i}]"), *v)?;
        }
        for (i, v) in p.bounding_box.iter().enumerate() {
            c.positive(&format!("platform.bounding_box[{i}]"), *v)?;
        }
        c.finite("platform.imu_position", &p.imu_position)?;
        let platform = PlatformModel {
            mass: p.mass,
            com: Vector3::from(p.com),
            inertia: Vector3::from(p.inertia),
            bounding_box: Vector3::from(p.bounding_box),
            imu_position: Vector3::from(p.imu_position),
            ball_joints: balls,
        };

        let pl = &raw.payload;
        c.non_negative("payload.mass", pl.mass)?;
        c.finite("payload.com", &pl.com)?;
        for (i, v) in pl.size.iter().enumerate() {
            c.positive(&format!("payload.size[{i}]"), *v)?;
        }
        let payload = PayloadModel {
            mass: pl.mass,
            com: Vector3::from(pl.com),
            size: Vector3::from(pl.size),
        };

        let max_pivot_deg = c.positive("ball_joint.max_pivot_deg", raw.ball_joint.max_pivot_deg)?;
        if max_pivot_deg >= 90.0 {
            return Err(c.err("ball_joint.max_pivot_deg", "must be below 90°"));
        }

        let links = LinkInertials {
            shoulder: c.inertial("links.shoulder", &raw.links.shoulder)?,
            upper_leg: c.inertial("links.upper_leg", &raw.links.upper_leg)?,
            lower_leg: c.inertial("links.lower_leg", &raw.links.lower_leg)?,
            foot: c.inertial("links.foot", &raw.links.foot)?,
        };

        let a = &raw.actuator;
        let actuator = Actuator {
            kt: c.positive("actuator.kt", a.kt)?,
            gear: c.positive("actuator.gear", a.gear)?,
            current_limit: c.positive("actuator.current_limit", a.current_limit)?,
            safety_damping: c.non_negative("actuator.safety_damping", a.safety_damping)?,
            driver_rate_hz: c.positive("actuator.driver_rate_hz", a.driver_rate_hz)?,
            encoder_counts_per_turn: c.positive(
                "actuator.encoder_counts_per_turn",
                a.encoder_counts_per_turn,
            )?,
        };

        let mut gain_sets = BTreeMap::new();
        for (name, g) in &raw.gains.sets {
            let key = format!("gains.{name}");
            let gains = Gains {
                kp: c.non_negative(&format!("{key}.kp"), g.kp)?,
                kd: c.non_negative(&format!("{key}.kd"), g.kd)?,
                torque_limit: match g.torque_limit {
                    Some(t) => Some(c.positive(&format!("{key}.torque_limit"), t)?),
                    None => None,
                },
            };
            gain_sets.insert(name.clone(), gains);
        }
        let gains = *gain_sets.get(&raw.gains.default).ok_or_else(|| {
            c.err(
                "gains.default",
                format!(
                    "names `{}`, which is no [gains.NAME] table (have: {})",
                    raw.gains.default,
                    gain_sets.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
            )
        })?;

        let defaults = ControlModel::default();
        let control = ControlModel {
            mode: match &raw.control.mode {
                Some(m) => ControlMode::parse(m).map_err(|e| c.err("control.mode", e))?,
                None => defaults.mode,
            },
            feedforward_share: match raw.control.feedforward_share {
                Some(s) => {
                    let s = c.positive("control.feedforward_share", s)?;
                    if s > 1.0 {
                        return Err(c.err(
                            "control.feedforward_share",
                            format!("is a share of the current limit: give 0 < share ≤ 1, got {s}"),
                        ));
                    }
                    s
                }
                None => defaults.feedforward_share,
            },
        };

        let l = &raw.limits;
        for (k, v) in [
            ("limits.workspace_min", l.workspace_min),
            ("limits.workspace_max", l.workspace_max),
        ] {
            c.finite(k, &v)?;
        }
        for i in 0..6 {
            if l.workspace_min[i] > 0.0 || l.workspace_max[i] < 0.0 {
                return Err(c.err(
                    format!("limits.workspace_min[{i}]"),
                    "the workspace must contain the home pose (min ≤ 0 ≤ max)",
                ));
            }
        }
        for (k, v) in [
            ("limits.velocity", l.velocity),
            ("limits.acceleration", l.acceleration),
            ("limits.stop_acceleration", l.stop_acceleration),
            ("limits.stop_jerk", l.stop_jerk),
            ("limits.jerk", l.jerk),
            ("limits.park_speed", l.park_speed),
            ("limits.jog_velocity", l.jog_velocity),
            ("limits.jog_acceleration", l.jog_acceleration),
            ("limits.jog_jerk", l.jog_jerk),
        ] {
            for (i, x) in v.iter().enumerate() {
                c.positive(&format!("{k}[{i}]"), *x)?;
            }
        }
        let limits = PoseLimits {
            workspace_min: l.workspace_min,
            workspace_max: l.workspace_max,
            velocity: l.velocity,
            acceleration: l.acceleration,
            stop_acceleration: l.stop_acceleration,
            stop_jerk: l.stop_jerk,
            jerk: l.jerk,
            park_speed: l.park_speed,
            jog_velocity: l.jog_velocity,
            jog_acceleration: l.jog_acceleration,
            jog_jerk: l.jog_jerk,
            jog_lease: c.positive("limits.jog_lease", l.jog_lease)?,
            underrun_timeout: c.positive("limits.underrun_timeout", l.underrun_timeout)?,
            max_lag: c.positive("limits.max_lag", l.max_lag)?,
            tracking: crate::verdict::TrackingLimits::from_raw(
                &l.tracking_warn,
                &l.tracking_fail,
                l.tracking_min_amplitude,
            )
            .map_err(|(key, message)| c.err(key, message))?,
            current_margin: c.non_negative("limits.current_margin", l.current_margin)?,
            payload_max: c.positive("limits.payload_max", l.payload_max)?,
        };
        if limits.current_margin >= 1.0 {
            return Err(c.err(
                "limits.current_margin",
                format!(
                    "is the share of the current limit kept free, from 0 to below 1 (0.1 keeps 10 %), got {}",
                    limits.current_margin
                ),
            ));
        }
        if raw.payload.mass > limits.payload_max {
            return Err(c.err(
                "payload.mass",
                format!(
                    "{} kg is beyond `limits.payload_max` {} kg: lighten the payload or raise the maximum",
                    raw.payload.mass, limits.payload_max
                ),
            ));
        }

        let k = &raw.link;
        let link = LinkLimits {
            window: c.positive("link.window", k.window)?,
            warn_loss: c.positive("link.warn_loss", k.warn_loss)?,
            stop_loss: c.positive("link.stop_loss", k.stop_loss)?,
            warn_latency_ticks: k.warn_latency_ticks,
            sequence_window: k.sequence_window,
        };
        if !(link.warn_loss < link.stop_loss && link.stop_loss < 1.0) {
            return Err(c.err(
                "link.stop_loss",
                "must lie between link.warn_loss and 1 (fractions of the packets lost)",
            ));
        }
        if !(1..=0x4000).contains(&link.sequence_window) {
            return Err(c.err(
                "link.sequence_window",
                "must be 1 to 16384 packets (the 16-bit indices wrap at 65536)",
            ));
        }

        Ok(RobotModel {
            name: raw.name.clone(),
            mount,
            home,
            legs,
            joint_min,
            joint_max,
            joint_speed_max,
            platform,
            payload,
            max_pivot: max_pivot_deg.to_radians(),
            links,
            actuator,
            gains,
            gain_sets,
            control,
            limits,
            gravity: c.positive("gravity", raw.gravity)?,
            link,
        })
    }

    /// The leg with the robot's name `leg`.
    pub fn leg(&self, leg: Leg) -> &LegModel {
        &self.legs[leg.index()]
    }

    /// The leg whose foot holds platform corner `corner`.
    pub fn leg_at_corner(&self, corner: Leg) -> &LegModel {
        self.legs
            .iter()
            .find(|l| l.corner == corner)
            .expect("every corner is held by one leg")
    }

    /// A copy with a payload of `mass` kg (the description's block geometry).
    pub fn with_payload(&self, mass: f64) -> RobotModel {
        let mut m = self.clone();
        m.payload.mass = mass.max(0.0);
        m
    }

    /// The link inertias of robot leg `leg`, mirrored from the FL values.
    pub fn leg_links(&self, leg: Leg) -> LinkInertials {
        let [sx, sy] = self.leg(leg).mirror;
        LinkInertials {
            shoulder: self.links.shoulder.mirrored(sx, sy),
            upper_leg: self.links.upper_leg.mirrored(sx, sy),
            lower_leg: self.links.lower_leg.mirrored(sx, sy),
            foot: self.links.foot.mirrored(sx, sy),
        }
    }

    /// The exact home solution of the IK as a joint vector (rad).
    pub fn home_joints(&self) -> Joints {
        let mut q = [0.0; NJ];
        for l in &self.legs {
            q[3 * l.name.index()..3 * l.name.index() + 3].copy_from_slice(&l.home_joints);
        }
        q
    }

    /// The reference home solution as a joint vector.
    pub fn reference_home(&self) -> Joints {
        let mut q = [0.0; NJ];
        for l in &self.legs {
            q[3 * l.name.index()..3 * l.name.index() + 3].copy_from_slice(&l.reference_home);
        }
        q
    }

    /// Total mass carried by the legs: platform plus payload (kg).
    pub fn carried_mass(&self) -> f64 {
        self.platform.mass + self.payload.mass
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(edit: impl Fn(&str) -> String) -> Result<RobotModel, RobotError> {
        RobotModel::from_toml_str(&edit(DEFAULT_DESCRIPTION), "test.toml")
    }

    #[test]
    fn default_is_valid_and_maps_corners_through_the_mounting() {
        let m = RobotModel::default_model();
        assert_eq!(m.leg(Leg::HL).corner, Leg::FL);
        assert_eq!(m.leg(Leg::HR).corner, Leg::FR);
        assert_eq!(m.leg(Leg::FL).corner, Leg::HL);
        assert_eq!(m.leg(Leg::FR).corner, Leg::HR);
        // The HAA of the leg holding a corner sits on that corner's side in W.
        for l in &m.legs {
            let b = l.ball_in_platform;
            assert_eq!(l.haa_world.x.signum(), b.x.signum(), "{}", l.name);
            assert_eq!(l.haa_world.y.signum(), b.y.signum(), "{}", l.name);
            assert!((l.haa_world.z - 0.031).abs() < 1e-12);
        }
        assert!((m.home.position().z - 0.25).abs() < 1e-12);
        assert_eq!(
            m.joint_max[Joint {
                leg: Leg::HR,
                kind: JointKind::Kfe
            }
            .index()],
            2.8
        );
    }

    #[test]
    fn current_margin_and_payload_max_are_validated() {
        let m = RobotModel::default_model();
        assert!(m.limits.current_margin > 0.0 && m.limits.current_margin < 1.0);
        assert!(m.limits.payload_max > 1.2);
        for (from, to, key) in [
            (
                "current_margin = 0.1",
                "current_margin = 1.0",
                "limits.current_margin",
            ),
            (
                "current_margin = 0.1",
                "current_margin = -0.1",
                "limits.current_margin",
            ),
            (
                "payload_max = 5.0",
                "payload_max = 0.0",
                "limits.payload_max",
            ),
            (
                "mass = 0.0                          # kg",
                "mass = 6.0",
                "payload.mass",
            ),
        ] {
            assert!(DEFAULT_DESCRIPTION.contains(from), "{from}");
            let e = with(|t| t.replace(from, to)).unwrap_err();
            assert_eq!(e.key, key, "{to}: {e}");
        }
    }

    #[test]
    fn mirrored_inertia_flips_products() {
        let m = RobotModel::default_model();
        let fr = m.leg_links(Leg::FR);
        assert_eq!(fr.shoulder.com.y, -0.01);
        assert_eq!(fr.shoulder.inertia[(0, 1)], -4.671e-5);
        let hl = m.leg_links(Leg::HL);
        assert_eq!(hl.shoulder.com.x, 0.0787);
        assert_eq!(hl.upper_leg.inertia[(1, 2)], 4.671e-5);
    }

    #[test]
    fn missing_key_is_named() {
        let e = with(|s| s.replace("kt = 0.025", "")).unwrap_err();
        assert!(e.message.contains("missing field `kt`"), "{e}");
        assert!(e.to_string().starts_with("robot description test.toml"));
    }

    #[test]
    fn negative_mass_is_named() {
        let e = with(|s| s.replacen("mass = 0.585", "mass = -0.585", 1)).unwrap_err();
        assert_eq!(e.key, "platform.mass");
        assert!(e.message.contains("must be positive"), "{e}");
    }

    #[test]
    fn non_unit_axis_is_named() {
        let e = with(|s| {
            s.replacen(
                "haa_axis = [1.0, 0.0, 0.0]",
                "haa_axis = [2.0, 0.0, 0.0]",
                1,
            )
        })
        .unwrap_err();
        assert_eq!(e.key, "legs[0].haa_axis");
        assert!(e.message.contains("unit vector"), "{e}");
    }

    #[test]
    fn unknown_key_is_refused() {
        let e = with(|s| s.replace("kt = 0.025", "kt = 0.025\nkt_typo = 1.0")).unwrap_err();
        assert!(e.message.contains("kt_typo"), "{e}");
    }

    #[test]
    fn duplicate_corner_is_refused() {
        let e = with(|s| s.replacen("corner = \"HR\"", "corner = \"HL\"", 1)).unwrap_err();
        assert_eq!(e.key, "legs[1].corner");
    }

    #[test]
    fn bad_default_gains_are_named() {
        let e = with(|s| s.replace("default = \"stiff\"", "default = \"fast\"")).unwrap_err();
        assert_eq!(e.key, "gains.default");
        assert!(e.message.contains("paper_sim"), "{e}");
    }

    #[test]
    fn payload_override() {
        let m = RobotModel::default_model().with_payload(1.2);
        assert!((m.carried_mass() - 1.785).abs() < 1e-12);
        assert!(m.payload.inertia().x > 0.0);
    }
}
