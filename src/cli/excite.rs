//! `simtwin excite`: an identification trajectory for the arm (band-limited multi-sines per joint
//! between rests, within the limits and clear of the cabinet) as a command file, and optionally that
//! trajectory played on the emulated robot with a hidden reality and recorded as `session.bag` for
//! `simtwin diagnose`.

use crate::config::Config;
use crate::sysid::excite::{excitation, to_csv, ExciteConfig};
use std::path::PathBuf;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Play {
    /// Only write the command file.
    None,
    /// Play it on the emulated Baxter in this process (with `--reality`) and record session.bag.
    Emulated,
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
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = Config::load(args.config.as_deref())?;
    let ex = ExciteConfig {
        seed: args.seed,
        sweep: args.sweep,
        rest: args.rest,
        max_speed: args.max_speed,
        clearance: args.clearance,
        ..ExciteConfig::default()
    };
    let traj = excitation(&cfg, &ex)?;
    let out = crate::io::run_folder("excite", args.out.clone())?;
    crate::io::write_atomic(&out.join("commands.csv"), to_csv(&traj, &cfg.scene.arm_joints).as_bytes())?;
    eprintln!(
        "commands.csv: {} commands at {} Hz ({:.1} s), the hand at least {:.3} m from the drawer's front",
        traj.commands.len(),
        traj.rate,
        traj.commands.len() as f64 / traj.rate,
        traj.clearance
    );
    if args.play == Play::Emulated {
        let reality = match &args.reality {
            Some(p) => crate::sysid::Reality::from_file(p)?,
            None => crate::sysid::Reality::default(),
        };
        let rc = crate::sysid::record::RecordConfig { rate: traj.rate, ..Default::default() };
        let rec = crate::sysid::record::record_commands(&cfg, &reality, &traj.commands, &rc, &|| {})?;
        let bag = out.join("session.bag");
        rec.write_bag(&bag, crate::io::bag::Compression::Lz4, &cfg.scene.drawer_joint)?;
        eprintln!("played on the emulated robot ({} effects hidden): {}", reality.effects.len(), bag.display());
    }
    eprintln!("wrote {}", out.display());
    Ok(())
}
