//! Platform poses.
//!
//! A [`Pose`] is the position and orientation of the platform frame P in the
//! world frame W, stored as an `Isometry3<f64>` in SI units. Orientation is
//! written as Euler angles `roll, pitch, yaw` about the **fixed** x, y, z axes
//! in that order: `R = Rz(yaw) · Ry(pitch) · Rx(roll)` (scipy's
//! `from_euler('xyz')`, nalgebra's `Rotation3::from_euler_angles`).
//!
//! Scripts speak poses *relative to home* in millimetres and degrees; the
//! engine converts once with [`Pose::from_relative_mm_deg`] and works in SI.
//! A relative pose `o` becomes the absolute pose `home · o`: the offset's
//! translation is expressed in the home frame, and its rotation is applied
//! about the platform centre.
//!
//! ```
//! use engine::pose::Pose;
//! let home = Pose::from_coords([0.0, 0.0, 0.25, 0.0, 0.0, 0.0]);
//! let p = Pose::from_relative_mm_deg(&home, [0.0, 0.0, 10.0, 0.0, 0.0, 5.0]);
//! assert!((p.coords()[2] - 0.26).abs() < 1e-12);
//! let back = p.relative_mm_deg(&home);
//! assert!((back[5] - 5.0).abs() < 1e-9);
//! ```

use crate::units::{coords_from_si, coords_to_si};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// The names of the pose coordinates, in order: translations `x, y, z`
/// (scripts: mm), rotations `roll, pitch, yaw` (scripts: degrees).
pub const AXES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

/// Pose coordinates `[x, y, z, roll, pitch, yaw]` (m and rad unless a name says otherwise).
pub type Coords = [f64; 6];

/// A pose with its coordinate rates and accelerations: the state of a motion
/// at one instant, whoever makes it — a motion's sample, a setpoint
/// ([`crate::stream::Setpoint::state`]), the safety filter's output, the
/// ramps and moves the control tick makes up itself, an offset added to one
/// of them (a rejoin's, the tare's dither).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct State {
    /// Pose offset from home (m, rad).
    pub p: Coords,
    /// Coordinate rates (m/s, rad/s).
    pub v: Coords,
    /// Coordinate accelerations (m/s², rad/s²).
    pub a: Coords,
}

impl State {
    /// At rest at `p`.
    ///
    /// # Real-time
    pub fn rest(p: Coords) -> State {
        State {
            p,
            ..State::default()
        }
    }

    /// The state `dt` later at constant acceleration (a state already
    /// reached, moved on by one sample).
    ///
    /// # Real-time
    pub fn advanced(&self, dt: f64) -> State {
        State {
            p: std::array::from_fn(|i| self.p[i] + self.v[i] * dt + 0.5 * self.a[i] * dt * dt),
            v: std::array::from_fn(|i| self.v[i] + self.a[i] * dt),
            a: self.a,
        }
    }

    /// Add an offset (a rejoin blend's, the tare's dither) to this state.
    ///
    /// # Real-time
    pub fn add(&mut self, offset: &State) {
        for i in 0..6 {
            self.p[i] += offset.p[i];
            self.v[i] += offset.v[i];
            self.a[i] += offset.a[i];
        }
    }
}

/// A platform pose: P in W, SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose(pub Isometry3<f64>);

impl Pose {
    /// The identity pose (P = W).
    pub fn identity() -> Self {
        Pose(Isometry3::identity())
    }

    /// From `[x, y, z, roll, pitch, yaw]` in m and rad.
    pub fn from_coords(c: Coords) -> Self {
        let rot = UnitQuaternion::from_euler_angles(c[3], c[4], c[5]);
        Pose(Isometry3::from_parts(
            Translation3::new(c[0], c[1], c[2]),
            rot,
        ))
    }

    /// `[x, y, z, roll, pitch, yaw]` in m and rad (angles in (−π, π]).
    pub fn coords(&self) -> Coords {
        let t = self.0.translation.vector;
        let (r, p, y) = self.0.rotation.euler_angles();
        [t.x, t.y, t.z, r, p, y]
    }

    /// The absolute pose of an offset relative to `home` (offset in m and rad).
    pub fn from_relative(home: &Pose, offset: Coords) -> Self {
        Pose(home.0 * Pose::from_coords(offset).0)
    }

    /// This pose as an offset relative to `home`, in m and rad.
    pub fn relative(&self, home: &Pose) -> Coords {
        Pose(home.0.inverse() * self.0).coords()
    }

    /// The absolute pose of an offset relative to `home` given in mm and degrees.
    pub fn from_relative_mm_deg(home: &Pose, offset: Coords) -> Self {
        Self::from_relative(home, coords_to_si(offset))
    }

    /// This pose relative to `home`, in mm and degrees.
    pub fn relative_mm_deg(&self, home: &Pose) -> Coords {
        coords_from_si(self.relative(home))
    }

    /// Position of P's origin in W (m).
    pub fn position(&self) -> Vector3<f64> {
        self.0.translation.vector
    }

    /// Rotation matrix of P in W.
    pub fn rotation(&self) -> Matrix3<f64> {
        *self.0.rotation.to_rotation_matrix().matrix()
    }

    /// Transform a point given in P into W.
    pub fn transform(&self, p_in_p: &Vector3<f64>) -> Vector3<f64> {
        self.0.rotation * p_in_p + self.0.translation.vector
    }

    /// Every coordinate finite.
    pub fn is_finite(&self) -> bool {
        self.coords().iter().all(|v| v.is_finite())
    }

    /// Linear interpolation of position and spherical interpolation of
    /// orientation, `s` in [0, 1].
    pub fn interpolate(&self, other: &Pose, s: f64) -> Pose {
        Pose(self.0.lerp_slerp(&other.0, s))
    }

    /// Rotation of `angle_rad` about `axis` (unit) through the point `pivot`
    /// (in the platform frame), as an offset: translation `c − R·c`.
    pub fn about_pivot(rot: Rotation3<f64>, pivot: Vector3<f64>) -> Pose {
        let t = pivot - rot * pivot;
        Pose(Isometry3::from_parts(
            Translation3::from(t),
            UnitQuaternion::from_rotation_matrix(&rot),
        ))
    }
}

/// Maps Euler-angle rates `[droll, dpitch, dyaw]` at angles `[roll, pitch, yaw]`
/// to the angular velocity ω in the fixed (world) frame:
/// `ω = Rz Ry ex·droll + Rz ey·dpitch + ez·dyaw`.
pub fn euler_rate_matrix(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    let _ = roll;
    euler_rate_matrix_sc(pitch.sin_cos(), yaw.sin_cos())
}

/// [`euler_rate_matrix`] from the sine and cosine of pitch and of yaw.
#[inline]
pub(crate) fn euler_rate_matrix_sc((sp, cp): (f64, f64), (sy, cy): (f64, f64)) -> Matrix3<f64> {
    Matrix3::new(
        cy * cp,
        -sy,
        0.0, //
        sy * cp,
        cy,
        0.0, //
        -sp,
        0.0,
        1.0,
    )
}

/// Twist `[vx, vy, vz, ωx, ωy, ωz]` (world frame, velocity of P's origin) from
/// pose-coordinate rates at coordinates `c`.
pub fn coord_rates_to_twist(c: &Coords, dc: &Coords) -> [f64; 6] {
    let e = euler_rate_matrix(c[3], c[4], c[5]);
    let w = e * Vector3::new(dc[3], dc[4], dc[5]);
    [dc[0], dc[1], dc[2], w.x, w.y, w.z]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_advances_at_constant_acceleration() {
        let s = State {
            p: [1.0, 0.0, 0.0, 0.0, 0.0, 0.5],
            v: [0.5, 0.0, 0.0, 0.0, 0.0, -1.0],
            a: [2.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        };
        let n = s.advanced(0.1);
        assert!((n.p[0] - (1.0 + 0.05 + 0.01)).abs() < 1e-15, "{:?}", n.p);
        assert!((n.p[5] - 0.4).abs() < 1e-15 && (n.v[0] - 0.7).abs() < 1e-15);
        assert_eq!((n.v[5], n.a), (-1.0, s.a));
    }

    #[test]
    fn euler_convention_is_fixed_xyz() {
        let (r, p, y) = (0.3, -0.2, 0.7);
        let pose = Pose::from_coords([0.0, 0.0, 0.0, r, p, y]);
        let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), y);
        let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), p);
        let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), r);
        let expect = (rz * ry * rx).into_inner();
        assert!((pose.rotation() - expect).norm() < 1e-14);
        let c = pose.coords();
        assert!((c[3] - r).abs() < 1e-12 && (c[4] - p).abs() < 1e-12 && (c[5] - y).abs() < 1e-12);
    }

    #[test]
    fn relative_round_trip() {
        let home = Pose::from_coords([0.0, 0.0, 0.25, 0.0, 0.0, 0.0]);
        let off = [0.01, -0.02, 0.03, 0.1, 0.2, -0.3];
        let abs = Pose::from_relative(&home, off);
        let back = abs.relative(&home);
        for i in 0..6 {
            assert!((back[i] - off[i]).abs() < 1e-12);
        }
        assert!((abs.position().z - 0.28).abs() < 1e-12);
    }

    #[test]
    fn pivot_rotation_keeps_pivot_fixed() {
        let c = Vector3::new(0.0, 0.0, 0.05);
        let rot = Rotation3::from_axis_angle(&Vector3::x_axis(), 0.3);
        let off = Pose::about_pivot(rot, c);
        assert!((off.transform(&c) - c).norm() < 1e-15);
    }

    #[test]
    fn euler_rates_match_finite_difference() {
        let c = [0.0, 0.0, 0.0, 0.2, -0.4, 0.9];
        let dc = [0.0, 0.0, 0.0, 0.3, 0.5, -0.7];
        let h = 1e-6;
        let mut c2 = c;
        for i in 3..6 {
            c2[i] += dc[i] * h;
        }
        let r1 = Pose::from_coords(c).0.rotation;
        let r2 = Pose::from_coords(c2).0.rotation;
        let w_fd = (r2 * r1.inverse()).scaled_axis() / h;
        let tw = coord_rates_to_twist(&c, &dc);
        let w = Vector3::new(tw[3], tw[4], tw[5]);
        assert!((w - w_fd).norm() < 1e-5, "{w} vs {w_fd}");
    }
}
