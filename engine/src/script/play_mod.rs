//! Script module `play`: the program's verbs. `play(m)` samples a motion
//! into the run's sink (joined smoothly to what was played before; blocks
//! while the sink's ring is full); `wait(s)` holds where the platform is.
//! Each call renews the operation budget between plays.
//!
//! `jog(axis, amount)`, `go_to(pose)` and `go_home()` (each with an optional
//! duration) are the prompt's short moves as verbs: a minimum-jerk move
//! from where the last motion ended — moving or not, the move blends out of
//! its velocity and acceleration — to rest at the target. Without a duration
//! it follows from the distance ([`JogConfig`](super::JogConfig)). With
//! a robot in the configuration (`ScriptConfig::reach`) a target out of
//! reach is refused before anything moves.

use super::error::{PlayFailure, StopSignal};
use super::session::Session;
use super::value::{
    axis_index, err, finite, non_negative, pose_of, positive, HostResult, ScriptMotion,
};
use crate::motion::{Coords, Motion, MotionError};
use crate::pose::AXES;
use crate::source::{PlayError, Sampler, Stop};
use crate::units::coords_to_si;
use rhai::{
    Dynamic, Engine, EvalAltResult, FuncRegistration, ImmutableString, Module, NativeCallContext,
    Position,
};
use std::sync::Arc;

/// `file:line:col` of the current call.
fn origin_of(ctx: &NativeCallContext, session: &Session) -> String {
    let pos = ctx.call_position();
    let file = ctx.call_source().map(str::to_string).unwrap_or_else(|| {
        session
            .main_file
            .lock()
            .map(|f| f.clone())
            .unwrap_or_default()
    });
    match pos.line() {
        Some(l) => format!("{file}:{l}:{}", pos.position().unwrap_or(1)),
        None => file,
    }
}

fn play_motion(
    ctx: &NativeCallContext,
    session: &Session,
    verb: &str,
    m: &Motion,
) -> HostResult<()> {
    with_producer(ctx, session, verb, |p, id| p.play(m, id))
}

/// The program's sampler, refused inside a motion closure: a closure runs
/// while its motion is being sampled (the sampler is busy with it), so a
/// verb there could only deadlock on it or play into the middle of it.
/// `try_lock` makes sure no path takes the sampler twice.
fn sampler<'a>(
    session: &'a Session,
    verb: &str,
) -> HostResult<std::sync::MutexGuard<'a, Option<Sampler>>> {
    if session.guard.in_closure() {
        return err(format!(
            "{verb}() cannot be called inside a motion closure: a closure only computes the pose at its time t; call {verb}() at the top level or in a function, outside motion(...)"
        ));
    }
    match session.producer.try_lock() {
        Ok(g) => Ok(g),
        Err(std::sync::TryLockError::WouldBlock) => err(format!(
            "{verb}() cannot be called while a motion is being sampled (inside a motion closure)"
        )),
        Err(std::sync::TryLockError::Poisoned(_)) => err("the sampler is poisoned"),
    }
}

/// Run `f` on the program's sampler with the call's origin id, and map what
/// it returns to a script result.
pub(crate) fn with_producer(
    ctx: &NativeCallContext,
    session: &Session,
    verb: &str,
    f: impl FnOnce(&mut Sampler, u32) -> Result<(), PlayError>,
) -> HostResult<()> {
    let origin = origin_of(ctx, session);
    let id = session
        .origins
        .lock()
        .map(|mut t| t.intern(&origin))
        .unwrap_or(0);
    let mut guard = sampler(session, verb)?;
    let Some(producer) = guard.as_mut() else {
        return err(format!(
            "{verb}() is not allowed here (outside a running program, e.g. in a module's top level)"
        ));
    };
    let before = producer.count();
    let r = f(producer, id);
    let advanced = producer.count() != before;
    drop(guard);
    // Only motion that takes time renews the budget: `loop { play(hold(0)) }`
    // still ends at the operation limit.
    if advanced {
        session.guard.renew();
    }
    match r {
        Ok(()) => Ok(()),
        Err(PlayError::Stop(s)) => Err(Box::new(EvalAltResult::ErrorRuntime(
            Dynamic::from(StopSignal(s)),
            Position::NONE,
        ))),
        Err(PlayError::Motion(MotionError::Stopped)) => Err(Box::new(EvalAltResult::ErrorRuntime(
            Dynamic::from(StopSignal(Stop::Requested)),
            Position::NONE,
        ))),
        Err(PlayError::Motion(e)) => Err(Box::new(EvalAltResult::ErrorRuntime(
            Dynamic::from(PlayFailure { error: e, origin }),
            Position::NONE,
        ))),
    }
}

/// Build the `play` module.
/// A move from where the last motion ended to rest at `target(from)` (m, rad).
fn move_here(
    ctx: &NativeCallContext,
    session: &Session,
    what: &str,
    target: impl FnOnce(&Coords) -> Coords,
    seconds: Option<f64>,
) -> HostResult<()> {
    let verb = what.split(' ').next().unwrap_or(what);
    with_producer(ctx, session, verb, |p, id| {
        let last = p.last();
        let to = target(&last.p);
        if let Some(model) = &session.config.reach {
            if let Some(why) = crate::kinematics::why_unreachable(model, &to) {
                return Err(
                    Stop::Refused(format!("{what}: {why}; the platform did not move")).into(),
                );
            }
        }
        let d = match seconds {
            Some(s) => s / p.speed(),
            None => {
                let cfg = &session.config.jog;
                let join = p.join();
                let mut d = cfg.min_duration;
                for i in 0..6 {
                    let speed = if i < 3 { cfg.speed.0 } else { cfg.speed.1 };
                    d = d
                        .max((to[i] - last.p[i]).abs() / speed)
                        // Time to take the velocity it moves at down to rest.
                        .max(2.0 * last.v[i].abs() / join.accel[i]);
                }
                d / p.speed()
            }
        };
        if let Some(model) = &session.config.reach {
            let dt = 1.0 / session.config.producer.rate_hz;
            if let Some(why) = too_fast(&model.limits, &last, &to, d, dt, p.speed()) {
                return Err(
                    Stop::Refused(format!("{what}: {why}; the platform did not move")).into(),
                );
            }
        }
        p.move_from_here(to, d, id)
    })
}

/// Whether the minimum-jerk move from `from` to rest at `to` over `d` s
/// (rounded to whole samples, as it is played) needs more velocity,
/// acceleration or jerk than `limits` allow on some axis: the first excess in
/// words, with the shortest duration that would do. `speed` is the speed
/// factor the duration was divided by: the words give the durations as
/// the user wrote them.
pub(crate) fn too_fast(
    limits: &crate::robot::PoseLimits,
    from: &crate::motion::Kin,
    to: &Coords,
    d: f64,
    dt: f64,
    speed: f64,
) -> Option<String> {
    let given = d * speed;
    let d = (d / dt).round().max(1.0) * dt;
    let n = (d / dt).round() as usize;
    for i in 0..6 {
        let c = crate::motion::quintic_coefficients(
            (from.p[i], from.v[i], from.a[i]),
            (to[i], 0.0, 0.0),
            d,
        );
        let (mut v, mut a, mut j) = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..=n {
            let t = k as f64 * dt;
            v = v.max(
                (c[1] + t * (2.0 * c[2] + t * (3.0 * c[3] + t * (4.0 * c[4] + t * 5.0 * c[5]))))
                    .abs(),
            );
            a = a.max((2.0 * c[2] + t * (6.0 * c[3] + t * (12.0 * c[4] + t * 20.0 * c[5]))).abs());
            j = j.max((6.0 * c[3] + t * (24.0 * c[4] + t * 60.0 * c[5])).abs());
        }
        // A one-sample move is a jump: its rates are those of a step.
        if n <= 1 {
            let h = (to[i] - from.p[i]).abs();
            v = v.max(h / dt);
            a = a.max(h / (dt * dt));
            j = j.max(h / (dt * dt * dt));
        }
        let ratio = (v / limits.velocity[i])
            .max((a / limits.acceleration[i]).sqrt())
            .max((j / limits.jerk[i]).cbrt());
        if ratio > 1.0 {
            let (unit, k) = if i < 3 {
                ("mm", 1e3)
            } else {
                ("deg", 180.0 / std::f64::consts::PI)
            };
            let what = if v > limits.velocity[i] {
                format!(
                    "{:.0} {unit}/s, beyond its velocity limit {:.0} {unit}/s",
                    v * k,
                    limits.velocity[i] * k
                )
            } else if a > limits.acceleration[i] {
                format!(
                    "{:.0} {unit}/s², beyond its acceleration limit {:.0} {unit}/s²",
                    a * k,
                    limits.acceleration[i] * k
                )
            } else {
                format!(
                    "a jerk of {:.3e} {unit}/s³, beyond its jerk limit {:.3e} {unit}/s³",
                    j * k,
                    limits.jerk[i] * k
                )
            };
            // The shortest rest-to-rest minimum-jerk move over this distance
            // (peaks 1.875·h/T, 5.7735·h/T², 60·h/T³), with 5 % to spare.
            let h = (to[i] - from.p[i]).abs();
            let t_min = (1.875 * h / limits.velocity[i])
                .max((5.7735 * h / limits.acceleration[i]).sqrt())
                .max((60.0 * h / limits.jerk[i]).cbrt());
            let shortest = ((t_min * 1.05 / dt) - 1e-6).ceil().max(10.0) * dt;
            let over = if (speed - 1.0).abs() > 1e-9 {
                format!(
                    "over {given:.3} s (at speed {:.0} %: {d:.3} s)",
                    speed * 100.0
                )
            } else {
                format!("over {d:.3} s")
            };
            return Some(format!(
                "{over} it needs {} at {what}: give it at least {:.3} s",
                AXES[i],
                shortest * speed
            ));
        }
    }
    None
}

fn jog(
    ctx: &NativeCallContext,
    session: &Session,
    axis: &str,
    amount: &Dynamic,
    seconds: Option<f64>,
) -> HostResult<()> {
    let i = axis_index(axis, "jog")?;
    let amount = finite(amount, "jog: amount")?;
    let mut c = [0.0; 6];
    c[i] = amount;
    let delta = coords_to_si(c);
    let what = format!("jog {axis} {amount:+}");
    move_here(
        ctx,
        session,
        &what,
        |from| std::array::from_fn(|k| from[k] + delta[k]),
        seconds,
    )
}

fn register_moves(m: &mut Module, session: &Arc<Session>) {
    let s = session.clone();
    FuncRegistration::new("jog")
        .with_params_info(["axis: &str", "amount: mm|deg"])
        .with_comments([
            "/// Move `amount` along one axis (\"x\", \"y\", \"z\" in mm, \"roll\", \"pitch\", \"yaw\" in deg) from where the platform is, at the jog speed.",
        ])
        .set_into_module(m, move |ctx: NativeCallContext, axis: ImmutableString, a: Dynamic| {
            jog(&ctx, &s, &axis, &a, None)
        });
    let s = session.clone();
    FuncRegistration::new("jog")
        .with_params_info(["axis: &str", "amount: mm|deg", "seconds: s"])
        .with_comments(["/// Move `amount` along one axis over `seconds`."])
        .set_into_module(
            m,
            move |ctx: NativeCallContext, axis: ImmutableString, a: Dynamic, d: Dynamic| {
                let d = positive(&d, "jog: seconds")?;
                jog(&ctx, &s, &axis, &a, Some(d))
            },
        );
    let s = session.clone();
    FuncRegistration::new("go_to")
        .with_params_info(["target: Pose"])
        .with_comments(["/// Move to `target` (relative to home) at the jog speed."])
        .set_into_module(m, move |ctx: NativeCallContext, t: Dynamic| {
            let to = pose_of(&t, "go_to: target")?.0;
            move_here(&ctx, &s, "go_to", |_| to, None)
        });
    let s = session.clone();
    FuncRegistration::new("go_to")
        .with_params_info(["target: Pose", "seconds: s"])
        .with_comments(["/// Move to `target` (relative to home) over `seconds`."])
        .set_into_module(m, move |ctx: NativeCallContext, t: Dynamic, d: Dynamic| {
            let to = pose_of(&t, "go_to: target")?.0;
            let d = positive(&d, "go_to: seconds")?;
            move_here(&ctx, &s, "go_to", |_| to, Some(d))
        });
    let s = session.clone();
    FuncRegistration::new("go_home")
        .with_comments(["/// Move back to home at the jog speed."])
        .set_into_module(m, move |ctx: NativeCallContext| {
            move_here(&ctx, &s, "go_home", |_| [0.0; 6], None)
        });
    let s = session.clone();
    FuncRegistration::new("go_home")
        .with_params_info(["seconds: s"])
        .with_comments(["/// Move back to home over `seconds`."])
        .set_into_module(m, move |ctx: NativeCallContext, d: Dynamic| {
            let d = positive(&d, "go_home: seconds")?;
            move_here(&ctx, &s, "go_home", |_| [0.0; 6], Some(d))
        });
}

pub fn module(session: &Arc<Session>) -> Module {
    let mut m = Module::new();
    let s = session.clone();
    FuncRegistration::new("play")
        .with_params_info(["m: Motion"])
        .with_comments(["/// Play a motion now (after what was played before), joined smoothly."])
        .set_into_module(&mut m, move |ctx: NativeCallContext, mo: ScriptMotion| {
            play_motion(&ctx, &s, "play", &mo.0)
        });
    let s = session.clone();
    FuncRegistration::new("wait")
        .with_params_info(["seconds: s"])
        .with_comments(["/// Hold where the platform is for `seconds`."])
        .set_into_module(&mut m, move |ctx: NativeCallContext, d: Dynamic| {
            let d = non_negative(&d, "wait: seconds")?;
            play_motion(
                &ctx,
                &s,
                "wait",
                &Motion::prim(crate::motion::Hold {
                    pose: None,
                    duration: d,
                }),
            )
        });
    let s = session.clone();
    FuncRegistration::new("time")
        .with_params_info(["float"])
        .with_comments([
            "/// Program time (s) at the end of what was played so far (not the wall clock); at the prompt, the engine's time (s since the session started).",
        ])
        .set_into_module(&mut m, move || -> HostResult<f64> {
            let g = sampler(&s, "time")?;
            HostResult::Ok(
                g.as_ref()
                    .map_or(0.0, |p| p.engine_time().unwrap_or_else(|| p.time())),
            )
        });
    register_moves(&mut m, session);
    m
}

/// Register the `play` module.
pub fn register(engine: &mut Engine, session: &Arc<Session>) {
    engine.register_global_module(module(session).into());
}
