//! `waypoints`: quintic Hermite segments through timed poses, the knot
//! velocities by [`WaypointShape`].

use super::super::profile::quintic;
use super::{Coords, Kin, Motion, MotionError, Primitive};
use std::sync::Arc;

/// Through waypoints, each reached after its segment time, with smooth
/// blends (quintic Hermite segments; the knot velocities by `shape`).
#[derive(Clone, Debug, PartialEq)]
pub struct Waypoints {
    /// Start pose (`None`: where the motion starts).
    pub from: Option<Coords>,
    /// Waypoints and the time to reach each from the previous (s).
    pub points: Arc<Vec<(Coords, f64)>>,
    /// How the velocity at an inner waypoint is chosen.
    pub shape: WaypointShape,
}

impl Primitive for Waypoints {
    fn duration(&self) -> f64 {
        self.points.iter().map(|p| p.1).sum()
    }

    fn name(&self) -> String {
        format!("waypoints({} points)", self.points.len())
    }

    fn eval(&self, t: f64) -> Result<Kin, MotionError> {
        Ok(waypoints_eval(
            self.from.unwrap_or_default(),
            &self.points,
            self.shape,
            t,
        ))
    }

    fn bind(&self, from: Coords) -> Option<Motion> {
        self.from.is_none().then(|| {
            Motion::prim(Waypoints {
                from: Some(from),
                ..self.clone()
            })
        })
    }
}

/// How `waypoints` chooses the velocity at an inner waypoint, per coordinate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum WaypointShape {
    /// Shape-preserving: zero where the coordinate turns round at the
    /// waypoint (or is flat on one side), else the Catmull-Rom slope bounded
    /// to twice the smaller neighbouring secant. A quintic Hermite segment
    /// with zero knot accelerations and both end slopes within [0, 2] ×
    /// its secant is monotone, so no coordinate leaves the range of the two
    /// waypoints it runs between: no overshoot.
    #[default]
    Monotone,
    /// Catmull-Rom: `(P[i+1] − P[i−1]) / (t[i+1] − t[i−1])`, smoother
    /// through turns, but it overshoots where a coordinate turns round or
    /// stops.
    CatmullRom,
}

/// The most a monotone knot slope may be, in units of the smaller
/// neighbouring secant (see [`WaypointShape::Monotone`]).
const MONOTONE_SLOPE_BOUND: f64 = 2.0;

fn waypoints_eval(
    from: Coords,
    points: &[(Coords, f64)],
    shape: WaypointShape,
    t: f64,
) -> Kin {
    // Knots: the start, then each waypoint; knot times are cumulative.
    let n = points.len();
    if n == 0 {
        return Kin::rest(from);
    }
    let knot = |i: usize| if i == 0 { from } else { points[i - 1].0 };
    let mut times = Vec::with_capacity(n + 1);
    times.push(0.0);
    for p in points {
        times.push(times.last().copied().unwrap_or(0.0) + p.1);
    }
    let vel = |i: usize| -> Coords {
        if i == 0 || i == n {
            [0.0; 6]
        } else {
            let (a, p, b) = (knot(i - 1), knot(i), knot(i + 1));
            let dt = times[i + 1] - times[i - 1];
            let (h0, h1) = (times[i] - times[i - 1], times[i + 1] - times[i]);
            std::array::from_fn(|j| {
                let catmull_rom = (b[j] - a[j]) / dt;
                match shape {
                    WaypointShape::CatmullRom => catmull_rom,
                    WaypointShape::Monotone => {
                        let (d0, d1) = ((p[j] - a[j]) / h0, (b[j] - p[j]) / h1);
                        if d0 * d1 <= 0.0 {
                            0.0
                        } else {
                            let bound = MONOTONE_SLOPE_BOUND * d0.abs().min(d1.abs());
                            catmull_rom.clamp(-bound, bound)
                        }
                    }
                }
            })
        }
    };
    let mut seg = n - 1;
    for i in 0..n {
        if t < times[i + 1] {
            seg = i;
            break;
        }
    }
    let (t0, t1) = (times[seg], times[seg + 1]);
    let (p0, p1, v0, v1) = (knot(seg), knot(seg + 1), vel(seg), vel(seg + 1));
    let mut k = Kin::default();
    for j in 0..6 {
        let (p, v, a) = quintic((p0[j], v0[j], 0.0), (p1[j], v1[j], 0.0), t1 - t0, t - t0);
        k.p[j] = p;
        k.v[j] = v;
        k.a[j] = a;
    }
    k
}
