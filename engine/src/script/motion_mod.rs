//! Script module `motion`: motion primitives, user closures and combinators.
//!
//! Primitives take the paper's generator parameters in mm, degrees, Hz and
//! seconds (see `docs/scripting.md`): `sine(#{...})`, `circle(#{...})`,
//! `step(target, hold)`, `move_to(target, duration)`,
//! `waypoints([[pose, t], ...])`, `hold(duration)`, `hold(pose, duration)`,
//! and `motion(duration, |t| pose(...))` for poses computed on the fly.
//! Combinators: `a.then(b)`, `a + b`, `a.scale(k)`, `a.repeat(n)`,
//! `a.speed(k)`, `a.reverse()`, `a.blend(b, s)`, `a.about(point)`,
//! `a.label(name)`, `a.duration`.

use super::error::{from_eval, LimitFigures};
use super::session::Session;
use super::value::{
    axis_index, check_keys, err, finite, non_negative, opt_num, opt_str, point_of, pose_of,
    positive, HostResult, ScriptMotion, ScriptPose,
};
use crate::motion::{
    ChirpSpec, CircleSpec, CustomFn, Hold, Motion, MotionError, MoveTo, SineSpec, Step,
    WaypointShape, Waypoints,
};
use rhai::{
    Array, Dynamic, Engine, EvalAltResult, FnPtr, FuncRegistration, GlobalRuntimeState,
    ImmutableString, Map, Module, NativeCallContext, Position, INT,
};
use std::sync::Arc;

macro_rules! reg {
    ($m:expr, $name:expr, $params:expr, $doc:expr, $f:expr) => {
        FuncRegistration::new($name)
            .with_params_info($params)
            .with_comments([concat!("/// ", $doc)])
            .set_into_module($m, $f);
    };
}

fn wrap(m: Motion) -> HostResult<ScriptMotion> {
    HostResult::Ok(ScriptMotion::new(m))
}

/// Parameters of `sine`.
pub const SINE_KEYS: [&str; 7] = [
    "axis",
    "amplitude",
    "freq",
    "duration",
    "phase",
    "ramp",
    "pivot",
];
/// Parameters of `circle`.
pub const CIRCLE_KEYS: [&str; 7] = [
    "radius",
    "angle",
    "freq",
    "rounds",
    "translate",
    "rotate",
    "ramp",
];

/// `sine(#{ axis, amplitude, freq, duration, phase, ramp, pivot })`.
pub fn sine(p: &Map) -> HostResult<Motion> {
    check_keys(p, &SINE_KEYS, "sine")?;
    let axis = axis_index(
        &opt_str(p, "axis", "sine")?.unwrap_or_else(|| "z".into()),
        "sine",
    )?;
    let amplitude = opt_num(p, "amplitude", "sine")?.unwrap_or(10.0);
    let freq = match p.get("freq") {
        Some(v) => positive(v, "sine: freq")?,
        None => 1.0,
    };
    let duration = match p.get("duration") {
        Some(v) => positive(v, "sine: duration")?,
        None => 4.0,
    };
    let ramp = match p.get("ramp") {
        Some(v) => non_negative(v, "sine: ramp")?,
        None => (1.0 / freq).min(duration / 4.0),
    };
    if 2.0 * ramp > duration {
        return err(format!(
            "sine: the ramps (2 × {ramp} s) are longer than the duration ({duration} s)"
        ));
    }
    let phase = opt_num(p, "phase", "sine")?.unwrap_or(0.0).to_radians();
    let pivot = match p.get("pivot") {
        Some(v) => point_of(v, "sine: pivot")?,
        None => [0.0; 3],
    };
    if axis < 3 && pivot != [0.0; 3] {
        return err("sine: a pivot applies to rotation axes (roll, pitch, yaw) only");
    }
    let amplitude = if axis < 3 {
        amplitude * 1e-3
    } else {
        amplitude.to_radians()
    };
    HostResult::Ok(Motion::sine(SineSpec {
        axis,
        amplitude,
        freq,
        phase,
        duration,
        ramp,
        pivot,
    }))
}

/// Parameters of `chirp`.
pub const CHIRP_KEYS: [&str; 6] = ["axis", "amplitude", "f0", "f1", "duration", "ramp"];

/// `chirp(#{ axis, amplitude, f0, f1, duration, ramp })`.
pub fn chirp(p: &Map) -> HostResult<Motion> {
    check_keys(p, &CHIRP_KEYS, "chirp")?;
    let axis = axis_index(
        &opt_str(p, "axis", "chirp")?.unwrap_or_else(|| "z".into()),
        "sine",
    )?;
    let amplitude = opt_num(p, "amplitude", "chirp")?.unwrap_or(5.0);
    let get = |k: &str, d: f64| -> HostResult<f64> {
        match p.get(k) {
            Some(v) => positive(v, &format!("chirp: {k}")),
            None => Ok(d),
        }
    };
    let (f0, f1, duration) = (get("f0", 0.5)?, get("f1", 5.0)?, get("duration", 10.0)?);
    let ramp = match p.get("ramp") {
        Some(v) => non_negative(v, "chirp: ramp")?,
        None => (1.0 / f0).min(duration / 4.0),
    };
    if 2.0 * ramp > duration {
        return err(format!(
            "chirp: the ramps (2 × {ramp} s) are longer than the duration ({duration} s)"
        ));
    }
    let amplitude = if axis < 3 {
        amplitude * 1e-3
    } else {
        amplitude.to_radians()
    };
    Ok(Motion::prim(ChirpSpec {
        axis,
        amplitude,
        f0,
        f1,
        duration,
        ramp,
    }))
}

fn direction(v: Option<String>, key: &str) -> HostResult<f64> {
    match v.as_deref() {
        None | Some("cw") => Ok(1.0),
        Some("ccw") => Ok(-1.0),
        Some("off") => Ok(0.0),
        Some(o) => err(format!(
            "circle: {key} must be \"cw\", \"ccw\" or \"off\", not \"{o}\""
        )),
    }
}

/// The wobble's tilt when `circle` is given a direction but no angle (deg).
const WOBBLE_DEG: f64 = 15.0;

/// `circle(#{ radius, angle, freq, rounds, translate, rotate, ramp })`: a
/// circular translation, with a wobble only when `angle` or `rotate` asks.
pub fn circle(p: &Map) -> HostResult<Motion> {
    check_keys(p, &CIRCLE_KEYS, "circle")?;
    let radius = opt_num(p, "radius", "circle")?.unwrap_or(30.0) * 1e-3;
    // No wobble unless asked: by its angle, or by a direction (15° then).
    let rotate_given = opt_str(p, "rotate", "circle")?;
    let wobble_asked = matches!(rotate_given.as_deref(), Some("cw" | "ccw"));
    let angle = opt_num(p, "angle", "circle")?
        .unwrap_or(if wobble_asked { WOBBLE_DEG } else { 0.0 })
        .to_radians();
    let freq = match p.get("freq") {
        Some(v) => positive(v, "circle: freq")?,
        None => 1.0,
    };
    let rounds = match p.get("rounds") {
        Some(v) => positive(v, "circle: rounds")?,
        None => 10.0,
    };
    let ramp = match p.get("ramp") {
        Some(v) => non_negative(v, "circle: ramp")?,
        None => 1.0,
    };
    HostResult::Ok(Motion::prim(CircleSpec {
        radius,
        angle,
        freq,
        rounds,
        translate: direction(opt_str(p, "translate", "circle")?, "translate")?,
        rotate: direction(rotate_given, "rotate")?,
        ramp,
    }))
}

fn waypoints(list: &Array, shape: WaypointShape) -> HostResult<Motion> {
    if list.is_empty() {
        return err("waypoints: the list is empty; give [[pose, seconds], ...]");
    }
    let mut pts = Vec::with_capacity(list.len());
    for (i, item) in list.iter().enumerate() {
        let what = format!("waypoints[{i}]");
        let pair = item
            .read_lock::<Array>()
            .map(|a| a.clone())
            .filter(|a| a.len() == 2);
        let Some(pair) = pair else {
            return err(format!("{what} must be [pose, seconds]"));
        };
        let p = pose_of(&pair[0], &what)?;
        let t = positive(&pair[1], &format!("{what}: seconds"))?;
        pts.push((p.0, t));
    }
    HostResult::Ok(Motion::prim(Waypoints {
        from: None,
        points: Arc::new(pts),
        shape,
    }))
}

/// The options of `waypoints(points, #{ shape })`.
fn waypoint_shape(p: &Map) -> HostResult<WaypointShape> {
    check_keys(p, &["shape"], "waypoints")?;
    match opt_str(p, "shape", "waypoints")?.as_deref() {
        None | Some("monotone") => Ok(WaypointShape::Monotone),
        Some("catmull-rom") => Ok(WaypointShape::CatmullRom),
        Some(o) => err(format!(
            "waypoints: shape must be \"monotone\" (no overshoot, the default) or \"catmull-rom\", not \"{o}\""
        )),
    }
}

/// `trajectory(name, #{ rate })`: a CSV table found beside the script (or
/// in the module search path; see [`crate::motion::track`] for its columns).
fn trajectory(session: &Session, name: &str, opts: Option<&Map>) -> HostResult<Motion> {
    let rate = match opts {
        Some(o) => {
            check_keys(o, &["rate"], "trajectory")?;
            match o.get("rate") {
                Some(r) => Some(positive(r, "trajectory: rate")?),
                None => None,
            }
        }
        None => None,
    };
    let roots = super::resolver::search_roots(&session.file_dir, &session.config.search_path);
    let path = super::resolver::locate_data(&roots, name)
        .map_err(|e| format!("trajectory: {e}"))
        .or_else(err)?;
    let text = crate::files::read_text(&path, crate::motion::track::MAX_BYTES)
        .map_err(|e| format!("trajectory: cannot read {name}: {e}"))
        .or_else(err)?;
    let home = session
        .config
        .home
        .unwrap_or_else(|| crate::robot::RobotModel::default_model().home);
    let track = crate::motion::track::Track::parse(&text, &home, rate)
        .map_err(|e| format!("trajectory: {name}: {e}"))
        .or_else(err)?;
    Ok(Motion::prim(track.named(name)))
}

/// `motion + pose`: the motion shifted by the pose.
fn shifted(a: ScriptMotion, p: ScriptPose) -> HostResult<ScriptMotion> {
    let d = [a.1];
    ScriptMotion::node(Motion::Sum(a.0, Arc::new(Motion::offset(p.0))), &d)
}

/// The file a closure's error happened in and the error itself: the
/// innermost call that names its source (a module function's file), else
/// `file` (the closure's own).
fn located<'e>(e: &'e EvalAltResult, file: &str) -> (String, &'e EvalAltResult) {
    let mut at = file.to_string();
    let mut e = e;
    while let EvalAltResult::ErrorInFunctionCall(_, src, inner, _) = e {
        if !src.is_empty() {
            at = src.clone();
        }
        e = inner;
    }
    (at, e)
}

/// Turn a rhai error raised inside a closure into a motion error.
fn closure_error(e: &EvalAltResult, t: f64, file: &str) -> MotionError {
    let (file, inner) = located(e, file);
    let pos = inner.position();
    let message = match inner {
        EvalAltResult::ErrorRuntime(d, _) => d.to_string(),
        // As the user wrote the call: `nothere (float)`.
        EvalAltResult::ErrorFunctionNotFound(sig, _) => format!(
            "unknown function `{}`",
            sig.trim().replace("i64", "int").replace("f64", "float")
        ),
        other => super::error::clean(other),
    };
    MotionError::Closure {
        t,
        message,
        file: Some(file),
        line_col: pos.line().map(|l| (l, pos.position().unwrap_or(1))),
    }
}

/// Where a closure was made, to sample it against: the script functions,
/// imports and constants in scope there. Made inside a module's function,
/// these are the module's own (its private functions, the modules it
/// imports, its constants) on top of the script's; made in the script, the
/// script's. Also the file the closure is written in, for its errors.
fn closure_scope(ctx: &NativeCallContext, f: &FnPtr) -> (GlobalRuntimeState, String) {
    let caller = ctx.global_runtime_state();
    let mut g = ctx.engine().new_global_runtime_state();
    g.lib = caller.lib.clone();
    for (name, m) in caller.scan_imports_raw() {
        g.push_import(name.clone(), m.clone());
    }
    g.constants = caller.constants.clone();
    // The innermost namespace that defines the closure's function is the
    // file it is written in (a module's lib carries the module's name).
    let arity = f.curry().len() + 1;
    let file = caller
        .lib
        .iter()
        .rev()
        .find(|m| m.get_script_fn(f.fn_name(), arity).is_some())
        .and_then(|m| m.id())
        .or(caller.source())
        .unwrap_or("")
        .to_string();
    g.source = Some(file.as_str().into());
    (g, file)
}

fn closure_motion(
    session: &Arc<Session>,
    ctx: &NativeCallContext,
    duration: f64,
    f: FnPtr,
) -> HostResult<Motion> {
    let (scope, file) = closure_scope(ctx, &f);
    let engine = session.engine.get().cloned();
    let sess = session.clone();
    let cb: CustomFn = Arc::new(move |t: f64| {
        let engine = engine
            .as_ref()
            .and_then(|w| w.upgrade())
            .ok_or(MotionError::Stopped)?;
        let ctx =
            NativeCallContext::new_with_all_fields(&engine, "motion", None, &scope, Position::NONE);
        let outer = sess.guard.set_in_closure(true);
        let r = f.call_within_context::<Dynamic>(&ctx, (t,));
        sess.guard.set_in_closure(outer);
        match r {
            HostResult::Ok(d) => pose_of(&d, "the closure's result")
                .map(|p| p.0)
                .map_err(|e| closure_error(&e, t, &file)),
            Err(e) => {
                if let EvalAltResult::ErrorTerminated(tok, _) = e.unwrap_inner() {
                    if tok.to_string() == "stop" {
                        return Err(MotionError::Stopped);
                    }
                    if tok.to_string() == "sample-ops" {
                        let lim: LimitFigures = sess.config.figures();
                        let se = from_eval(&e, &file, &sess.sources, &Vec::new, &lim);
                        return Err(MotionError::Closure {
                            t,
                            message: se.message,
                            file: Some(se.file),
                            line_col: (se.line > 0).then_some((se.line, se.col)),
                        });
                    }
                }
                Err(closure_error(&e, t, &file))
            }
        }
    });
    HostResult::Ok(Motion::custom(duration, cb))
}

/// Range of a speed factor: beyond it a motion's rates (×k, ×k²) or its
/// duration (÷k) leave what floating point and the platform can mean.
pub const SPEED_RANGE: (f64, f64) = (1e-6, 1e6);

fn speed_factor(k: &Dynamic) -> HostResult<f64> {
    let k = positive(k, "speed: k")?;
    if !(SPEED_RANGE.0..=SPEED_RANGE.1).contains(&k) {
        return err(format!(
            "speed: k must be between {:e} and {:e}, not {k:e}",
            SPEED_RANGE.0, SPEED_RANGE.1
        ));
    }
    Ok(k)
}

/// Build the `motion` module.
pub fn module(session: &Arc<Session>) -> Module {
    let mut m = Module::new();
    let m_ = &mut m;
    reg!(
        m_,
        "sine",
        ["params: Map", "Motion"],
        "Sine on one axis: #{ axis: \"z\", amplitude: 20 (mm|deg), freq: 2 (Hz), duration: 3 (s), phase: 0 (deg), ramp: 1/freq (s), pivot: [0, 0, 50] (mm) }.",
        |p: Map| wrap(sine(&p)?)
    );
    reg!(
        m_,
        "circle",
        ["params: Map", "Motion"],
        "Circular translation, and a wobble when asked: #{ radius: 30 (mm), angle: 0 (deg; 15 when rotate is given), freq: 1 (Hz), rounds: 10, translate: \"cw\", rotate: \"cw\" (the wobble's direction), ramp: 1 (s) }.",
        |p: Map| wrap(circle(&p)?)
    );
    reg!(
        m_,
        "chirp",
        ["params: Map", "Motion"],
        "Linear frequency sweep on one axis: #{ axis: \"z\", amplitude: 5 (mm|deg), f0: 0.5 (Hz), f1: 5 (Hz), duration: 10 (s), ramp: 1/f0 (s) }.",
        |p: Map| wrap(chirp(&p)?)
    );
    reg!(
        m_,
        "step",
        ["target: Pose", "hold: s", "Motion"],
        "Jump to target (an intended step) and hold it for `hold` s. The dry run refuses a jump beyond the robot's velocity, acceleration or jerk limit (any but a tiny one): use move_to(target, 0.05) for the fastest smooth step.",
        |target: Dynamic, hold: Dynamic| wrap(Motion::prim(Step {
            target: pose_of(&target, "step: target")?.0,
            hold: positive(&hold, "step: hold")?,
        }))
    );
    reg!(
        m_,
        "move_to",
        ["target: Pose", "duration: s", "Motion"],
        "Minimum-jerk move from where the platform is to target.",
        |target: Dynamic, d: Dynamic| wrap(Motion::prim(MoveTo {
            from: None,
            target: pose_of(&target, "move_to: target")?.0,
            duration: positive(&d, "move_to: duration")?,
        }))
    );
    reg!(
        m_,
        "waypoints",
        ["points: Array", "Motion"],
        "Through [[pose, seconds], ...] from where the platform is, with smooth blends that never overshoot a waypoint; seconds is each segment's time.",
        |a: Array| wrap(waypoints(&a, WaypointShape::Monotone)?)
    );
    reg!(
        m_,
        "waypoints",
        ["points: Array", "options: Map", "Motion"],
        "waypoints with #{ shape: \"monotone\" (the default: no overshoot) or \"catmull-rom\" (smoother through turns, overshoots) }.",
        |a: Array, o: Map| wrap(waypoints(&a, waypoint_shape(&o)?)?)
    );
    reg!(
        m_,
        "hold",
        ["duration: s", "Motion"],
        "Stay where the platform is.",
        |d: Dynamic| wrap(Motion::prim(Hold {
            pose: None,
            duration: non_negative(&d, "hold: duration")?,
        }))
    );
    reg!(
        m_,
        "hold",
        ["pose: Pose", "duration: s", "Motion"],
        "Stay at a pose (joined smoothly from where the platform is).",
        |p: Dynamic, d: Dynamic| wrap(Motion::prim(Hold {
            pose: Some(pose_of(&p, "hold: pose")?.0),
            duration: non_negative(&d, "hold: duration")?,
        }))
    );
    let s = session.clone();
    reg!(
        m_,
        "trajectory",
        ["file: &str", "Motion"],
        "Timed poses from a CSV file beside the script: columns t (s) and any of x_mm, y_mm, z_mm, roll_deg, pitch_deg, yaw_deg (relative to home), or the paper's tx, ty, tz, rx, ry, rz (m, rad, absolute); smooth between the rows.",
        move |f: ImmutableString| wrap(trajectory(&s, &f, None)?)
    );
    let s = session.clone();
    reg!(
        m_,
        "trajectory",
        ["file: &str", "options: Map", "Motion"],
        "trajectory with #{ rate: rows per second } for a file without a time column.",
        move |f: ImmutableString, o: Map| wrap(trajectory(&s, &f, Some(&o))?)
    );
    let s = session.clone();
    reg!(
        m_,
        "motion",
        ["duration: s", "f: |t| -> Pose", "Motion"],
        "A motion computed on the fly: f(t) gives the pose at motion time t (s) in [0, duration].",
        move |ctx: NativeCallContext, d: Dynamic, f: FnPtr| wrap(closure_motion(
            &s,
            &ctx,
            positive(&d, "motion: duration")?,
            f
        )?)
    );
    reg!(
        m_,
        "then",
        ["a: Motion", "b: Motion", "Motion"],
        "a, then b (joined smoothly).",
        |a: ScriptMotion, b: ScriptMotion| ScriptMotion::node(
            a.0.then(&b.0),
            &[a.part_depth(), b.part_depth()]
        )
    );
    reg!(
        m_,
        "relative",
        ["m: Motion", "Motion"],
        "m played from where the motion before it ends: its poses are offsets to that end pose.",
        |a: ScriptMotion| {
            let d = [a.1];
            ScriptMotion::node(Motion::Relative(a.0), &d)
        }
    );
    reg!(
        m_,
        "then_rel",
        ["a: Motion", "b: Motion", "Motion"],
        "a, then b as offsets from where a ends: a.then(relative(b)).",
        |a: ScriptMotion, b: ScriptMotion| {
            let d = [a.part_depth(), b.1 + 1];
            ScriptMotion::node(a.0.then(&Motion::Relative(b.0)), &d)
        }
    );
    reg!(
        m_,
        "+",
        ["m: Motion", "p: Pose", "Motion"],
        "The motion shifted by the pose (an offset, added coordinate by coordinate).",
        shifted
    );
    reg!(
        m_,
        "+",
        ["p: Pose", "m: Motion", "Motion"],
        "The motion shifted by the pose (an offset, added coordinate by coordinate).",
        |p: ScriptPose, a: ScriptMotion| shifted(a, p)
    );
    reg!(
        m_,
        "+",
        ["a: Motion", "b: Motion", "Motion"],
        "Superposition of offsets (the shorter holds its end).",
        |a: ScriptMotion, b: ScriptMotion| {
            let d = [a.1, b.1];
            ScriptMotion::node(Motion::Sum(a.0, b.0), &d)
        }
    );
    reg!(
        m_,
        "scale",
        ["m: Motion", "k: number", "Motion"],
        "Every coordinate scaled by k.",
        |a: ScriptMotion, k: Dynamic| {
            let d = a.1;
            ScriptMotion::node(Motion::Scale(a.0, finite(&k, "scale: k")?), &[d])
        }
    );
    reg!(
        m_,
        "*",
        ["m: Motion", "k: number", "Motion"],
        "Same as m.scale(k).",
        |a: ScriptMotion, k: Dynamic| {
            let d = a.1;
            ScriptMotion::node(Motion::Scale(a.0, finite(&k, "scale: k")?), &[d])
        }
    );
    reg!(
        m_,
        "repeat",
        ["m: Motion", "n: int", "Motion"],
        "m, n times in a row.",
        |a: ScriptMotion, n: INT| {
            if !(1..=1_000_000).contains(&n) {
                return err(format!("repeat: n must be between 1 and 1000000, not {n}"));
            }
            let d = a.1;
            ScriptMotion::node(Motion::Repeat(a.0, n as u32), &[d])
        }
    );
    reg!(
        m_,
        "speed",
        ["m: Motion", "k: number", "Motion"],
        "Time scaled: k = 2 plays twice as fast.",
        |a: ScriptMotion, k: Dynamic| {
            let d = a.1;
            ScriptMotion::node(Motion::Speed(a.0, speed_factor(&k)?), &[d])
        }
    );
    reg!(
        m_,
        "reverse",
        ["m: Motion", "Motion"],
        "Played backwards.",
        |a: ScriptMotion| {
            let d = a.1;
            ScriptMotion::node(Motion::Reverse(a.0), &[d])
        }
    );
    reg!(
        m_,
        "blend",
        ["a: Motion", "b: Motion", "seconds: s", "Motion"],
        "a, handing over smoothly to b during the last `seconds` of a.",
        |a: ScriptMotion, b: ScriptMotion, s: Dynamic| {
            let s = positive(&s, "blend: seconds")?;
            let (da, db) = (a.0.duration(), b.0.duration());
            if s > da || s > db {
                return err(format!(
                    "blend: the hand-over ({s} s) is longer than a motion ({da:.3} s and {db:.3} s)"
                ));
            }
            let d = [a.1, b.1];
            ScriptMotion::node(Motion::Blend(a.0, b.0, s), &d)
        }
    );
    reg!(
        m_,
        "about",
        ["m: Motion", "point: [x, y, z] mm", "Motion"],
        "The motion's rotations taken about a point of the platform (mm).",
        |a: ScriptMotion, p: Dynamic| {
            let d = a.1;
            ScriptMotion::node(Motion::About(a.0, point_of(&p, "about: point")?), &[d])
        }
    );
    let s = session.clone();
    reg!(
        m_,
        "label",
        ["m: Motion", "name: string", "Motion"],
        "A label carried into the log (for reports per segment).",
        move |a: ScriptMotion, name: &str| {
            let id = s.labels.lock().map(|mut t| t.intern(name)).unwrap_or(0);
            if id > u32::from(u16::MAX) {
                return err("label: too many different labels (65535)");
            }
            let d = a.1;
            ScriptMotion::node(Motion::Label(a.0, id as u16, name.into()), &[d])
        }
    );
    reg!(
        m_,
        "duration",
        ["m: Motion", "float"],
        "Duration (s).",
        |a: ScriptMotion| a.0.duration()
    );
    m_.set_getter_fn("duration", |a: &mut ScriptMotion| {
        HostResult::Ok(a.0.duration())
    });
    m_.set_native_fn("to_string", |a: &mut ScriptMotion| {
        HostResult::Ok(a.to_string())
    });
    m_.set_native_fn("to_debug", |a: &mut ScriptMotion| {
        HostResult::Ok(a.to_string())
    });
    reg!(
        m_,
        "pose_at",
        ["m: Motion", "t: s", "Pose"],
        "The motion's pose at time t (relative starts taken from home).",
        |a: ScriptMotion, t: Dynamic| {
            let t = finite(&t, "pose_at: t")?;
            a.0.pose(t).map(ScriptPose).or_else(|e| err(e.to_string()))
        }
    );
    m
}

/// Register the `motion` module and the `Motion` type.
pub fn register(engine: &mut Engine, session: &Arc<Session>) {
    engine.register_type_with_name::<ScriptMotion>("Motion");
    engine.register_global_module(module(session).into());
}
