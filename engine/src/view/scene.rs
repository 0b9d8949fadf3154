//! What the 3D page draws, as compact JSON: the fixed [`scene`] (sizes and
//! the body's pose, from the robot description) once, then one [`Frame`]
//! per snapshot. The live stream and the report's replay send the same
//! messages (docs/view.md describes every field).

use crate::kinematics::leg_points;
use crate::log::TickFlags;
use crate::pose::Pose;
use crate::robot::{Joint, Joints, RobotModel, NJ};
use nalgebra::Isometry3;
use std::fmt::Write as _;

/// One picture of the platform: what a frame of the page shows.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Run time (s).
    pub t: f64,
    pub tick: u64,
    /// `track`, `hold`, `stop`, `safe`, … (the tick's state).
    pub state: &'static str,
    /// The segment's label ("" = none).
    pub segment: String,
    /// Measured joint positions (rad).
    pub q: Joints,
    /// Motor currents (A).
    pub current: Joints,
    /// The platform as measured (FK of `q`), relative to home (m, rad).
    pub estimate: [f64; 6],
    /// The script's target, relative to home (m, rad).
    pub target: [f64; 6],
}

/// `[x, y, z]` in mm (0.1 mm) and the unit quaternion `[x, y, z, w]` (1e-4).
fn push_pose(out: &mut String, iso: &Isometry3<f64>) {
    let t = iso.translation.vector * 1000.0;
    let q = iso.rotation.coords;
    let finite = t.iter().chain(q.iter()).all(|v| v.is_finite());
    if !finite {
        out.push_str("null");
        return;
    }
    let _ = write!(
        out,
        "[{:.1},{:.1},{:.1},{:.4},{:.4},{:.4},{:.4}]",
        t.x, t.y, t.z, q.x, q.y, q.z, q.w
    );
}

fn push_mm(out: &mut String, v: &[f64]) {
    out.push('[');
    for (i, x) in v.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        let _ = write!(out, "{:.1}", x * 1000.0);
    }
    out.push(']');
}

/// A JSON string literal (labels are user text).
pub fn json_string(out: &mut String, s: &str) {
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 || c == '<' || c == '>' || c == '&' => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
}

/// The fixed part of the scene, from the robot description: the trunk's
/// pose and size, the platform's, the payload block's (in P), the joint
/// names, their current limit and the home pose. Lengths in mm.
pub fn scene(model: &RobotModel) -> String {
    let mut s = String::from("{\"body\":{\"pose\":");
    push_pose(&mut s, &model.mount);
    s.push_str(",\"size\":");
    push_mm(&mut s, model.body_size.as_slice());
    s.push_str("},\"platform\":{\"size\":");
    push_mm(&mut s, model.platform.bounding_box.as_slice());
    s.push_str(",\"balls\":[");
    for (i, b) in model.platform.ball_joints.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        push_mm(&mut s, b.as_slice());
    }
    s.push_str("]},\"payload\":{\"size\":");
    push_mm(&mut s, model.payload.size.as_slice());
    s.push_str(",\"com\":");
    push_mm(&mut s, model.payload.com.as_slice());
    let _ = write!(s, ",\"mass\":{}", model.payload.mass);
    s.push_str("},\"home\":");
    push_pose(&mut s, &model.home.0);
    let _ = write!(
        s,
        ",\"current_limit\":{},\"joints\":[",
        model.actuator.current_limit
    );
    for j in 0..NJ {
        if j > 0 {
            s.push(',');
        }
        json_string(&mut s, Joint::from_index(j).name());
    }
    s.push_str("]}");
    s
}

impl Frame {
    /// The frame's JSON message: `legs` (per robot leg, the HAA, HFE, KFE
    /// and ball-joint centres in W through the robot's FK, mm), `plat` and
    /// `ghost` (the measured and the target pose of P in W), `cur` (A) and
    /// the labels. `wall_ms`, when given, is the sender's clock (ms since
    /// the Unix epoch) for latency measurements.
    pub fn json(&self, model: &RobotModel, wall_ms: Option<f64>) -> String {
        let mut s = String::with_capacity(640);
        let _ = write!(
            s,
            "{{\"t\":{:.3},\"tick\":{},\"state\":\"{}\",\"seg\":",
            self.t, self.tick, self.state
        );
        json_string(&mut s, &self.segment);
        s.push_str(",\"legs\":[");
        if self.q.iter().all(|v| v.is_finite()) {
            let pts = leg_points(model, &self.q);
            for (i, leg) in pts.iter().enumerate() {
                if i > 0 {
                    s.push(',');
                }
                let flat: Vec<f64> = leg.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
                push_mm(&mut s, &flat);
            }
        }
        s.push_str("],\"plat\":");
        push_pose(&mut s, &Pose::from_relative(&model.home, self.estimate).0);
        s.push_str(",\"ghost\":");
        push_pose(&mut s, &Pose::from_relative(&model.home, self.target).0);
        s.push_str(",\"cur\":[");
        for (j, c) in self.current.iter().enumerate() {
            if j > 0 {
                s.push(',');
            }
            if c.is_finite() {
                let _ = write!(s, "{c:.2}");
            } else {
                s.push_str("null");
            }
        }
        s.push(']');
        if let Some(w) = wall_ms {
            let _ = write!(s, ",\"wall\":{w:.3}");
        }
        s.push('}');
        s
    }
}

/// The state's name in a frame, from a log row's flags (the live
/// stream uses the control phase's own name).
pub fn state_of_flags(flags: TickFlags) -> &'static str {
    if flags.intersects(TickFlags::SAFE) {
        "safe"
    } else if flags.intersects(TickFlags::STOPPING) {
        "stopping"
    } else if flags.intersects(TickFlags::HOLD) {
        "hold"
    } else if flags.intersects(TickFlags::PARK) {
        "park"
    } else if flags.intersects(TickFlags::APPROACH) {
        "approach"
    } else if flags.intersects(TickFlags::IDLE) {
        "idle"
    } else if flags.intersects(TickFlags::PAUSED) {
        "paused"
    } else {
        "track"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::inverse;

    #[test]
    fn a_frame_draws_the_legs_to_the_platforms_ball_joints() {
        let model = RobotModel::default_model();
        let rel = [0.01, 0.0, -0.005, 0.0, 0.05, 0.0];
        let pose = Pose::from_relative(&model.home, rel);
        let q = inverse(&model, &pose).unwrap();
        let f = Frame {
            t: 1.5,
            tick: 1500,
            state: "track",
            segment: "a \"wave\"".into(),
            q,
            current: [1.0; NJ],
            estimate: rel,
            target: rel,
        };
        let json = f.json(&model, None);
        assert!(json.starts_with(
            "{\"t\":1.500,\"tick\":1500,\"state\":\"track\",\"seg\":\"a \\\"wave\\\"\""
        ));
        // each leg's last point is its corner's ball joint carried by the pose
        let pts = leg_points(&model, &q);
        for (i, leg) in model.legs.iter().enumerate() {
            let ball = pose.transform(&leg.ball_in_platform);
            assert!((pts[i][3] - ball).norm() < 1e-9, "leg {i}");
            // HAA is fixed in W whatever the joints
            assert!((pts[i][0] - leg.haa_world).norm() < 1e-12, "leg {i} HAA");
        }
        let foot = pts[0][3] * 1000.0;
        assert!(json.contains(&format!("{:.1},{:.1},{:.1}]", foot.x, foot.y, foot.z)));
        assert!(scene(&model).contains("\"current_limit\":12"));
    }
}
