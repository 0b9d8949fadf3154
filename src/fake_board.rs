//! `mpscript fake-board --iface NAME`: a fake ODRI master board on a raw
//! Ethernet interface, for rehearsing the Solo-12 path without a robot
//! (typically one end of a veth pair). Logic: `solo::fake_board`.

use crate::common::{Failure, RobotArgs};
use clap::Args;
use solo::fake_board::{self, BoardConfig, FakeBoard, JointModel};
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
    #[command(flatten)]
    pub robot: RobotArgs,
}

pub fn run(args: &FakeBoardArgs) -> Result<(), Failure> {
    let model = args.robot.load()?;
    if args.sim {
        return Err(Failure::Setup(
            "--sim is not available in this build yet: the fake board runs its built-in joint model \
             (solo::fake_board::Plant is the hook for the simulator); drop --sim"
                .into(),
        ));
    }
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
    let q0 = if args.at_home {
        model.reference_home()
    } else {
        [0.0; 12]
    };
    let mut board = FakeBoard::new(config, Box::new(JointModel::new(&model, q0)));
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
                "{:?}: session {:#06x}, {} commands ({} lost, {} late), {} sensor packets, {} ignored",
                b.state(),
                b.session(),
                s.commands,
                b.packet_loss(),
                s.late,
                s.sensors,
                s.ignored
            );
        },
    )
    .map_err(|e| Failure::Setup(format!("fake board on {}: {e}", args.iface)))
}
