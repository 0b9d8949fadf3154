//! A fake ODRI master board, faithful to the protocol page: the board's
//! state machine, six µDrivers with their PD+ law, and the motors behind
//! them. Tests run it in-process ([`Lockstep`], [`lockstep`]); `mpscript
//! fake-board --iface NAME` runs it on a raw socket ([`run`]).
//!
//! State machine, one tick per ms ([`FakeBoard::tick`]):
//!
//! 1. [`BoardState::Waiting`]: sends nothing; a valid Init → autodetect
//!    (Inits repeated during autodetect, or for the session being acked,
//!    are ignored; from any other state a valid Init restarts).
//! 2. [`BoardState::Autodetect`] (≈ 50 ms): probes the drivers, sends sensor
//!    packets with the *old* session id.
//! 3. [`BoardState::SendingAck`]: the 5-byte ack every ms; the first Command
//!    of the session → active; 1000 ms without one → error.
//! 4. [`BoardState::Active`]: applies the latest Command (one-deep mailbox),
//!    sends one Sensor packet per tick; > 20 ms without a Command → error.
//! 5. [`BoardState::Error`]: drivers get enable-system only (limp, no
//!    damping); sensor packets continue with the old session; only a new
//!    Init recovers.
//!
//! The drivers: motors enable on the mode word and become ready after an
//! alignment time ([`BoardConfig::alignment_ms`]); an index pulse once per
//! motor turn sets "index seen" and flips "index toggle"; with index-offset
//! compensation the position reads 0 at the first index; the PD+ law
//! `I = kp·(pos_ref − pos) + kd·(vel_ref − vel) + I_ff`, clamped at ±sat when
//! sat ≠ 0, runs [`Plant::steps_per_tick`] times per ms (10 kHz for the
//! built-in plant); gains are read unsigned; errors latch; the SPI timeout of
//! the mode word trips error 2.
//!
//! Faults ([`FakeBoard::faults`]): a fraction of frames dropped in each
//! direction (seeded xorshift), a stall (the link dead both ways for N ms),
//! one driver's SPI corrupted for N ticks (status 0xF, zeroed block), and an
//! old-firmware 3-byte ack.
//!
//! The motors are a [`Plant`]: the built-in [`JointModel`] (a rotor-plus-link
//! inertia and viscous friction per joint), or — behind the same trait — a
//! simulator's joints for hardware-in-the-loop rehearsals.

use crate::mapping::{Wiring, RAD_S_PER_KRPM};
use crate::protocol::*;
use crate::transport::{LinkError, Timebase, Transport};
use engine::robot::{Joints, RobotModel, NJ};
use std::sync::atomic::{AtomicBool, Ordering};

pub mod lockstep;
pub use lockstep::Lockstep;

/// The motors behind the drivers, in joint space (robot joint order).
pub trait Plant: Send {
    /// Joint positions (rad) and velocities (rad/s) now.
    fn state(&self) -> (Joints, Joints);

    /// How many steps per 1 ms board tick the plant takes; the drivers' law is
    /// evaluated before each step and its currents held during it.
    fn steps_per_tick(&self) -> u32 {
        10
    }

    /// Advance by `dt` seconds under joint currents `current` (A, joint sign
    /// convention: joint torque = kt · gear · current).
    fn step(&mut self, current: &Joints, dt: f64);
}

/// The built-in plant: each joint an independent inertia with viscous
/// friction, driven by `kt · gear · current`. Semi-implicit Euler.
#[derive(Clone, Copy, Debug)]
pub struct JointModel {
    /// rad
    pub q: Joints,
    /// rad/s
    pub v: Joints,
    /// Joint-side inertia: reflected rotor plus link (kg·m²), typically 0.005.
    pub inertia: f64,
    /// Viscous friction at the joint (N·m·s/rad), typically 0.01.
    pub damping: f64,
    /// Joint torque per ampere (N·m/A).
    pub torque_per_amp: f64,
}

impl JointModel {
    /// Joints at rest at `q0`, figures of a Solo-12 joint.
    pub fn new(model: &RobotModel, q0: Joints) -> JointModel {
        JointModel {
            q: q0,
            v: [0.0; NJ],
            inertia: 0.005,
            damping: 0.01,
            torque_per_amp: model.actuator.torque_per_amp(),
        }
    }
}

impl Plant for JointModel {
    fn state(&self) -> (Joints, Joints) {
        (self.q, self.v)
    }

    fn step(&mut self, current: &Joints, dt: f64) {
        for j in 0..NJ {
            let tau = self.torque_per_amp * current[j] - self.damping * self.v[j];
            self.v[j] += tau / self.inertia * dt;
            self.q[j] += self.v[j] * dt;
        }
    }
}

/// A tiny seeded xorshift64* generator for fault injection.
#[derive(Clone, Copy, Debug)]
pub struct XorShift(u64);

impl XorShift {
    pub fn new(seed: u64) -> XorShift {
        XorShift(seed.max(1))
    }

    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The board's state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoardState {
    Waiting,
    /// Probing the drivers, `ms` left.
    Autodetect {
        ms: u32,
    },
    /// Sending acks, `ms` since the ack began.
    SendingAck {
        ms: u32,
    },
    Active,
    Error,
}

/// Figures of a fake board.
#[derive(Clone, Copy, Debug)]
pub struct BoardConfig {
    pub wiring: Wiring,
    /// Gear ratio (joint ↔ motor).
    pub gear: f64,
    /// The board's own MAC.
    pub mac: [u8; 6],
    /// The protocol version the board speaks.
    pub version: u16,
    /// Autodetect duration (ms), ≈ 50.
    pub autodetect_ms: u32,
    /// Rotor alignment after a motor's first enable (ms), ≈ 1000.
    pub alignment_ms: u32,
    /// Bit i set: driver i is connected.
    pub drivers_present: u8,
    /// Error after this long without a Command while active (ms): 20.
    pub command_timeout_ms: u32,
    /// Error after this long without a Command while acking (ms): 1000.
    pub ack_timeout_ms: u32,
    /// Motor angle of each motor's index pulse within a turn (turns, 0..1),
    /// motor order.
    pub index_phase: [f64; N_MOTORS],
    /// The drivers have already seen every index (they keep it while powered).
    pub indexes_known: bool,
    /// Seed of the fault-injection RNG.
    pub seed: u64,
}

impl BoardConfig {
    /// A Solo-12 board with figures from the robot description.
    pub fn solo12(model: &RobotModel) -> BoardConfig {
        let mut index_phase = [0.0; N_MOTORS];
        for (m, p) in index_phase.iter_mut().enumerate() {
            // Spread the index pulses over the turn, as assembly does.
            *p = ((m as f64) * 0.379 + 0.137).fract();
        }
        BoardConfig {
            wiring: Wiring::solo12(),
            gear: model.actuator.gear,
            mac: [0x02, 0xb0, 0xa2, 0xd0, 0x00, 0x01],
            version: PROTOCOL_VERSION,
            autodetect_ms: 50,
            alignment_ms: 1000,
            drivers_present: 0x3f,
            command_timeout_ms: COMMAND_TIMEOUT_MS,
            ack_timeout_ms: ACK_TIMEOUT_MS,
            index_phase,
            indexes_known: false,
            seed: 0x5eed,
        }
    }
}

/// Injected faults, set by tests and `mpscript fake-board` options.
#[derive(Clone, Copy, Debug, Default)]
pub struct Faults {
    /// Fraction (0..1) of frames dropped, each direction independently.
    pub drop_fraction: f64,
    /// The link is dead both ways for this many more ticks.
    pub stall_ms: u32,
    /// `(driver, ticks)`: that driver's SPI exchange fails for `ticks` more ticks.
    pub spi_fault: Option<(usize, u32)>,
    /// Answer Init with protocol 3's 3-byte ack.
    pub old_firmware: bool,
}

/// Counters of the board, for tests and the `fake-board` display.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BoardStats {
    /// Valid commands received.
    pub commands: u64,
    /// Commands dropped by the one-deep mailbox (two in one tick).
    pub overwritten: u64,
    /// Ticks in which no command arrived while active (the previous one re-applied).
    pub late: u64,
    /// Frames ignored (unknown length, wrong session, bad frame).
    pub ignored: u64,
    /// Frames dropped by fault injection, both directions.
    pub dropped: u64,
    /// Sensor packets sent.
    pub sensors: u64,
    /// Times the board went to error.
    pub errors: u64,
    /// Ticks in which at least one motor was enabled.
    pub enabled_ticks: u64,
    /// Ticks [`run`] ran late, at once, to make good a late wake-up.
    pub caught_up: u64,
    /// Ticks [`run`] could not make good: a wake-up later than
    /// [`MAX_CATCH_UP_TICKS`] (a stopped process, a starved host).
    pub lost_ticks: u64,
}

#[derive(Clone, Copy, Debug, Default)]
struct Motor {
    enabled: bool,
    /// Tick of the first enable (alignment start).
    first_enable: Option<u64>,
    ready: bool,
    index_seen: bool,
    index_toggle: bool,
    /// Encoder reading (turns since power-on) at the first index.
    index_reading: f64,
    /// Absolute motor angle of that index (turns).
    index_angle: f64,
    compensate: bool,
    current: f64,
}

#[derive(Clone, Copy, Debug, Default)]
struct Driver {
    present: bool,
    system_enabled: bool,
    motors: [Motor; 2],
    error: u8,
    timestamp: u16,
    /// ms since the last good SPI exchange.
    spi_silence_ms: u32,
    cmd: DriverCommand,
}

/// The fake master board.
pub struct FakeBoard {
    config: BoardConfig,
    plant: Box<dyn Plant>,
    state: BoardState,
    session: u16,
    old_session: u16,
    spi_connected: u8,
    drivers: [Driver; N_DRIVERS],
    mailbox: Option<CommandPacket>,
    ms_without_command: u32,
    last_cmd_index: Option<u16>,
    packet_loss: u16,
    sensor_index: u16,
    /// Version of an Init that did not match, to answer once.
    mismatch_ack: Option<InitPacket>,
    tick_count: u64,
    /// Absolute motor angles (turns) at power-on, motor order.
    power_on_angle: [f64; N_MOTORS],
    /// Motor angles at the end of the last step (turns).
    angle: [f64; N_MOTORS],
    faults: Faults,
    rng: XorShift,
    stats: BoardStats,
    /// The driver whose SPI exchange failed this tick.
    spi_failed: Option<usize>,
    frame: [u8; MAX_FRAME],
}

impl FakeBoard {
    /// A powered-up board with its drivers, motors in `plant`.
    pub fn new(config: BoardConfig, plant: Box<dyn Plant>) -> FakeBoard {
        let mut b = FakeBoard {
            config,
            plant,
            state: BoardState::Waiting,
            session: 0,
            old_session: 0,
            spi_connected: 0,
            drivers: [Driver::default(); N_DRIVERS],
            mailbox: None,
            ms_without_command: 0,
            last_cmd_index: None,
            packet_loss: 0,
            sensor_index: 0,
            mismatch_ack: None,
            tick_count: 0,
            power_on_angle: [0.0; N_MOTORS],
            angle: [0.0; N_MOTORS],
            faults: Faults::default(),
            rng: XorShift::new(config.seed),
            stats: BoardStats::default(),
            spi_failed: None,
            frame: [0; MAX_FRAME],
        };
        for (i, d) in b.drivers.iter_mut().enumerate() {
            d.present = config.drivers_present & (1 << i) != 0;
        }
        b.angle = b.motor_angles();
        b.power_on_angle = b.angle;
        if config.indexes_known {
            for m in 0..N_MOTORS {
                let phase = config.index_phase[m];
                let idx = (b.angle[m] - phase).floor() + phase;
                let mo = &mut b.drivers[m / 2].motors[m % 2];
                mo.index_seen = true;
                mo.index_angle = idx;
                mo.index_reading = idx - b.power_on_angle[m];
            }
        }
        b
    }

    /// The board's state.
    pub fn state(&self) -> BoardState {
        self.state
    }

    /// The current session id.
    pub fn session(&self) -> u16 {
        self.session
    }

    /// Counters.
    pub fn stats(&self) -> BoardStats {
        self.stats
    }

    /// Cumulative commands lost, as the sensor packet reports it.
    pub fn packet_loss(&self) -> u16 {
        self.packet_loss
    }

    /// The injected faults, to change.
    pub fn faults(&mut self) -> &mut Faults {
        &mut self.faults
    }

    /// The plant's true joint state.
    pub fn joints(&self) -> (Joints, Joints) {
        self.plant.state()
    }

    /// Motors enabled now (bit per motor).
    pub fn motors_enabled(&self) -> u16 {
        let mut mask = 0;
        for (i, d) in self.drivers.iter().enumerate() {
            for s in 0..2 {
                if d.motors[s].enabled {
                    mask |= 1 << (2 * i + s);
                }
            }
        }
        mask
    }

    /// Latched error code of driver `d`.
    pub fn driver_error(&self, d: usize) -> u8 {
        self.drivers[d].error
    }

    /// Latch error `code` on driver `d` (as a fault in the driver would).
    pub fn inject_driver_error(&mut self, d: usize, code: u8) {
        self.drivers[d].error = code & 0x7;
    }

    /// Power-cycle the drivers: clears latched errors, alignment and indexes.
    pub fn power_cycle_drivers(&mut self) {
        for d in self.drivers.iter_mut() {
            let present = d.present;
            *d = Driver {
                present,
                ..Driver::default()
            };
        }
        self.angle = self.motor_angles();
        self.power_on_angle = self.angle;
    }

    /// Joint angle (rad) at each joint's index once seen — the offsets a
    /// correct calibration finds (ground truth for tests).
    pub fn true_index_offsets(&self) -> Option<Joints> {
        let w = &self.config.wiring;
        let mut q = [0.0; NJ];
        for j in 0..NJ {
            let m = w.motor[j];
            let mo = &self.drivers[m / 2].motors[m % 2];
            if !mo.index_seen {
                return None;
            }
            q[j] = w.polarity[j] * mo.index_angle * 2.0 * std::f64::consts::PI / self.config.gear;
        }
        Some(q)
    }

    /// Absolute motor angles (turns) from the plant's joints.
    fn motor_angles(&self) -> [f64; N_MOTORS] {
        let (q, _) = self.plant.state();
        let w = &self.config.wiring;
        let mut a = [0.0; N_MOTORS];
        for j in 0..NJ {
            a[w.motor[j]] = w.polarity[j] * q[j] * self.config.gear / (2.0 * std::f64::consts::PI);
        }
        a
    }

    fn drop_now(&mut self) -> bool {
        self.faults.drop_fraction > 0.0 && self.rng.next_f64() < self.faults.drop_fraction
    }

    /// A frame arrives from the PC. The board tells packets apart by payload
    /// length only: 4 = Init, 172 = Command; anything else is ignored.
    ///
    /// # Real-time
    pub fn receive(&mut self, frame: &[u8]) {
        if self.faults.stall_ms > 0 || self.drop_now() {
            self.stats.dropped += 1;
            return;
        }
        let payload = match parse_frame(frame) {
            Ok(p) => p,
            Err(_) => {
                self.stats.ignored += 1;
                return;
            }
        };
        match payload.len() {
            INIT_LEN => {
                let init = InitPacket::decode(payload).expect("length checked");
                if init.session_id == 0 {
                    self.stats.ignored += 1;
                } else if init.version != self.config.version {
                    self.mismatch_ack = Some(init);
                } else if matches!(self.state, BoardState::Autodetect { .. })
                    || (matches!(self.state, BoardState::SendingAck { .. })
                        && init.session_id == self.session)
                {
                    // The PC repeats its Init every ms until the ack: busy
                    // autodetecting, or already acking that session.
                } else {
                    self.old_session = self.session;
                    self.session = init.session_id;
                    self.state = BoardState::Autodetect {
                        ms: self.config.autodetect_ms,
                    };
                    self.mailbox = None;
                    self.last_cmd_index = None;
                    self.packet_loss = 0;
                }
            }
            COMMAND_LEN => {
                let cmd = CommandPacket::decode(payload).expect("length checked");
                let accepting = matches!(
                    self.state,
                    BoardState::SendingAck { .. } | BoardState::Active
                );
                if !accepting || cmd.session_id != self.session {
                    self.stats.ignored += 1;
                    return;
                }
                if let Some(last) = self.last_cmd_index {
                    let gap = cmd.command_index.wrapping_sub(last).wrapping_sub(1);
                    if gap < 0x8000 {
                        self.packet_loss = self.packet_loss.wrapping_add(gap);
                    }
                }
                self.last_cmd_index = Some(cmd.command_index);
                self.stats.commands += 1;
                if self.mailbox.replace(cmd).is_some() {
                    self.stats.overwritten += 1;
                }
            }
            _ => self.stats.ignored += 1,
        }
    }

    /// One 1 ms board tick; frames for the PC go to `send`. In named steps:
    /// the answer to a mismatched Init, the state machine (and the command
    /// the drivers get), the SPI exchange and the drivers, what the board
    /// sends.
    ///
    /// # Real-time
    pub fn tick(&mut self, send: &mut dyn FnMut(&[u8])) {
        self.tick_count += 1;
        let stalled = self.faults.stall_ms > 0;
        if stalled {
            self.faults.stall_ms -= 1;
        }
        self.answer_mismatch(stalled, send);
        let command = self.step_state();
        self.spi_exchange(command.as_ref());
        self.run_drivers();
        self.send_for_state(stalled, send);
    }

    /// An Init of another version is answered once with the board's own.
    ///
    /// # Real-time
    fn answer_mismatch(&mut self, stalled: bool, send: &mut dyn FnMut(&[u8])) {
        if let Some(init) = self.mismatch_ack.take() {
            let ack = AckPacket {
                version: self.config.version,
                session_id: init.session_id,
                spi_connected: 0,
            };
            let mut p = [0u8; ACK_LEN];
            ack.encode(&mut p);
            self.send_payload(&p, stalled, send);
        }
    }

    /// The state machine's step: the command the drivers get this tick.
    ///
    /// # Real-time
    fn step_state(&mut self) -> Option<CommandPacket> {
        let mut command: Option<CommandPacket> = None;
        match self.state {
            BoardState::Waiting => {}
            BoardState::Autodetect { ms } => {
                if ms <= 1 {
                    self.spi_connected = self.config.drivers_present;
                    self.state = BoardState::SendingAck { ms: 0 };
                } else {
                    self.state = BoardState::Autodetect { ms: ms - 1 };
                }
            }
            BoardState::SendingAck { ms } => {
                if let Some(c) = self.mailbox.take() {
                    self.state = BoardState::Active;
                    self.sensor_index = 0;
                    self.ms_without_command = 0;
                    command = Some(c);
                } else if ms + 1 >= self.config.ack_timeout_ms {
                    self.enter_error();
                } else {
                    self.state = BoardState::SendingAck { ms: ms + 1 };
                }
            }
            BoardState::Active => match self.mailbox.take() {
                Some(c) => {
                    self.ms_without_command = 0;
                    command = Some(c);
                }
                None => {
                    self.stats.late += 1;
                    self.ms_without_command += 1;
                    if self.ms_without_command > self.config.command_timeout_ms {
                        self.enter_error();
                    }
                }
            },
            BoardState::Error => {}
        }
        command
    }

    /// What the board sends this tick, by its state.
    ///
    /// # Real-time
    fn send_for_state(&mut self, stalled: bool, send: &mut dyn FnMut(&[u8])) {
        match self.state {
            BoardState::Waiting => {}
            BoardState::Autodetect { .. } | BoardState::Error => {
                let s = self.old_session_for_sensor();
                self.send_sensor(s, stalled, send);
            }
            BoardState::SendingAck { .. } => {
                if self.faults.old_firmware {
                    let mut p = [0u8; OLD_ACK_LEN];
                    OldAckPacket {
                        session_id: self.session,
                        spi_connected: self.spi_connected,
                    }
                    .encode(&mut p);
                    self.send_payload(&p, stalled, send);
                } else {
                    let mut p = [0u8; ACK_LEN];
                    AckPacket {
                        version: self.config.version,
                        session_id: self.session,
                        spi_connected: self.spi_connected,
                    }
                    .encode(&mut p);
                    self.send_payload(&p, stalled, send);
                }
            }
            BoardState::Active => {
                let s = self.session;
                self.send_sensor(s, stalled, send);
            }
        }
    }

    /// The board's process wakes with `due` ticks to run (1 when on time):
    /// how many it runs now, at once — at most [`MAX_CATCH_UP_TICKS`], the
    /// rest counted lost ([`BoardStats::lost_ticks`]), the late ones made
    /// good counted in [`BoardStats::caught_up`]. [`run`] and the paused
    /// board of [`Lockstep`] both wake through it.
    pub fn wake_up_late(&mut self, due: u64) -> u64 {
        let owed = due.clamp(1, MAX_CATCH_UP_TICKS);
        self.stats.lost_ticks += due.saturating_sub(MAX_CATCH_UP_TICKS);
        self.stats.caught_up += owed - 1;
        owed
    }

    fn old_session_for_sensor(&self) -> u16 {
        match self.state {
            BoardState::Autodetect { .. } => self.old_session,
            _ => self.session,
        }
    }

    fn enter_error(&mut self) {
        self.state = BoardState::Error;
        self.stats.errors += 1;
    }

    /// The SPI exchange: the board gives each driver this tick's command (or
    /// the limp one in error, or re-applies the last while active).
    fn spi_exchange(&mut self, command: Option<&CommandPacket>) {
        let spi_fault = self.faults.spi_fault;
        if let Some((d, n)) = spi_fault {
            self.faults.spi_fault = if n > 1 { Some((d, n - 1)) } else { None };
        }
        self.spi_failed = spi_fault.map(|(d, _)| d);
        for (i, d) in self.drivers.iter_mut().enumerate() {
            if !d.present || matches!(spi_fault, Some((f, _)) if f == i) {
                d.spi_silence_ms += 1;
                continue;
            }
            d.spi_silence_ms = 0;
            match self.state {
                BoardState::Error => {
                    d.cmd = DriverCommand {
                        mode: MODE_ENABLE_SYSTEM,
                        ..DriverCommand::default()
                    }
                }
                BoardState::Active => {
                    if let Some(c) = command {
                        d.cmd = c.drivers[i];
                    }
                }
                // Before a session's first command, the drivers idle.
                _ => d.cmd = DriverCommand::default(),
            }
        }
    }

    /// The drivers' logic for one ms and the PD+ law at the plant's rate.
    fn run_drivers(&mut self) {
        let tick = self.tick_count;
        for d in self.drivers.iter_mut() {
            if !d.present {
                continue;
            }
            d.timestamp = d.timestamp.wrapping_add(1);
            let timeout = (d.cmd.mode & MODE_TIMEOUT_MASK) as u32;
            if timeout > 0 && d.spi_silence_ms > timeout && d.error == ERROR_NONE {
                d.error = ERROR_SPI_TIMEOUT;
            }
            d.system_enabled = d.cmd.mode & MODE_ENABLE_SYSTEM != 0;
            for s in 0..2 {
                let m = &mut d.motors[s];
                m.enabled = d.system_enabled
                    && d.error == ERROR_NONE
                    && d.cmd.mode & MODE_ENABLE_MOTOR[s] != 0;
                m.compensate = d.cmd.mode & MODE_INDEX_COMPENSATION[s] != 0;
                if m.enabled && m.first_enable.is_none() {
                    m.first_enable = Some(tick);
                }
                if let Some(t0) = m.first_enable {
                    if tick - t0 >= self.config.alignment_ms as u64 {
                        m.ready = true;
                    }
                }
            }
        }

        if self
            .drivers
            .iter()
            .any(|d| d.motors.iter().any(|m| m.enabled))
        {
            self.stats.enabled_ticks += 1;
        }

        let steps = self.plant.steps_per_tick().max(1);
        let dt = 1e-3 / steps as f64;
        let w = self.config.wiring;
        let mut current = [0.0; NJ];
        for _ in 0..steps {
            let (_, v) = self.plant.state();
            for j in 0..NJ {
                let motor = w.motor[j];
                let (di, s) = (motor / 2, motor % 2);
                let reading = self.reading(motor);
                let d = &mut self.drivers[di];
                let m = &mut d.motors[s];
                let i = if m.enabled && m.ready {
                    let c = d.cmd.motor(s);
                    let vel = w.polarity[j] * v[j] * self.config.gear / RAD_S_PER_KRPM;
                    let mut i =
                        c.kp * (c.position - reading) + c.kd * (c.velocity - vel) + c.current;
                    if c.saturation > 0.0 {
                        i = i.clamp(-c.saturation, c.saturation);
                    }
                    i
                } else {
                    0.0
                };
                m.current = i;
                current[j] = w.polarity[j] * i;
            }
            self.plant.step(&current, dt);
            let now = self.motor_angles();
            for (motor, &a) in now.iter().enumerate() {
                self.index_check(motor, self.angle[motor], a);
            }
            self.angle = now;
        }
        // Rollover: the Q24 position only holds ±128 turns.
        for motor in 0..N_MOTORS {
            let r = self.reading(motor);
            let d = &mut self.drivers[motor / 2];
            if r.abs() >= 128.0 && d.cmd.mode & MODE_ROLLOVER_ERROR != 0 && d.error == ERROR_NONE {
                d.error = ERROR_POSITION_ROLLOVER;
            }
        }
    }

    /// An index pulse between motor angles `a0` and `a1` (turns)?
    fn index_check(&mut self, motor: usize, a0: f64, a1: f64) {
        let phase = self.config.index_phase[motor];
        let (k0, k1) = ((a0 - phase).floor(), (a1 - phase).floor());
        if k0 == k1 {
            return;
        }
        let idx = k0.max(k1) + phase;
        let power_on = self.power_on_angle[motor];
        let m = &mut self.drivers[motor / 2].motors[motor % 2];
        m.index_toggle = !m.index_toggle;
        if !m.index_seen {
            m.index_seen = true;
            m.index_angle = idx;
            m.index_reading = idx - power_on;
        }
    }

    /// The driver's position reading of `motor` (turns).
    fn reading(&self, motor: usize) -> f64 {
        let m = &self.drivers[motor / 2].motors[motor % 2];
        let raw = self.angle[motor] - self.power_on_angle[motor];
        if m.compensate && m.index_seen {
            raw - m.index_reading
        } else {
            raw
        }
    }

    fn send_sensor(&mut self, session: u16, stalled: bool, send: &mut dyn FnMut(&[u8])) {
        self.sensor_index = self.sensor_index.wrapping_add(1);
        let mut p = SensorPacket {
            session_id: session,
            sensor_index: self.sensor_index,
            packet_loss: self.packet_loss,
            last_cmd_index: self.last_cmd_index.unwrap_or(0),
            ..SensorPacket::default()
        };
        let (_, v) = self.plant.state();
        let w = self.config.wiring;
        let spi_fault = self.spi_failed;
        for (i, d) in self.drivers.iter().enumerate() {
            if !d.present {
                continue;
            }
            if spi_fault == Some(i) {
                p.drivers[i] = DriverSensor {
                    status: ERROR_SPI_FAILED as u16,
                    ..DriverSensor::default()
                };
                continue;
            }
            let mut status = d.error as u16;
            if d.system_enabled {
                status |= STATUS_SYSTEM_ENABLED;
            }
            let b = &mut p.drivers[i];
            for s in 0..2 {
                let m = &d.motors[s];
                let motor = 2 * i + s;
                let j = w.joint_of_motor[motor];
                for (on, bit) in [
                    (m.enabled, STATUS_MOTOR_ENABLED[s]),
                    (m.ready, STATUS_MOTOR_READY[s]),
                    (m.index_seen, STATUS_INDEX_SEEN[s]),
                    (m.index_toggle, STATUS_INDEX_TOGGLE[s]),
                ] {
                    if on {
                        status |= bit;
                    }
                }
                b.position[s] = to_q_i32(self.reading(motor), q::POSITION);
                b.velocity[s] = to_q_i16(
                    w.polarity[j] * v[j] * self.config.gear / RAD_S_PER_KRPM,
                    q::VELOCITY,
                );
                b.current[s] = to_q_i16(m.current, q::CURRENT);
            }
            b.status = status;
            b.timestamp = d.timestamp;
        }
        let mut payload = [0u8; SENSOR_LEN];
        p.encode(&mut payload);
        self.stats.sensors += 1;
        self.send_payload(&payload, stalled, send);
    }

    fn send_payload(&mut self, payload: &[u8], stalled: bool, send: &mut dyn FnMut(&[u8])) {
        if stalled || self.drop_now() {
            self.stats.dropped += 1;
            return;
        }
        let mac = self.config.mac;
        let n = write_frame(&mac, payload, &mut self.frame);
        send(&self.frame[..n]);
    }
}

/// The most ticks a late wake-up of [`run`] makes good at once (ms); the
/// rest are lost ([`BoardStats::lost_ticks`]) and the timer restarts.
pub const MAX_CATCH_UP_TICKS: u64 = 50;

/// Run `board` on a real link until `stop` is set: every ms, hand it the
/// frames that arrived and send what it answers.
pub fn run<T: Transport, C: Timebase>(
    board: &mut FakeBoard,
    transport: &mut T,
    clock: &mut C,
    stop: &AtomicBool,
) -> Result<(), LinkError> {
    run_with(board, transport, clock, stop, &mut |_| {})
}

/// [`run`], calling `every_second` with the board once per second (for a
/// status display).
pub fn run_with<T: Transport, C: Timebase>(
    board: &mut FakeBoard,
    transport: &mut T,
    clock: &mut C,
    stop: &AtomicBool,
    every_second: &mut dyn FnMut(&FakeBoard),
) -> Result<(), LinkError> {
    let mut buf = [0u8; MAX_FRAME];
    let mut ticks = 0u64;
    let mut next = clock.now_us() + 1000;
    let mut err: Option<LinkError> = None;
    while !stop.load(Ordering::Relaxed) {
        read_arrived(board, transport, &mut buf)?;
        let now = clock.now_us();
        if now < next {
            clock.sleep_us((next - now).min(200));
            continue;
        }
        // The real board's timer is hardware: it never loses a tick, so its
        // plant's time is the wall clock's. A late wake-up (this process
        // descheduled) runs the ticks it owes at once, each after reading
        // every frame that has arrived: each answers the latest command, so
        // no command is reported older than it is, however long the burst.
        let due = (now - next) / 1000 + 1;
        let owed = board.wake_up_late(due);
        next += (due - owed) * 1000;
        for k in 0..owed {
            next += 1000;
            if k > 0 {
                read_arrived(board, transport, &mut buf)?;
            }
            board.tick(&mut |f: &[u8]| {
                if let Err(e) = transport.send(f) {
                    err = Some(e);
                }
            });
            if let Some(e) = err.take() {
                if e == LinkError::Closed {
                    return Err(e);
                }
            }
            ticks += 1;
            if ticks % 1000 == 0 {
                every_second(board);
            }
        }
    }
    Ok(())
}

/// Hand `board` every frame that has arrived on `transport`.
fn read_arrived<T: Transport>(
    board: &mut FakeBoard,
    transport: &mut T,
    buf: &mut [u8; MAX_FRAME],
) -> Result<(), LinkError> {
    while let Some(n) = transport.recv(buf)? {
        board.receive(&buf[..n]);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A link that counts what the board sends and delivers one command
    /// (session 5, index rising) whenever asked.
    struct Counting {
        sent: u64,
    }

    impl Transport for Counting {
        fn send(&mut self, _frame: &[u8]) -> Result<(), LinkError> {
            self.sent += 1;
            Ok(())
        }
        fn recv(&mut self, _buf: &mut [u8; MAX_FRAME]) -> Result<Option<usize>, LinkError> {
            Ok(None)
        }
        fn mac(&self) -> [u8; 6] {
            [0x02, 0, 0, 0, 0, 0x02]
        }
    }

    /// Virtual time in which sleeping advances the clock, with the process
    /// "suspended" (time jumping) at given moments; it stops the run at `end`.
    struct Jumpy {
        now: u64,
        jumps: Vec<(u64, u64)>,
        end: u64,
        stop: &'static AtomicBool,
    }

    impl Timebase for Jumpy {
        fn now_us(&self) -> u64 {
            self.now
        }
        fn sleep_us(&mut self, us: u64) {
            let mut t = self.now + us.max(1);
            if let Some(k) = self.jumps.iter().position(|&(at, _)| t >= at) {
                t += self.jumps.remove(k).1;
            }
            self.now = t;
            if t >= self.end {
                self.stop.store(true, Ordering::Relaxed);
            }
        }
    }

    #[test]
    fn a_late_wake_up_runs_the_owed_ticks_and_a_longer_one_is_counted_lost() {
        let stop: &'static AtomicBool = Box::leak(Box::new(AtomicBool::new(false)));
        let mut clock = Jumpy {
            now: 0,
            // 30 ms late at 20 ms (made good), 400 ms suspended at 100 ms
            // (50 made good, the rest lost).
            jumps: vec![(20_000, 30_000), (100_000, 400_000)],
            end: 1_000_000,
            stop,
        };
        let mut b = board(0);
        let mut link = Counting { sent: 0 };
        run(&mut b, &mut link, &mut clock, stop).unwrap();
        let s = b.stats();
        assert!(
            s.lost_ticks.abs_diff(400 - MAX_CATCH_UP_TICKS) <= 2,
            "{s:?}"
        );
        assert!(s.caught_up.abs_diff(30 + MAX_CATCH_UP_TICKS) <= 2, "{s:?}");
        // One tick per ms of the second but for the lost stretch.
        let expect = 1000 - s.lost_ticks;
        assert!(
            b.tick_count.abs_diff(expect) <= 2,
            "{} ticks, {expect} expected",
            b.tick_count
        );
    }

    fn board(alignment_ms: u32) -> FakeBoard {
        let m = RobotModel::default_model();
        let mut c = BoardConfig::solo12(&m);
        c.alignment_ms = alignment_ms;
        FakeBoard::new(c, Box::new(JointModel::new(&m, [0.0; NJ])))
    }

    fn frame(payload: &[u8]) -> Vec<u8> {
        let mut f = [0u8; MAX_FRAME];
        let n = write_frame(&[2, 0, 0, 0, 0, 9], payload, &mut f);
        f[..n].to_vec()
    }

    fn init(session: u16) -> Vec<u8> {
        let mut p = [0u8; INIT_LEN];
        InitPacket {
            version: 4,
            session_id: session,
        }
        .encode(&mut p);
        frame(&p)
    }

    fn command(c: &CommandPacket) -> Vec<u8> {
        let mut p = [0u8; COMMAND_LEN];
        c.encode(&mut p);
        frame(&p)
    }

    fn tick(b: &mut FakeBoard) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        b.tick(&mut |f: &[u8]| out.push(parse_frame(f).unwrap().to_vec()));
        out
    }

    fn run_cmd(session: u16, index: u16) -> CommandPacket {
        let mut c = CommandPacket {
            session_id: session,
            command_index: index,
            ..CommandPacket::default()
        };
        for d in c.drivers.iter_mut() {
            d.mode = MODE_RUN;
        }
        c
    }

    #[test]
    fn state_machine_init_autodetect_ack_active_error() {
        let mut b = board(10);
        assert!(tick(&mut b).is_empty(), "waiting: sends nothing");
        b.receive(&init(7));
        let mut autodetect = 0;
        loop {
            let out = tick(&mut b);
            assert_eq!(out.len(), 1);
            if out[0].len() == ACK_LEN {
                let a = AckPacket::decode(&out[0]).unwrap();
                assert_eq!((a.version, a.session_id, a.spi_connected), (4, 7, 0x3f));
                break;
            }
            let s = SensorPacket::decode(&out[0]).unwrap();
            assert_eq!(s.session_id, 0, "autodetect sends the old session");
            autodetect += 1;
        }
        assert!(
            (45..=55).contains(&autodetect),
            "{autodetect} ms of autodetect"
        );
        // Acks every ms until the first command.
        for _ in 0..5 {
            assert_eq!(tick(&mut b)[0].len(), ACK_LEN);
        }
        // A command of another session is ignored.
        b.receive(&command(&run_cmd(8, 0)));
        assert_eq!(tick(&mut b)[0].len(), ACK_LEN);
        b.receive(&command(&run_cmd(7, 0)));
        let s = SensorPacket::decode(&tick(&mut b)[0]).unwrap();
        assert_eq!(b.state(), BoardState::Active);
        assert_eq!((s.session_id, s.sensor_index), (7, 1));
        assert!(s.drivers[0].has(STATUS_SYSTEM_ENABLED));
        // Keep commanding: motors align, then are ready.
        for i in 1..20 {
            b.receive(&command(&run_cmd(7, i)));
            tick(&mut b);
        }
        b.receive(&command(&run_cmd(7, 20)));
        let s = SensorPacket::decode(&tick(&mut b)[0]).unwrap();
        assert_eq!(s.sensor_index, 21);
        assert_eq!(s.last_cmd_index, 20);
        assert!((0..6).all(|d| s.drivers[d].motor_ready(0) && s.drivers[d].motor_ready(1)));
        // 20 ms without a command is tolerated, the 21st errors.
        for _ in 0..20 {
            tick(&mut b);
        }
        assert_eq!(b.state(), BoardState::Active);
        let s = SensorPacket::decode(&tick(&mut b)[0]).unwrap();
        assert_eq!(b.state(), BoardState::Error);
        assert!(!s.drivers[0].has(STATUS_MOTOR_ENABLED[0]), "limp");
        assert!(s.drivers[0].has(STATUS_SYSTEM_ENABLED));
        // Commands no longer help; a new Init does.
        b.receive(&command(&run_cmd(7, 21)));
        tick(&mut b);
        assert_eq!(b.state(), BoardState::Error);
        b.receive(&init(9));
        tick(&mut b);
        assert!(matches!(b.state(), BoardState::Autodetect { .. }));
        let s = SensorPacket::decode(&tick(&mut b)[0]).unwrap();
        assert_eq!(s.session_id, 7, "autodetect reports the previous session");
    }

    #[test]
    fn version_mismatch_gets_one_ack_with_the_board_version() {
        let mut b = board(10);
        let mut p = [0u8; INIT_LEN];
        InitPacket {
            version: 5,
            session_id: 3,
        }
        .encode(&mut p);
        b.receive(&frame(&p));
        let out = tick(&mut b);
        assert_eq!(out.len(), 1);
        assert_eq!(AckPacket::decode(&out[0]).unwrap().version, 4);
        assert!(tick(&mut b).is_empty());
        assert_eq!(b.state(), BoardState::Waiting);
    }

    fn activate(b: &mut FakeBoard, session: u16) -> u16 {
        b.receive(&init(session));
        while b.state() != BoardState::Active {
            if matches!(b.state(), BoardState::SendingAck { .. }) {
                b.receive(&command(&run_cmd(session, 0)));
            }
            tick(b);
        }
        0
    }

    #[test]
    fn packet_loss_counts_command_index_gaps_and_mailbox_is_one_deep() {
        let mut b = board(10);
        activate(&mut b, 5);
        b.receive(&command(&run_cmd(5, 1)));
        b.receive(&command(&run_cmd(5, 4))); // 2 and 3 lost; 1 overwritten
        let s = SensorPacket::decode(&tick(&mut b)[0]).unwrap();
        assert_eq!(s.packet_loss, 2);
        assert_eq!(s.last_cmd_index, 4);
        assert_eq!(b.stats().overwritten, 1);
        // Wrapping indices.
        b.receive(&command(&run_cmd(5, 0xffff)));
        b.receive(&command(&run_cmd(5, 1))); // 0 lost
        tick(&mut b);
        b.receive(&command(&run_cmd(5, 2)));
        let s = SensorPacket::decode(&tick(&mut b)[0]).unwrap();
        // 4 → 0xffff is a backward jump (ignored), then 0 is lost.
        assert_eq!(s.packet_loss, 3);
    }

    #[test]
    fn pd_law_drives_the_motor_to_the_reference_with_unsigned_gains() {
        let mut b = board(5);
        activate(&mut b, 5);
        let w = Wiring::solo12();
        // FR_HFE (joint 4) = motor 5: driver 2 slot 1, not reversed.
        let target_turns = 0.5;
        for i in 1..1000u16 {
            let mut c = run_cmd(5, i);
            c.drivers[2].set_motor(
                1,
                &MotorCommand {
                    position: target_turns,
                    kp: 3.0,
                    kd: 5.0,
                    saturation: 12.0,
                    ..MotorCommand::default()
                },
            );
            b.receive(&command(&c));
            tick(&mut b);
        }
        let (q, _) = b.joints();
        let expect = target_turns * 2.0 * std::f64::consts::PI / 9.0;
        assert!((q[4] - expect).abs() < 2e-3, "q {} vs {}", q[4], expect);
        assert_eq!(w.motor[4], 5);
        // Other joints have no gains: they stay put.
        assert!(q[0].abs() < 1e-9);
    }

    #[test]
    fn saturation_bounds_the_current() {
        let mut b = board(1);
        activate(&mut b, 5);
        for i in 1..5u16 {
            let mut c = run_cmd(5, i);
            c.drivers[0].set_motor(
                0,
                &MotorCommand {
                    current: 20.0,
                    saturation: 2.5,
                    ..MotorCommand::default()
                },
            );
            b.receive(&command(&c));
            let s = SensorPacket::decode(&tick(&mut b)[0]).unwrap();
            if i > 2 {
                assert_eq!(s.drivers[0].current_a(0), 2.5);
            }
        }
    }

    #[test]
    fn index_pulse_once_per_turn_and_compensation() {
        let m = RobotModel::default_model();
        let mut c = BoardConfig::solo12(&m);
        c.alignment_ms = 1;
        let mut b = FakeBoard::new(c, Box::new(JointModel::new(&m, [0.0; NJ])));
        activate(&mut b, 5);
        // Motor 0 (FL_HAA, not reversed) velocity-controlled through 2.5 turns.
        let mut toggles = 0;
        let mut last_toggle = false;
        let mut seen_at = None;
        for i in 1..3000u16 {
            let mut cmd = run_cmd(5, i);
            cmd.drivers[0].set_motor(
                0,
                &MotorCommand {
                    velocity: 0.06, // krpm = 1 turn/s
                    kd: 4.0,
                    saturation: 10.0,
                    ..MotorCommand::default()
                },
            );
            b.receive(&command(&cmd));
            let s = SensorPacket::decode(&tick(&mut b)[0]).unwrap();
            let d = s.drivers[0];
            if d.has(STATUS_INDEX_TOGGLE[0]) != last_toggle {
                toggles += 1;
                last_toggle = !last_toggle;
            }
            if seen_at.is_none() && d.has(STATUS_INDEX_SEEN[0]) {
                seen_at = Some(d.position_turns(0));
            }
            if b.joints().0[0] * 9.0 / (2.0 * std::f64::consts::PI) > 2.5 {
                break;
            }
        }
        // Indexes at 0.137, 1.137 and 2.137 turns.
        assert_eq!(toggles, 3, "one pulse per turn");
        let at = seen_at.unwrap();
        assert!(
            (at - c.index_phase[0]).abs() < 0.01,
            "first index near the phase, {at}"
        );
        // Compensation on: the reading is relative to the first index.
        let mut cmd = run_cmd(5, 3001);
        cmd.drivers[0].mode |= MODE_INDEX_COMPENSATION[0];
        b.receive(&command(&cmd));
        let s = SensorPacket::decode(&tick(&mut b)[0]).unwrap();
        let turns = b.joints().0[0] * 9.0 / (2.0 * std::f64::consts::PI);
        assert!((s.drivers[0].position_turns(0) - (turns - c.index_phase[0])).abs() < 1e-6);
        let off = b.true_index_offsets();
        assert!(off.is_none(), "not every motor saw its index");
    }

    #[test]
    fn spi_fault_zeroes_the_block_then_times_out_the_driver() {
        let mut b = board(1);
        activate(&mut b, 5);
        b.faults().spi_fault = Some((3, 1));
        b.receive(&command(&run_cmd(5, 1)));
        let s = SensorPacket::decode(&tick(&mut b)[0]).unwrap();
        assert_eq!(
            s.drivers[3],
            DriverSensor {
                status: 0xF,
                ..DriverSensor::default()
            }
        );
        b.receive(&command(&run_cmd(5, 2)));
        let s = SensorPacket::decode(&tick(&mut b)[0]).unwrap();
        assert_eq!(s.drivers[3].error(), 0, "one failed tick does not latch");
        // Longer than the 5 ms SPI timeout of the mode word: error 2 latches.
        b.faults().spi_fault = Some((3, 8));
        for i in 3..20 {
            b.receive(&command(&run_cmd(5, i)));
            tick(&mut b);
        }
        b.receive(&command(&run_cmd(5, 20)));
        let s = SensorPacket::decode(&tick(&mut b)[0]).unwrap();
        assert_eq!(s.drivers[3].error(), ERROR_SPI_TIMEOUT);
        assert!(!s.drivers[3].has(STATUS_MOTOR_ENABLED[0]));
        assert_eq!(s.drivers[2].error(), 0);
    }

    #[test]
    fn drop_and_stall() {
        let mut b = board(1);
        activate(&mut b, 5);
        b.faults().drop_fraction = 0.1;
        let mut got = 0;
        for i in 1..=1000u16 {
            b.receive(&command(&run_cmd(5, i)));
            got += tick(&mut b).len();
        }
        b.faults().drop_fraction = 0.0;
        assert!((850..=950).contains(&got), "{got} of 1000");
        assert!((60..=140).contains(&b.packet_loss()), "{}", b.packet_loss());
        b.faults().stall_ms = 25;
        for i in 1001..1026u16 {
            b.receive(&command(&run_cmd(5, i)));
            assert!(tick(&mut b).is_empty());
        }
        assert_eq!(b.state(), BoardState::Error);
    }

    #[test]
    fn xorshift_is_seeded_and_uniform() {
        let mut a = XorShift::new(1);
        let mut b = XorShift::new(1);
        let xs: Vec<f64> = (0..10000).map(|_| a.next_f64()).collect();
        assert!(xs
            .iter()
            .zip((0..10000).map(|_| b.next_f64()))
            .all(|(x, y)| *x == y));
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        assert!((mean - 0.5).abs() < 0.02);
        assert!(xs.iter().all(|x| (0.0..1.0).contains(x)));
    }
}
