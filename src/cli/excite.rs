//! `simtwin excite`: an identification trajectory for the arm (band-limited multi-sines per joint
//! between rests, within the limits and clear of the cabinet) as a command file, and optionally that
//! trajectory played and recorded as `session.bag` for `simtwin diagnose`: on Baxter (or `simtwin
//! emulate`) over ROS through the twin loop's approach, clamps and safety stops, or on the in-process
//! emulated robot with a hidden reality.

use crate::cli::config::Config;
use crate::sysid::excite::{excitation, to_csv, Excitation, ExciteConfig};
use crate::twin::observer::SessionLog;
use crate::twin::robot::{Robot, RobotSettings};
use crate::twin::{play_script, LoopConfig, Script};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Play {
    /// Only write the command file.
    None,
    /// Play it on the emulated Baxter in this process (with `--reality`) and record session.bag.
    Emulated,
    /// Play it on Baxter (or `simtwin emulate`) at ROS_MASTER_URI through the twin loop: a slow
    /// approach to the first command, the command clamps and the safety stops of `deploy`; record
    /// session.bag and report.json.
    Ros,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Run folder for commands.csv (and session.bag when played); default runs/excite-<time>.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seed of the sines' frequencies and phases.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Length of the sweep between the rests (s).
    #[arg(long, default_value_t = 8.0)]
    pub sweep: f64,
    /// Rest before and after the sweep (s).
    #[arg(long, default_value_t = 2.0)]
    pub rest: f64,
    /// The fastest any joint is commanded to move (rad/s).
    #[arg(long, default_value_t = 0.6)]
    pub max_speed: f64,
    /// Distance the hand keeps from the drawer's front (m).
    #[arg(long, default_value_t = 0.1)]
    pub clearance: f64,
    #[arg(long, value_enum, default_value = "none")]
    pub play: Play,
    /// With --play emulated: the emulated robot's hidden reality (effects, noise; see `diagnose --help`).
    #[arg(long)]
    pub reality: Option<PathBuf>,
    /// With --play ros: Baxter's speed ratio while playing (0..1; Baxter's default 0.3 is given back).
    #[arg(long, default_value_t = 0.5)]
    pub speed_ratio: f64,
    /// With --play ros: stop when the measured end-effector force exceeds this (N).
    #[arg(long, default_value_t = crate::twin::safety::SafetyConfig::default().max_force)]
    pub max_force: f64,
    #[arg(long, default_value = "right")]
    pub side: String,
    /// With --play ros: stay on the normal scheduler (see `deploy --help`).
    #[arg(long)]
    pub no_realtime: bool,
    #[arg(long, default_value = "simtwin_excite")]
    pub node_name: String,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = Config::load(args.config.as_deref())?;
    anyhow::ensure!(
        args.reality.is_none() || args.play == Play::Emulated,
        "--reality hides effects in the in-process emulated robot: it needs --play emulated (over ROS, give it to `simtwin emulate`)"
    );
    anyhow::ensure!((0.0..=1.0).contains(&args.speed_ratio), "--speed-ratio {}: must be in 0..1", args.speed_ratio);
    let ex = ExciteConfig {
        seed: args.seed,
        sweep: args.sweep,
        rest: args.rest,
        max_speed: args.max_speed,
        clearance: args.clearance,
        ..ExciteConfig::default()
    };
    let traj = excitation(&cfg.model, &ex)?;
    let out = crate::io::run_folder("excite", args.out.clone())?;
    crate::io::write_atomic(&out.join("commands.csv"), to_csv(&traj, &cfg.model.scene.arm_joints).as_bytes())?;
    eprintln!(
        "commands.csv: {} commands at {} Hz ({:.1} s), the hand at least {:.3} m from the drawer's front",
        traj.commands.len(),
        traj.rate,
        traj.commands.len() as f64 / traj.rate,
        traj.clearance
    );
    match args.play {
        Play::None => {}
        Play::Emulated => {
            let reality = match &args.reality {
                Some(p) => crate::sysid::Reality::from_file(p)?,
                None => crate::sysid::Reality::default(),
            };
            let rc = crate::sysid::record::RecordConfig { rate: traj.rate, ..Default::default() };
            let rec = crate::sysid::record::record_commands(&cfg.model, &reality, &traj.commands, &rc, &|| {})?;
            let bag = out.join("session.bag");
            rec.write_bag(&bag, crate::io::bag::Compression::Lz4, &cfg.model.scene.drawer_joint)?;
            eprintln!("played on the emulated robot ({} effects hidden): {}", reality.effects.len(), bag.display());
        }
        Play::Ros => play_on_ros(&args, &cfg, &traj, &out)?,
    }
    eprintln!("wrote {}", out.display());
    Ok(())
}

/// How far (rad, each joint) the arm may have settled from the sweep's first command for the sweep to
/// start: a robot whose model is wrong stands off its commands (a 2.5 kg payload the model does not
/// know of sags Baxter's shoulder 0.06 rad), and that standing error is what the sweep is to measure.
pub const SETTLE_TOLERANCE: f64 = 0.2;

/// The trajectory through the twin loop against the robot at ROS_MASTER_URI, recorded as deploy
/// records its sessions. A safety stop keeps what was recorded up to it and fails the command.
fn play_on_ros(args: &Args, cfg: &Config, traj: &Excitation, out: &Path) -> anyhow::Result<()> {
    use crate::twin::safety::SafetyConfig;
    let mut twin = crate::twin::sim::TwinSim::new(&cfg.model, &cfg.task)?;
    let script = Script { commands: traj.commands.clone(), rate: traj.rate };
    let safety = SafetyConfig { max_force: args.max_force, ..SafetyConfig::default() };
    // The loop's speed clamp would bend the trajectory, and diagnose replays what was sent, so that
    // would still be identifiable; but a sweep that asks for more than the clamp is a mistake.
    anyhow::ensure!(
        args.max_speed <= safety.max_joint_speed,
        "--max-speed {} rad/s is above the loop's joint speed limit {} rad/s",
        args.max_speed,
        safety.max_joint_speed
    );
    let loop_cfg = LoopConfig {
        settings: RobotSettings { speed_ratio: args.speed_ratio, ..LoopConfig::default().settings },
        safety,
        settle_tolerance: Some(SETTLE_TOLERANCE),
        ..LoopConfig::default()
    };
    let interrupt = Arc::new(AtomicBool::new(false));
    let (mut robot, clock) = crate::cli::deploy::ros_robot(&args.side, &args.node_name, args.no_realtime, &interrupt)?;
    eprintln!("excite: playing {:.1} s on {}", script.duration(), robot.describe());
    let mut log = SessionLog::default();
    let report = play_script(&mut robot, &mut twin, &script, &mut [&mut log], &loop_cfg, &interrupt)?;
    crate::io::write_atomic(&out.join("report.json"), serde_json::to_string_pretty(&report)?.as_bytes())?;
    crate::cli::deploy::write_session_bag(&out.join("session.bag"), &log, &clock)?;
    eprintln!(
        "played {} commands ({:.1} s approach, {:.1} s script), {} clamped to speed, largest force {:.1} N: {}",
        report.commands,
        report.approach_seconds,
        report.policy_seconds,
        report.clamped_to_speed,
        report.max_measured_force,
        out.join("session.bag").display()
    );
    match &report.stop {
        None => Ok(()),
        Some(stop) => anyhow::bail!("excite stopped: {stop} (what was recorded up to the stop is in {})", out.display()),
    }
}
