//! `simtwin emulate`: a ROS node that stands in for Baxter (see `ros::emulate`), with a hidden reality.

use crate::cli::config::Config;
use crate::sysid::reality::Reality;
use crate::twin::emulator::{BaxterEmulator, EmulatorConfig};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// The hidden reality (effects and sensor noise), the format of `simtwin rollout --reality`.
    #[arg(long)]
    pub reality: Option<PathBuf>,
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run folder for `emulate.json` (default `runs/emulate-<time>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Stop once no command has come for this many seconds, after the first one.
    #[arg(long)]
    pub exit_after_idle: Option<f64>,
    #[arg(long, default_value = "right")]
    pub side: String,
    /// Stay on the normal scheduler (by default the node asks for real-time FIFO scheduling, so that its
    /// 100 Hz loop keeps time on a busy machine, and goes on without it if refused).
    #[arg(long)]
    pub no_realtime: bool,
    #[arg(long, default_value = "baxter_emulator")]
    pub node_name: String,
    /// The arm's pose at power-on, added to the task's reset pose (rad, seven values s0..w2).
    #[arg(long, value_delimiter = ',', default_value = "0.1,0,0,-0.1,0,0,0")]
    pub start_offset: Vec<f64>,
    /// `baxter` (servos and sensors as the twin models them) or `other` (a Baxter whose servos lag
    /// and whose force and gripper read otherwise than the twin's).
    #[arg(long, value_enum, default_value = "baxter")]
    pub robot_model: crate::twin::emulator::RobotModel,
    /// Publish the gripper's finger joint in the joint states under this name (a real Baxter does
    /// not: its opening is on the gripper's end-effector state).
    #[arg(long)]
    pub finger_joint: Option<String>,
}

/// The hidden reality of `--reality` (the format of `simtwin rollout --reality`); none: the nominal model.
pub fn hidden_reality(path: Option<&Path>) -> anyhow::Result<Reality> {
    match path {
        None => Ok(Reality::default()),
        Some(p) => Reality::from_file(p),
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = Config::load(args.config.as_deref())?;
    let reality = hidden_reality(args.reality.as_deref())?;
    let ecfg = EmulatorConfig {
        start_offset: args.start_offset.clone(),
        finger_joint: args.finger_joint.clone(),
        ..args.robot_model.config(reality.seed)
    };
    let mut emulator = BaxterEmulator::new(&cfg.model, &reality, ecfg)?;
    let out = crate::io::files::run_folder("emulate", args.out.clone())?;
    if !args.no_realtime {
        if let Err(e) = crate::ros::topics::realtime(crate::ros::topics::REALTIME_PRIORITY) {
            eprintln!("emulate: {e}; running on the normal scheduler");
        }
    }
    crate::ros::topics::init(&args.node_name)?;
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, std::sync::atomic::Ordering::Relaxed))
        .map_err(|e| anyhow::anyhow!("cannot install the Ctrl-C handler: {e}"))?;
    let ecfg = crate::ros::emulate::EmulateConfig {
        side: args.side.clone(),
        duration: args.duration,
        exit_after_idle: args.exit_after_idle,
    };
    let summary = crate::ros::emulate::run(&mut emulator, &ecfg, &stop)?;
    let path = out.join("emulate.json");
    crate::io::files::write_atomic(&path, serde_json::to_string_pretty(&summary)?.as_bytes())?;
    eprintln!(
        "emulate: {:.1} s, {} commands accepted, {} refused, {} timeouts; drawer opening {:.3} m (largest {:.3} m); wrote {}",
        summary.seconds,
        summary.commands_accepted,
        summary.commands_refused,
        summary.command_timeouts,
        summary.final_opening,
        summary.max_opening,
        path.display()
    );
    Ok(())
}
