//! The short commands of the interactive prompt: [`parse`] turns one line
//! into a [`Command`] (`jog z +5`, `goto 0 0 10 0 0 0`, `speed 50%`, …) or,
//! when the line is not one of them, into [`Command::Script`] (Rhai source).
//!
//! Lengths are in mm and angles in degrees at the prompt; a [`Command`]
//! holds SI values (m, rad), relative to home.
//!
//! ```
//! use engine::live::command::{parse, Command};
//! match parse("jog z +5 over 0.5").unwrap() {
//!     Command::Jog { delta, duration, now } => {
//!         assert!((delta[2] - 0.005).abs() < 1e-12);
//!         assert_eq!(duration, Some(0.5));
//!         assert!(!now);
//!     }
//!     _ => unreachable!(),
//! }
//! assert!(matches!(parse("play(hold(1))").unwrap(), Command::Script(_)));
//! ```

use crate::units::coords_to_si;
use std::path::PathBuf;

/// Axis names, in coordinate order.
use crate::pose::AXES;

/// The words that start a short command (for completion and help).
pub const WORDS: [&str; 16] = [
    "jog", "goto", "home", "stop", "estop", "pause", "resume", "speed", "pose", "status", "run",
    "log", "help", "timing", "exit", "quit",
];

/// One line of the prompt.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    /// Nothing to do (an empty line).
    Empty,
    /// Rhai source to evaluate against the live engine.
    Script(String),
    /// A relative move (m, rad) over `duration` s (`None`: from the distance);
    /// `now` replaces the running motion instead of queueing after it.
    Jog {
        delta: [f64; 6],
        duration: Option<f64>,
        now: bool,
    },
    /// The continuous jog mode (keys move the platform while held).
    JogMode,
    /// Speed of the continuous jog: linear (m/s) and angular (rad/s).
    JogSpeed(f64, f64),
    /// A move to a pose relative to home (m, rad).
    Goto {
        target: [f64; 6],
        duration: Option<f64>,
        now: bool,
    },
    /// Smooth stop: end the motion, empty the queue.
    Stop,
    /// Immediate safe stop (damping); ends the session's engine.
    Estop,
    /// Brake to rest and hold, keeping the queue.
    Pause,
    /// Go on after a pause.
    Resume,
    /// Speed factor of every following motion (1 = as written).
    Speed(f64),
    /// Print target, estimate and (simulator) true pose.
    Pose,
    /// Print currents, limit margins, loop timing and counters.
    Status,
    /// Play a script file; `now` replaces the running motion.
    Run { path: PathBuf, now: bool },
    /// Write a second log of the ticks from now on to this file.
    LogStart(PathBuf),
    /// Close the second log.
    LogStop,
    /// Help, on a topic.
    Help(Option<String>),
    /// Print the engine time at which each motion command was sent.
    Timing(bool),
    /// Leave.
    Exit,
}

/// A prompt line that is a short command used wrongly; the message says how
/// to use it.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// The command's usage line: the words do not fit it.
    #[error("{0}")]
    Usage(&'static str),
    #[error("{what}: `{word}` is not a number")]
    NotANumber { what: &'static str, word: String },
    #[error("`over` needs a duration in seconds ({0})")]
    NoDuration(&'static str),
    #[error("over {0}: the duration must be > 0 s")]
    NonPositiveDuration(String),
    #[error("unexpected `{word}` ({usage})")]
    Unexpected { word: String, usage: &'static str },
    #[error("jog: unknown axis `{0}`: use one of x, y, z (mm), roll, pitch, yaw (deg)")]
    UnknownAxis(String),
    #[error("goto needs six numbers ({0})")]
    GotoArity(&'static str),
    #[error("speed {0}: give a factor in (0, 1000%]")]
    SpeedRange(String),
    #[error("`{0}` takes no arguments")]
    NoArguments(String),
}

fn number(word: &str, what: &'static str) -> Result<f64, CommandError> {
    let w = word.trim_start_matches('+');
    match w.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(CommandError::NotANumber {
            what,
            word: word.to_string(),
        }),
    }
}

/// `[over SECONDS] [now]` at the end of a move.
fn tail(words: &[&str], usage: &'static str) -> Result<(Option<f64>, bool), CommandError> {
    let mut duration = None;
    let mut now = false;
    let mut i = 0;
    while i < words.len() {
        match words[i] {
            "over" => {
                let w = words.get(i + 1).ok_or(CommandError::NoDuration(usage))?;
                let d = number(w, "over")?;
                if d <= 0.0 {
                    return Err(CommandError::NonPositiveDuration(w.to_string()));
                }
                duration = Some(d);
                i += 2;
            }
            "now" => {
                now = true;
                i += 1;
            }
            w => {
                return Err(CommandError::Unexpected {
                    word: w.to_string(),
                    usage,
                })
            }
        }
    }
    Ok((duration, now))
}

fn jog(words: &[&str]) -> Result<Command, CommandError> {
    const USAGE: &str =
        "usage: jog AXIS AMOUNT [over SECONDS] [now], e.g. jog z +5 (mm) or jog roll -2 (deg)";
    if words.is_empty() {
        return Ok(Command::JogMode);
    }
    if words[0] == "speed" {
        const SPEED: &str = "usage: jog speed MM_PER_S [DEG_PER_S], e.g. jog speed 10 5";
        let lin = number(words.get(1).ok_or(CommandError::Usage(SPEED))?, "jog speed")?;
        let ang = match words.get(2) {
            Some(w) => number(w, "jog speed")?,
            None => lin / 2.0,
        };
        if words.len() > 3 || !(lin > 0.0 && ang > 0.0) {
            return Err(CommandError::Usage(SPEED));
        }
        return Ok(Command::JogSpeed(lin * 1e-3, ang.to_radians()));
    }
    let (Some(axis), Some(amount)) = (words.first(), words.get(1)) else {
        return Err(CommandError::Usage(USAGE));
    };
    let i = AXES
        .iter()
        .position(|a| a == axis)
        .ok_or_else(|| CommandError::UnknownAxis(axis.to_string()))?;
    let mut c = [0.0; 6];
    c[i] = number(amount, "jog")?;
    let (duration, now) = tail(&words[2..], USAGE)?;
    Ok(Command::Jog {
        delta: coords_to_si(c),
        duration,
        now,
    })
}

fn goto(words: &[&str]) -> Result<Command, CommandError> {
    const USAGE: &str =
        "usage: goto X Y Z ROLL PITCH YAW [over SECONDS] [now] (mm, deg, relative to home)";
    if words.len() < 6 {
        return Err(CommandError::GotoArity(USAGE));
    }
    let mut c = [0.0; 6];
    for (i, w) in words[..6].iter().enumerate() {
        c[i] = number(w, "goto")?;
    }
    let (duration, now) = tail(&words[6..], USAGE)?;
    Ok(Command::Goto {
        target: coords_to_si(c),
        duration,
        now,
    })
}

fn speed(words: &[&str]) -> Result<Command, CommandError> {
    const USAGE: &str = "usage: speed PERCENT%, e.g. speed 50% (or speed 0.5)";
    let [w] = words else {
        return Err(CommandError::Usage(USAGE));
    };
    let k = match w.strip_suffix('%') {
        Some(p) => number(p, "speed")? / 100.0,
        None => number(w, "speed")?,
    };
    if !(k > 0.0 && k <= 10.0) {
        return Err(CommandError::SpeedRange(w.to_string()));
    }
    Ok(Command::Speed(k))
}

/// Parse one prompt line. A line whose first word is not a short command is
/// Rhai source, returned whole.
pub fn parse(line: &str) -> Result<Command, CommandError> {
    let trimmed = line.trim();
    let words: Vec<&str> = trimmed.split_whitespace().collect();
    let Some(first) = words.first() else {
        return Ok(Command::Empty);
    };
    let rest = &words[1..];
    let alone = |c: Command| -> Result<Command, CommandError> {
        if rest.is_empty() {
            Ok(c)
        } else {
            Err(CommandError::NoArguments(first.to_string()))
        }
    };
    match *first {
        "jog" => jog(rest),
        "goto" => goto(rest),
        "home" => {
            let (duration, now) = tail(rest, "usage: home [over SECONDS] [now]")?;
            Ok(Command::Goto {
                target: [0.0; 6],
                duration,
                now,
            })
        }
        "stop" => alone(Command::Stop),
        "estop" => alone(Command::Estop),
        "pause" => alone(Command::Pause),
        "resume" => alone(Command::Resume),
        "speed" => speed(rest),
        "pose" if rest.is_empty() => Ok(Command::Pose),
        "status" => alone(Command::Status),
        "exit" | "quit" => alone(Command::Exit),
        "run" => match rest {
            [file] => Ok(Command::Run {
                path: PathBuf::from(file),
                now: false,
            }),
            [file, "now"] => Ok(Command::Run {
                path: PathBuf::from(file),
                now: true,
            }),
            _ => Err(CommandError::Usage("usage: run FILE.rhai [now]")),
        },
        "log" => match rest {
            ["start", file] => Ok(Command::LogStart(PathBuf::from(file))),
            ["stop"] => Ok(Command::LogStop),
            _ => Err(CommandError::Usage("usage: log start FILE.csv | log stop")),
        },
        "help" => match rest {
            [] => Ok(Command::Help(None)),
            [topic] => Ok(Command::Help(Some(topic.to_string()))),
            _ => Err(CommandError::Usage("usage: help [TOPIC]")),
        },
        "timing" => match rest {
            ["on"] => Ok(Command::Timing(true)),
            ["off"] => Ok(Command::Timing(false)),
            _ => Err(CommandError::Usage("usage: timing on|off")),
        },
        _ => Ok(Command::Script(trimmed.to_string())),
    }
}

/// Help text: the command list, or one topic.
pub fn help(topic: Option<&str>) -> String {
    let all = "\
commands (lengths in mm, angles in degrees, relative to home):
  jog AXIS AMOUNT [over S] [now]   relative move, e.g. jog z +5, jog roll -2 over 1
  jog                              continuous jog: keys move while held (help jog); Esc leaves
  jog speed MM/S [DEG/S]           speed of the continuous jog, e.g. jog speed 10 5
  goto X Y Z ROLL PITCH YAW [over S] [now]   move to a pose
  home [over S] [now]              move back to home
  stop                             smooth stop; empties the queue (also Ctrl-C)
  estop                            immediate safe stop (damping); ends the session
  pause / resume                   brake to rest and hold, keeping the queue / go on
  speed PERCENT%                   speed of every following motion, e.g. speed 50%
  pose                             target, setpoint, estimate (and true pose on the simulator)
  status                           phase, currents per joint, limit margin, loop timing, counters
  run FILE.rhai [now]              play a script file
  log start FILE / log stop        also log the ticks from now on to FILE (CSV, same columns)
  timing on|off                    print the engine time each motion command was sent at
  help [TOPIC]                     this text; topics: jog, script, functions
  exit                             leave (also Ctrl-D); the log is flushed
Anything else is Rhai, evaluated against the live engine: variables and
functions persist, e.g. play(sine(#{ axis: \"z\", amplitude: 10, freq: 1, duration: 5 }));
Motions queue after the one playing, unless the command says `now`.";
    match topic {
        None => all.into(),
        Some("jog") | Some("goto") | Some("home") => "\
jog AXIS AMOUNT [over S] [now]: AXIS is x, y, z (mm) or roll, pitch, yaw (deg);
  without `over` the duration follows from the distance (20 mm/s, 10 deg/s, at least 0.3 s).
goto X Y Z ROLL PITCH YAW [over S] [now] and home [over S] [now]: absolute moves.
`now` replaces the running motion, blending out of its velocity, and empties the queue.
A target out of reach is refused before anything moves.
In scripts: jog(\"z\", 5), jog(\"roll\", -2, 0.5), go_to(pose(0, 0, 10, 0, 0, 0)), go_home().
jog (alone): the continuous jog. While a key is held the platform moves:
  Up/Down  x +/- (forward)   Left/Right  y +/- (left)   PageUp/PageDown  z +/-
  with Shift: pitch +/- (Up/Down), roll -/+ (Left/Right), yaw +/- (PageUp/PageDown);
  the same on letters: w/s x, a/d y, r/f z, i/k pitch, j/l roll, u/o yaw;
  + / - double or halve the speed, Space stops, Esc (or q) leaves.
Releasing the key brings the platform smoothly to rest."
            .into(),
        Some("script") => "\
Any Rhai statement of the script API: play(m), wait(s), pose(...), sine(#{...}),
move_to(pose, s), import \"module\" as m; … Every play blends smoothly from where
the platform is. `help functions` lists the API."
            .into(),
        Some(t) => format!("no help on `{t}`: try help, help jog, help script, help functions"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pause_and_resume_stand_alone() {
        assert_eq!(parse("pause").unwrap(), Command::Pause);
        assert_eq!(parse(" resume ").unwrap(), Command::Resume);
        assert!(parse("pause now").is_err());
    }

    #[test]
    fn jogs_in_mm_and_degrees() {
        let Command::Jog {
            delta,
            duration,
            now,
        } = parse("jog roll -2 over 0.5 now").unwrap()
        else {
            panic!("not a jog");
        };
        assert!((delta[3] + 2f64.to_radians()).abs() < 1e-15);
        assert_eq!(delta.iter().filter(|v| **v != 0.0).count(), 1);
        assert_eq!(duration, Some(0.5));
        assert!(now);
        let Command::Jog { delta, .. } = parse("  jog x 5 ").unwrap() else {
            panic!("not a jog");
        };
        assert_eq!(delta[0], 0.005);
    }

    #[test]
    fn continuous_jog_and_side_logs() {
        assert_eq!(parse("jog").unwrap(), Command::JogMode);
        let Command::JogSpeed(lin, ang) = parse("jog speed 10 4").unwrap() else {
            panic!("not a jog speed");
        };
        assert!((lin - 0.010).abs() < 1e-15 && (ang - 4f64.to_radians()).abs() < 1e-15);
        let Command::JogSpeed(_, ang) = parse("jog speed 10").unwrap() else {
            panic!("not a jog speed");
        };
        assert!(
            (ang - 5f64.to_radians()).abs() < 1e-15,
            "half the linear figure"
        );
        assert_eq!(
            parse("log start a.csv").unwrap(),
            Command::LogStart(PathBuf::from("a.csv"))
        );
        assert_eq!(parse("log stop").unwrap(), Command::LogStop);
        assert_eq!(
            parse("run a.rhai now").unwrap(),
            Command::Run {
                path: PathBuf::from("a.rhai"),
                now: true
            }
        );
        assert!(parse("run a.rhai later").is_err());
    }

    #[test]
    fn goto_home_speed() {
        let Command::Goto { target, .. } = parse("goto 0 0 10 0 0 5").unwrap() else {
            panic!("not a goto");
        };
        assert_eq!(target[2], 0.01);
        assert!((target[5] - 5f64.to_radians()).abs() < 1e-15);
        assert_eq!(
            parse("home").unwrap(),
            Command::Goto {
                target: [0.0; 6],
                duration: None,
                now: false
            }
        );
        assert_eq!(parse("speed 50%").unwrap(), Command::Speed(0.5));
        assert_eq!(parse("speed 0.25").unwrap(), Command::Speed(0.25));
    }

    #[test]
    fn bad_commands_say_what_to_type() {
        assert!(parse("jog q 5")
            .unwrap_err()
            .to_string()
            .contains("unknown axis `q`"));
        assert!(parse("jog z five")
            .unwrap_err()
            .to_string()
            .contains("not a number"));
        assert!(parse("jog z")
            .unwrap_err()
            .to_string()
            .contains("usage: jog"));
        assert!(parse("jog speed")
            .unwrap_err()
            .to_string()
            .contains("usage: jog speed"));
        assert!(parse("jog speed -1")
            .unwrap_err()
            .to_string()
            .contains("usage: jog speed"));
        assert!(parse("log").unwrap_err().to_string().contains("usage: log"));
        assert!(parse("log start")
            .unwrap_err()
            .to_string()
            .contains("usage: log"));
        assert!(parse("goto 1 2 3")
            .unwrap_err()
            .to_string()
            .contains("six numbers"));
        assert!(parse("jog z 5 over -1")
            .unwrap_err()
            .to_string()
            .contains("> 0 s"));
        assert!(parse("speed 0%").is_err());
        assert!(parse("stop now please").is_err());
    }

    #[test]
    fn everything_else_is_script() {
        assert_eq!(parse("").unwrap(), Command::Empty);
        for src in [
            "pose(",
            "pose(0, 0, 10, 0, 0, 0)",
            "let a = 1;",
            "home()",
            "stopper(1)",
        ] {
            assert_eq!(parse(src).unwrap(), Command::Script(src.into()), "{src}");
        }
    }
}
