//! Motions for tuning controller gains: steps and chirps on one axis.
//! Amplitudes in mm (x, y, z) or degrees (roll, pitch, yaw).

/// Step response: hold 1 s, jump to +`amplitude` on `axis`, hold `hold` s,
/// jump back home, hold `hold` s. The jumps are intended steps.
fn step_response(axis, amplitude, hold) {
    let m = #{};
    m[axis] = amplitude;
    hold(home(), 1).then(step(pose(m), hold)).then(step(home(), hold)).label(axis + "-step")
}

/// Staircase: `n` steps of `amplitude` each on `axis`, `hold` s per level, then back home smoothly.
fn staircase(axis, amplitude, n, hold) {
    let m = hold(home(), 1);
    for i in 1..=n {
        let p = #{};
        p[axis] = amplitude * i;
        m = m.then(step(pose(p), hold));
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
