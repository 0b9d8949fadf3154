//! Excitation for `mpscript identify`: motions that make every identified
//! parameter (payload mass, centre of mass and inertia; joint viscous and
//! Coulomb friction; armature) visible in the logged currents.
//! Amplitudes in mm and degrees, frequencies in Hz.

// The multi-sine: on each of the six axes, two sines at frequencies that
// share no low harmonic with any other axis's (0.5 to 3.1 Hz), so that no two
// axes move in step and the regressor's columns stay independent. The slow
// sines carry the tilts (gravity on the centre of mass) and the velocities
// (viscous friction); the fast ones the accelerations (armature, mass,
// inertia); every joint reverses many times (Coulomb friction).
//
// Margins (the embedded description, `mpscript check`): the worst case sums
// every axis's peaks at once — 18 mm in x and y, 15 mm in z, 9° in roll,
// pitch and yaw — which keeps the ball-joint pivot, the joint limits and the
// 105 mm / 30° workspace with at least half their range to spare; the peak
// acceleration (≈ 3 m/s², ≈ 25 rad/s²) is under 4 % of the limits, and the
// `full` feed-forward at 1.2 kg stays under a third of the current limit.

/// The multi-sine alone: `seconds` s (at least 6) of every axis at once,
/// with 1 s smooth ramps in and out. Labelled "excite".
fn multisine(seconds) {
    let s = seconds * 1.0;
    if s < 6.0 {
        throw "ident::multisine: give at least 6 s (the fit needs several periods of the slowest sine, 0.5 Hz)";
    }
    let parts = [
        ["x", 12, 0.8], ["x", 6, 2.3],
        ["y", 12, 0.9], ["y", 6, 2.7],
        ["z", 10, 1.1], ["z", 5, 3.1],
        ["roll", 6, 0.6], ["roll", 3, 1.9],
        ["pitch", 6, 0.7], ["pitch", 3, 2.1],
        ["yaw", 6, 0.5], ["yaw", 3, 1.7],
    ];
    let m = ();
    for p in parts {
        let one = sine(#{ axis: p[0], amplitude: p[1], freq: p[2], duration: s, ramp: 1.0 });
        m = if type_of(m) == "()" { one } else { m + one };
    }
    m.label("excite")
}

/// The identification run: a 2 s hold at home (the tare: the payload's weight
/// from the gravity currents), `seconds` s of [`multisine`], a 1 s hold.
fn excite(seconds) {
    hold(home(), 2).then(multisine(seconds)).then(hold(home(), 1))
}

/// Self-test: a short excitation, then the multi-sine alone (checked by
/// the test suite).
fn demo() {
    excite(6).then(multisine(6))
}
