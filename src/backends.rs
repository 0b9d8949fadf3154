//! `--backend sim|solo|kinematic`: building the backend a run or the REPL drives.

use crate::common::Failure;
use clap::ValueEnum;
use engine::backend::{Backend, KinematicBackend};
use engine::robot::RobotModel;
use std::path::PathBuf;

/// Which backend to drive.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BackendKind {
    /// The physics simulator (default).
    Sim,
    /// The real Solo-12 over raw Ethernet (`--iface`).
    Solo,
    /// Joints follow commands exactly: tests and dry rehearsals.
    Kinematic,
}

/// Options that select and configure a backend.
#[derive(clap::Args, Debug, Clone)]
pub struct BackendArgs {
    /// Backend to drive.
    #[arg(long, value_enum, default_value = "sim")]
    pub backend: BackendKind,
    /// Network interface of the master board (`--backend solo`).
    #[arg(long, value_name = "NAME")]
    pub iface: Option<String>,
    /// Per-robot calibration offsets (`--backend solo`), from `mpscript calibrate --measure`.
    #[arg(long, value_name = "FILE")]
    pub offsets: Option<PathBuf>,
}

/// Build the backend `args` names for `model`.
pub fn make(args: &BackendArgs, model: &RobotModel) -> Result<Box<dyn Backend>, Failure> {
    Ok(match args.backend {
        BackendKind::Kinematic => Box::new(KinematicBackend::new(model, model.home_joints())),
        BackendKind::Sim => Box::new(sim::SimBackend::new(model, sim::SimConfig::default())),
        BackendKind::Solo => {
            let iface = args.iface.as_deref().ok_or_else(|| {
                Failure::Setup(
                    "--backend solo needs --iface NAME: the network card wired to the master board"
                        .into(),
                )
            })?;
            let mut options = solo::client::SoloOptions::default();
            if let Some(p) = &args.offsets {
                options.offsets = Some(
                    solo::mapping::Offsets::from_file(p)
                        .map_err(|e| Failure::Setup(e.to_string()))?,
                );
            }
            Box::new(
                solo::client::SoloBackend::open(model, iface, options)
                    .map_err(|e| Failure::Setup(e.to_string()))?,
            )
        }
    })
}
