//! Script module `cue`: motion cueing — a vehicle's motion rendered as
//! what the occupant would feel.
//!
//! - `telemetry(GAME)`, `telemetry(GAME, #{ port, address, xplane })`: a
//!   live source, a game's telemetry on a UDP port ("forza", "f1",
//!   "outsim", "xplane"); nothing is bound until the cue plays;
//! - `maneuver(NAME)`: a test maneuver's vehicle model ("brake", "slalom",
//!   "lap", "kerbs") as a recorded drive;
//! - `vehicle(FILE)`: a recorded drive (the CSV `mpscript telemetry record`
//!   writes), found beside the script like a `trajectory` file;
//! - `cue(source)`, `cue(source, #{ … })`: the cue of a source, played by
//!   `play(cue)`. Options: a `preset` ("car", "rally", "flight"; their
//!   values in `stdlib/cueing.rhai`), the `algorithm` ("classical", the
//!   washout at the control rate, or "optimal", the model-predictive
//!   cueing at [`OPTIMAL_HZ`] with the robot's own velocity and
//!   acceleration limits as its constraints), each block's parameters
//!   (see [`CUE_KEYS`]), the additive effects' gains (`road_gain`,
//!   `kerb_gain`, `engine_gain`; `effects: false` switches them off) and,
//!   for a live source, `end_after_silence` (s); for a recorded drive's
//!   cue, `preview` (default true: the optimal cueing plans toward the
//!   drive's samples ahead over its horizon, the classical washout starts
//!   half of each long tilt ahead of its change; false: as live, the
//!   newest sample held).
//!
//! `play(cue)` runs the cue source ([`crate::source::cue`]): a recorded
//! drive plays on its own clock (a motion of known length that `check`
//! checks like any other) and ends back at neutral; a live one is
//! open-ended — it ends when the game, once heard, has been silent for
//! `end_after_silence` seconds (and the cue is back at neutral), or on a
//! stop (Ctrl-C). The live source
//! keeps the run's ring [`LIVE_LEAD`] setpoint deep (deeper on a machine
//! that keeps waking it late), so a packet reaches the control thread
//! within two periods of its arrival. A dry run
//! does not listen: it holds where the cue starts and says the cue is
//! checked live.

use super::play_mod::with_producer;
use super::session::Session;
use super::value::{check_keys, err, finite, opt_num, opt_str, type_name, HostResult};
use crate::robot::{PoseLimits, RobotModel};
use crate::source::{CueSource, LiveVehicle, RecordedVehicle};
use crate::source::{PlayError, Sampler, Stop, MAX_PROGRAM_DURATION};
use cueing::preview::Preview;
use cueing::{
    ClassicalWashout, Cueing, EffectParams, EngineLimits, Game, OptimalCueing, OptimalParams,
    VehicleState, WashoutParams,
};
use rhai::{Dynamic, Engine, FuncRegistration, ImmutableString, Map, Module, NativeCallContext};
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Setpoints a live cue keeps queued ahead of the platform: a packet
/// reaches the control thread within one period more than that; deeper
/// while the control thread keeps finding the ring empty
/// ([`Lead`](crate::source::Lead), up to [`LIVE_LEAD_MAX`]).
pub const LIVE_LEAD: usize = 1;

/// The deepest a live cue's lead grows on a machine that keeps waking the
/// script thread late.
pub const LIVE_LEAD_MAX: usize = 4;

/// Setpoints a live optimal cue keeps queued: 20 ms, room for an update's
/// four programs at their time limit (2 ms each) and a loaded machine.
pub const LIVE_LEAD_OPTIMAL: usize = 20;

/// The optimal cueing's update rate (Hz): an update every 10 control
/// periods; the cue source's smoothing and tracking interpolate to 1 kHz.
pub const OPTIMAL_HZ: f64 = 100.0;

/// How long a recorded drive's cue may take to settle at neutral after
/// its last sample (s): the washout's hold and return take 3.1 s.
const SETTLE_MAX: f64 = 10.0;

/// A vehicle's motion: where a cue's samples come from.
#[derive(Clone, Debug)]
pub enum VehicleSource {
    /// A game's telemetry on `address:port`.
    Live {
        game: Game,
        address: String,
        port: u16,
        /// Where X-Plane listens (the X-Plane source's subscription).
        xplane: Option<SocketAddr>,
    },
    /// A recorded drive.
    Recorded {
        name: String,
        states: Arc<[VehicleState]>,
    },
}

impl VehicleSource {
    fn describe(&self) -> String {
        match self {
            VehicleSource::Live {
                game,
                address,
                port,
                ..
            } => format!("telemetry(\"{game}\") on UDP {address}:{port}"),
            VehicleSource::Recorded { name, states } => {
                format!("{name}, {} samples", states.len())
            }
        }
    }
}

/// Which cueing algorithm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Algorithm {
    /// The classical washout ([`cueing::washout`]).
    Classical,
    /// The optimal (model-predictive) cueing.
    Optimal,
}

/// A cue: a source and how to render it; played by `play(cue)`.
#[derive(Clone, Debug)]
pub struct ScriptCue {
    pub source: VehicleSource,
    pub algorithm: Algorithm,
    /// The washout's parameters: the classical algorithm's, and the
    /// optimal one's safety state machine, conditioning, workspace, tilt
    /// limit and rate.
    pub params: WashoutParams,
    /// The optimal cueing's own scales (its other parameters are
    /// [`OptimalParams::default`]'s; its washout is `params`, its limits
    /// the robot's).
    pub optimal_force_scale: f64,
    pub optimal_rate_scale: f64,
    /// The additive effects added after the algorithm.
    pub effects: EffectParams,
    /// A live cue ends after this much silence (s); `None`: on a stop only.
    pub end_after_silence: Option<f64>,
    /// A recorded drive's cue knows the drive ahead ([`Preview`]): the
    /// optimal cueing plans toward its samples, the classical washout tilts
    /// ahead of its changes ([`ClassicalWashout::with_preview`]); off, both
    /// cue as a live cue must.
    pub preview: bool,
}

/// The options `cue(source, #{ … })` takes, each a parameter of
/// [`WashoutParams`] in the unit its name or `stdlib/cueing.rhai` says.
pub const CUE_KEYS: &[&str] = &[
    "preset",
    "algorithm",
    "end_after_silence",
    "preview",
    "translation",
    "tilt",
    "rotation",
    "force_scale",
    "rate_scale",
    "optimal_force_scale",
    "optimal_rate_scale",
    "translation_gain",
    "translation_hp",
    "translation_zeta",
    "translation_break",
    "tilt_lp",
    "tilt_zeta",
    "tilt_rate",
    "tilt_max",
    "rotation_hp",
    "rotation_zeta",
    "workspace_mm",
    "workspace_deg",
    "force_max",
    "rate_max",
    "force_spike",
    "rate_spike",
    "spike_release",
    "stale",
    "return_after",
    "return_time",
    "ramp",
    "effects",
    "road_gain",
    "kerb_gain",
    "kerb_hz",
    "engine_gain",
    "engine_rpm_max",
];

fn game_of(name: &str) -> HostResult<Game> {
    Game::parse(name).or_else(|_| {
        err(format!(
            "telemetry: unknown game \"{name}\": the sources are \"forza\", \"f1\", \"outsim\" and \"xplane\""
        ))
    })
}

/// `telemetry(game, #{ port, address, xplane })`.
fn telemetry(game: &str, opts: Option<&Map>) -> HostResult<VehicleSource> {
    let game = game_of(game)?;
    let mut port = game.default_port();
    let mut address = "0.0.0.0".to_string();
    let mut xplane = None;
    if let Some(o) = opts {
        check_keys(o, &["port", "address", "xplane"], "telemetry")?;
        if let Some(p) = opt_num(o, "port", "telemetry")? {
            if p.fract() != 0.0 || !(0.0..=65535.0).contains(&p) {
                return err(format!(
                    "telemetry: port {p} is not a UDP port: give a whole number from 1 to 65535 (the port set in the game's telemetry menu; {game}'s usual one is {})",
                    game.default_port()
                ));
            }
            port = p as u16;
        }
        if let Some(a) = opt_str(o, "address", "telemetry")? {
            if a.parse::<std::net::IpAddr>().is_err() {
                return err(format!(
                    "telemetry: address \"{a}\" is not an IP address of this machine: give e.g. \"0.0.0.0\" (every interface) or \"127.0.0.1\""
                ));
            }
            address = a;
        }
        if let Some(x) = opt_str(o, "xplane", "telemetry")? {
            match x.parse::<SocketAddr>() {
                Ok(a) => xplane = Some(a),
                Err(_) => {
                    return err(format!(
                        "telemetry: xplane \"{x}\": give where X-Plane listens as IP:PORT, e.g. \"127.0.0.1:49000\""
                    ))
                }
            }
        }
    }
    if game == Game::XPlane && xplane.is_none() {
        xplane = Some(SocketAddr::from(([127, 0, 0, 1], 49000)));
    }
    Ok(VehicleSource::Live {
        game,
        address,
        port,
        xplane,
    })
}

/// `vehicle(file)`: a recorded drive beside the script.
fn vehicle(session: &Session, name: &str) -> HostResult<VehicleSource> {
    let roots = super::resolver::search_roots(&session.file_dir, &session.config.search_path);
    let path = super::resolver::locate_data(&roots, name)
        .map_err(|e| format!("vehicle: {e}"))
        .or_else(err)?;
    let states = cueing::drive::read_drive_file(&path)
        .map_err(|e| format!("vehicle: {name}: {e}"))
        .or_else(err)?;
    if states.is_empty() {
        return err(format!(
            "vehicle: {name} has no samples: record one with `mpscript telemetry record GAME {name}`"
        ));
    }
    Ok(VehicleSource::Recorded {
        name: format!("vehicle(\"{name}\")"),
        states: states.into(),
    })
}

/// `maneuver(name)`: a test maneuver's vehicle model ("brake", "slalom",
/// "lap", "kerbs"; what `mpscript telemetry fake` sends), sampled at 60
/// Hz as a recorded drive.
fn maneuver(name: &str) -> HostResult<VehicleSource> {
    use cueing::maneuver::{Maneuver, ManeuverRun};
    let Some(m) = Maneuver::parse(name) else {
        return err(format!(
            "maneuver: unknown maneuver \"{name}\": \"brake\", \"slalom\", \"lap\" or \"kerbs\""
        ));
    };
    let rate = 60.0;
    let mut car = ManeuverRun::new(m);
    let n = (m.duration_s() * rate).round() as usize;
    let states: Vec<VehicleState> = (0..n)
        .map(|i| {
            let mut s = car.step(1.0 / rate);
            s.t = i as f64 / rate;
            s
        })
        .collect();
    Ok(VehicleSource::Recorded {
        name: format!("maneuver(\"{name}\")"),
        states: states.into(),
    })
}

/// A number, or three: `[x, y, z]`.
fn three(d: &Dynamic, what: &str) -> HostResult<[f64; 3]> {
    if let Some(a) = d.read_lock::<rhai::Array>() {
        if a.len() != 3 {
            return err(format!(
                "{what}: give one number or three ([x, y, z] or [roll, pitch, yaw]), not {}",
                a.len()
            ));
        }
        let mut out = [0.0; 3];
        for (o, v) in out.iter_mut().zip(a.iter()) {
            *o = finite(v, what)?;
        }
        return Ok(out);
    }
    Ok([finite(d, what)?; 3])
}

/// `key` from `m`: a number within `lo..=hi` (`unit` for the message).
fn ranged(m: &Map, key: &str, lo: f64, hi: f64, unit: &str) -> HostResult<Option<f64>> {
    let what = format!("cue: {key}");
    match opt_num(m, key, "cue")? {
        Some(v) if !(lo..=hi).contains(&v) => err(format!(
            "{what} = {v}{unit} is out of range: give {lo} to {hi}{unit}"
        )),
        v => Ok(v),
    }
}

fn flag(m: &Map, key: &str) -> HostResult<Option<bool>> {
    match m.get(key) {
        None => Ok(None),
        Some(v) => v.as_bool().map(Some).or_else(|_| {
            err(format!(
                "cue: {key} must be true or false (the block on or off), not {}",
                type_name(v)
            ))
        }),
    }
}

/// `cue(source, #{ … })`.
fn cue(source: VehicleSource, opts: Option<&Map>) -> HostResult<ScriptCue> {
    let empty = Map::new();
    let o = opts.unwrap_or(&empty);
    check_keys(o, CUE_KEYS, "cue")?;
    let (mut p, mut fx) = match opt_str(o, "preset", "cue")? {
        None => (WashoutParams::default(), EffectParams::default()),
        Some(name) => WashoutParams::preset(&name)
            .zip(EffectParams::preset(&name))
            .map_or_else(
                || {
                    err(format!(
                        "cue: unknown preset \"{name}\": the presets are \"car\", \"rally\" and \"flight\" (stdlib/cueing.rhai lists their values)"
                    ))
                },
                Ok,
            )?,
    };
    let algorithm = match opt_str(o, "algorithm", "cue")?.as_deref() {
        None | Some("classical") => Algorithm::Classical,
        Some("optimal") => Algorithm::Optimal,
        Some(a) => {
            return err(format!(
                "cue: unknown algorithm \"{a}\": \"classical\" (the washout, the default) or \"optimal\" (model-predictive)"
            ))
        }
    };
    macro_rules! set {
        ($key:literal, $lo:expr, $hi:expr, $unit:literal, $field:expr) => {
            if let Some(v) = ranged(o, $key, $lo, $hi, $unit)? {
                $field = v;
            }
        };
    }
    set!("force_scale", 0.0, 2.0, "", p.force_scale);
    set!("rate_scale", 0.0, 2.0, "", p.rate_scale);
    let o_defaults = OptimalParams::default();
    let mut optimal_force_scale = o_defaults.force_scale;
    let mut optimal_rate_scale = o_defaults.rate_scale;
    set!("optimal_force_scale", 0.0, 2.0, "", optimal_force_scale);
    set!("optimal_rate_scale", 0.0, 2.0, "", optimal_rate_scale);
    set!(
        "translation_hp",
        0.1,
        20.0,
        " rad/s",
        p.translation_hp_rad_s
    );
    set!("translation_zeta", 0.3, 2.0, "", p.translation_zeta);
    set!(
        "translation_break",
        0.01,
        5.0,
        " rad/s",
        p.translation_break_rad_s
    );
    set!("tilt_lp", 0.1, 20.0, " rad/s", p.tilt_lp_rad_s);
    set!("tilt_zeta", 0.3, 2.0, "", p.tilt_zeta);
    set!("tilt_rate", 0.1, 10.0, " deg/s", p.tilt_rate_deg_s);
    set!("tilt_max", 0.0, 20.0, " deg", p.tilt_max_deg);
    set!("rotation_hp", 0.05, 10.0, " rad/s", p.rotation_hp_rad_s);
    set!("rotation_zeta", 0.3, 2.0, "", p.rotation_zeta);
    set!("force_max", 1.0, 50.0, " m/s²", p.condition.force_max);
    set!("rate_max", 0.1, 10.0, " rad/s", p.condition.rate_max);
    set!("force_spike", 0.5, 100.0, " m/s²", p.condition.force_spike);
    set!("rate_spike", 0.05, 10.0, " rad/s", p.condition.rate_spike);
    set!("spike_release", 0.05, 10.0, " s", p.condition.release_s);
    set!("stale", 0.02, 1.0, " s", p.stale_s);
    set!("return_after", 0.1, 10.0, " s", p.return_after_s);
    set!("return_time", 1.0, 10.0, " s", p.return_s);
    set!("ramp", 1.0, 10.0, " s", p.ramp_s);
    set!("road_gain", 0.0, 2.0, " mm/mm", fx.road_gain);
    set!("kerb_gain", 0.0, 2.0, " mm", fx.kerb_mm);
    set!("kerb_hz", 1.0, 10.0, " Hz", fx.kerb_hz);
    set!("engine_gain", 0.0, 1.0, " mm", fx.engine_mm);
    set!(
        "engine_rpm_max",
        1000.0,
        25000.0,
        " rev/min",
        fx.engine_rpm_max
    );
    if flag(o, "effects")? == Some(false) {
        fx = EffectParams {
            road_gain: 0.0,
            kerb_mm: 0.0,
            engine_mm: 0.0,
            ..fx
        };
    }
    if let Some(v) = o.get("translation_gain") {
        let g = three(v, "cue: translation_gain")?;
        if g.iter().any(|g| !(0.0..=1.0).contains(g)) {
            return err(format!(
                "cue: translation_gain {g:?} is out of range: give 0 to 1 per axis (≈ 0.1 keeps ±20 mm)"
            ));
        }
        p.translation_gain = g;
    }
    if let Some(v) = o.get("workspace_mm") {
        let w = three(v, "cue: workspace_mm")?;
        if w.iter().any(|w| !(0.0..=50.0).contains(w)) {
            return err(format!(
                "cue: workspace_mm {w:?} is out of range: give 0 to 50 mm per axis"
            ));
        }
        p.workspace.translation_mm = w;
    }
    if let Some(v) = o.get("workspace_deg") {
        let w = three(v, "cue: workspace_deg")?;
        if w.iter().any(|w| !(0.0..=20.0).contains(w)) {
            return err(format!(
                "cue: workspace_deg {w:?} is out of range: give 0 to 20 deg per axis"
            ));
        }
        p.workspace.rotation_deg = w;
    }
    if flag(o, "translation")? == Some(false) {
        p.translation_gain = [0.0; 3];
    }
    if flag(o, "tilt")? == Some(false) {
        p.tilt_max_deg = 0.0;
    }
    if flag(o, "rotation")? == Some(false) {
        p.rate_scale = 0.0;
        optimal_rate_scale = 0.0;
    }
    let end_after_silence = ranged(o, "end_after_silence", 0.0, 86_400.0, " s")?;
    if end_after_silence.is_some() && matches!(source, VehicleSource::Recorded { .. }) {
        return err(
            "cue: end_after_silence is for a live source (telemetry(...)); a recorded drive ends with its last sample",
        );
    }
    let recorded = matches!(source, VehicleSource::Recorded { .. });
    let preview = match flag(o, "preview")? {
        Some(true) if !recorded => {
            return err(
                "cue: preview is for a recorded drive (vehicle(...), maneuver(...)): a live game's motion ahead is unknown",
            )
        }
        Some(on) => on,
        None => recorded,
    };
    Ok(ScriptCue {
        source,
        algorithm,
        params: p,
        optimal_force_scale,
        optimal_rate_scale,
        effects: fx,
        end_after_silence,
        preview,
    })
}

/// The algorithm of `c`: the classical washout stepped at the control
/// rate `control_hz`, or the optimal cueing at [`OPTIMAL_HZ`] within the
/// robot's velocity and acceleration `limits`.
fn algorithm(
    c: &ScriptCue,
    control_hz: f64,
    limits: &PoseLimits,
) -> Result<Box<dyn Cueing>, PlayError> {
    match c.algorithm {
        Algorithm::Classical => {
            let mut cue = ClassicalWashout::new(c.params, control_hz);
            if let (true, VehicleSource::Recorded { states, .. }) = (c.preview, &c.source) {
                cue = cue.with_preview(&Preview::new(states.to_vec()));
            }
            Ok(Box::new(cue))
        }
        Algorithm::Optimal => {
            let p = optimal_params(c, limits);
            let mut cue = OptimalCueing::new(p, OPTIMAL_HZ.min(control_hz))
                .map_err(|e| Stop::Refused(format!("cue: {e}")))?;
            if let (true, VehicleSource::Recorded { states, .. }) = (c.preview, &c.source) {
                cue = cue.with_preview(Preview::new(states.to_vec()));
            }
            Ok(Box::new(cue))
        }
    }
}

/// The optimal cueing's parameters for `c`: its washout, its scales and
/// the robot's own limits of the pose. A recorded drive's programs have no
/// time limit (only the iteration limit): its cue is the same motion in a
/// dry run and in a run, however loaded the machine; a live one keeps the
/// 2 ms limit and its fallback.
pub fn optimal_params(c: &ScriptCue, limits: &PoseLimits) -> OptimalParams {
    let d = OptimalParams::default();
    let live = matches!(c.source, VehicleSource::Live { .. });
    OptimalParams {
        washout: c.params,
        limits: EngineLimits {
            velocity: limits.velocity,
            acceleration: limits.acceleration,
        },
        force_scale: c.optimal_force_scale,
        rate_scale: c.optimal_rate_scale,
        solver_time_limit_s: if live {
            d.solver_time_limit_s
        } else {
            f64::INFINITY
        },
        ..d
    }
}

fn limits_of(session: &Session) -> PoseLimits {
    match &session.config.reach {
        Some(m) => m.limits,
        None => RobotModel::default_model().limits,
    }
}

/// Say `text` on the terminal unless the run is quiet (a preflight).
fn say(session: &Session, text: &str) {
    if !session.config.quiet {
        eprintln!("{text}");
    }
}

/// One step of the cue into the sampler, recording the sample it took
/// into the run's vehicle track.
fn step_into(
    p: &mut Sampler,
    src: &mut CueSource,
    track: Option<&crate::log::VehicleTrack>,
    origin: u32,
    first: bool,
) -> Result<(), PlayError> {
    let st = src.step().state;
    if let (Some(track), Some(s)) = (track, src.took()) {
        track.record(p.next_take().unwrap_or(p.count() + 1), s);
    }
    p.push_state(st, origin, first)
}

/// `play(cue)`.
fn play_cue(
    p: &mut Sampler,
    session: &Session,
    c: &ScriptCue,
    origin: u32,
) -> Result<(), PlayError> {
    let dt = p.dt();
    let limits = limits_of(session);
    let algo = algorithm(c, 1.0 / dt, &limits)?;
    let last = p.last();
    let from = last.state;
    let mut src = CueSource::new(algo, &limits, dt, from).with_effects(c.effects);
    session
        .played_cue
        .store(true, std::sync::atomic::Ordering::Relaxed);
    let track = session.vehicle_track.lock().ok().and_then(|t| t.clone());
    let track = track.as_ref();
    match &c.source {
        VehicleSource::Recorded { states, .. } => {
            let mut drive = RecordedVehicle::new(states.clone());
            let end = drive.duration() + SETTLE_MAX;
            let mut first = true;
            while !(drive.done() && src.settled()) && src.time() <= end {
                if p.stopped() {
                    return Err(Stop::Requested.into());
                }
                if let Some(s) = drive.due(src.time()) {
                    src.offer(s);
                }
                step_into(p, &mut src, track, origin, first)?;
                first = false;
            }
            Ok(())
        }
        VehicleSource::Live { .. } if p.dry_run() => {
            session
                .played_live_cue
                .store(true, std::sync::atomic::Ordering::Relaxed);
            say(
                session,
                &format!(
                    "{}: a live source, not listened to by a dry run: its cue is checked live, setpoint by setpoint, as the platform plays it",
                    c.source.describe()
                ),
            );
            p.hold_here(MAX_PROGRAM_DURATION - p.time(), origin)
        }
        VehicleSource::Live {
            game,
            address,
            port,
            xplane,
        } => {
            let live = LiveVehicle::bind(*game, address, *port, *xplane)
                .map_err(|e| Stop::Refused(format!("telemetry: {e}")))?;
            p.brake_ahead();
            say(
                session,
                &format!(
                    "cue: listening for {game} on UDP {}; Ctrl-C to stop",
                    live.local_addr()
                ),
            );
            let r = play_live(p, session, c, &live, &mut src, track, origin);
            let n = live.counts();
            let t = n.tally;
            say(
                session,
                &format!(
                    "cue: {} packets: motion {}, other {}, refused {} (size {}, another game {}, not finite {}, out of order {}); {} superseded by a newer one, {} beyond the queue, {} spikes limited",
                    t.motion + t.other + t.refused(),
                    t.motion,
                    t.other,
                    t.refused(),
                    t.size,
                    t.foreign,
                    t.non_finite,
                    t.backwards,
                    src.superseded(),
                    n.overflow,
                    src.spikes()
                ),
            );
            r
        }
    }
}

/// The live cue's loop: take what arrived, keep the ring [`LIVE_LEAD`]
/// deep (deeper while it keeps running dry), [`LIVE_LEAD_OPTIMAL`] for the optimal cueing (or, for a sink
/// without a ring, one setpoint per period of the wall clock), say what is
/// wrong once a second, end on silence.
fn play_live(
    p: &mut Sampler,
    session: &Session,
    c: &ScriptCue,
    live: &LiveVehicle,
    src: &mut CueSource,
    track: Option<&crate::log::VehicleTrack>,
    origin: u32,
) -> Result<(), PlayError> {
    let dt = p.dt();
    let mut lead = match c.algorithm {
        Algorithm::Classical => crate::source::Lead::new(LIVE_LEAD, LIVE_LEAD_MAX),
        Algorithm::Optimal => crate::source::Lead::fixed(LIVE_LEAD_OPTIMAL),
    };
    let start = Instant::now();
    let mut last_motion = start;
    let mut arrived = Vec::with_capacity(64);
    let mut pushed = 0u64;
    let mut silent_said = false;
    let mut refusals_said = 0u64;
    let mut next_say = start;
    loop {
        if p.stopped() {
            return Err(Stop::Requested.into());
        }
        live.poll_into(&mut arrived);
        for a in &arrived {
            src.offer(a.state);
            last_motion = a.at;
            silent_said = false;
        }
        if let Some(n) = p.underruns() {
            lead.watch(n, start.elapsed().as_secs_f64());
        }
        let due = match p.queued() {
            Some(q) => lead.depth().saturating_sub(q) as u64,
            None => ((start.elapsed().as_secs_f64() / dt) as u64).saturating_sub(pushed),
        };
        for _ in 0..due {
            step_into(p, src, track, origin, pushed == 0)?;
            pushed += 1;
        }
        let now = Instant::now();
        let silence = now.duration_since(last_motion).as_secs_f64();
        if now >= next_say {
            next_say = now + Duration::from_secs(1);
            let n = live.counts();
            if n.tally.refused() > refusals_said {
                if let Some(e) = n.last_refusal {
                    say(
                        session,
                        &format!(
                            "telemetry {}: {} packets refused so far; the last: {e}",
                            game_name(c),
                            n.tally.refused()
                        ),
                    );
                }
                refusals_said = n.tally.refused();
            }
            if !silent_said && silence >= 2.0 {
                say(
                    session,
                    &format!(
                        "cue: no motion packet on UDP port {} for {silence:.0} s{}: the platform holds, then returns to neutral; is the game sending there?",
                        live.local_addr().port(),
                        if n.tally.other > 0 {
                            " (only packets that carry no motion: paused, or a menu)"
                        } else {
                            ""
                        }
                    ),
                );
                silent_said = true;
            }
        }
        // Silence counts from the first motion packet: a cue started before
        // the game waits for it.
        let heard = src.offered() > 0;
        if heard
            && c.end_after_silence.is_some_and(|s| silence >= s)
            && src.settled()
            && !src.pending()
        {
            return Ok(());
        }
        std::thread::sleep(Duration::from_micros(100));
    }
}

fn game_name(c: &ScriptCue) -> &'static str {
    match &c.source {
        VehicleSource::Live { game, .. } => game.name(),
        VehicleSource::Recorded { .. } => "drive",
    }
}

pub fn module(session: &Arc<Session>) -> Module {
    let mut m = Module::new();
    FuncRegistration::new("telemetry")
        .with_params_info(["game: &str", "VehicleSource"])
        .with_comments([
            "/// A game's live telemetry (\"forza\", \"f1\", \"outsim\", \"xplane\") on its usual UDP port (forza 5300, f1 20777, outsim 4123, xplane 49001).",
        ])
        .set_into_module(&mut m, |game: ImmutableString| telemetry(&game, None));
    FuncRegistration::new("telemetry")
        .with_params_info(["game: &str", "options: Map", "VehicleSource"])
        .with_comments([
            "/// A game's live telemetry: `port` (the UDP port set in the game), `address` (the local IP to listen on, default \"0.0.0.0\"), `xplane` (where X-Plane listens, \"127.0.0.1:49000\").",
        ])
        .set_into_module(&mut m, |game: ImmutableString, o: Map| {
            telemetry(&game, Some(&o))
        });
    let s = session.clone();
    FuncRegistration::new("vehicle")
        .with_params_info(["file: &str", "VehicleSource"])
        .with_comments([
            "/// A recorded drive (the CSV `mpscript telemetry record` writes: t, specific force, angular velocity, attitude, flags), found beside the script.",
        ])
        .set_into_module(&mut m, move |name: ImmutableString| vehicle(&s, &name));
    FuncRegistration::new("maneuver")
        .with_params_info(["name: &str", "VehicleSource"])
        .with_comments([
            "/// A test maneuver's vehicle (\"brake\", \"slalom\", \"lap\", \"kerbs\": what `mpscript telemetry fake` sends) as a recorded drive at 60 samples/s.",
        ])
        .set_into_module(&mut m, |name: ImmutableString| maneuver(&name));
    FuncRegistration::new("cue")
        .with_params_info(["source: VehicleSource", "Cue"])
        .with_comments(["/// The cue of a vehicle source with the \"car\" preset: `play` it."])
        .set_into_module(&mut m, |src: VehicleSource| cue(src, None));
    FuncRegistration::new("cue")
        .with_params_info(["source: VehicleSource", "options: Map", "Cue"])
        .with_comments([
            "/// The cue of a vehicle source: `preset` (\"car\", \"rally\", \"flight\"), `algorithm` (\"classical\", \"optimal\"), the blocks' parameters (stdlib/cueing.rhai documents each with its unit), live, `end_after_silence` (s), and for a recorded drive `preview` (true by default: the cue knows the drive ahead).",
        ])
        .set_into_module(&mut m, |src: VehicleSource, o: Map| cue(src, Some(&o)));
    let s = session.clone();
    FuncRegistration::new("play")
        .with_params_info(["c: Cue"])
        .with_comments([
            "/// Play a cue: a recorded drive to its end and back to neutral; a live source until it has been silent for `end_after_silence` s, or a stop.",
        ])
        .set_into_module(&mut m, move |ctx: NativeCallContext, c: ScriptCue| {
            with_producer(&ctx, &s, "play", |p, id| play_cue(p, &s, &c, id))
        });
    m
}

pub fn register(engine: &mut Engine, session: &Arc<Session>) {
    engine
        .register_type_with_name::<VehicleSource>("VehicleSource")
        .register_fn("to_string", |s: &mut VehicleSource| s.describe())
        .register_type_with_name::<ScriptCue>("Cue")
        .register_fn("to_string", |c: &mut ScriptCue| {
            format!("cue of {}", c.source.describe())
        });
    engine.register_global_module(module(session).into());
}

#[cfg(test)]
mod tests {
    use crate::script::{Program, ScriptConfig, VecSink};

    fn run(src: &str) -> Result<VecSink, String> {
        let mut p = Program::compile("cue.rhai", src, ScriptConfig::default())
            .map_err(|e| e.to_string())?;
        let (sink, r) = p.run(VecSink::default());
        r.map(|_| sink).map_err(|e| e.to_string())
    }

    /// A recorded maneuver's cue plays to its end and back to neutral: the
    /// brake pitches the nose down (positive pitch), and the last setpoint
    /// is at home.
    #[test]
    fn a_recorded_brake_pitches_nose_down_and_ends_at_home() {
        let sink = run("play(cue(maneuver(\"brake\"), #{ preset: \"car\" }));").unwrap();
        let sps = &sink.setpoints;
        let peak = sps.iter().map(|s| s.state.p[4]).fold(f64::MIN, f64::max);
        // 6 m/s² at the "car" scale, 0.045: g·sin(pitch) = 0.27 m/s², 1.6°.
        assert!(peak > 1f64.to_radians(), "pitch peaked at {peak} rad");
        let end = sps.last().unwrap();
        assert!(
            end.state.p.iter().all(|v| v.abs() < 1e-5),
            "{:?}",
            end.state.p
        );
        // 10 s of drive, then the hold and the return (≈ 3.1 s) and the tracking's settling.
        let secs = sps.len() as f64 * 1e-3;
        assert!((12.0..=21.0).contains(&secs), "{secs} s");
        if let Some((i, what)) = crate::source::discontinuity(sps, 1e-3, 1e-6, 1e-3) {
            panic!("jump at {i}: {what}");
        }
    }

    /// The optimal cueing plays a recorded brake from a script: nose down
    /// (positive pitch) within its tilt limit and the workspace, its
    /// setpoints continuous, and back at home at the end.
    #[test]
    fn an_optimal_brake_pitches_nose_down_within_the_workspace_and_ends_at_home() {
        let sink = run("play(cue(maneuver(\"brake\"), #{ algorithm: \"optimal\" }));").unwrap();
        let sps = &sink.setpoints;
        let peak = sps.iter().map(|s| s.state.p[4]).fold(f64::MIN, f64::max);
        // 6 m/s² at the "car" scale, 0.045: g·sin(pitch) = 0.27 m/s², 1.6°.
        assert!(peak > 1f64.to_radians(), "pitch peaked at {peak} rad");
        let ws = cueing::Workspace::default();
        for s in sps {
            for a in 0..3 {
                assert!(
                    s.state.p[a].abs() <= ws.translation_mm[a] * 1e-3 + 1e-6,
                    "{:?}",
                    s.state.p
                );
                assert!(
                    s.state.p[3 + a].abs() <= ws.rotation_deg[a].to_radians() + 1e-6,
                    "{:?}",
                    s.state.p
                );
            }
        }
        assert!(sps.last().unwrap().state.p.iter().all(|v| v.abs() < 1e-5));
        if let Some((i, what)) = crate::source::discontinuity(sps, 1e-3, 1e-6, 1e-3) {
            panic!("jump at {i}: {what}");
        }
        // A recorded drive's optimal cue is the same motion every time
        // (no solver time limit to fall back on under load).
        let again = run("play(cue(maneuver(\"brake\"), #{ algorithm: \"optimal\" }));").unwrap();
        assert_eq!(again.setpoints.len(), sps.len());
        for (a, b) in sps.iter().zip(&again.setpoints) {
            assert_eq!(a.state.p, b.state.p);
        }
    }

    /// A recorded drive's cue knows the drive ahead unless told not to:
    /// with either algorithm the brake's pitch sets off sooner than as a
    /// live cue would (`preview: false`). `preview` on a live source is
    /// refused, saying why.
    #[test]
    fn a_recorded_drives_cue_tilts_ahead_of_the_brake_unless_told_not_to() {
        let sets_off = |src: &str| {
            let sink = run(src).unwrap();
            let k = sink
                .setpoints
                .iter()
                .position(|s| s.state.p[4] > 0.05f64.to_radians());
            k.expect("the brake pitches the nose down") as f64 * 1e-3
        };
        for algorithm in ["optimal", "classical"] {
            let ahead = sets_off(&format!(
                "play(cue(maneuver(\"brake\"), #{{ algorithm: \"{algorithm}\" }}));"
            ));
            let held = sets_off(&format!(
                "play(cue(maneuver(\"brake\"), #{{ algorithm: \"{algorithm}\", preview: false }}));"
            ));
            assert!(
                ahead < held - 0.05,
                "{algorithm}: ahead {ahead} s, held {held} s"
            );
        }
        let e = run("play(cue(telemetry(\"forza\"), #{ algorithm: \"optimal\", preview: true }));")
            .unwrap_err();
        assert!(e.contains("preview is for a recorded drive"), "{e}");
    }

    /// The amplitude (m) of `x`'s component at `f` Hz (1 kHz samples).
    fn amplitude_at(x: &[f64], f: f64) -> f64 {
        let (mut c, mut s) = (0.0, 0.0);
        for (k, v) in x.iter().enumerate() {
            let ph = std::f64::consts::TAU * f * k as f64 * 1e-3;
            c += v * ph.cos();
            s += v * ph.sin();
        }
        2.0 * (c * c + s * s).sqrt() / x.len() as f64
    }

    /// The kerbs maneuver's first kerb (3 s to 4 s) vibrates the platform
    /// vertically at the kerb effect's 8 Hz, within the 1–10 Hz band, by
    /// about its gain (0.3 mm; 0.28 after the 30 Hz filter); with the gain
    /// 0 nothing is there, and before the kerb neither.
    #[test]
    fn a_kerb_vibrates_the_platform_at_its_frequency_and_with_no_gain_not_at_all() {
        let z_of = |opts: &str| -> Vec<f64> {
            let sink = run(&format!("play(cue(maneuver(\"kerbs\"), #{{ {opts} }}));")).unwrap();
            let sps = &sink.setpoints;
            if let Some((i, what)) = crate::source::discontinuity(sps, 1e-3, 1e-6, 1e-3) {
                panic!("{opts}: jump at {i}: {what}");
            }
            sps.iter().map(|s| s.state.p[2]).collect()
        };
        let on = z_of("road_gain: 0, engine_gain: 0");
        let off = z_of("kerb_gain: 0, road_gain: 0, engine_gain: 0");
        let kerb = |z: &[f64]| amplitude_at(&z[3100..3900], 8.0);
        assert!((0.2e-3..0.35e-3).contains(&kerb(&on)), "{} m", kerb(&on));
        assert!(kerb(&off) < 0.01e-3, "{} m", kerb(&off));
        assert!(
            amplitude_at(&on[1000..2900], 8.0) < 0.01e-3,
            "none before the kerb"
        );
        // Within the band: nothing at 15 Hz or above from the kerb effect.
        let diff: Vec<f64> = on.iter().zip(&off).map(|(a, b)| a - b).collect();
        for f in [15.0, 30.0, 60.0] {
            assert!(
                amplitude_at(&diff[3100..3900], f) < 0.1 * kerb(&on),
                "{f} Hz"
            );
        }
    }

    /// The stdlib's presets are the engine's: `cue(src, cueing::car())`
    /// plays exactly what `cue(src, #{ preset: "car" })` does.
    #[test]
    fn the_stdlib_presets_are_the_named_presets() {
        for name in cueing::WashoutParams::PRESETS {
            let by_name = run(&format!(
                "play(cue(maneuver(\"slalom\"), #{{ preset: \"{name}\" }}));"
            ))
            .unwrap();
            let by_map = run(&format!(
                "import \"cueing\" as c;\nplay(cue(maneuver(\"slalom\"), c::{name}()));"
            ))
            .unwrap();
            assert_eq!(by_name.setpoints.len(), by_map.setpoints.len(), "{name}");
            for (a, b) in by_name.setpoints.iter().zip(&by_map.setpoints) {
                assert_eq!(a.state.p, b.state.p, "{name}");
            }
        }
    }

    /// Bad options are script errors at the call, saying what to give.
    #[test]
    fn bad_options_are_refused_at_their_line() {
        for (src, want) in [
            (
                "let s = maneuver(\"brake\");\nplay(cue(s, #{ tilt_rat: 2 }));",
                "cue.rhai:2",
            ),
            (
                "play(cue(maneuver(\"brake\"), #{ tilt_rat: 2 }));",
                "did you mean `tilt_rate`?",
            ),
            (
                "play(cue(maneuver(\"brake\"), #{ preset: \"boat\" }));",
                "the presets are \"car\", \"rally\" and \"flight\"",
            ),
            (
                "play(cue(maneuver(\"brake\"), #{ tilt_rate: 50 }));",
                "tilt_rate = 50 deg/s is out of range",
            ),
            (
                "play(cue(maneuver(\"brake\"), #{ end_after_silence: 2 }));",
                "is for a live source",
            ),
            ("play(cue(telemetry(\"gt7\")));", "unknown game \"gt7\""),
            (
                "play(cue(telemetry(\"forza\", #{ port: 70000 })));",
                "is not a UDP port",
            ),
            (
                "play(cue(telemetry(\"forza\", #{ address: \"nowhere\" })));",
                "is not an IP address",
            ),
            (
                "play(cue(maneuver(\"brake\"), #{ algorithm: \"mpc\" }));",
                "unknown algorithm \"mpc\": \"classical\" (the washout, the default) or \"optimal\"",
            ),
            (
                "play(cue(maneuver(\"brake\"), #{ optimal_force_scale: 3 }));",
                "optimal_force_scale = 3 is out of range",
            ),
            ("play(cue(vehicle(\"missing.csv\")));", "vehicle:"),
        ] {
            let e = run(src).err().unwrap_or_else(|| panic!("{src} ran"));
            assert!(e.contains(want), "{src}: {e}");
        }
    }

    /// A live source in a sink without a ring is paced by the wall clock;
    /// it waits for the game, and once heard ends after the silence asked
    /// for, back at neutral. Margin: the sender's 30 packets at 60/s take
    /// 0.5 s; the run must end within 30 s (a loaded machine) and last at
    /// least the silence.
    #[test]
    fn a_live_source_ends_after_its_silence_once_heard() {
        use cueing::forza::{encode, ForzaFormat, MOTORSPORT_LEN};
        let port = std::net::UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let sender = std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(500));
            let tx = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
            let mut buf = [0u8; MOTORSPORT_LEN];
            for k in 0..30 {
                let mut s = cueing::VehicleState::at_rest(k as f64 / 60.0);
                s.specific_force.x = -3.0;
                let n = encode(&s, ForzaFormat::Sled, &mut buf);
                let _ = tx.send_to(&buf[..n], ("127.0.0.1", port));
                std::thread::sleep(std::time::Duration::from_millis(16));
            }
        });
        let started = std::time::Instant::now();
        let sink = run(&format!(
            "play(cue(telemetry(\"forza\", #{{ port: {port}, address: \"127.0.0.1\" }}), #{{ end_after_silence: 0.5 }}));"
        ))
        .unwrap();
        sender.join().unwrap();
        let wall = started.elapsed().as_secs_f64();
        assert!((1.0..30.0).contains(&wall), "{wall} s");
        let sps = &sink.setpoints;
        let peak = sps.iter().map(|s| s.state.p[4]).fold(0.0f64, f64::max);
        assert!(peak > 0.0, "the braking pitched the platform");
        assert!(sps.last().unwrap().state.p.iter().all(|v| v.abs() < 1e-5));
    }
}
