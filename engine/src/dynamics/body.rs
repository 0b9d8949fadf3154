//! Rigid-body mass properties: mass, centre of mass and inertia about it,
//! in the body's own frame, and how two bodies fixed together combine.

use crate::robot::Inertial;
use nalgebra::{Matrix3, Vector3};

/// Mass properties of a rigid body in its frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Body {
    /// kg
    pub mass: f64,
    /// Centre of mass in the body frame (m).
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, body axes (kg·m²).
    pub inertia: Matrix3<f64>,
}

/// `|d|² I − d dᵀ`: the parallel-axis term of a unit mass at `d`.
#[inline]
pub(crate) fn parallel_axis(d: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::identity() * d.norm_squared() - d * d.transpose()
}

/// The six independent entries of a symmetric inertia (kg·m²), in the
/// order `[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]` (the identification regressor's,
/// `θ[4..10]`).
#[inline]
pub(crate) fn inertia_entries(i: &Matrix3<f64>) -> [f64; 6] {
    [
        i[(0, 0)],
        i[(1, 1)],
        i[(2, 2)],
        i[(0, 1)],
        i[(0, 2)],
        i[(1, 2)],
    ]
}

/// The symmetric inertia of its six entries in [`inertia_entries`]' order.
#[inline]
pub(crate) fn inertia_from_entries(e: &[f64; 6]) -> Matrix3<f64> {
    let [xx, yy, zz, xy, xz, yz] = *e;
    Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
}

impl Body {
    /// No mass.
    pub fn zero() -> Body {
        Body {
            mass: 0.0,
            com: Vector3::zeros(),
            inertia: Matrix3::zeros(),
        }
    }

    /// From a link inertial of the description, placed at `offset` in the
    /// body frame (the foot sits at the ball-joint centre of the lower leg).
    pub fn from_inertial(i: &Inertial, offset: &Vector3<f64>) -> Body {
        Body {
            mass: i.mass,
            com: i.com + offset,
            inertia: i.inertia,
        }
    }

    /// From principal moments along the frame's axes.
    pub fn principal(mass: f64, com: Vector3<f64>, moments: Vector3<f64>) -> Body {
        Body {
            mass,
            com,
            inertia: Matrix3::from_diagonal(&moments),
        }
    }

    /// The two bodies fixed together (same frame).
    pub fn combined(&self, other: &Body) -> Body {
        let mass = self.mass + other.mass;
        if mass <= 0.0 {
            return Body::zero();
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let inertia = self.inertia
            + parallel_axis(&(self.com - com)) * self.mass
            + other.inertia
            + parallel_axis(&(other.com - com)) * other.mass;
        Body { mass, com, inertia }
    }

    /// Inertia about the frame's origin (kg·m²).
    pub fn inertia_about_origin(&self) -> Matrix3<f64> {
        self.inertia + parallel_axis(&self.com) * self.mass
    }
}
