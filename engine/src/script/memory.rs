//! The memory budget of a script's data.
//!
//! Rhai's own size limits (`max_string_size`, `max_array_size`,
//! `max_map_size`) rescan a whole array after every call that takes it by
//! reference, so a loop of pushes costs the square of its length. A program
//! that can count its heap instead installs a meter with
//! [`set_memory_meter`] (the `mpscript` binary counts every allocation with a
//! global allocator): then those limits are off, and the script stops at its
//! next operation once the heap grew more than
//! [`ScriptConfig::max_memory`](super::ScriptConfig::max_memory) bytes since
//! the script's engine was built. A doubling per operation (`a += a`)
//! overshoots by at most one doubling. The calls that allocate a size set by
//! a number (`pad` of arrays, strings and blobs, `blob(n)`, `blob(n, v)`) are
//! replaced by versions that refuse a request larger than the budget left,
//! before allocating. Without a meter (library users, tests) Rhai's size
//! limits hold as before.

use super::host::Session;
use rhai::{Array, Blob, Dynamic, Engine, EvalAltResult, ImmutableString, NativeCallContext, INT};
use std::sync::{Arc, OnceLock};

/// Reads how many bytes the process has allocated now.
pub type MemoryMeter = fn() -> usize;

static METER: OnceLock<MemoryMeter> = OnceLock::new();

/// Install the process's heap meter (once; later calls are ignored). Engines
/// built afterwards with a default [`super::ScriptConfig`] use it.
pub fn set_memory_meter(meter: MemoryMeter) {
    let _ = METER.set(meter);
}

/// The installed heap meter, if any.
pub fn memory_meter() -> Option<MemoryMeter> {
    METER.get().copied()
}

/// The token of the error raised when the script's data passed its budget.
pub(crate) const OVER_BUDGET: &str = "memory";
/// The token of the error raised when one call asks for more than is left.
pub(crate) const REQUEST_REFUSED: &str = "memory-request";

type Res<T> = Result<T, Box<EvalAltResult>>;

/// Refuse `bytes` if they exceed what is left of the budget.
fn reserve(ctx: &NativeCallContext, session: &Session, bytes: usize) -> Res<()> {
    match session.guard.memory_left() {
        Some(left) if bytes > left => Err(EvalAltResult::ErrorTerminated(
            Dynamic::from(REQUEST_REFUSED),
            ctx.call_position(),
        )
        .into()),
        _ => Ok(()),
    }
}

/// The new length asked for, if longer than `now`.
fn growth(len: INT, now: usize) -> Option<usize> {
    let len = usize::try_from(len).ok()?;
    (len > now).then_some(len)
}

/// Register the checked versions of the calls whose allocation is set by a
/// number argument (only with a meter: without one, Rhai's own checks hold).
pub(crate) fn register(engine: &mut Engine, session: &Arc<Session>) {
    let s = session.clone();
    engine.register_fn(
        "pad",
        move |ctx: NativeCallContext, a: &mut Array, len: INT, item: Dynamic| -> Res<()> {
            if let Some(len) = growth(len, a.len()) {
                let each = std::mem::size_of::<Dynamic>();
                reserve(&ctx, &s, (len - a.len()).saturating_mul(each))?;
                a.resize(len, item);
            }
            Ok(())
        },
    );
    let s = session.clone();
    engine.register_fn(
        "pad",
        move |ctx: NativeCallContext, t: &mut ImmutableString, len: INT, c: char| -> Res<()> {
            let now = t.chars().count();
            if let Some(len) = growth(len, now) {
                reserve(&ctx, &s, (len - now).saturating_mul(c.len_utf8()))?;
                let p = t.make_mut();
                p.extend(std::iter::repeat_n(c, len - now));
            }
            Ok(())
        },
    );
    let s = session.clone();
    engine.register_fn(
        "pad",
        move |ctx: NativeCallContext, t: &mut ImmutableString, len: INT, pad: &str| -> Res<()> {
            let now = t.chars().count();
            let Some(len) = growth(len, now) else {
                return Ok(());
            };
            if pad.is_empty() {
                return Ok(());
            }
            let widest = pad.chars().map(char::len_utf8).max().unwrap_or(1);
            reserve(&ctx, &s, (len - now).saturating_mul(widest))?;
            let p = t.make_mut();
            p.extend(pad.chars().cycle().take(len - now));
            Ok(())
        },
    );
    let s = session.clone();
    engine.register_fn(
        "pad",
        move |ctx: NativeCallContext, b: &mut Blob, len: INT, v: INT| -> Res<()> {
            if let Some(len) = growth(len, b.len()) {
                reserve(&ctx, &s, len - b.len())?;
                b.resize(len, (v & 0xff) as u8);
            }
            Ok(())
        },
    );
    let s = session.clone();
    engine.register_fn(
        "blob",
        move |ctx: NativeCallContext, len: INT| -> Res<Blob> { blob(&ctx, &s, len, 0) },
    );
    let s = session.clone();
    engine.register_fn(
        "blob",
        move |ctx: NativeCallContext, len: INT, v: INT| -> Res<Blob> { blob(&ctx, &s, len, v) },
    );
}

fn blob(ctx: &NativeCallContext, session: &Session, len: INT, v: INT) -> Res<Blob> {
    let Some(len) = growth(len, 0) else {
        return Ok(Blob::new());
    };
    reserve(ctx, session, len)?;
    Ok(vec![(v & 0xff) as u8; len])
}
