//! Shapes traced by the platform centre: figure-eight, Lissajous, helix,
//! rounded square. Sizes in mm, times in seconds; every shape starts and ends
//! at home, at rest.

/// Figure-eight in the x–y plane: `width` mm wide, one figure per `period` s, `rounds` times.
fn figure_eight(width, period, rounds) {
    let d = period * rounds + period;
    let f = 1.0 / period;
    sine(#{ axis: "x", amplitude: width / 2.0, freq: f, duration: d, ramp: period / 2.0 })
        + sine(#{ axis: "y", amplitude: width / 4.0, freq: 2.0 * f, duration: d, ramp: period / 2.0 })
}

/// Lissajous figure: amplitudes `ax`, `ay` (mm) at frequencies `fx`, `fy` (Hz) for `duration` s.
fn lissajous(ax, ay, fx, fy, duration) {
    sine(#{ axis: "x", amplitude: ax, freq: fx, duration: duration, phase: 90 })
        + sine(#{ axis: "y", amplitude: ay, freq: fy, duration: duration })
}

/// Helix: circles of `radius` mm at `freq` Hz while rising `height` mm over `turns` turns, then back down.
fn helix(radius, height, freq, turns) {
    let c = circle(#{ radius: radius, angle: 0, freq: freq, rounds: turns, rotate: "off", ramp: 1 });
    let d = c.duration;
    let up = move_to(pose(#{ z: height }), d / 2.0).then(move_to(home(), d / 2.0));
    c + up
}

/// Square of `side` mm in the x–y plane with smooth (blended) corners, `seconds` per side.
fn rounded_square(side, seconds) {
    let h = side / 2.0;
    waypoints([
        [pose(#{ x: h }), seconds / 2.0],
        [pose(#{ x: h, y: h }), seconds / 2.0],
        [pose(#{ x: -h, y: h }), seconds],
        [pose(#{ x: -h, y: -h }), seconds],
        [pose(#{ x: h, y: -h }), seconds],
        [pose(#{ x: h }), seconds / 2.0],
        [home(), seconds / 2.0]
    ])
}

/// Self-test: every shape once (checked by the test suite).
fn demo() {
    figure_eight(40, 2, 2).then(lissajous(20, 15, 0.5, 0.75, 8)).then(helix(15, 10, 0.5, 3)).then(rounded_square(30, 1))
}
