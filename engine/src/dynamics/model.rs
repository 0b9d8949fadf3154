//! [`Dynamics`]: the mass model of the machine, precomputed once from the
//! robot description, off the real-time path.

use super::body::Body;
use crate::robot::{RobotModel, NJ};
use nalgebra::{Matrix3, Vector3};

/// One leg's chain in the robot frame: joint axes and offsets at zero
/// angles, the three moving bodies in their link frames.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LegDyn {
    /// Joint axes HAA, HFE, KFE (unit, robot frame at zero angles).
    pub axes: [Vector3<f64>; 3],
    /// Origin of link k in the frame of link k − 1: the HAA position from
    /// the body origin, the HFE offset, the KFE offset (m).
    pub origins: [Vector3<f64>; 3],
    /// Ball-joint centre in the lower-leg frame (m).
    pub foot: Vector3<f64>,
    /// Shoulder, upper leg, lower leg with the foot merged in.
    pub bodies: [Body; 3],
    /// The ball-joint centre of the leg's corner, in P (m).
    pub ball: Vector3<f64>,
}

/// The closed chain's mass model and everything its per-sample methods need.
///
/// Built once with [`Dynamics::new`] (it keeps its own copy of the robot
/// description for the IK); every method is then allocation-free.
/// Joint vectors are in the robot's joint order; platform coordinates
/// `p = [x, y, z, roll, pitch, yaw]` relative to home (m, rad), with their
/// rates `v` and accelerations `a`, exactly as `stream::Setpoint` carries them.
#[derive(Clone, Debug)]
pub struct Dynamics {
    pub(crate) model: RobotModel,
    pub(crate) legs: [LegDyn; 4],
    /// The platform alone, in P.
    pub(crate) platform: Body,
    /// The payload block, in P (mass 0 when there is none).
    pub(crate) payload: Body,
    /// Platform and payload as one body, in P.
    pub(crate) carried: Body,
    /// Gravity in W and in the robot frame (m/s²).
    pub(crate) gravity_w: Vector3<f64>,
    pub(crate) gravity_r: Vector3<f64>,
    /// Robot frame → W.
    pub(crate) mount_r: Matrix3<f64>,
    pub(crate) mount_t: Vector3<f64>,
    /// Home orientation (P at home in W).
    pub(crate) home_r: Matrix3<f64>,
    /// kt · gear (N·m/A) and the current limit (A).
    pub(crate) torque_per_amp: f64,
    pub(crate) current_limit: f64,
}

impl Dynamics {
    /// The dynamics of `model` (take `model.with_payload(kg)` for a payload).
    pub fn new(model: &RobotModel) -> Dynamics {
        let legs = model.legs.each_ref().map(|l| {
            let links = model.leg_links(l.name);
            let zero = Vector3::zeros();
            LegDyn {
                axes: [
                    l.haa_axis.into_inner(),
                    l.hfe_axis.into_inner(),
                    l.kfe_axis.into_inner(),
                ],
                origins: [l.haa_position, l.hfe_offset, l.kfe_offset],
                foot: l.foot_offset,
                bodies: [
                    Body::from_inertial(&links.shoulder, &zero),
                    Body::from_inertial(&links.upper_leg, &zero),
                    Body::from_inertial(&links.lower_leg, &zero)
                        .combined(&Body::from_inertial(&links.foot, &l.foot_offset)),
                ],
                ball: l.ball_in_platform,
            }
        });
        let pf = &model.platform;
        let platform = Body::principal(pf.mass, pf.com, pf.inertia);
        let pl = &model.payload;
        let payload = if pl.mass > 0.0 {
            Body::principal(pl.mass, pl.com, pl.inertia())
        } else {
            Body::zero()
        };
        let mount_r = model.mount.rotation.to_rotation_matrix().into_inner();
        let gravity_w = Vector3::new(0.0, 0.0, -model.gravity);
        Dynamics {
            model: model.clone(),
            legs,
            platform,
            payload,
            carried: platform.combined(&payload),
            gravity_w,
            gravity_r: mount_r.transpose() * gravity_w,
            mount_r,
            mount_t: model.mount.translation.vector,
            home_r: model.home.rotation(),
            torque_per_amp: model.actuator.torque_per_amp(),
            current_limit: model.actuator.current_limit,
        }
    }

    /// The robot description this was built from.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// Platform and payload as one rigid body, in P.
    pub fn carried(&self) -> &Body {
        &self.carried
    }

    /// The payload block alone, in P.
    pub fn payload(&self) -> &Body {
        &self.payload
    }

    /// The payload block with mass `kg` instead (its centre of mass and
    /// size kept; its inertia scales with the mass): the tare's estimate
    /// taken into the feed-forward (`--payload auto`).
    ///
    /// # Real-time
    /// No allocation.
    pub fn set_payload_mass(&mut self, kg: f64) {
        let pl = &mut self.model.payload;
        pl.mass = kg.max(0.0);
        self.payload = if pl.mass > 0.0 {
            Body::principal(pl.mass, pl.com, pl.inertia())
        } else {
            Body::zero()
        };
        self.carried = self.platform.combined(&self.payload);
    }

    /// Motor currents for joint torques: `τ / (kt · gear)` (A).
    ///
    /// # Real-time
    /// No allocation.
    pub fn currents(&self, tau: &[f64; NJ]) -> [f64; NJ] {
        tau.map(|t| t / self.torque_per_amp)
    }
}
