//! The benchmarks of the paper (upside-down Solo-12 motion platform), one call each.
//! Amplitudes in mm and degrees, frequencies in Hz. Every benchmark starts
//! with the paper's 2 s hold at home; sines ramp in and out smoothly.

/// B1: the 6-DoF sine sequence. A 2 s hold, then for each of x, y, z (±20 mm)
/// and roll, pitch, yaw (±10°): 3 s of sine at 2 Hz, then 2 s at home. 32 s in all.
/// Segments are labelled "x-sine" … "yaw-sine".
fn b1() {
    let m = hold(home(), 2);
    for axis in ["x", "y", "z", "roll", "pitch", "yaw"] {
        let amp = if axis.len() == 1 { 20 } else { 10 };
        let s = sine(#{ axis: axis, amplitude: amp, freq: 2, duration: 3 });
        m = m.then(s.label(axis + "-sine")).then(hold(home(), 2));
    }
    m
}

/// B2: the circle. Clockwise circular translation (radius 30 mm) and wobble
/// (15°) at 2 Hz for 20 rounds, with 1 s ramps in and out, after a 2 s hold. 14 s.
fn b2() {
    hold(home(), 2).then(circle(#{ radius: 30, angle: 15, freq: 2, rounds: 20, translate: "cw", rotate: "cw" }).label("circle"))
}

/// B3: high frequency. A 2 s hold, then a 10 Hz sine of ±10 mm along z for 3 s
/// (≈ 4 g peak acceleration; the paper ran it with 0.3 kg).
fn b3() {
    b3_axis("z")
}

/// B3 along another translation axis ("x", "y" or "z").
fn b3_axis(axis) {
    hold(home(), 2).then(sine(#{ axis: axis, amplitude: 10, freq: 10, duration: 3 }).label(axis + "-10hz"))
}

/// B4: load test motion. A 2 s hold, then 3 s at 2 Hz along `axis`:
/// ±20 mm for x, y, z or ±10° for roll, pitch, yaw (the paper used 1.2 kg:
/// set the payload with --payload).
fn b4(axis) {
    let amp = if axis.len() == 1 { 20 } else { 10 };
    hold(home(), 2).then(sine(#{ axis: axis, amplitude: amp, freq: 2, duration: 3 }).label(axis + "-load"))
}

/// Self-test: every benchmark once, in order (checked by the test suite).
fn demo() {
    b1().then(b2()).then(b3()).then(b3_axis("y")).then(b4("pitch"))
}
