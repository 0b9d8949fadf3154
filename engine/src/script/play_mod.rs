//! Script module `play`: the program's verbs. `play(m)` samples a motion
//! into the run's sink (joined smoothly to what was played before; blocks
//! while the sink's ring is full); `wait(s)` holds where the platform is.
//! Each call renews the operation budget between plays.

use super::error::{PlayFailure, StopSignal};
use super::host::Session;
use super::producer::PlayError;
use super::value::{err, non_negative, HostResult, ScriptMotion};
use crate::motion::{Motion, MotionError};
use rhai::{Dynamic, Engine, EvalAltResult, FuncRegistration, Module, NativeCallContext, Position};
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

fn play_motion(ctx: &NativeCallContext, session: &Session, m: &Motion) -> HostResult<()> {
    let origin = origin_of(ctx, session);
    let id = session
        .origins
        .lock()
        .map(|mut t| t.intern(&origin))
        .unwrap_or(0);
    let mut guard = session
        .producer
        .lock()
        .map_err(|_| "the sampler is poisoned".to_string())?;
    let Some(producer) = guard.as_mut() else {
        return err(
            "play() is not allowed here (outside a running program, e.g. in a module's top level)",
        );
    };
    let r = producer.play(m, id);
    drop(guard);
    session.guard.renew();
    match r {
        Ok(()) => Ok(()),
        Err(PlayError::Stop(s)) => Err(Box::new(EvalAltResult::ErrorRuntime(
            Dynamic::from(StopSignal(s)),
            Position::NONE,
        ))),
        Err(PlayError::Motion(MotionError::Stopped)) => Err(Box::new(EvalAltResult::ErrorRuntime(
            Dynamic::from(StopSignal(super::producer::Stop::Requested)),
            Position::NONE,
        ))),
        Err(PlayError::Motion(e)) => Err(Box::new(EvalAltResult::ErrorRuntime(
            Dynamic::from(PlayFailure { error: e, origin }),
            Position::NONE,
        ))),
    }
}

/// Build the `play` module.
pub fn module(session: &Arc<Session>) -> Module {
    let mut m = Module::new();
    let s = session.clone();
    FuncRegistration::new("play")
        .with_params_info(["m: Motion"])
        .with_comments(["/// Play a motion now (after what was played before), joined smoothly."])
        .set_into_module(&mut m, move |ctx: NativeCallContext, mo: ScriptMotion| {
            play_motion(&ctx, &s, &mo.0)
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
                &Motion::Hold {
                    pose: None,
                    duration: d,
                },
            )
        });
    let s = session.clone();
    FuncRegistration::new("time")
        .with_params_info(["float"])
        .with_comments([
            "/// Program time (s) at the end of what was played so far (not the wall clock).",
        ])
        .set_into_module(&mut m, move || -> HostResult<f64> {
            let g = s
                .producer
                .lock()
                .map_err(|_| "the sampler is poisoned".to_string())?;
            HostResult::Ok(g.as_ref().map_or(0.0, |p| p.time()))
        });
    m
}

/// Register the `play` module.
pub fn register(engine: &mut Engine, session: &Arc<Session>) {
    engine.register_global_module(module(session).into());
}
