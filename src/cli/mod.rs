//! The command line: one file per subcommand, each thin, calling the library.

pub mod bench;
pub mod common;
pub mod config;
pub mod deploy;
pub mod diagnose;
pub mod dynamics;
pub mod emulate;
pub mod eval;
pub mod excite;
pub mod main_job;
pub mod rollout;
pub mod train;
pub mod transfer;
pub mod twin;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "simtwin",
    version,
    about = "Zero-shot sim-to-real RL for robot manipulation: simulate, train, evaluate and benchmark Baxter + cabinet",
    long_about = "With no subcommand: the main job (train SAC from demonstrations on the embedded default configuration, evaluate it, print a summary).",
    args_conflicts_with_subcommands = true
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// CPU threads for the simulator's batches and the CPU learner's matrix products (default: every
    /// core this process may use).
    #[arg(long, global = true)]
    pub threads: Option<usize>,
    #[command(flatten)]
    pub main: main_job::Args,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Rigid-body terms (mass matrix, bias, gravity, qdd, link poses) of a URDF at states read as JSON lines.
    Dynamics(dynamics::Args),
    /// Step N environments under given actions and write joint states, drawer and wrench as CSV.
    Rollout(rollout::Args),
    /// Success rate, opening and return of a policy (the demonstration or a trained run) under randomisation.
    Eval(eval::Args),
    /// Train SAC from demonstrations into a run folder (checkpoints, metrics, reward curve); --resume continues.
    Train(train::Args),
    /// The paper's Fig. 7: train with and without the demonstration and plot both reward curves.
    Ablation(train::AblationArgs),
    /// Environment steps per second of the batched solver, gripper on the handle, random actions.
    Bench(bench::Args),
    /// The twin loop against Baxter over ROS 1: the policy runs in the simulator, the arm follows at 100 Hz.
    Deploy(deploy::Args),
    /// A ROS node that stands in for Baxter (its topics and position mode), with a hidden reality.
    Emulate(emulate::Args),
    /// Where measured robot data and the simulation disagree, which effect the model misses, and the fix.
    Diagnose(diagnose::Args),
    /// An identification trajectory for the arm (multi-sines between rests), optionally played on the emulated robot.
    Excite(excite::Args),
    /// The Twin-Net: `twin train` (dataset, training, held-out confusion matrix), `twin eval`.
    Twin(twin::Args),
    /// Sweep a hidden cabinet offset with the Twin module on and off against the emulated Baxter.
    Transfer(transfer::Args),
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(e) = set_threads(cli.threads) {
        eprintln!("error: {e:#}");
        return ExitCode::FAILURE;
    }
    let result = match cli.command {
        Some(Command::Dynamics(a)) => dynamics::run(a),
        Some(Command::Bench(a)) => bench::run(a),
        Some(Command::Eval(a)) => eval::run(a),
        Some(Command::Rollout(a)) => rollout::run(a),
        Some(Command::Train(a)) => train::run(a),
        Some(Command::Ablation(a)) => train::run_ablation(a),
        Some(Command::Deploy(a)) => deploy::run(a),
        Some(Command::Emulate(a)) => emulate::run(a),
        Some(Command::Diagnose(a)) => diagnose::run(a),
        Some(Command::Excite(a)) => excite::run(a),
        Some(Command::Twin(a)) => twin::run(a),
        Some(Command::Transfer(a)) => transfer::run(a),
        // The main job on its embedded default configuration.
        None => main_job::run(cli.main),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Sizes the two thread pools the CPU work runs on, before either starts: rayon's (the simulator's
/// environments, burn-ndarray's element-wise work) and matrixmultiply's (the learner's matrix
/// products; it reads `MATMUL_NUM_THREADS` once and otherwise counts physical cores, which a virtual
/// machine may report as one).
fn set_threads(threads: Option<usize>) -> anyhow::Result<()> {
    let available = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let n = match threads {
        Some(0) => anyhow::bail!("--threads 0: give at least 1"),
        Some(n) => n,
        None => std::env::var("RAYON_NUM_THREADS").ok().and_then(|v| v.parse().ok()).filter(|n| *n > 0).unwrap_or(available),
    };
    if threads.is_some() || std::env::var_os("MATMUL_NUM_THREADS").is_none() {
        // No other thread runs yet, so nothing reads the environment meanwhile.
        std::env::set_var("MATMUL_NUM_THREADS", n.to_string());
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global()
        .map_err(|e| anyhow::anyhow!("cannot start {n} worker threads: {e}"))
}
