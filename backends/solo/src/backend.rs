//! [`SoloBackend`], the engine's [`Backend`] for the Solo-12, over a
//! [`Session`] with its master board ([`crate::session`]: the Init/Ack
//! handshake, commands out, sensor packets in, link statistics).
//!
//! A run goes:
//!
//! 1. [`Backend::connect`]: Init every 1 ms until the Ack (2.5 s timeout);
//!    a 3-byte ack is old firmware, an ack with another version a version
//!    mismatch — each its own clear error; every driver must have answered
//!    the board's autodetect ([`SoloBackend::drivers_answered`]).
//! 2. [`Backend::arm`]: zero commands with mode `0xF005` every 1 ms until all
//!    twelve motors report enabled and ready; then, unless told otherwise,
//!    the robot must be calibrated (every index seen, an offsets file):
//!    index-offset compensation goes on and positions read in joint angles;
//!    then it holds the current joint positions — a keep-alive thread
//!    repeats that hold command every ms until the engine's first
//!    [`Backend::write`] takes over, so the board's 20 ms timeout cannot
//!    strike while the engine starts its threads. A refusal for the link
//!    names what stalled ([`Stall`](crate::session::Stall): this program's
//!    own wake-ups, the board's silences): [`SessionError::LinkLost`] (no
//!    sensor packet for 50 ms), [`SessionError::BoardStopped`] (the board's
//!    packets go on with an old command of ours as their last: it timed
//!    out); another client is [`SessionError::TakenOver`], named by its
//!    [`Intruder`](crate::session::Intruder) signs.
//! 3. Every tick [`Backend::read`] then [`Backend::write`]: the command goes
//!    to the drivers' own 10 kHz PD+ (references, feed-forward current, kp,
//!    kd and the current limit, converted to motor units).
//! 4. Safe mode latches on a joint outside its limits, a joint faster than
//!    `joint_speed_max`, any driver error (including one failed SPI tick),
//!    or link loss (no sensor packet for 50 ms, or the board reporting its
//!    motors disabled — it timed out). From then on every write sends kp = 0,
//!    kd = `safety_damping`: the motors damp the fall instead of going limp.
//!
//! # Real-time
//! `read`, `write`, `safe`, `applied` and `fault` never allocate, lock,
//! format or block: the socket is non-blocking and every buffer is
//! allocated at construction.

use crate::link::InterfaceLock;
use crate::link::{LinkOpenError, RawSocket};
use crate::mapping::{Conversion, Offsets, Wiring};
use crate::protocol::*;
use crate::session::{joint_list, session_id_now, Session, SessionError};
use crate::transport::{MonotonicClock, Timebase, Transport};
use engine::backend::{Backend, BackendError, BackendState, Fault, JointCommand};
use engine::robot::{Joints, LinkLimits, RobotModel, JOINT_NAMES, NJ};
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Options of a Solo-12 connection.
#[derive(Clone, Debug)]
pub struct SoloOptions {
    /// Which motor drives each joint.
    pub wiring: Wiring,
    /// Per-robot index offsets (from `mpscript calibrate --measure`).
    pub offsets: Option<Offsets>,
    /// Refuse to arm an uncalibrated robot (default true). Off only for
    /// rehearsals against a fake board whose zero is known.
    pub require_calibration: bool,
    /// Session id (default: low 16 bits of the Unix time in ms, non-zero).
    pub session_id: Option<u16>,
    /// Give up the Init after this long (ms), 2500.
    pub init_timeout_ms: u32,
    /// Give up waiting for every motor enabled and ready (ms), 5000.
    pub ready_timeout_ms: u32,
    /// Declare the link lost after this long without a sensor packet (ms), 50.
    pub link_timeout_ms: u32,
    /// The drivers' own SPI timeout (ms) in the mode word, 5.
    pub spi_timeout_ms: u8,
    /// Listen this long (ms) before the Init for another client commanding
    /// the board, 30 (the board sends a packet every ms).
    pub listen_ms: u32,
    /// An arm that fails once the motors are enabled damps them this long
    /// (ms) before disabling them, 300.
    pub refusal_damping_ms: u32,
}

impl Default for SoloOptions {
    fn default() -> Self {
        SoloOptions {
            wiring: Wiring::solo12(),
            offsets: None,
            require_calibration: true,
            session_id: None,
            init_timeout_ms: 2500,
            ready_timeout_ms: 5000,
            link_timeout_ms: 50,
            spi_timeout_ms: 5,
            listen_ms: 30,
            refusal_damping_ms: 300,
        }
    }
}

/// The Solo-12 backend.
pub struct SoloBackend<T: Transport = RawSocket, C: Timebase = MonotonicClock> {
    session: Session<T, C>,
    conv: Conversion,
    options: SoloOptions,
    mode: u16,
    armed: bool,
    connected: bool,
    fault: Option<Fault>,
    applied: JointCommand,
    safe_cmd: JointCommand,
    state: BackendState,
    joint_min: Joints,
    joint_max: Joints,
    speed_max: f64,
    hold_kp: f64,
    hold_kd: f64,
    current_limit: f64,
    /// Time commanding began (µs), for link-loss before the first sensor.
    armed_at_us: u64,
    /// Holds the robot between `arm` and the engine's first `write`.
    keepalive: Option<Keepalive>,
    /// The keep-alive thread is still sending.
    keepalive_running: bool,
    /// The next `read` is the first since arming: drain the socket.
    first_read: bool,
    /// This process's claim on the interface (one client per robot on a host).
    lock: Option<InterfaceLock>,
    safety_damping: f64,
    gear: f64,
}

/// A thread that repeats the hold command every ms from the end of `arm`
/// until the engine's first `write`, so that the board's 20 ms timeout does
/// not strike while the engine starts its threads (real-time set-up,
/// `mlockall` and the like can take longer than that).
struct Keepalive {
    stop: Arc<AtomicBool>,
    next_index: Arc<AtomicU32>,
    thread: Option<JoinHandle<()>>,
}

impl Keepalive {
    /// At most this long: if the engine never starts, the board's own
    /// timeout takes over.
    const MAX: Duration = Duration::from_secs(10);

    fn start(
        mut tx: Box<dyn Transport>,
        mac: [u8; 6],
        mut cmd: CommandPacket,
        next: u16,
    ) -> Keepalive {
        let stop = Arc::new(AtomicBool::new(false));
        let next_index = Arc::new(AtomicU32::new(next as u32));
        let (s, n) = (stop.clone(), next_index.clone());
        let thread = std::thread::Builder::new()
            .name("mpscript-solo-hold".into())
            .spawn(move || {
                let t0 = Instant::now();
                let mut payload = [0u8; COMMAND_LEN];
                let mut frame = [0u8; MAX_FRAME];
                while !s.load(Ordering::Acquire) && t0.elapsed() < Self::MAX {
                    cmd.command_index = n.fetch_add(1, Ordering::AcqRel) as u16;
                    cmd.encode(&mut payload);
                    let len = write_frame(&mac, &payload, &mut frame);
                    let _ = tx.send(&frame[..len]);
                    std::thread::sleep(Duration::from_millis(1));
                }
            })
            .ok();
        Keepalive {
            stop,
            next_index,
            thread,
        }
    }

    fn join(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl<T: Transport, C: Timebase> Drop for SoloBackend<T, C> {
    fn drop(&mut self) {
        if let Some(k) = self.keepalive.as_mut() {
            k.join();
        }
    }
}

impl SoloBackend<RawSocket, MonotonicClock> {
    /// Open the raw socket on `iface` (needs CAP_NET_RAW) and make the
    /// backend; [`Backend::connect`] then talks to the board.
    pub fn open(
        model: &RobotModel,
        iface: &str,
        options: SoloOptions,
    ) -> Result<Self, BackendError> {
        // Nothing is opened on an interface another client of this host holds.
        let lock = InterfaceLock::acquire(iface).map_err(|e| BackendError::new(e.to_string()))?;
        let socket =
            RawSocket::open(iface).map_err(|e: LinkOpenError| BackendError::new(e.to_string()))?;
        let mut solo = SoloBackend::with_transport(model, socket, MonotonicClock::new(), options);
        solo.hold_lock(lock);
        Ok(solo)
    }
}

impl<T: Transport, C: Timebase> SoloBackend<T, C> {
    /// A backend over any transport and clock.
    pub fn with_transport(
        model: &RobotModel,
        transport: T,
        clock: C,
        options: SoloOptions,
    ) -> Self {
        let session_id = options.session_id.unwrap_or_else(session_id_now);
        let conv = Conversion::new(model, options.wiring);
        let a = &model.actuator;
        SoloBackend {
            session: Session::new(transport, clock, session_id, &model.link),
            conv,
            mode: (MODE_RUN & !MODE_TIMEOUT_MASK) | options.spi_timeout_ms as u16,
            options,
            armed: false,
            connected: false,
            fault: None,
            applied: JointCommand::zero(a.current_limit),
            safe_cmd: JointCommand::safe(a.safety_damping, a.current_limit),
            state: BackendState::default(),
            joint_min: model.joint_min,
            joint_max: model.joint_max,
            speed_max: model.joint_speed_max,
            hold_kp: model.gains.kp,
            hold_kd: model.gains.kd,
            current_limit: a.current_limit,
            armed_at_us: 0,
            keepalive: None,
            keepalive_running: false,
            first_read: false,
            lock: None,
            safety_damping: a.safety_damping,
            gear: a.gear,
        }
    }

    /// Keep `lock` (this process's claim on the interface) while the backend lives.
    pub fn hold_lock(&mut self, lock: InterfaceLock) {
        self.lock = Some(lock);
    }

    /// The link thresholds in use (the robot description's `[link]`).
    pub fn link_limits(&self) -> LinkLimits {
        *self.session.quality.limits()
    }

    /// Every check that needs no board: the offsets, the gains and limits
    /// the drivers will be sent. Runs before anything goes on the wire.
    pub fn validate(&self) -> Result<(), SessionError> {
        if self.options.require_calibration && self.options.offsets.is_none() {
            return Err(SessionError::NotCalibrated(
                "no offsets file: measure one with `mpscript calibrate --iface NAME --measure` with the robot in its mechanical zero pose".into(),
            ));
        }
        self.validate_figures()
    }

    /// The figures of [`SoloBackend::validate`] (offsets given, gains,
    /// limits), without asking for an offsets file: what `connect` checks.
    pub fn validate_figures(&self) -> Result<(), SessionError> {
        if let Some(o) = &self.options.offsets {
            // An index the drivers saw lies within the joint's travel, give
            // or take the one motor turn between two index pulses.
            let turn = 2.0 * std::f64::consts::PI / self.gear;
            for j in 0..NJ {
                let v = o.q_at_index[j];
                let (lo, hi) = (self.joint_min[j] - turn, self.joint_max[j] + turn);
                if !(v.is_finite() && (lo..=hi).contains(&v)) {
                    return Err(SessionError::BadOffset {
                        joint: JOINT_NAMES[j],
                        value: v,
                        min: lo,
                        max: hi,
                    });
                }
            }
        }
        let c = &self.conv;
        let kp_max = u16::MAX as f64 / (1u64 << q::KP) as f64;
        let kd_max = u16::MAX as f64 / (1u64 << q::KD) as f64;
        let i_max = u8::MAX as f64 / (1u64 << q::SATURATION) as f64;
        let figure = |what, value: f64, max: f64, unit| {
            if value.is_finite() && (0.0..=max).contains(&value) {
                Ok(())
            } else {
                Err(SessionError::BadFigure {
                    what,
                    value,
                    min: 0.0,
                    max,
                    unit,
                })
            }
        };
        figure(
            "gains.kp (hold)",
            self.hold_kp,
            c.from_kp_wire(kp_max),
            " N·m/rad",
        )?;
        figure(
            "gains.kd (hold)",
            self.hold_kd,
            c.from_kd_wire(kd_max),
            " N·m·s/rad",
        )?;
        figure(
            "actuator.safety_damping",
            self.safety_damping,
            c.from_kd_wire(kd_max),
            " N·m·s/rad",
        )?;
        figure("actuator.current_limit", self.current_limit, i_max, " A")?;
        if self.current_limit <= 0.0 {
            return Err(SessionError::BadFigure {
                what: "actuator.current_limit",
                value: self.current_limit,
                min: 1.0 / 8.0,
                max: i_max,
                unit: " A",
            });
        }
        Ok(())
    }

    /// Bit i set: driver i answered the board's autodetect.
    pub fn drivers_answered(&self) -> u8 {
        self.session.spi_connected()
    }

    /// The session (for calibration and diagnostics).
    pub fn session(&mut self) -> &mut Session<T, C> {
        &mut self.session
    }

    /// Joint ⇄ motor conversion in use.
    pub fn conversion(&self) -> &Conversion {
        &self.conv
    }

    /// The mode word sent to every driver.
    pub fn mode(&self) -> u16 {
        self.mode
    }

    /// Listen for another client (refusing, with nothing sent, when one
    /// commands the board), then the handshake (Init until Ack), and check
    /// every driver answered.
    pub fn start_session(&mut self) -> Result<(), SessionError> {
        let since = self.session.clock.now_us();
        if let Some(intruder) = self.session.listen(self.options.listen_ms)? {
            return Err(SessionError::BoardBusy { intruder });
        }
        let answered = self.session.init(self.options.init_timeout_ms, since)?;
        let all = (1u8 << N_DRIVERS) - 1;
        if answered & all != all {
            let missing = (0..N_DRIVERS)
                .filter(|d| answered & (1 << d) == 0)
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ");
            return Err(SessionError::DriversMissing { answered, missing });
        }
        self.connected = true;
        Ok(())
    }

    /// Zero commands with the running mode until every motor is enabled and
    /// ready. Blocking. The link is lost after `link_timeout_ms` without a
    /// sensor packet.
    pub fn enable_motors(&mut self) -> Result<(), SessionError> {
        let zero = JointCommand::zero(self.current_limit);
        self.conv
            .encode_command(&zero, self.mode, &mut self.session.command);
        let start = self.session.clock.now_us();
        loop {
            self.session.setup_tick()?;
            if self.session.silence_us(start) > self.options.link_timeout_ms as u64 * 1000 {
                return Err(self.session.link_lost(start));
            }
            if let Some(s) = self.session.latest() {
                for (i, d) in s.drivers.iter().enumerate() {
                    if d.error() != 0 && d.error() != ERROR_SPI_FAILED {
                        return Err(SessionError::Driver {
                            driver: i as u8,
                            code: d.error(),
                        });
                    }
                }
                let not_ready = self.motor_mask(s, |d, slot| !d.motor_ready(slot));
                if not_ready == 0 {
                    return Ok(());
                }
                let elapsed = (self.session.clock.now_us() - start) / 1000;
                if elapsed > self.options.ready_timeout_ms as u64 {
                    return Err(SessionError::NotReady {
                        ms: self.options.ready_timeout_ms,
                        motors: joint_list(not_ready),
                    });
                }
            }
        }
    }

    /// One blocking setup tick commanding `cmd`: send, wait 1 ms, read.
    /// Returns the latest sensor packet; a driver error is an error.
    pub fn setup_command(&mut self, cmd: &JointCommand) -> Result<SensorPacket, SessionError> {
        self.conv
            .encode_command(cmd, self.mode, &mut self.session.command);
        let start = self.session.clock.now_us();
        self.session.setup_tick()?;
        let s = *self
            .session
            .latest()
            .ok_or_else(|| self.session.link_lost(start))?;
        if self.session.silence_us(start) > self.options.link_timeout_ms as u64 * 1000 {
            return Err(self.session.link_lost(start));
        }
        for (i, d) in s.drivers.iter().enumerate() {
            if d.error() != 0 {
                return Err(SessionError::Driver {
                    driver: i as u8,
                    code: d.error(),
                });
            }
        }
        Ok(s)
    }

    /// Switch the drivers' index-offset compensation on or off, and read
    /// positions through `offsets` (rad at the index) from now on.
    pub fn set_compensation(&mut self, on: bool, offsets: Joints) {
        let bits = MODE_INDEX_COMPENSATION[0] | MODE_INDEX_COMPENSATION[1];
        if on {
            self.mode |= bits;
        } else {
            self.mode &= !bits;
        }
        self.conv.offset = offsets;
    }

    /// Joints (bit per joint) whose index the drivers have not seen.
    pub fn unseen_indexes(&self, s: &SensorPacket) -> u16 {
        self.motor_mask(s, |d, slot| !d.has(STATUS_INDEX_SEEN[slot]))
    }

    /// Joints (bit per joint) whose driver block satisfies `f`.
    fn motor_mask(&self, s: &SensorPacket, f: impl Fn(&DriverSensor, usize) -> bool) -> u16 {
        let mut mask = 0u16;
        for j in 0..NJ {
            let (d, slot) = self.conv.wiring.driver_slot(j);
            if f(&s.drivers[d], slot) {
                mask |= 1 << j;
            }
        }
        mask
    }

    /// The index-compensation bits and offsets this arm reads positions
    /// through (none for an uncalibrated rehearsal).
    fn calibration(&self) -> (u16, Joints) {
        match self.options.offsets {
            Some(o) => (
                MODE_INDEX_COMPENSATION[0] | MODE_INDEX_COMPENSATION[1],
                o.q_at_index,
            ),
            None => (0, [0.0; NJ]),
        }
    }

    /// Look before enabling: commands with every motor *disabled* (enable-
    /// system only, as the board itself leaves the drivers after a timeout)
    /// and index compensation on, until the board answers; then every check
    /// that needs the board — driver errors, the calibration (every index
    /// seen), the calibrated pose within the joint limits. A refusal sends
    /// the same disabled command a few more times: no motor was enabled.
    fn probe(&mut self) -> Result<(), SessionError> {
        let (bits, offsets) = self.calibration();
        self.mode = (self.mode & !(MODE_INDEX_COMPENSATION[0] | MODE_INDEX_COMPENSATION[1])) | bits;
        self.conv.offset = offsets;
        let probe_mode = MODE_ENABLE_SYSTEM | bits | (self.mode & MODE_TIMEOUT_MASK);
        let zero = JointCommand::zero(self.current_limit);
        self.conv
            .encode_command(&zero, probe_mode, &mut self.session.command);
        let start = self.session.clock.now_us();
        let result = (|| {
            // The compensated positions show from the next exchanges on.
            let mut answered = 0;
            while answered < 5 {
                answered += self.session.setup_tick()?.min(1);
                if self.session.silence_us(start) > self.options.link_timeout_ms as u64 * 1000 {
                    return Err(self.session.link_lost(start));
                }
            }
            let s = *self
                .session
                .latest()
                .ok_or_else(|| self.session.link_lost(start))?;
            for (i, d) in s.drivers.iter().enumerate() {
                if d.error() != 0 && d.error() != ERROR_SPI_FAILED {
                    return Err(SessionError::Driver {
                        driver: i as u8,
                        code: d.error(),
                    });
                }
            }
            if self.options.require_calibration || self.options.offsets.is_some() {
                let unseen = self.motor_mask(&s, |d, slot| !d.has(STATUS_INDEX_SEEN[slot]));
                if unseen != 0 {
                    return Err(SessionError::NotCalibrated(format!(
                        "the drivers have not seen the index of {}: run `mpscript calibrate --iface NAME` first",
                        joint_list(unseen)
                    )));
                }
            }
            self.check_pose(&s)
        })();
        if result.is_err() {
            self.release(false);
        }
        result
    }

    /// The joints of `s` within their limits, else which is not.
    fn check_pose(&mut self, s: &SensorPacket) -> Result<(), SessionError> {
        let r = self.conv.decode_sensor(s);
        self.state.q = r.q;
        self.state.v = r.v;
        self.state.current = r.current;
        for j in 0..NJ {
            let q = r.q[j];
            if !(q >= self.joint_min[j] && q <= self.joint_max[j]) {
                return Err(SessionError::OutsideLimits {
                    joint: JOINT_NAMES[j],
                    value: q,
                    min: self.joint_min[j],
                    max: self.joint_max[j],
                });
            }
        }
        Ok(())
    }

    /// Let go after a refused arm: with the motors enabled, the safe
    /// command (damping only) for `refusal_damping_ms` first; then the motors
    /// disabled (enable-system only), a few times against packet loss. The
    /// board then times out into the same state. Errors are ignored: this is
    /// the way out.
    fn release(&mut self, enabled: bool) {
        if enabled {
            let safe = self.safe_cmd;
            self.conv
                .encode_command(&safe, self.mode, &mut self.session.command);
            for _ in 0..self.options.refusal_damping_ms {
                if self.session.setup_tick().is_err() && self.session.intruder().is_some() {
                    break; // not ours to command any more
                }
            }
        }
        self.session.command = CommandPacket::default();
        for d in self.session.command.drivers.iter_mut() {
            d.mode = MODE_ENABLE_SYSTEM;
        }
        for _ in 0..3 {
            let _ = self.session.setup_tick();
        }
        self.connected = false;
    }

    /// Enabled motors, ready: check again (errors, pose) and hold.
    fn enable_and_hold(&mut self) -> Result<(), SessionError> {
        self.enable_motors()?;
        let s = *self
            .session
            .latest()
            .ok_or_else(|| self.session.link_lost(0))?;
        self.check_pose(&s)?;
        let hold = JointCommand::track(
            self.state.q,
            [0.0; NJ],
            self.hold_kp,
            self.hold_kd,
            self.current_limit,
        );
        self.conv
            .encode_command(&hold, self.mode, &mut self.session.command);
        self.applied = self.conv.decode_command(&self.session.command.drivers);
        self.session.send_command().map_err(SessionError::Link)?;
        Ok(())
    }

    /// The engine's loop has begun: take commanding over from the hold
    /// thread (a store and a load: no lock), so that the command indices
    /// this session judges the board's replies by are the ones sent.
    ///
    /// # Real-time
    fn take_over_from_keepalive(&mut self) {
        if self.keepalive_running {
            if let Some(k) = &self.keepalive {
                k.stop.store(true, Ordering::Release);
                let next = k.next_index.load(Ordering::Acquire) as u16;
                self.session.set_next_index(next);
            }
            self.keepalive_running = false;
        }
    }

    /// Read the latest packet into `self.state`, latching faults, in named
    /// steps: poll the wire, watch for another client, notice a silent
    /// link, then take the packet's drivers and joints in.
    ///
    /// # Real-time
    fn update(&mut self) {
        let fresh = self.poll();
        self.state.link = self.session.stats();
        self.watch_intruder();
        if fresh == 0 {
            self.watch_silence();
            return;
        }
        let s = *self.session.latest().expect("fresh packet");
        let failed = self.take_driver_errors(&s);
        self.take_joints(&s, failed);
    }

    /// Poll the wire for sensor packets (after arming, the ones queued
    /// while the engine started too): how many fresh ones came.
    ///
    /// # Real-time
    fn poll(&mut self) -> u32 {
        let max = if self.first_read { 4096 } else { 64 };
        self.first_read = false;
        let draining = max > 64;
        self.session.draining = draining;
        self.take_over_from_keepalive();
        let fresh = self.session.poll_up_to(max).unwrap_or(0);
        self.session.draining = false;
        if draining {
            // The link is judged from the engine's first tick on.
            let now = self.session.clock.now_us();
            self.session.quality.start(now);
            self.session.skip_next_gap = true;
        }
        fresh
    }

    /// Another client is on the wire: whatever the packets say next, the
    /// board is not (or soon not) this run's.
    ///
    /// # Real-time
    fn watch_intruder(&mut self) {
        if let Some(intruder) = self.session.intruder() {
            if self.armed && self.fault.is_none() {
                self.fault = Some(Fault::TakenOver {
                    session: intruder.session,
                });
            }
        }
    }

    /// No packet this tick: an armed link silent beyond
    /// `link_timeout_ms` is lost.
    ///
    /// # Real-time
    fn watch_silence(&mut self) {
        if self.armed && self.fault.is_none() {
            let silence = self.session.silence_us(self.armed_at_us);
            if silence > self.options.link_timeout_ms as u64 * 1000 {
                self.fault = Some(Fault::LinkLost {
                    ms: (silence / 1000) as u32,
                });
            }
        }
    }

    /// The drivers of packet `s` that report an error, one bit each; the
    /// first error latches as the fault of an armed run.
    ///
    /// # Real-time
    fn take_driver_errors(&mut self, s: &SensorPacket) -> u8 {
        let mut failed = 0u8;
        for (i, d) in s.drivers.iter().enumerate() {
            let code = d.error();
            if code != 0 {
                failed |= 1 << i;
                if self.armed && self.fault.is_none() {
                    self.fault = Some(Fault::Driver {
                        driver: i as u8,
                        code,
                    });
                }
            }
        }
        failed
    }

    /// The joints of packet `s` into `self.state` (a failed driver's
    /// zeroed block keeps the last good values); an armed run latches a
    /// limp motor, a joint beyond its limits or an overspeed as its fault.
    ///
    /// # Real-time
    fn take_joints(&mut self, s: &SensorPacket, failed: u8) {
        let r = self.conv.decode_sensor(s);
        for j in 0..NJ {
            let (d, slot) = self.conv.wiring.driver_slot(j);
            if failed & (1 << d) != 0 {
                continue; // zeroed block: keep the last good values
            }
            self.state.q[j] = r.q[j];
            self.state.v[j] = r.v[j];
            self.state.current[j] = r.current[j];
            if !self.armed || self.fault.is_some() {
                continue;
            }
            if !s.drivers[d].has(STATUS_MOTOR_ENABLED[slot]) {
                self.fault = Some(if self.session.sent_by_us(s.last_cmd_index) {
                    // The board timed out (> 20 ms without a command) and went
                    // limp, one of our commands its last however old.
                    let gap = self.session.last_gap_ticks().max(COMMAND_TIMEOUT_MS);
                    Fault::LinkLost { ms: gap }
                } else {
                    // Limp, and not after any command of ours: someone's Init
                    // restarted the board.
                    Fault::TakenOver { session: 0 }
                });
            } else if r.q[j] < self.joint_min[j] || r.q[j] > self.joint_max[j] {
                self.fault = Some(Fault::JointLimit {
                    joint: j as u8,
                    value: r.q[j],
                });
            } else if r.v[j].abs() > self.speed_max {
                self.fault = Some(Fault::Overspeed {
                    joint: j as u8,
                    speed: r.v[j],
                });
            }
        }
    }
}

impl<T: Transport, C: Timebase> Backend for SoloBackend<T, C> {
    fn name(&self) -> &'static str {
        "solo"
    }

    fn connect(&mut self, period: f64) -> Result<(), BackendError> {
        if !(period > 0.0 && period <= 0.01) {
            return Err(SessionError::Period { period }.into());
        }
        self.validate_figures()?;
        self.start_session()?;
        Ok(())
    }

    /// Arm in three steps, each refusing before the next:
    ///
    /// 1. [`SoloBackend::validate`]: offsets, gains, limits — nothing sent;
    /// 2. the session (listening first for another client) and the probe
    ///    with every motor disabled: driver errors, calibration, the pose
    ///    within limits — a refusal leaves the motors disabled;
    /// 3. the motors enabled and ready, the pose checked again, the hold —
    ///    a failure here damps the motors, then disables them.
    fn arm(&mut self) -> Result<(), BackendError> {
        self.validate()?;
        if !self.connected {
            self.start_session()?;
        }
        self.fault = None;
        self.probe()?;
        if let Err(e) = self.enable_and_hold() {
            self.release(true);
            return Err(e.into());
        }
        if let Some(mut k) = self.keepalive.take() {
            k.join();
        }
        if let Some(tx) = self.session.transport.sender() {
            let mac = self.session.transport.mac();
            let next = self.session.next_index();
            self.keepalive = Some(Keepalive::start(tx, mac, self.session.command, next));
            self.keepalive_running = true;
        }
        self.armed = true;
        self.first_read = true;
        self.armed_at_us = self.session.clock.now_us();
        self.session.quality.start(self.armed_at_us);
        Ok(())
    }

    fn read(&mut self, state: &mut BackendState) -> Result<(), Fault> {
        self.update();
        *state = self.state;
        match self.fault {
            Some(f) => Err(f),
            None => Ok(()),
        }
    }

    /// Send `cmd` to the drivers — or, in latched safe mode, the safe
    /// command (returning the fault). A command that is not
    /// [`JointCommand::is_valid`] (NaN, negative gain) is replaced by the
    /// safe command for that tick.
    fn write(&mut self, cmd: &JointCommand) -> Result<(), Fault> {
        if !self.armed {
            return Err(Fault::NotArmed);
        }
        self.take_over_from_keepalive();
        let c = if self.fault.is_some() || !cmd.is_valid() {
            &self.safe_cmd
        } else {
            cmd
        };
        self.conv
            .encode_command(c, self.mode, &mut self.session.command);
        self.applied = self.conv.decode_command(&self.session.command.drivers);
        // A refused send is a lost command: the board's index gap counts it.
        let _ = self.session.send_command();
        match self.fault {
            Some(f) => Err(f),
            None => Ok(()),
        }
    }

    fn applied(&self) -> &JointCommand {
        &self.applied
    }

    fn fault(&self) -> Option<Fault> {
        self.fault
    }

    fn safe_command(&self) -> &JointCommand {
        &self.safe_cmd
    }

    fn disarm(&mut self) {
        if !self.connected {
            return;
        }
        // Motors off (enable-system only), a few times against packet loss.
        self.session.command = CommandPacket::default();
        for d in self.session.command.drivers.iter_mut() {
            d.mode = MODE_ENABLE_SYSTEM;
        }
        if let Some(mut k) = self.keepalive.take() {
            k.join();
        }
        self.keepalive_running = false;
        self.session.quality.stop();
        for _ in 0..3 {
            let _ = self.session.setup_tick();
        }
        self.armed = false;
        // The board times out without commands: arming again starts a new session.
        self.connected = false;
    }
}
