//! Motions for tuning controller gains: steps and chirps on one axis.
//! Amplitudes in mm (x, y, z) or degrees (roll, pitch, yaw).

// The steps below rise in 50 ms, minimum-jerk: a true jump needs an
// unbounded jerk, which the dry run refuses and the safety filter would
// smooth; 50 ms keeps a 10 mm step at 4.8e3 m/s³, within the jerk limit.

/// Step response: hold 1 s, rise to +`amplitude` on `axis` in 50 ms,
/// hold `hold` s, come back home the same way, hold `hold` s.
fn step_response(axis, amplitude, hold) {
    let m = #{};
    m[axis] = amplitude;
    hold(home(), 1)
        .then(move_to(pose(m), 0.05)).then(hold(hold))
        .then(move_to(home(), 0.05)).then(hold(hold))
        .label(axis + "-step")
}

/// Staircase: `n` steps of `amplitude` each on `axis` (each rising in 50 ms), `hold` s per level, then back home smoothly.
fn staircase(axis, amplitude, n, hold) {
    let m = hold(home(), 1);
    for i in 1..=n {
        let p = #{};
        p[axis] = amplitude * i;
        m = m.then(move_to(pose(p), 0.05)).then(hold(hold));
    }
    m.then(move_to(home(), 1)).label(axis + "-staircase")
}

/// Chirp: a sine on `axis` of `amplitude` sweeping from `f0` to `f1` Hz over `duration` s.
fn sweep(axis, amplitude, f0, f1, duration) {
    chirp(#{ axis: axis, amplitude: amplitude, f0: f0, f1: f1, duration: duration }).label(axis + "-chirp")
}

/// Self-test: every tuning motion once (checked by the test suite).
fn demo() {
    step_response("z", 5, 1).then(staircase("x", 2, 3, 0.5)).then(sweep("y", 3, 0.5, 4, 8))
}
