//! Motion cueing presets: the options of `cue(source, #{ … })` for a car,
//! a rally car and an aircraft, every parameter with its unit. Use one as
//! it is, `play(cue(telemetry("forza"), cueing::car()))`, or change what
//! you need: `let o = cueing::car(); o.tilt_rate = 2.0; play(cue(src, o));`.
//! `cue(src, #{ preset: "car" })` is the same as `cue(src, cueing::car())`.

/// A road or race car: sustained forces by tilt (up to 10°, at 3°/s),
/// onsets by translation (±20 mm), the yaw and roll rates at half scale.
/// The tuning docs/cueing.md measures: a car's 4–7 m/s² felt as 0.18–0.32
/// m/s² (above the 0.17 m/s² threshold), shape and timing kept.
fn car() {
    #{
        preset: "car",
        // Scale of the vehicle's specific force (dimensionless): 0.045 keeps
        // a car's forces a tilt of 1–2° that 3°/s follows; larger is a
        // stronger cue the rate limit delays.
        force_scale: 0.045,
        // Scale of its angular velocity (dimensionless).
        rate_scale: 0.5,
        // Translation channel: gain (dimensionless, per axis x, y, z),
        // high-pass corner (rad/s) and damping, third-order break (rad/s).
        translation_gain: [0.3, 0.3, 0.3],
        translation_hp: 4.0,
        translation_zeta: 1.0,
        translation_break: 0.3,
        // Tilt coordination: low-pass corner (rad/s) and damping, largest
        // tilt (deg), tilt rate limit (deg/s: at or below 3, not felt as rotation).
        // The rate limit keeps the tilt unfelt; the low-pass only delays.
        tilt_lp: 15.0,
        tilt_zeta: 0.7,
        tilt_max: 10.0,
        tilt_rate: 3.0,
        // The optimal cueing's (algorithm: "optimal") scales of the specific
        // force and the angular velocity (dimensionless).
        optimal_force_scale: 0.045,
        optimal_rate_scale: 0.3,
        // Rotation channel: high-pass corner (rad/s) and damping.
        rotation_hp: 1.0,
        rotation_zeta: 1.0,
        // The room the cue may use about home: x, y, z (mm), roll, pitch, yaw (deg).
        workspace_mm: [20.0, 20.0, 20.0],
        workspace_deg: [12.0, 12.0, 12.0],
        // Input clamp: largest specific force per axis (m/s²; vertical: from 1 g)
        // and angular velocity (rad/s).
        force_max: 15.0,
        rate_max: 3.0,
        // Spike limiter: a jump from the mean of the last 3 samples beyond
        // these (m/s², rad/s) is held, then released over spike_release (s).
        force_spike: 8.0,
        rate_spike: 1.5,
        spike_release: 1.0,
        // Safety: no motion packet for `stale` (s) → hold; held `return_after`
        // (s) → back to neutral over `return_time` (s); resume → ramp in over `ramp` (s).
        stale: 0.1,
        return_after: 1.0,
        return_time: 2.0,
        ramp: 2.0,
        // Additive effects, 1–10 Hz heave and roll added after the cueing
        // (0 switches one off; `effects: false` all of them):
        // road texture from the suspension travel (mm of platform per mm
        // of travel in the band), kerbs from the rumble strips (mm of
        // vibration per unit of rumble, at kerb_hz Hz), engine vibration
        // from the engine speed (mm at engine_rpm_max rev/min, 2 to 10 Hz).
        road_gain: 0.3,
        kerb_gain: 0.3,
        kerb_hz: 8.0,
        engine_gain: 0.05,
        engine_rpm_max: 8000.0,
    }
}

/// A rally car: rough roads and hard landings — more translation, a
/// higher spike threshold, a quicker tilt low-pass.
fn rally() {
    let o = car();
    o.preset = "rally";
    o.translation_gain = [0.4, 0.4, 0.4];
    o.tilt_lp = 20.0;
    o.force_spike = 12.0;
    o.road_gain = 0.5;
    o.kerb_gain = 0.4;
    o
}

/// An aircraft: smaller sustained forces, more of the rotation (rates at
/// 0.8 scale, a slower rotation high-pass), up to 12° of tilt, a slower
/// translation high-pass.
fn flight() {
    let o = car();
    o.preset = "flight";
    o.force_scale = 0.035;
    o.rate_scale = 0.8;
    o.rotation_hp = 0.5;
    o.tilt_max = 12.0;
    o.translation_hp = 3.0;
    o.road_gain = 0.2;
    o.kerb_gain = 0.0;
    o.engine_gain = 0.03;
    o
}

/// Self-test: each preset on a recorded maneuver (a live source cannot be
/// in a self-test).
fn demo() {
    play(cue(maneuver("brake"), car()));
    play(cue(maneuver("kerbs"), rally()));
    cue(maneuver("slalom"), flight())
}
