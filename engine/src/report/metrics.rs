//! The numbers of a report: tracking errors, joint errors, currents, lag and
//! loop timing, computed from columnar log data.
//!
//! - [`PoseErrors`]: RMSE per axis (x, y, z in mm; roll, pitch, yaw in deg)
//!   and the two means, as the paper's tables; angle errors are wrapped to
//!   (−180°, 180°]. Rows where either side is not finite are skipped.
//! - [`segments`]: maximal runs of rows with the same non-empty label.
//! - [`lag`]: the delay (whole samples) that maximises the normalised
//!   cross-correlation of target and estimate, per moving axis.
//! - [`CurrentStats`], [`Timing`]: peak/RMS current, time at the current
//!   limit, and statistics of the loop's period error and compute time.

use crate::log::TickFlags;
use crate::robot::NJ;
pub use crate::units::axis_error;

/// Axis names of pose coordinates.
pub use crate::pose::AXES;
/// Units of pose coordinates in the log and the tables.
pub const AXIS_UNITS: [&str; 6] = ["mm", "mm", "mm", "deg", "deg", "deg"];

/// RMSE per pose axis (mm, mm, mm, deg, deg, deg).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseErrors {
    pub rmse: [f64; 6],
    /// Rows that entered the sums.
    pub samples: usize,
}

impl PoseErrors {
    /// Mean of the x, y, z RMSE (mm).
    pub fn mean_translation(&self) -> f64 {
        (self.rmse[0] + self.rmse[1] + self.rmse[2]) / 3.0
    }
    /// Mean of the roll, pitch, yaw RMSE (deg).
    pub fn mean_rotation(&self) -> f64 {
        (self.rmse[3] + self.rmse[4] + self.rmse[5]) / 3.0
    }
}

/// RMSE of `actual − target` per axis over rows `range`.
pub fn pose_errors(
    target: &[Vec<f64>; 6],
    actual: &[Vec<f64>; 6],
    range: std::ops::Range<usize>,
) -> PoseErrors {
    let mut sum = [0.0; 6];
    let mut n = 0usize;
    for i in range {
        let ok = (0..6).all(|a| target[a][i].is_finite() && actual[a][i].is_finite());
        if !ok {
            continue;
        }
        n += 1;
        for a in 0..6 {
            let e = axis_error(a, actual[a][i], target[a][i]);
            sum[a] += e * e;
        }
    }
    let rmse = if n == 0 {
        [f64::NAN; 6]
    } else {
        sum.map(|s| (s / n as f64).sqrt())
    };
    PoseErrors { rmse, samples: n }
}

/// A labelled stretch of the run.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    /// Label name (with `#2`, `#3` … when a label comes back later).
    pub name: String,
    /// First row and one past the last.
    pub start: usize,
    pub end: usize,
    /// Time of the first and last row (s).
    pub t0: f64,
    pub t1: f64,
    pub errors: PoseErrors,
}

/// The labelled segments of a run: maximal runs of rows with one label id.
pub fn segments(
    labels: &[u32],
    names: &[String],
    t: &[f64],
    target: &[Vec<f64>; 6],
    actual: &[Vec<f64>; 6],
) -> Vec<Segment> {
    let mut out = Vec::new();
    let mut seen = vec![0usize; names.len()];
    let mut i = 0;
    while i < labels.len() {
        let id = labels[i];
        let mut j = i + 1;
        while j < labels.len() && labels[j] == id {
            j += 1;
        }
        if id != 0 {
            let k = id as usize;
            seen[k] += 1;
            let name = if seen[k] == 1 {
                names[k].clone()
            } else {
                format!("{} #{}", names[k], seen[k])
            };
            out.push(Segment {
                name,
                start: i,
                end: j,
                t0: t[i],
                t1: t[j - 1],
                errors: pose_errors(target, actual, i..j),
            });
        }
        i = j;
    }
    out
}

/// The paper's B1 row: each axis's RMSE over the segment where that axis's
/// target moves most (its "own run"). `None` with fewer than two segments.
pub fn own_segment_errors(
    segs: &[Segment],
    target: &[Vec<f64>; 6],
) -> Option<([f64; 6], [String; 6])> {
    if segs.len() < 2 {
        return None;
    }
    let mut rmse = [f64::NAN; 6];
    let mut which: [String; 6] = Default::default();
    for a in 0..6 {
        let mut best = (0.0, None);
        for s in segs {
            let sd = std_dev(&target[a][s.start..s.end]);
            if sd > best.0 {
                best = (sd, Some(s));
            }
        }
        if let (sd, Some(s)) = best {
            if sd > 1e-9 {
                rmse[a] = s.errors.rmse[a];
                which[a] = s.name.clone();
            }
        }
    }
    Some((rmse, which))
}

fn std_dev(x: &[f64]) -> f64 {
    let v: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    if v.len() < 2 {
        return 0.0;
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt()
}

/// Joint-angle RMSE `q − q_ref` per joint (deg).
pub fn joint_rmse_deg(q_ref: &[Vec<f64>; NJ], q: &[Vec<f64>; NJ]) -> [f64; NJ] {
    std::array::from_fn(|j| {
        let (mut s, mut n) = (0.0, 0usize);
        for (a, b) in q_ref[j].iter().zip(&q[j]) {
            if a.is_finite() && b.is_finite() {
                let e = (b - a).to_degrees();
                s += e * e;
                n += 1;
            }
        }
        if n == 0 {
            f64::NAN
        } else {
            (s / n as f64).sqrt()
        }
    })
}

/// Motor current statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct CurrentStats {
    /// Largest |i| per motor (A).
    pub peak: [f64; NJ],
    /// RMS current per motor (A).
    pub rms: [f64; NJ],
    /// Time with |i| at the current limit (within 0.1 %) per motor (s).
    pub time_at_limit: [f64; NJ],
    /// The limit used (A).
    pub limit: f64,
    /// Time with the `saturated` flag set (s).
    pub saturated_flag_time: f64,
}

/// Current statistics with the actuator's `limit` (A), sample period `dt` (s).
pub fn current_stats(
    current: &[Vec<f64>; NJ],
    flags: &[TickFlags],
    limit: f64,
    dt: f64,
) -> CurrentStats {
    let mut peak = [0.0; NJ];
    let mut rms = [0.0; NJ];
    let mut at = [0.0; NJ];
    for j in 0..NJ {
        let (mut s, mut n, mut k) = (0.0, 0usize, 0usize);
        for &i in &current[j] {
            if !i.is_finite() {
                continue;
            }
            peak[j] = f64::max(peak[j], i.abs());
            s += i * i;
            n += 1;
            if i.abs() >= limit * 0.999 {
                k += 1;
            }
        }
        rms[j] = if n > 0 {
            (s / n as f64).sqrt()
        } else {
            f64::NAN
        };
        at[j] = k as f64 * dt;
    }
    let sat = flags
        .iter()
        .filter(|f| f.intersects(TickFlags::SATURATED))
        .count();
    CurrentStats {
        peak,
        rms,
        time_at_limit: at,
        limit,
        saturated_flag_time: sat as f64 * dt,
    }
}

/// Tracking lag per axis (s): positive when the estimate trails the target.
/// `None` for an axis whose target does not move.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lag {
    pub per_axis: [Option<f64>; 6],
    /// Largest lag over the moving axes (s) and its axis.
    pub max: Option<(usize, f64)>,
    /// The search window (s): lags are searched in ±window.
    pub window: f64,
}

/// Tracking lag by normalised cross-correlation, searched within ±`window` s.
pub fn lag(target: &[Vec<f64>; 6], actual: &[Vec<f64>; 6], dt: f64, window: f64) -> Lag {
    let mut per_axis = [None; 6];
    let n = target[0].len();
    let max_k = ((window / dt).round() as usize).min(n / 4);
    for a in 0..6 {
        let x = &target[a];
        let y = &actual[a];
        if std_dev(x) < 1e-6 || x.iter().chain(y.iter()).any(|v| !v.is_finite()) {
            continue;
        }
        if let Some(k) = best_shift(x, y, max_k) {
            per_axis[a] = Some(k as f64 * dt);
        }
    }
    let max = per_axis
        .iter()
        .enumerate()
        .filter_map(|(a, l)| l.map(|l| (a, l)))
        .max_by(|p, q| p.1.abs().total_cmp(&q.1.abs()));
    Lag {
        per_axis,
        max,
        window,
    }
}

/// The shift k in [−max_k, max_k] maximising corr(x[i], y[i + k]).
fn best_shift(x: &[f64], y: &[f64], max_k: usize) -> Option<isize> {
    let n = x.len();
    let mx = x.iter().sum::<f64>() / n as f64;
    let my = y.iter().sum::<f64>() / n as f64;
    let xc: Vec<f64> = x.iter().map(|v| v - mx).collect();
    let yc: Vec<f64> = y.iter().map(|v| v - my).collect();
    // prefix sums for the overlap's sums and sums of squares
    let pre = |v: &[f64]| -> (Vec<f64>, Vec<f64>) {
        let mut s = vec![0.0; v.len() + 1];
        let mut q = vec![0.0; v.len() + 1];
        for i in 0..v.len() {
            s[i + 1] = s[i] + v[i];
            q[i + 1] = q[i] + v[i] * v[i];
        }
        (s, q)
    };
    let (sx, qx) = pre(&xc);
    let (sy, qy) = pre(&yc);
    let corr = |k: isize| -> Option<f64> {
        // overlap: x[i], y[i + k], i in [i0, i1)
        let i0 = if k < 0 { (-k) as usize } else { 0 };
        let i1 = if k > 0 { n - k as usize } else { n };
        let m = (i1 - i0) as f64;
        let j0 = (i0 as isize + k) as usize;
        let j1 = (i1 as isize + k) as usize;
        let d = dot(&xc[i0..i1], &yc[j0..j1]);
        let (ax, ay) = (sx[i1] - sx[i0], sy[j1] - sy[j0]);
        let vx = (qx[i1] - qx[i0]) - ax * ax / m;
        let vy = (qy[j1] - qy[j0]) - ay * ay / m;
        if vx <= 0.0 || vy <= 0.0 {
            return None;
        }
        Some((d - ax * ay / m) / (vx * vy).sqrt())
    };
    // Coarse search every STEP samples, then every sample around the best:
    // the correlation of signals well below the Nyquist rate is smooth.
    const STEP: isize = 4;
    let mk = max_k as isize;
    let mut best: Option<(f64, isize)> = None;
    let consider = |k: isize, best: &mut Option<(f64, isize)>| {
        if let Some(r) = corr(k) {
            if best.is_none_or(|(b, _)| r > b) {
                *best = Some((r, k));
            }
        }
    };
    let mut k = -mk;
    while k <= mk {
        consider(k, &mut best);
        k += STEP;
    }
    consider(mk, &mut best);
    if let Some((_, c)) = best {
        for k in (c - STEP).max(-mk)..=(c + STEP).min(mk) {
            consider(k, &mut best);
        }
    }
    best.map(|b| b.1)
}

/// Dot product with four accumulators (lets the compiler vectorise).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (p, q) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += p[l] * q[l];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(p, q)| p * q).sum();
    acc[0] + acc[1] + acc[2] + acc[3] + tail
}

/// Summary statistics of a sampled quantity.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Stats {
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
    pub count: usize,
}

impl Stats {
    /// Statistics of the finite values of `x`.
    pub fn of(x: &[f64]) -> Stats {
        let mut v: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
        if v.is_empty() {
            return Stats {
                mean: f64::NAN,
                std: f64::NAN,
                min: f64::NAN,
                p50: f64::NAN,
                p99: f64::NAN,
                p999: f64::NAN,
                max: f64::NAN,
                count: 0,
            };
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n as f64;
        let q = |p: f64| v[((p * (n - 1) as f64).round() as usize).min(n - 1)];
        Stats {
            mean,
            std: var.sqrt(),
            min: v[0],
            p50: q(0.5),
            p99: q(0.99),
            p999: q(0.999),
            max: v[n - 1],
            count: n,
        }
    }
}

/// Loop timing and flag counts.
#[derive(Clone, Debug, PartialEq)]
pub struct Timing {
    /// Sample period of the log (s).
    pub period: f64,
    /// Tick start lateness (µs).
    pub period_error_us: Stats,
    /// Tick compute time (µs).
    pub compute_us: Stats,
    /// Rows with each flag set, by flag name, in bit order.
    pub flag_counts: Vec<(&'static str, usize)>,
}

/// Timing statistics of a run.
pub fn timing(
    period: f64,
    period_error_us: &[f64],
    compute_us: &[f64],
    flags: &[TickFlags],
) -> Timing {
    Timing {
        period,
        period_error_us: Stats::of(period_error_us),
        compute_us: Stats::of(compute_us),
        flag_counts: TickFlags::NAMES
            .iter()
            .map(|(bit, name)| (*name, flags.iter().filter(|f| f.intersects(*bit)).count()))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(n: usize, f: impl Fn(usize, usize) -> f64) -> [Vec<f64>; 6] {
        std::array::from_fn(|a| (0..n).map(|i| f(a, i)).collect())
    }

    #[test]
    fn offset_gives_its_rmse_and_angles_wrap() {
        let t = pose(100, |a, i| (i as f64 * 0.1 + a as f64).sin() * 20.0);
        let e = pose(100, |a, i| t[a][i] + if a == 0 { 1.0 } else { 0.0 });
        let p = pose_errors(&t, &e, 0..100);
        assert!((p.rmse[0] - 1.0).abs() < 1e-12);
        assert!(p.rmse[1..].iter().all(|v| *v < 1e-12));
        assert!((axis_error(5, 179.0, -179.0) - -2.0).abs() < 1e-12);
        assert!((axis_error(0, 179.0, -179.0) - 358.0).abs() < 1e-12);
    }

    #[test]
    fn lag_of_a_delayed_sine() {
        let dt = 0.001;
        let k = 23;
        let t = pose(4000, |a, i| {
            if a == 1 {
                (i as f64 * dt * 2.0 * std::f64::consts::TAU).sin()
            } else {
                0.0
            }
        });
        let e = pose(4000, |a, i| {
            if a == 1 {
                ((i as f64 - k as f64) * dt * 2.0 * std::f64::consts::TAU).sin()
            } else {
                0.0
            }
        });
        let l = lag(&t, &e, dt, 0.25);
        assert_eq!(l.per_axis[0], None);
        assert!((l.per_axis[1].unwrap() - k as f64 * dt).abs() < 1e-12);
        assert_eq!(l.max.unwrap().0, 1);
        // a faster, leading signal: 10 Hz, the estimate 7 samples early
        let t = pose(3000, |a, i| {
            if a == 2 {
                (i as f64 * dt * 10.0 * std::f64::consts::TAU).sin()
            } else {
                0.0
            }
        });
        let e = pose(3000, |a, i| {
            if a == 2 {
                ((i as f64 + 7.0) * dt * 10.0 * std::f64::consts::TAU).sin()
            } else {
                0.0
            }
        });
        let l = lag(&t, &e, dt, 0.04);
        assert!((l.per_axis[2].unwrap() + 7.0 * dt).abs() < 1e-12, "{l:?}");
    }

    #[test]
    fn stats_and_currents() {
        let s = Stats::of(&[1.0, 2.0, 3.0, f64::NAN]);
        assert_eq!((s.count, s.min, s.p50, s.max), (3, 1.0, 2.0, 3.0));
        let mut cur: [Vec<f64>; NJ] = std::array::from_fn(|_| vec![0.0; 10]);
        cur[4] = vec![12.0, -12.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let flags = [vec![TickFlags::SATURATED; 2], vec![TickFlags::NONE; 8]].concat();
        let c = current_stats(&cur, &flags, 12.0, 0.001);
        assert_eq!(c.peak[4], 12.0);
        assert!((c.time_at_limit[4] - 0.002).abs() < 1e-15);
        assert!((c.saturated_flag_time - 0.002).abs() < 1e-15);
        assert!((c.rms[4] - (297.0f64 / 10.0).sqrt()).abs() < 1e-12);
    }
}
