//! Script-visible values ([`ScriptPose`], [`ScriptMotion`]) and the
//! conversions every module shares: numbers that may be integers or floats,
//! parameter maps with "did you mean" for unknown keys.

use crate::motion::{Coords, Motion};
use crate::units::{coords_from_si, coords_to_si};
use rhai::{Dynamic, EvalAltResult, Map, Position};
use std::sync::Arc;

/// Result of a host function.
pub type HostResult<T> = Result<T, Box<EvalAltResult>>;

/// A pose offset relative to home, as scripts see it. Stored in SI
/// (m, rad); shown and built in mm and degrees.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ScriptPose(pub Coords);

impl ScriptPose {
    /// From mm and degrees.
    pub fn from_mm_deg(c: Coords) -> Self {
        ScriptPose(coords_to_si(c))
    }
    /// In mm and degrees.
    pub fn mm_deg(&self) -> Coords {
        coords_from_si(self.0)
    }
}

impl std::fmt::Display for ScriptPose {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let c = self.mm_deg();
        write!(
            f,
            "pose({}, {}, {}, {}, {}, {})",
            short(c[0]),
            short(c[1]),
            short(c[2]),
            short(c[3]),
            short(c[4]),
            short(c[5])
        )
    }
}

/// A number without trailing noise (at most 6 decimals).
pub fn short(x: f64) -> String {
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// A motion value as scripts see it, with the depth of its tree (a
/// primitive is 1; each combinator adds one to the deepest of its parts).
#[derive(Clone, Debug)]
pub struct ScriptMotion(pub Arc<Motion>, pub u32);

/// Deepest motion tree a script may build: combinators nested (e.g.
/// `.scale(1)` chained) more than this are refused where they are written.
/// Every walk over a motion (sampling, resolving, dropping) recurses once per
/// level, so this bounds the stack a motion needs the same way in `check`,
/// the preflight, `run` and the prompt. A sequence built with `then` counts
/// as one level, however long.
pub const MAX_MOTION_DEPTH: u32 = 200;

impl std::fmt::Display for ScriptMotion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "motion({})", self.0.describe())
    }
}

impl ScriptMotion {
    /// Wrap a primitive motion (depth 1).
    pub fn new(m: Motion) -> Self {
        ScriptMotion(Arc::new(m), 1)
    }

    /// Wrap a combinator over `parts`: one level deeper than the deepest
    /// part, refused beyond [`MAX_MOTION_DEPTH`].
    pub fn node(m: Motion, parts: &[u32]) -> HostResult<Self> {
        let depth = 1 + parts.iter().copied().max().unwrap_or(0);
        if depth > MAX_MOTION_DEPTH {
            return err(format!(
                "this motion nests combinators {depth} deep, beyond the limit of {MAX_MOTION_DEPTH}: build long sequences with then() or a loop, not nested calls"
            ));
        }
        Ok(ScriptMotion(Arc::new(m), depth))
    }

    /// Depth of the parts a `then` flattens this motion into.
    pub fn part_depth(&self) -> u32 {
        match &*self.0 {
            Motion::Chain(_) | Motion::Seq(_) => self.1.saturating_sub(1),
            _ => self.1,
        }
    }
}

/// A value as the prompt shows it: poses and motions as the script's own
/// `to_string` prints them, anything else as Rhai does.
pub fn show(d: &Dynamic) -> String {
    if let Some(p) = d.read_lock::<ScriptPose>() {
        return p.to_string();
    }
    if let Some(m) = d.read_lock::<ScriptMotion>() {
        return m.to_string();
    }
    d.to_string()
}

/// The coordinate index of an axis name (`"x"` … `"yaw"`), or an error
/// naming `verb`, with the closest name as a hint.
pub fn axis_index(name: &str, verb: &str) -> HostResult<usize> {
    match AXES.iter().position(|a| *a == name) {
        Some(i) => Ok(i),
        None => {
            let hint = closest(name, AXES.into_iter())
                .map(|s| format!(": did you mean `{s}`?"))
                .unwrap_or_default();
            err(format!(
                "{verb}: unknown axis \"{name}\"{hint} (axes: x, y, z, roll, pitch, yaw)"
            ))
        }
    }
}

/// A runtime error with a message (position filled in by the caller's call site).
pub fn err<T>(msg: impl Into<String>) -> HostResult<T> {
    Err(Box::new(EvalAltResult::ErrorRuntime(
        Dynamic::from(msg.into()),
        Position::NONE,
    )))
}

/// A number from an integer or a float, with `what` naming it in errors.
pub fn num(d: &Dynamic, what: &str) -> HostResult<f64> {
    if let Ok(f) = d.as_float() {
        Ok(f)
    } else if let Ok(i) = d.as_int() {
        Ok(i as f64)
    } else {
        err(format!("{what} must be a number, not {}", type_name(d)))
    }
}

/// A finite number.
pub fn finite(d: &Dynamic, what: &str) -> HostResult<f64> {
    let x = num(d, what)?;
    if x.is_finite() {
        Ok(x)
    } else {
        err(format!("{what} must be finite, not {x}"))
    }
}

/// A positive finite number.
pub fn positive(d: &Dynamic, what: &str) -> HostResult<f64> {
    let x = finite(d, what)?;
    if x > 0.0 {
        Ok(x)
    } else {
        err(format!("{what} must be positive, not {}", short(x)))
    }
}

/// A non-negative finite number.
pub fn non_negative(d: &Dynamic, what: &str) -> HostResult<f64> {
    let x = finite(d, what)?;
    if x >= 0.0 {
        Ok(x)
    } else {
        err(format!("{what} must not be negative, not {}", short(x)))
    }
}

/// The script-facing type name of a value.
pub fn type_name(d: &Dynamic) -> String {
    if d.is::<ScriptPose>() {
        "Pose".into()
    } else if d.is::<ScriptMotion>() {
        "Motion".into()
    } else {
        match d.type_name() {
            "i64" => "integer".into(),
            "f64" => "float".into(),
            "map" => "map".into(),
            "array" => "array".into(),
            "string" => "string".into(),
            t => t.into(),
        }
    }
}

/// A pose from a value: a `Pose`, an array of six numbers, or a map of axes.
pub fn pose_of(d: &Dynamic, what: &str) -> HostResult<ScriptPose> {
    if let Some(p) = d.read_lock::<ScriptPose>() {
        return Ok(*p);
    }
    if d.is_array() {
        let a = d
            .read_lock::<rhai::Array>()
            .map(|a| a.clone())
            .unwrap_or_default();
        if a.len() != 6 {
            return err(format!(
                "{what}: an array pose needs 6 numbers [x, y, z, roll, pitch, yaw] (mm, deg), not {}",
                a.len()
            ));
        }
        let mut c = [0.0; 6];
        for (i, v) in a.iter().enumerate() {
            c[i] = finite(v, &format!("{what}[{i}]"))?;
        }
        return Ok(ScriptPose::from_mm_deg(c));
    }
    if d.is_map() {
        let m = d.read_lock::<Map>().map(|m| m.clone()).unwrap_or_default();
        return pose_of_map(&m, what);
    }
    err(format!(
        "{what} must be a pose (pose(...), [x, y, z, roll, pitch, yaw] or #{{ z: ... }}), not {}",
        type_name(d)
    ))
}

/// Axis names in coordinate order.
use crate::pose::AXES;

/// A pose from a map of axes (`#{ z: 10, yaw: 5 }`), missing axes 0.
pub fn pose_of_map(m: &Map, what: &str) -> HostResult<ScriptPose> {
    check_keys(m, &AXES, what)?;
    let mut c = [0.0; 6];
    for (i, a) in AXES.iter().enumerate() {
        if let Some(v) = m.get(*a) {
            c[i] = finite(v, &format!("{what}: {a}"))?;
        }
    }
    Ok(ScriptPose::from_mm_deg(c))
}

/// Refuse keys that are not in `known`, suggesting the closest one.
pub fn check_keys(m: &Map, known: &[&str], what: &str) -> HostResult<()> {
    for k in m.keys() {
        if !known.contains(&k.as_str()) {
            let hint = match closest(k, known.iter().copied()) {
                Some(s) => format!(": did you mean `{s}`?"),
                None => String::new(),
            };
            return err(format!(
                "{what}: unknown parameter `{k}`{hint} (parameters: {})",
                known.join(", ")
            ));
        }
    }
    Ok(())
}

/// Optional number parameter from a map.
pub fn opt_num(m: &Map, key: &str, what: &str) -> HostResult<Option<f64>> {
    m.get(key)
        .map(|v| finite(v, &format!("{what}: {key}")))
        .transpose()
}

/// Optional string parameter from a map.
pub fn opt_str(m: &Map, key: &str, what: &str) -> HostResult<Option<String>> {
    match m.get(key) {
        None => Ok(None),
        Some(v) if v.is_string() => Ok(Some(v.to_string())),
        Some(v) if v.is_bool() => Ok(Some(
            if v.as_bool().unwrap_or(false) {
                "cw"
            } else {
                "off"
            }
            .into(),
        )),
        Some(v) => err(format!(
            "{what}: {key} must be a string, not {}",
            type_name(v)
        )),
    }
}

/// Three numbers (mm) from an array `[x, y, z]` or a pose's translation.
pub fn point_of(d: &Dynamic, what: &str) -> HostResult<[f64; 3]> {
    if let Some(p) = d.read_lock::<ScriptPose>() {
        return Ok([p.0[0], p.0[1], p.0[2]]);
    }
    if d.is_array() {
        let a = d
            .read_lock::<rhai::Array>()
            .map(|a| a.clone())
            .unwrap_or_default();
        if a.len() == 3 {
            let mut c = [0.0; 3];
            for (i, v) in a.iter().enumerate() {
                c[i] = finite(v, &format!("{what}[{i}]"))? * 1e-3;
            }
            return Ok(c);
        }
    }
    err(format!(
        "{what} must be a point [x, y, z] in mm, not {}",
        type_name(d)
    ))
}

/// Levenshtein distance.
pub fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

/// The closest candidate within a distance of a third of the word (at least 1, at most 3).
pub fn closest<'a>(word: &str, candidates: impl Iterator<Item = &'a str>) -> Option<&'a str> {
    let limit = (word.chars().count() / 3).clamp(1, 3);
    candidates
        .filter(|c| *c != word)
        .filter(|c| edit_distance(word, c) < word.chars().count().max(c.chars().count()))
        .map(|c| (edit_distance(word, c), c))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, c)| (*d, c.len()))
        .map(|(_, c)| c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suggestions() {
        assert_eq!(edit_distance("sinee", "sine"), 1);
        assert_eq!(
            closest("amplitud", ["axis", "amplitude", "freq"].into_iter()),
            Some("amplitude")
        );
        assert_eq!(closest("zzzzzz", ["axis", "freq"].into_iter()), None);
        assert_eq!(short(20.0), "20");
        assert_eq!(short(-0.0), "0");
        assert_eq!(short(1.25), "1.25");
    }
}
