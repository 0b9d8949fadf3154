//! `mpscript fake-board --iface NAME`: a fake ODRI master board on a raw
//! Ethernet interface, for rehearsing the Solo-12 path without a robot
//! (typically one end of a veth pair). Logic: `solo::fake_board`.
//!
//! With `--sim`, the drivers' motors are the physics simulator's joints: the
//! board's PD+ law runs at 10 kHz and each 100 µs its currents drive one
//! explicit-torque step of the simulated closed chain (hardware-in-the-loop
//! rehearsal of a run).

use crate::common::{Failure, RobotArgs};
use clap::Args;
use engine::robot::{Joints, RobotModel, NJ};
use solo::fake_board::{self, BoardConfig, FakeBoard, JointModel, Plant};
use solo::link::RawSocket;
use solo::transport::MonotonicClock;
use std::sync::atomic::AtomicBool;

/// Run a fake master board on a network interface.
#[derive(Args, Debug)]
pub struct FakeBoardArgs {
    /// Network interface to serve on (needs CAP_NET_RAW or root).
    #[arg(long, value_name = "NAME")]
    pub iface: String,
    /// Put the physics simulator's joints behind the drivers (hardware in the loop).
    #[arg(long)]
    pub sim: bool,
    /// Rotor alignment time after the first enable (ms).
    #[arg(long, default_value_t = 1000, value_name = "MS")]
    pub alignment_ms: u32,
    /// The drivers already know every index (as after an earlier calibration).
    #[arg(long)]
    pub indexes_known: bool,
    /// Start with the joints at the robot description's home solution
    /// (default: all joints at zero, the mechanical zero pose).
    #[arg(long)]
    pub at_home: bool,
    /// Drop this fraction of frames in each direction (0..1).
    #[arg(long, default_value_t = 0.0, value_name = "FRACTION")]
    pub drop: f64,
    /// Seed of the packet-drop generator.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub seed: u64,
    /// Answer like protocol-3 firmware (3-byte ack).
    #[arg(long)]
    pub old_firmware: bool,
    /// Write the drivers' true index offsets here (with `--indexes-known`),
    /// for `--offsets` of a rehearsal run.
    #[arg(long, value_name = "FILE")]
    pub write_offsets: Option<std::path::PathBuf>,
    #[command(flatten)]
    pub robot: RobotArgs,
}

pub fn run(args: &FakeBoardArgs) -> Result<(), Failure> {
    let model = args.robot.load()?;
    if !(0.0..1.0).contains(&args.drop) {
        return Err(Failure::Setup(format!(
            "--drop {} must be a fraction in [0, 1)",
            args.drop
        )));
    }
    let mut socket = RawSocket::open(&args.iface).map_err(|e| Failure::Setup(e.to_string()))?;
    let mut config = BoardConfig::solo12(&model);
    config.alignment_ms = args.alignment_ms;
    config.indexes_known = args.indexes_known;
    config.seed = args.seed;
    let plant: Box<dyn Plant> = if args.sim {
        Box::new(SimPlant::new(&model)?)
    } else {
        let q0 = if args.at_home {
            model.reference_home()
        } else {
            [0.0; NJ]
        };
        Box::new(JointModel::new(&model, q0))
    };
    let mut board = FakeBoard::new(config, plant);
    if let Some(path) = &args.write_offsets {
        let q = board
            .true_index_offsets()
            .ok_or_else(|| Failure::Setup("--write-offsets needs --indexes-known".into()))?;
        let text = solo::Offsets { q_at_index: q }.to_toml(&model.name);
        std::fs::write(path, text)
            .map_err(|e| Failure::Setup(format!("cannot write {}: {e}", path.display())))?;
    }
    board.faults().drop_fraction = args.drop;
    board.faults().old_firmware = args.old_firmware;
    eprintln!(
        "fake master board on {} (protocol 4, socket priority {}); Ctrl-C to stop",
        args.iface,
        if socket.has_priority() {
            "7"
        } else {
            "default"
        }
    );
    let stop = AtomicBool::new(false);
    fake_board::run_with(
        &mut board,
        &mut socket,
        &mut MonotonicClock::new(),
        &stop,
        &mut |b| {
            let s = b.stats();
            eprintln!(
                "{:?}: session {:#06x}, {} commands ({} lost, {} late), {} sensor packets, {} ignored; timer: {} ticks made up late, {} ticks lost",
                b.state(),
                b.session(),
                s.commands,
                b.packet_loss(),
                s.late,
                s.sensors,
                s.ignored,
                s.caught_up,
                s.lost_ticks
            );
        },
    )
    .map_err(|e| Failure::Setup(format!("fake board on {}: {e}", args.iface)))
}

/// Physics steps (and runs of the drivers' PD+ law) per 1 ms board tick
/// with the simulator as the plant: 5 kHz, half the real drivers' 10 kHz,
/// so that the board keeps real time on a 2-core host (at 10 kHz one tick
/// cost about as much as its millisecond, and the plant fell behind the
/// wall clock by 16 %).
const SIM_STEPS_PER_TICK: u32 = 5;

/// The simulator's closed chain as the fake board's motors: explicit joint
/// torques `kt · gear · current`, one physics step per driver period. Until
/// the drivers first apply a current, the platform rests on its stand at
/// home (physics paused), as the real one does before a run is armed.
struct SimPlant {
    world: sim::World,
    live: bool,
    torque_per_amp: f64,
    q: Joints,
    v: Joints,
}

impl SimPlant {
    fn new(model: &RobotModel) -> Result<SimPlant, Failure> {
        let config = sim::SimConfig {
            motor_mode: sim::MotorMode::Explicit,
            substeps: Some(SIM_STEPS_PER_TICK as usize),
            ..sim::SimConfig::from_model(model)
        };
        let start = sim::SimBackend::new(model, config).start_joints();
        let world = sim::World::new(model, &config, 1e-3, &start)
            .map_err(|e| Failure::Setup(format!("--sim: {e}")))?;
        let (mut q, mut v) = ([0.0; NJ], [0.0; NJ]);
        world.joint_state(&mut q, &mut v);
        Ok(SimPlant {
            world,
            live: false,
            torque_per_amp: model.actuator.torque_per_amp(),
            q,
            v,
        })
    }
}

impl Plant for SimPlant {
    fn state(&self) -> (Joints, Joints) {
        (self.q, self.v)
    }

    fn steps_per_tick(&self) -> u32 {
        SIM_STEPS_PER_TICK
    }

    fn step(&mut self, current: &Joints, _dt: f64) {
        self.live = self.live || current.iter().any(|&i| i != 0.0);
        if !self.live {
            return;
        }
        self.world.clear_torques();
        for (j, i) in current.iter().enumerate() {
            self.world.add_joint_torque(j, self.torque_per_amp * i);
        }
        self.world.step();
        self.world.joint_state(&mut self.q, &mut self.v);
    }
}
