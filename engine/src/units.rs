//! Unit conversions between what users speak (millimetres, degrees) and what
//! the engine computes in (metres, radians, seconds).
//!
//! Pose coordinates are `[x, y, z, roll, pitch, yaw]`; the first three are
//! lengths, the last three angles.

/// Metres per millimetre.
pub const MM: f64 = 1e-3;
/// Radians per degree.
pub const DEG: f64 = std::f64::consts::PI / 180.0;

/// Millimetres → metres.
#[inline]
pub fn mm_to_m(mm: f64) -> f64 {
    mm * MM
}

/// Metres → millimetres.
#[inline]
pub fn m_to_mm(m: f64) -> f64 {
    m / MM
}

/// Degrees → radians.
#[inline]
pub fn deg_to_rad(deg: f64) -> f64 {
    deg * DEG
}

/// Radians → degrees.
#[inline]
pub fn rad_to_deg(rad: f64) -> f64 {
    rad / DEG
}

/// `[x_mm, y_mm, z_mm, roll_deg, pitch_deg, yaw_deg]` → `[m, m, m, rad, rad, rad]`.
#[inline]
pub fn coords_to_si(c: [f64; 6]) -> [f64; 6] {
    [
        mm_to_m(c[0]),
        mm_to_m(c[1]),
        mm_to_m(c[2]),
        deg_to_rad(c[3]),
        deg_to_rad(c[4]),
        deg_to_rad(c[5]),
    ]
}

/// `[m, m, m, rad, rad, rad]` → `[x_mm, y_mm, z_mm, roll_deg, pitch_deg, yaw_deg]`.
#[inline]
pub fn coords_from_si(c: [f64; 6]) -> [f64; 6] {
    [
        m_to_mm(c[0]),
        m_to_mm(c[1]),
        m_to_mm(c[2]),
        rad_to_deg(c[3]),
        rad_to_deg(c[4]),
        rad_to_deg(c[5]),
    ]
}

/// A pose relative to home (m, rad) in the prompt's units: `x y z mm, roll
/// pitch yaw deg`, fixed width.
pub fn format_pose(p: &[f64; 6]) -> String {
    let c = coords_from_si(*p);
    format!(
        "x {:8.3} y {:8.3} z {:8.3} mm  roll {:7.3} pitch {:7.3} yaw {:7.3} deg",
        c[0], c[1], c[2], c[3], c[4], c[5]
    )
}

/// Difference of pose coordinates in display units (mm, deg) `a − b`, angles wrapped to (−180°, 180°].
pub fn axis_error(axis: usize, a: f64, b: f64) -> f64 {
    let d = a - b;
    if axis >= 3 {
        let w = d.rem_euclid(360.0);
        if w > 180.0 {
            w - 360.0
        } else {
            w
        }
    } else {
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips() {
        let c = [12.5, -3.0, 250.0, 10.0, -30.0, 179.0];
        let back = coords_from_si(coords_to_si(c));
        for i in 0..6 {
            assert!((back[i] - c[i]).abs() < 1e-12);
        }
        assert!((deg_to_rad(180.0) - std::f64::consts::PI).abs() < 1e-15);
        assert!((mm_to_m(250.0) - 0.25).abs() < 1e-15);
    }
}
