//! The PC side of the master-board protocol: the [`Session`] (Init/Ack
//! handshake, commands out, sensor packets in, link statistics) and
//! [`SoloBackend`], the engine's [`Backend`] over it.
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
//!    strike while the engine starts its threads.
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

use crate::fake_board::FakeBoard;
use crate::link::{LinkOpenError, RawSocket};
use crate::mapping::{Conversion, Offsets, Wiring};
use crate::protocol::*;
use crate::transport::{Clock, LinkError, Lockstep, MonotonicClock, Transport};
use engine::backend::{Backend, BackendError, BackendState, Fault, JointCommand, LinkStats};
use engine::robot::{Joints, RobotModel, JOINT_NAMES, NJ};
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
        }
    }
}

/// Why a session could not be set up (off the real-time path).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SessionError {
    #[error("no answer from the master board within {ms} ms: check that it is powered, that the cable goes to the interface given, and that the interface is up")]
    NoAnswer { ms: u32 },
    #[error("the master board's firmware is too old (protocol 3, 3-byte ack): flash a firmware speaking protocol {PROTOCOL_VERSION}")]
    FirmwareTooOld,
    #[error("the master board speaks protocol {board}, this program protocol {PROTOCOL_VERSION}: flash a matching firmware")]
    VersionMismatch { board: u16 },
    #[error("{0}")]
    Link(LinkError),
    #[error("{0}")]
    Open(String),
    #[error("motor drivers {missing} did not answer the master board (spi_connected = {answered:#08b}): check their power and SPI cables")]
    DriversMissing { answered: u8, missing: String },
    #[error("motors {motors} not enabled and ready after {ms} ms: check the drivers' power")]
    NotReady { ms: u32, motors: String },
    #[error("motor driver {driver} reported error {code} ({name}): power-cycle the drivers", name = engine::backend::driver_error_name(*code))]
    Driver { driver: u8, code: u8 },
    #[error("the robot is not calibrated: {0}")]
    NotCalibrated(String),
    #[error("joint {joint} is at {value:.3} rad, outside its limits [{min:.3}, {max:.3}]: move it inside by hand before arming")]
    OutsideLimits {
        joint: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("the link to the master board was lost while arming")]
    LinkLost,
    #[error("control period {period} s is too long: the board stops after 20 ms without a command; use 0.001 s")]
    Period { period: f64 },
}

impl From<SessionError> for BackendError {
    fn from(e: SessionError) -> Self {
        BackendError::new(e.to_string())
    }
}

fn session_id_now() -> u16 {
    let ms = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis())
        .unwrap_or(1);
    ((ms & 0xffff) as u16).max(1)
}

/// The latest sensor packet and how it arrived.
#[derive(Clone, Copy, Debug, Default)]
struct SensorSlot {
    packet: SensorPacket,
    /// Time it arrived (µs).
    at_us: u64,
    /// A packet of this session has arrived at all.
    valid: bool,
}

/// One session with a master board: frames in and out, statistics.
pub struct Session<T: Transport, C: Clock> {
    pub transport: T,
    pub clock: C,
    session_id: u16,
    mac: [u8; 6],
    /// The command sent by [`Session::send_command`]; its index is set there.
    pub command: CommandPacket,
    tx_payload: [u8; COMMAND_LEN],
    tx: [u8; MAX_FRAME],
    rx: [u8; MAX_FRAME],
    latest: SensorSlot,
    last_sensor_index: Option<u16>,
    last_packet_loss: u16,
    stats: LinkStats,
    spi_connected: u8,
    /// A frame of another session was seen (the board restarted or another
    /// program talks to it).
    pub foreign: u64,
    /// Ticks between the last two sensor packets.
    gap_ticks: u32,
    /// Index of the next command.
    next_index: u16,
}

impl<T: Transport, C: Clock> Session<T, C> {
    /// A session over `transport`, not yet initialised.
    pub fn new(transport: T, clock: C, session_id: u16) -> Self {
        let mac = transport.mac();
        Session {
            transport,
            clock,
            session_id: session_id.max(1),
            mac,
            command: CommandPacket::default(),
            tx_payload: [0; COMMAND_LEN],
            tx: [0; MAX_FRAME],
            rx: [0; MAX_FRAME],
            latest: SensorSlot::default(),
            last_sensor_index: None,
            last_packet_loss: 0,
            stats: LinkStats::default(),
            spi_connected: 0,
            foreign: 0,
            gap_ticks: 0,
            next_index: 0,
        }
    }

    /// The session id.
    pub fn id(&self) -> u16 {
        self.session_id
    }

    /// Link statistics so far.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// Bit i set: driver i answered the board's autodetect.
    pub fn spi_connected(&self) -> u8 {
        self.spi_connected
    }

    /// Init every 1 ms until the Ack. Blocking.
    pub fn init(&mut self, timeout_ms: u32) -> Result<u8, SessionError> {
        let mut p = [0u8; INIT_LEN];
        InitPacket {
            version: PROTOCOL_VERSION,
            session_id: self.session_id,
        }
        .encode(&mut p);
        let start = self.clock.now_us();
        self.latest.valid = false;
        self.last_sensor_index = None;
        loop {
            let n = write_frame(&self.mac, &p, &mut self.tx);
            self.transport
                .send(&self.tx[..n])
                .map_err(SessionError::Link)?;
            self.clock.sleep_us(1000);
            while let Some(n) = self
                .transport
                .recv(&mut self.rx)
                .map_err(SessionError::Link)?
            {
                let Ok(payload) = parse_frame(&self.rx[..n]) else {
                    self.stats.malformed += 1;
                    continue;
                };
                match payload.len() {
                    ACK_LEN => {
                        let a = AckPacket::decode(payload).expect("length checked");
                        if a.version != PROTOCOL_VERSION {
                            return Err(SessionError::VersionMismatch { board: a.version });
                        }
                        if a.session_id == self.session_id {
                            self.spi_connected = a.spi_connected;
                            return Ok(a.spi_connected);
                        }
                        self.foreign += 1;
                    }
                    OLD_ACK_LEN => return Err(SessionError::FirmwareTooOld),
                    SENSOR_LEN => {} // autodetect, old session
                    _ => self.stats.malformed += 1,
                }
            }
            if self.clock.now_us() - start > timeout_ms as u64 * 1000 {
                return Err(SessionError::NoAnswer { ms: timeout_ms });
            }
        }
    }

    /// Send [`Session::command`] with this session's id and the next index.
    ///
    /// # Real-time
    pub fn send_command(&mut self) -> Result<(), LinkError> {
        self.command.session_id = self.session_id;
        self.command.command_index = self.next_index;
        self.next_index = self.next_index.wrapping_add(1);
        self.command.encode(&mut self.tx_payload);
        let n = write_frame(&self.mac, &self.tx_payload, &mut self.tx);
        self.stats.sent += 1;
        self.transport.send(&self.tx[..n])
    }

    /// Index of the next command.
    pub fn next_index(&self) -> u16 {
        self.next_index
    }

    /// Continue commanding from index `i` (after another sender).
    pub fn set_next_index(&mut self, i: u16) {
        self.next_index = i;
    }

    /// Take every waiting frame (at most 64); returns how many sensor
    /// packets of this session arrived.
    ///
    /// # Real-time
    pub fn poll(&mut self) -> Result<u32, LinkError> {
        self.poll_up_to(64)
    }

    /// [`Session::poll`], at most `max` frames.
    ///
    /// # Real-time
    pub fn poll_up_to(&mut self, max: usize) -> Result<u32, LinkError> {
        let mut fresh = 0;
        for _ in 0..max {
            let Some(n) = self.transport.recv(&mut self.rx)? else {
                break;
            };
            let payload = match parse_frame(&self.rx[..n]) {
                Ok(p) => p,
                Err(_) => {
                    self.stats.malformed += 1;
                    continue;
                }
            };
            match payload.len() {
                SENSOR_LEN => {
                    let s = SensorPacket::decode(payload).expect("length checked");
                    if s.session_id != self.session_id {
                        self.foreign += 1;
                        continue;
                    }
                    let now = self.clock.now_us();
                    self.account(&s, now);
                    self.latest = SensorSlot {
                        packet: s,
                        at_us: now,
                        valid: true,
                    };
                    fresh += 1;
                }
                ACK_LEN | OLD_ACK_LEN => {} // acks until the first command lands
                _ => self.stats.malformed += 1,
            }
        }
        Ok(fresh)
    }

    fn account(&mut self, s: &SensorPacket, now: u64) {
        self.stats.received += 1;
        if let Some(last) = self.last_sensor_index {
            let gap = s.sensor_index.wrapping_sub(last).wrapping_sub(1);
            if gap < 0x8000 {
                self.stats.sensors_lost += gap as u64;
            }
        }
        self.last_sensor_index = Some(s.sensor_index);
        if self.latest.valid {
            let ticks = ((now.saturating_sub(self.latest.at_us) + 500) / 1000) as u32;
            self.stats.worst_gap_ticks = self.stats.worst_gap_ticks.max(ticks);
            self.gap_ticks = ticks;
        }
        self.stats.commands_lost += s.packet_loss.wrapping_sub(self.last_packet_loss) as u64;
        self.last_packet_loss = s.packet_loss;
        // The last command sent has index sent − 1.
        if self.stats.sent > 0 {
            let latest_sent = self.next_index.wrapping_sub(1);
            let lat = latest_sent.wrapping_sub(s.last_cmd_index) as u32;
            if lat < 0x8000 {
                self.stats.latency_ticks = lat;
                self.stats.worst_latency_ticks = self.stats.worst_latency_ticks.max(lat);
            }
        }
    }

    /// Ticks between the last two sensor packets.
    pub fn last_gap_ticks(&self) -> u32 {
        self.gap_ticks
    }

    /// The latest sensor packet of this session, if any arrived.
    pub fn latest(&self) -> Option<&SensorPacket> {
        self.latest.valid.then_some(&self.latest.packet)
    }

    /// Microseconds since the latest sensor packet (since `since_us` if none).
    pub fn silence_us(&self, since_us: u64) -> u64 {
        let t = if self.latest.valid {
            self.latest.at_us.max(since_us)
        } else {
            since_us
        };
        self.clock.now_us().saturating_sub(t)
    }

    /// Send the command, sleep 1 ms, poll: one blocking setup tick.
    pub fn setup_tick(&mut self) -> Result<u32, SessionError> {
        self.send_command().map_err(SessionError::Link)?;
        self.clock.sleep_us(1000);
        self.poll().map_err(SessionError::Link)
    }
}

/// Names of the joints in `mask` (bit per joint), comma-separated.
pub fn joint_list(mask: u16) -> String {
    (0..NJ)
        .filter(|j| mask & (1 << j) != 0)
        .map(|j| JOINT_NAMES[j])
        .collect::<Vec<_>>()
        .join(", ")
}

/// The Solo-12 backend.
pub struct SoloBackend<T: Transport = RawSocket, C: Clock = MonotonicClock> {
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

impl<T: Transport, C: Clock> Drop for SoloBackend<T, C> {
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
        let socket =
            RawSocket::open(iface).map_err(|e: LinkOpenError| BackendError::new(e.to_string()))?;
        Ok(SoloBackend::with_transport(
            model,
            socket,
            MonotonicClock::new(),
            options,
        ))
    }
}

impl SoloBackend<Lockstep, Lockstep> {
    /// A backend talking in-process to `board` on a virtual clock; the
    /// returned [`Lockstep`] handle advances time and reaches the board.
    pub fn in_process(
        model: &RobotModel,
        board: FakeBoard,
        options: SoloOptions,
    ) -> (Self, Lockstep) {
        let link = Lockstep::new(board);
        (
            SoloBackend::with_transport(model, link.clone(), link.clone(), options),
            link,
        )
    }
}

impl<T: Transport, C: Clock> SoloBackend<T, C> {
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
            session: Session::new(transport, clock, session_id),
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
        }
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

    /// Handshake with the board (Init until Ack) and check every driver answered.
    pub fn start_session(&mut self) -> Result<(), SessionError> {
        let answered = self.session.init(self.options.init_timeout_ms)?;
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
    /// ready. Blocking.
    pub fn enable_motors(&mut self) -> Result<(), SessionError> {
        let zero = JointCommand::zero(self.current_limit);
        self.conv
            .encode_command(&zero, self.mode, &mut self.session.command);
        let start = self.session.clock.now_us();
        loop {
            self.session.setup_tick()?;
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
            } else if self.session.silence_us(start) > self.options.ready_timeout_ms as u64 * 1000 {
                return Err(SessionError::LinkLost);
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
        let s = *self.session.latest().ok_or(SessionError::LinkLost)?;
        if self.session.silence_us(start) > self.options.link_timeout_ms as u64 * 1000 {
            return Err(SessionError::LinkLost);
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

    /// Switch index compensation on and read joint angles through the
    /// offsets, or refuse when the robot is not calibrated.
    fn apply_calibration(&mut self) -> Result<(), SessionError> {
        if !self.options.require_calibration && self.options.offsets.is_none() {
            return Ok(());
        }
        let s = *self.session.latest().ok_or(SessionError::LinkLost)?;
        let unseen = self.motor_mask(&s, |d, slot| !d.has(STATUS_INDEX_SEEN[slot]));
        if unseen != 0 {
            return Err(SessionError::NotCalibrated(format!(
                "the drivers have not seen the index of {}: run `mpscript calibrate --iface NAME` first",
                joint_list(unseen)
            )));
        }
        let Some(offsets) = self.options.offsets else {
            return Err(SessionError::NotCalibrated(
                "no offsets file: measure one with `mpscript calibrate --iface NAME --measure` with the robot in its mechanical zero pose".into(),
            ));
        };
        self.mode |= MODE_INDEX_COMPENSATION[0] | MODE_INDEX_COMPENSATION[1];
        self.conv.offset = offsets.q_at_index;
        let zero = JointCommand::zero(self.current_limit);
        self.conv
            .encode_command(&zero, self.mode, &mut self.session.command);
        // The compensated positions show from the next exchange on.
        for _ in 0..3 {
            self.session.setup_tick()?;
        }
        Ok(())
    }

    /// Read the latest packet into `self.state`, latching faults.
    ///
    /// # Real-time
    fn update(&mut self) {
        // After arming, packets may have queued while the engine started.
        let max = if self.first_read { 4096 } else { 64 };
        self.first_read = false;
        let fresh = self.session.poll_up_to(max).unwrap_or(0);
        self.state.link = self.session.stats();
        if fresh == 0 {
            if self.armed && self.fault.is_none() {
                let silence = self.session.silence_us(self.armed_at_us);
                if silence > self.options.link_timeout_ms as u64 * 1000 {
                    self.fault = Some(Fault::LinkLost {
                        ms: (silence / 1000) as u32,
                    });
                }
            }
            return;
        }
        let s = *self.session.latest().expect("fresh packet");
        let r = self.conv.decode_sensor(&s);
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
                // The board timed out (> 20 ms without a command) and went limp.
                let gap = self.session.last_gap_ticks().max(20);
                self.fault = Some(Fault::LinkLost { ms: gap });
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

impl<T: Transport, C: Clock> Backend for SoloBackend<T, C> {
    fn name(&self) -> &'static str {
        "solo"
    }

    fn connect(&mut self, period: f64) -> Result<(), BackendError> {
        if !(period > 0.0 && period <= 0.01) {
            return Err(SessionError::Period { period }.into());
        }
        self.start_session()?;
        Ok(())
    }

    fn arm(&mut self) -> Result<(), BackendError> {
        if !self.connected {
            self.start_session()?;
        }
        self.fault = None;
        self.enable_motors()?;
        self.apply_calibration()?;
        let s = *self.session.latest().ok_or(SessionError::LinkLost)?;
        let r = self.conv.decode_sensor(&s);
        self.state.q = r.q;
        self.state.v = r.v;
        self.state.current = r.current;
        for j in 0..NJ {
            let q = self.state.q[j];
            if q < self.joint_min[j] || q > self.joint_max[j] {
                return Err(SessionError::OutsideLimits {
                    joint: JOINT_NAMES[j],
                    value: q,
                    min: self.joint_min[j],
                    max: self.joint_max[j],
                }
                .into());
            }
        }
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
        if self.keepalive_running {
            // Take over from the hold thread (a store and a load: no lock).
            if let Some(k) = &self.keepalive {
                k.stop.store(true, Ordering::Release);
                let next = k.next_index.load(Ordering::Acquire) as u16;
                self.session.set_next_index(next);
            }
            self.keepalive_running = false;
        }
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

    fn safe(&mut self) {
        let c = self.safe_cmd;
        let _ = self.write(&c);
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
        for _ in 0..3 {
            let _ = self.session.setup_tick();
        }
        self.armed = false;
        // The board times out without commands: arming again starts a new session.
        self.connected = false;
    }
}
