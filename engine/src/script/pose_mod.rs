//! Script module `pose`: building poses (mm and degrees relative to home),
//! reading their axes, and pose arithmetic.
//!
//! `pose(x, y, z, roll, pitch, yaw)`, `pose(#{ z: 10, yaw: 5 })`,
//! `pose([x, y, z, roll, pitch, yaw])`, `home()`; `a + b`, `a - b`, `-a`,
//! `a * k`, `k * a`, `a / k` act on coordinates (superposition of offsets);
//! `a.compose(b)` is the rigid composition (b expressed in a's frame);
//! `a.lerp(b, s)` interpolates (linear position, spherical orientation);
//! `p.x`, `p.y`, `p.z` (mm), `p.roll`, `p.pitch`, `p.yaw` (deg).

use super::value::{finite, pose_of, pose_of_map, HostResult, ScriptPose};
use crate::pose::Pose;
use rhai::{Dynamic, Engine, FuncRegistration, Map, Module, FLOAT};

macro_rules! reg {
    ($m:expr, $name:expr, $params:expr, $doc:expr, $f:expr) => {
        FuncRegistration::new($name)
            .with_params_info($params)
            .with_comments([concat!("/// ", $doc)])
            .set_into_module($m, $f);
    };
}

fn pose6(v: [&Dynamic; 6]) -> HostResult<ScriptPose> {
    const N: [&str; 6] = [
        "pose: x",
        "pose: y",
        "pose: z",
        "pose: roll",
        "pose: pitch",
        "pose: yaw",
    ];
    let mut c = [0.0; 6];
    for i in 0..6 {
        c[i] = finite(v[i], N[i])?;
    }
    HostResult::Ok(ScriptPose::from_mm_deg(c))
}

fn map2(a: &ScriptPose, b: &ScriptPose, f: impl Fn(f64, f64) -> f64) -> HostResult<ScriptPose> {
    finite_pose(ScriptPose(std::array::from_fn(|i| f(a.0[i], b.0[i]))))
}

/// Pose arithmetic that overflowed is refused where it happens.
fn finite_pose(p: ScriptPose) -> HostResult<ScriptPose> {
    match p.0.iter().position(|x| !x.is_finite()) {
        None => Ok(p),
        Some(i) => super::value::err(format!(
            "pose arithmetic overflowed: {} became {}",
            crate::pose::AXES[i],
            p.0[i]
        )),
    }
}

/// Build the `pose` module.
pub fn module() -> Module {
    let mut m = Module::new();
    let m_ = &mut m;
    reg!(
        m_,
        "pose",
        [
            "x: mm",
            "y: mm",
            "z: mm",
            "roll: deg",
            "pitch: deg",
            "yaw: deg",
            "Pose"
        ],
        "A pose relative to home: x, y, z in mm, roll, pitch, yaw in degrees.",
        |x: Dynamic, y: Dynamic, z: Dynamic, r: Dynamic, p: Dynamic, w: Dynamic| pose6([
            &x, &y, &z, &r, &p, &w
        ])
    );
    reg!(
        m_,
        "pose",
        ["axes: Map", "Pose"],
        "A pose from named axes, e.g. pose(#{ z: 10, yaw: 5 }); missing axes are 0.",
        |axes: Map| pose_of_map(&axes, "pose")
    );
    reg!(
        m_,
        "pose",
        ["coords: Array", "Pose"],
        "A pose from [x, y, z, roll, pitch, yaw] (mm, deg).",
        |a: rhai::Array| pose_of(&Dynamic::from_array(a), "pose")
    );
    reg!(
        m_,
        "home",
        ["Pose"],
        "The home pose (all zero).",
        ScriptPose::default
    );
    reg!(
        m_,
        "+",
        ["a: Pose", "b: Pose", "Pose"],
        "Sum of offsets.",
        |a: ScriptPose, b: ScriptPose| map2(&a, &b, |x, y| x + y)
    );
    reg!(
        m_,
        "-",
        ["a: Pose", "b: Pose", "Pose"],
        "Difference of offsets.",
        |a: ScriptPose, b: ScriptPose| map2(&a, &b, |x, y| x - y)
    );
    reg!(
        m_,
        "-",
        ["a: Pose", "Pose"],
        "Opposite offset.",
        |a: ScriptPose| HostResult::Ok(ScriptPose(a.0.map(|x| -x)))
    );
    reg!(
        m_,
        "*",
        ["a: Pose", "k: number", "Pose"],
        "Scaled offset.",
        |a: ScriptPose, k: Dynamic| {
            let k = finite(&k, "scale factor")?;
            finite_pose(ScriptPose(a.0.map(|x| x * k)))
        }
    );
    reg!(
        m_,
        "*",
        ["k: number", "a: Pose", "Pose"],
        "Scaled offset.",
        |k: Dynamic, a: ScriptPose| {
            let k = finite(&k, "scale factor")?;
            finite_pose(ScriptPose(a.0.map(|x| x * k)))
        }
    );
    reg!(
        m_,
        "/",
        ["a: Pose", "k: number", "Pose"],
        "Offset divided by k.",
        |a: ScriptPose, k: Dynamic| {
            let k = finite(&k, "divisor")?;
            if k == 0.0 {
                return super::value::err("a pose cannot be divided by 0");
            }
            finite_pose(ScriptPose(a.0.map(|x| x / k)))
        }
    );
    reg!(
        m_,
        "==",
        ["a: Pose", "b: Pose", "bool"],
        "Equal poses.",
        |a: ScriptPose, b: ScriptPose| HostResult::Ok(a == b)
    );
    reg!(
        m_,
        "compose",
        ["a: Pose", "b: Pose", "Pose"],
        "Rigid composition: b applied in the frame of a.",
        |a: ScriptPose, b: ScriptPose| HostResult::Ok(ScriptPose(
            Pose(Pose::from_coords(a.0).0 * Pose::from_coords(b.0).0).coords()
        ))
    );
    reg!(
        m_,
        "lerp",
        ["a: Pose", "b: Pose", "s: number", "Pose"],
        "Interpolation from a (s = 0) to b (s = 1): linear position, spherical orientation.",
        |a: ScriptPose, b: ScriptPose, s: Dynamic| {
            let s = finite(&s, "lerp: s")?;
            HostResult::Ok(ScriptPose(
                Pose::from_coords(a.0)
                    .interpolate(&Pose::from_coords(b.0), s)
                    .coords(),
            ))
        }
    );
    for (i, name) in crate::pose::AXES.into_iter().enumerate() {
        m_.set_getter_fn(name, move |p: &mut ScriptPose| {
            HostResult::Ok(p.mm_deg()[i] as FLOAT)
        });
    }
    m_.set_native_fn("to_string", |p: &mut ScriptPose| {
        HostResult::Ok(p.to_string())
    });
    m_.set_native_fn("to_debug", |p: &mut ScriptPose| {
        HostResult::Ok(p.to_string())
    });
    m_.set_native_fn("to_array", |p: &mut ScriptPose| {
        HostResult::Ok(
            p.mm_deg()
                .iter()
                .map(|x| Dynamic::from_float(*x))
                .collect::<rhai::Array>(),
        )
    });
    m
}

/// Register the `pose` module and the `Pose` type.
pub fn register(engine: &mut Engine) {
    engine.register_type_with_name::<ScriptPose>("Pose");
    engine.register_global_module(module().into());
}

#[cfg(test)]
mod tests {
    use super::*;

    fn eng() -> Engine {
        let mut e = Engine::new();
        register(&mut e);
        e
    }

    #[test]
    fn integers_and_floats_both_work() {
        let e = eng();
        let p: ScriptPose = e.eval("pose(0, 0, 10, 0.5, 0, 5)").unwrap();
        assert_eq!(p.mm_deg()[2], 10.0);
        assert!((p.0[5] - 5f64.to_radians()).abs() < 1e-15);
        let q: ScriptPose = e.eval("pose(#{ z: 10, yaw: 5 })").unwrap();
        assert!((q.0[2] - 0.01).abs() < 1e-15 && (q.0[5] - p.0[5]).abs() < 1e-15);
        let z: f64 = e.eval("pose(#{ z: 10 }).z").unwrap();
        assert!((z - 10.0).abs() < 1e-12);
        let s: String = e
            .eval("(pose(1, 2, 3, 0, 0, 0) * 2 + home()).to_string()")
            .unwrap();
        assert_eq!(s, "pose(2, 4, 6, 0, 0, 0)");
        let l: f64 = e
            .eval("home().lerp(pose(0, 0, 10, 0, 0, 0), 0.25).z")
            .unwrap();
        assert!((l - 2.5).abs() < 1e-12);
        let c: f64 = e
            .eval("pose(0, 0, 0, 0, 0, 90).compose(pose(10, 0, 0, 0, 0, 0)).y")
            .unwrap();
        assert!((c - 10.0).abs() < 1e-9);
        let bad = e
            .eval::<ScriptPose>("pose(#{ zz: 1 })")
            .unwrap_err()
            .to_string();
        assert!(
            bad.contains("unknown parameter `zz`: did you mean `z`?"),
            "{bad}"
        );
        let bad = e
            .eval::<ScriptPose>(r#"pose(0, 0, "a", 0, 0, 0)"#)
            .unwrap_err()
            .to_string();
        assert!(
            bad.contains("pose: z must be a number, not string"),
            "{bad}"
        );
    }
}
