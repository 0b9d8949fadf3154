//! Joints ⇄ motors: which master-board motor drives each robot joint
//! ([`Wiring`]), and the unit conversions between the engine's joint side
//! (rad, rad/s, N·m/rad, A in the joint's sign convention) and the wire's
//! motor side (turns, krpm, A per turn, A per krpm) ([`Conversion`]).
//!
//! Joint vectors are in the robot's own joint order and convention
//! (`FL_HAA … HR_KFE`, see `engine::robot`); the platform-corner naming does
//! not enter here: the engine's joints already are the robot's joints.
//!
//! The wiring is a figure of the Solo-12's harness, kept in this crate's own
//! small TOML file (`data/solo12-wiring.toml`, embedded with `include_str!`)
//! rather than in the robot description, which describes the mechanism that
//! every backend shares; [`Wiring::from_toml_str`] reads another harness.
//!
//! Derivation, with `g` the gear ratio, `kt` the torque constant and `pol`
//! ±1 the motor's polarity:
//!
//! - motor angle `θ = pol · g · (q − offset)` rad, so turns `= θ / 2π`;
//! - motor speed krpm `= pol · g · v · 60 / (2π · 1000)`;
//! - motor current `= pol · I` (the engine's current is in the joint's sign);
//! - the driver's law `I = kp_w · Δturns + kd_w · Δkrpm` must give the joint
//!   torque `τ = kt·g·I = Kp·Δq + Kd·Δv`; with `Δq = pol · 2π · Δturns / g`
//!   (and the polarity of the current cancelling that of the angle):
//!   `kp_w [A/turn] = Kp · 2π / (kt · g²)` and
//!   `kd_w [A/krpm] = Kd / (kt · g²) · 2π · 1000 / 60`.
//!   (`kt · g² = 2.025` on Solo-12: the spec's A/rad figure is `Kp / 2.025`.)
//!
//! Position offsets: with index-offset compensation on, a driver reports 0 at
//! its motor's index pulse; the per-robot [`Offsets`] file says which joint
//! angle that is.

use crate::protocol::{
    CommandPacket, DriverCommand, MotorCommand, SensorPacket, N_DRIVERS, N_MOTORS,
};
use engine::backend::JointCommand;
use engine::robot::{Joints, RobotModel, JOINT_NAMES, NJ};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::fmt;
use std::path::Path;

/// The embedded Solo-12 wiring.
pub const DEFAULT_WIRING: &str = include_str!("../data/solo12-wiring.toml");

/// rad/s per krpm.
pub const RAD_S_PER_KRPM: f64 = 2.0 * PI * 1000.0 / 60.0;

/// A bad wiring or offsets file: where, which key, what to change.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{source_name}: {key}{sep}{message}", sep = if key.is_empty() { "" } else { ": " })]
pub struct ConfigError {
    /// File path or "embedded".
    pub source_name: String,
    /// The offending key, or empty.
    pub key: String,
    /// What is wrong and what to do.
    pub message: String,
}

impl ConfigError {
    fn new(source: &str, key: impl Into<String>, message: impl Into<String>) -> Self {
        ConfigError {
            source_name: source.to_string(),
            key: key.into(),
            message: message.into(),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWiring {
    joints: BTreeMap<String, RawMotor>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMotor {
    motor: usize,
    reversed: bool,
}

/// Which motor drives each joint, and its polarity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wiring {
    /// Motor number (0..12, `2·driver + slot`) of each joint, joint order.
    pub motor: [usize; NJ],
    /// +1, or −1 where the motor is reversed, joint order.
    pub polarity: [f64; NJ],
    /// The joint each motor drives (inverse of `motor`).
    pub joint_of_motor: [usize; N_MOTORS],
}

impl Wiring {
    /// The embedded Solo-12 wiring.
    pub fn solo12() -> Wiring {
        Wiring::from_toml_str(DEFAULT_WIRING, "embedded wiring").expect("embedded wiring is valid")
    }

    /// Parse and validate a wiring file's text.
    pub fn from_toml_str(text: &str, source: &str) -> Result<Wiring, ConfigError> {
        let raw: RawWiring =
            toml::from_str(text).map_err(|e| ConfigError::new(source, "", e.to_string()))?;
        let mut motor = [usize::MAX; NJ];
        let mut polarity = [1.0; NJ];
        let mut joint_of_motor = [usize::MAX; N_MOTORS];
        for (name, m) in &raw.joints {
            let key = format!("joints.{name}");
            let j = JOINT_NAMES.iter().position(|n| n == name).ok_or_else(|| {
                ConfigError::new(
                    source,
                    &key,
                    format!("unknown joint; the joints are {}", JOINT_NAMES.join(", ")),
                )
            })?;
            if m.motor >= N_MOTORS {
                return Err(ConfigError::new(
                    source,
                    &key,
                    format!("motor {} does not exist: motors are 0..=11", m.motor),
                ));
            }
            if joint_of_motor[m.motor] != usize::MAX {
                return Err(ConfigError::new(
                    source,
                    &key,
                    format!(
                        "motor {} already drives {}: every motor drives one joint",
                        m.motor, JOINT_NAMES[joint_of_motor[m.motor]]
                    ),
                ));
            }
            motor[j] = m.motor;
            polarity[j] = if m.reversed { -1.0 } else { 1.0 };
            joint_of_motor[m.motor] = j;
        }
        if let Some(j) = motor.iter().position(|&m| m == usize::MAX) {
            return Err(ConfigError::new(
                source,
                format!("joints.{}", JOINT_NAMES[j]),
                "missing: every joint needs `{ motor = N, reversed = BOOL }`",
            ));
        }
        Ok(Wiring {
            motor,
            polarity,
            joint_of_motor,
        })
    }

    /// Driver and slot of joint `j`.
    #[inline]
    pub fn driver_slot(&self, j: usize) -> (usize, usize) {
        (self.motor[j] / 2, self.motor[j] % 2)
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOffsets {
    robot: Option<String>,
    offsets: BTreeMap<String, f64>,
}

/// Per-robot joint angles (rad) at each motor's index pulse, measured once by
/// `mpscript calibrate --measure` with the robot in its mechanical zero pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Offsets {
    /// rad, joint order.
    pub q_at_index: Joints,
}

impl Offsets {
    /// Parse an offsets file's text.
    pub fn from_toml_str(text: &str, source: &str) -> Result<Offsets, ConfigError> {
        let raw: RawOffsets =
            toml::from_str(text).map_err(|e| ConfigError::new(source, "", e.to_string()))?;
        let _ = raw.robot;
        let mut q = [f64::NAN; NJ];
        for (name, v) in &raw.offsets {
            let key = format!("offsets.{name}");
            let j = JOINT_NAMES
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| ConfigError::new(source, &key, "unknown joint name"))?;
            if !v.is_finite() {
                return Err(ConfigError::new(
                    source,
                    &key,
                    "must be a finite angle (rad)",
                ));
            }
            q[j] = *v;
        }
        if let Some(j) = q.iter().position(|v| v.is_nan()) {
            return Err(ConfigError::new(
                source,
                format!("offsets.{}", JOINT_NAMES[j]),
                "missing: measure the offsets again with `mpscript calibrate --measure`",
            ));
        }
        Ok(Offsets { q_at_index: q })
    }

    /// Read an offsets file.
    pub fn from_file(path: &Path) -> Result<Offsets, ConfigError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| {
            ConfigError::new(
                &name,
                "",
                format!("cannot read it ({e}); measure it with `mpscript calibrate --measure`"),
            )
        })?;
        Offsets::from_toml_str(&text, &name)
    }

    /// Read an offsets file (same as [`Offsets::from_file`]).
    pub fn load(path: &Path) -> Result<Offsets, ConfigError> {
        Offsets::from_file(path)
    }

    /// The file's text.
    pub fn to_toml(&self, robot: &str) -> String {
        let mut s = String::from(
            "# Joint angle (rad) at each motor's index pulse, measured by\n\
             # `mpscript calibrate --measure` with the robot in its mechanical zero pose.\n",
        );
        s.push_str(&format!("robot = {robot:?}\n\n[offsets]\n"));
        for (j, name) in JOINT_NAMES.iter().enumerate() {
            s.push_str(&format!("{name} = {:.9}\n", self.q_at_index[j]));
        }
        s
    }
}

impl fmt::Display for Offsets {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (j, name) in JOINT_NAMES.iter().enumerate() {
            write!(f, "{name} {:+.4} ", self.q_at_index[j])?;
        }
        Ok(())
    }
}

/// Joint ⇄ motor units for one robot and wiring.
#[derive(Clone, Copy, Debug)]
pub struct Conversion {
    pub wiring: Wiring,
    /// Gear ratio.
    pub gear: f64,
    /// Motor torque constant (N·m/A).
    pub kt: f64,
    /// Joint angle at motor position 0 (rad): the index offsets once
    /// compensation is on, else 0.
    pub offset: Joints,
}

/// Joint state decoded from a sensor packet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointReading {
    /// rad
    pub q: Joints,
    /// rad/s
    pub v: Joints,
    /// A, joint sign convention.
    pub current: Joints,
}

impl Conversion {
    /// From the robot description's actuator figures, no offsets.
    pub fn new(model: &RobotModel, wiring: Wiring) -> Conversion {
        Conversion {
            wiring,
            gear: model.actuator.gear,
            kt: model.actuator.kt,
            offset: [0.0; NJ],
        }
    }

    /// Motor turns per joint radian (unsigned).
    #[inline]
    pub fn turns_per_rad(&self) -> f64 {
        self.gear / (2.0 * PI)
    }

    /// Joint position (rad) → motor position (turns).
    #[inline]
    pub fn to_turns(&self, j: usize, q: f64) -> f64 {
        self.wiring.polarity[j] * (q - self.offset[j]) * self.turns_per_rad()
    }

    /// Motor position (turns) → joint position (rad).
    #[inline]
    pub fn from_turns(&self, j: usize, turns: f64) -> f64 {
        self.wiring.polarity[j] * turns / self.turns_per_rad() + self.offset[j]
    }

    /// Joint speed (rad/s) → motor speed (krpm).
    #[inline]
    pub fn to_krpm(&self, j: usize, v: f64) -> f64 {
        self.wiring.polarity[j] * v * self.gear / RAD_S_PER_KRPM
    }

    /// Motor speed (krpm) → joint speed (rad/s).
    #[inline]
    pub fn from_krpm(&self, j: usize, krpm: f64) -> f64 {
        self.wiring.polarity[j] * krpm * RAD_S_PER_KRPM / self.gear
    }

    /// `kt · gear²` (N·m per A per motor-rad·… = 2.025 on Solo-12).
    #[inline]
    fn k(&self) -> f64 {
        self.kt * self.gear * self.gear
    }

    /// Joint position gain (N·m/rad) → wire kp (A per motor turn).
    #[inline]
    pub fn to_kp_wire(&self, kp: f64) -> f64 {
        kp * 2.0 * PI / self.k()
    }

    /// Wire kp (A per motor turn) → joint position gain (N·m/rad).
    #[inline]
    pub fn from_kp_wire(&self, kp: f64) -> f64 {
        kp * self.k() / (2.0 * PI)
    }

    /// Joint velocity gain (N·m·s/rad) → wire kd (A per motor krpm).
    #[inline]
    pub fn to_kd_wire(&self, kd: f64) -> f64 {
        kd * RAD_S_PER_KRPM / self.k()
    }

    /// Wire kd (A per motor krpm) → joint velocity gain (N·m·s/rad).
    #[inline]
    pub fn from_kd_wire(&self, kd: f64) -> f64 {
        kd * self.k() / RAD_S_PER_KRPM
    }

    /// Fill the six driver blocks of `packet` from a joint command, mode word
    /// `mode` on every driver.
    ///
    /// # Real-time
    pub fn encode_command(&self, cmd: &JointCommand, mode: u16, packet: &mut CommandPacket) {
        for d in packet.drivers.iter_mut() {
            d.mode = mode;
        }
        for j in 0..NJ {
            let (d, s) = self.wiring.driver_slot(j);
            let pol = self.wiring.polarity[j];
            packet.drivers[d].set_motor(
                s,
                &MotorCommand {
                    position: self.to_turns(j, cmd.q[j]),
                    velocity: self.to_krpm(j, cmd.v[j]),
                    current: pol * cmd.i_ff[j],
                    kp: self.to_kp_wire(cmd.kp[j]),
                    kd: self.to_kd_wire(cmd.kd[j]),
                    saturation: cmd.i_max[j],
                },
            );
        }
    }

    /// The joint command the drivers will apply, read back from the wire
    /// integers (so it shows every rounding and clamping).
    ///
    /// # Real-time
    pub fn decode_command(&self, drivers: &[DriverCommand; N_DRIVERS]) -> JointCommand {
        let mut c = JointCommand::zero(0.0);
        for j in 0..NJ {
            let (d, s) = self.wiring.driver_slot(j);
            let m = drivers[d].motor(s);
            let pol = self.wiring.polarity[j];
            c.q[j] = self.from_turns(j, m.position);
            c.v[j] = self.from_krpm(j, m.velocity);
            c.i_ff[j] = pol * m.current;
            c.kp[j] = self.from_kp_wire(m.kp);
            c.kd[j] = self.from_kd_wire(m.kd);
            c.i_max[j] = m.saturation;
        }
        c
    }

    /// Joint positions, speeds and currents from a sensor packet.
    ///
    /// # Real-time
    pub fn decode_sensor(&self, s: &SensorPacket) -> JointReading {
        let mut r = JointReading {
            q: [0.0; NJ],
            v: [0.0; NJ],
            current: [0.0; NJ],
        };
        for j in 0..NJ {
            let (d, slot) = self.wiring.driver_slot(j);
            let b = &s.drivers[d];
            r.q[j] = self.from_turns(j, b.position_turns(slot));
            r.v[j] = self.from_krpm(j, b.velocity_krpm(slot));
            r.current[j] = self.wiring.polarity[j] * b.current_a(slot);
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::{q, DriverSensor};

    const SPEC_MOTOR: [usize; 12] = [0, 3, 2, 1, 5, 4, 6, 9, 8, 7, 11, 10];
    const SPEC_REVERSED: [bool; 12] = [
        false, true, true, true, false, false, false, true, true, true, false, false,
    ];

    #[test]
    fn embedded_wiring_is_the_spec_table() {
        let w = Wiring::solo12();
        for j in 0..NJ {
            assert_eq!(w.motor[j], SPEC_MOTOR[j], "{}", JOINT_NAMES[j]);
            assert_eq!(w.polarity[j] < 0.0, SPEC_REVERSED[j], "{}", JOINT_NAMES[j]);
            assert_eq!(w.joint_of_motor[w.motor[j]], j);
        }
        assert_eq!(w.driver_slot(1), (1, 1)); // FL_HFE = motor 3
        assert_eq!(w.driver_slot(11), (5, 0)); // HR_KFE = motor 10
    }

    #[test]
    fn bad_wiring_is_named() {
        let e = Wiring::from_toml_str(
            &DEFAULT_WIRING.replace("motor = 3,", "motor = 2,"),
            "w.toml",
        )
        .unwrap_err();
        assert!(e.message.contains("already drives"), "{e}");
        let e = Wiring::from_toml_str(&DEFAULT_WIRING.replace("motor = 3,", "motor = 12,"), "w")
            .unwrap_err();
        assert_eq!(e.key, "joints.FL_HFE");
        let e = Wiring::from_toml_str(
            &DEFAULT_WIRING.replace("FR_KFE = { motor = 4, reversed = false }", ""),
            "w",
        )
        .unwrap_err();
        assert_eq!(e.key, "joints.FR_KFE");
        assert!(
            e.to_string().starts_with("w: joints.FR_KFE: missing"),
            "{e}"
        );
    }

    #[test]
    fn spec_figures() {
        let m = RobotModel::default_model();
        let c = Conversion::new(&m, Wiring::solo12());
        // 1 N·m at the joint needs 4.44 A.
        assert!((1.0 / (c.kt * c.gear) - 4.444).abs() < 1e-3);
        // kp_motor[A/rad] = Kp / 2.025: the paper's 3.5 A/rad is the robot gain set.
        let robot = m.gain_sets["robot"];
        assert!((c.to_kp_wire(robot.kp) / (2.0 * PI) - 3.5).abs() < 1e-9);
        assert!((c.to_kd_wire(robot.kd) / RAD_S_PER_KRPM - 0.0375).abs() < 1e-9);
        // The default set fits the drivers' gain fields (kp Q11, kd Q10, u16).
        let (kp_max, kd_max) = (
            u16::MAX as f64 / (1u64 << crate::protocol::q::KP) as f64,
            u16::MAX as f64 / (1u64 << crate::protocol::q::KD) as f64,
        );
        assert!(c.to_kp_wire(m.gains.kp) <= kp_max, "{:?}", m.gains);
        assert!(c.to_kd_wire(m.gains.kd) <= kd_max, "{:?}", m.gains);
        // One joint radian is 9/2π motor turns; FL_HFE is reversed.
        assert!((c.to_turns(0, 1.0) - 9.0 / (2.0 * PI)).abs() < 1e-12);
        assert!((c.to_turns(1, 1.0) + 9.0 / (2.0 * PI)).abs() < 1e-12);
        // 10 rad/s at the joint = 90 rad/s at the motor = 0.859 krpm.
        assert!((c.to_krpm(5, 10.0) - 0.859_436_692_696_234_7).abs() < 1e-12);
        for j in 0..NJ {
            assert!((c.from_turns(j, c.to_turns(j, 0.7)) - 0.7).abs() < 1e-12);
            assert!((c.from_krpm(j, c.to_krpm(j, -3.0)) + 3.0).abs() < 1e-12);
        }
        assert!((c.from_kp_wire(c.to_kp_wire(7.0)) - 7.0).abs() < 1e-12);
        assert!((c.from_kd_wire(c.to_kd_wire(0.2)) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn encode_puts_each_joint_on_its_motor() {
        let m = RobotModel::default_model();
        let c = Conversion::new(&m, Wiring::solo12());
        let mut cmd = JointCommand::zero(12.0);
        for j in 0..NJ {
            cmd.q[j] = 0.01 * (j as f64 + 1.0);
            cmd.i_ff[j] = 0.5;
            cmd.kp[j] = 5.0;
            cmd.kd[j] = 0.1;
        }
        let mut p = CommandPacket::default();
        c.encode_command(&cmd, 0xF005, &mut p);
        for j in 0..NJ {
            let motor = SPEC_MOTOR[j];
            let pol = if SPEC_REVERSED[j] { -1.0 } else { 1.0 };
            let d = &p.drivers[motor / 2];
            let s = motor % 2;
            assert_eq!(d.mode, 0xF005);
            let turns = pol * cmd.q[j] * 9.0 / (2.0 * PI);
            assert_eq!(
                d.position[s],
                (turns * (1u64 << q::POSITION) as f64) as i32,
                "{j}"
            );
            assert_eq!(d.current[s], (pol * 0.5 * 1024.0) as i16);
            assert_eq!(d.kp[s], (5.0 * 2.0 * PI / 2.025 * 2048.0) as u16);
            assert_eq!(d.saturation[s], 96);
        }
        let back = c.decode_command(&p.drivers);
        for j in 0..NJ {
            assert!((back.q[j] - cmd.q[j]).abs() < 1e-6);
            assert!((back.kp[j] - 5.0).abs() < 1e-3);
            assert!((back.kd[j] - 0.1).abs() < 1e-3);
            assert_eq!(back.i_max[j], 12.0);
        }
        // Gains beyond the wire's range are reported clamped.
        let mut big = cmd;
        big.kp = [100.0; NJ];
        c.encode_command(&big, 0xF005, &mut p);
        let back = c.decode_command(&p.drivers);
        assert!((back.kp[0] - c.from_kp_wire(65535.0 / 2048.0)).abs() < 1e-9);
    }

    #[test]
    fn sensor_decodes_through_wiring_and_offsets() {
        let m = RobotModel::default_model();
        let mut c = Conversion::new(&m, Wiring::solo12());
        c.offset[1] = 0.3;
        let mut s = SensorPacket::default();
        // FL_HFE is motor 3: driver 1, slot 1, reversed.
        s.drivers[1] = DriverSensor {
            position: [0, 1 << 24],
            velocity: [0, 2048],
            current: [0, -1024],
            ..DriverSensor::default()
        };
        let r = c.decode_sensor(&s);
        assert!((r.q[1] - (0.3 - 2.0 * PI / 9.0)).abs() < 1e-12);
        assert!((r.v[1] + RAD_S_PER_KRPM / 9.0).abs() < 1e-12);
        assert_eq!(r.current[1], 1.0);
        assert_eq!(r.q[0], 0.0);
    }

    #[test]
    fn offsets_file_round_trip_and_errors() {
        let mut o = Offsets {
            q_at_index: [0.0; NJ],
        };
        for j in 0..NJ {
            o.q_at_index[j] = 0.1 * j as f64 - 0.5;
        }
        let text = o.to_toml("solo12");
        let back = Offsets::from_toml_str(&text, "o.toml").unwrap();
        for j in 0..NJ {
            assert!((back.q_at_index[j] - o.q_at_index[j]).abs() < 1e-9);
        }
        let e = Offsets::from_toml_str(&text.replace("HR_KFE", "HR_KNEE"), "o.toml").unwrap_err();
        assert_eq!(e.key, "offsets.HR_KNEE");
        let e = Offsets::from_toml_str(
            &text
                .lines()
                .filter(|l| !l.starts_with("FL_HAA"))
                .collect::<Vec<_>>()
                .join("\n"),
            "o.toml",
        )
        .unwrap_err();
        assert_eq!(e.key, "offsets.FL_HAA");
        assert!(e.message.contains("calibrate --measure"));
    }
}
