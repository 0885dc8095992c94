//! `simtwin twin train | eval`: the Twin-Net. `train` makes its dataset on the batched simulator (the
//! demonstration, and a trained policy with `--run`), trains it on the simulator's device and writes
//! the net, the training curve and the held-out confusion matrix (CSV, PNG) to the run folder; `eval`
//! scores a trained net on fresh held-out episodes.

use crate::cli::config::Config;
use crate::twin::training::{find_net, train_twin, write_confusion};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: TwinCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum TwinCommand {
    /// Make the dataset, train the Twin-Net, score it on held-out episodes.
    Train(TrainArgs),
    /// Score a trained Twin-Net on fresh randomised episodes: the confusion matrix and per-class accuracy.
    Eval(EvalArgs),
}

#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// A training run folder: its SAC policy drives part of the dataset (see `[twin.dataset]`), and its
    /// configuration is used.
    #[arg(long)]
    pub run: Option<PathBuf>,
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Environments and episodes per environment (default: `[twin.dataset]`).
    #[arg(long)]
    pub envs: Option<usize>,
    #[arg(long)]
    pub episodes: Option<usize>,
    #[arg(long)]
    pub epochs: Option<usize>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[command(flatten)]
    pub device: crate::cli::common::DeviceArgs,
    /// Run folder (default `runs/twin-<time>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// The Twin-Net: a `twin_net.bin`, or a folder holding one (itself or in `twin/`).
    #[arg(long)]
    pub twin: PathBuf,
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[arg(long)]
    pub envs: Option<usize>,
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// Seed of the evaluation episodes (keep it away from the training seed).
    #[arg(long, default_value_t = 1000)]
    pub seed: u64,
    #[command(flatten)]
    pub device: crate::cli::common::DeviceArgs,
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        TwinCommand::Train(a) => run_train(a),
        TwinCommand::Eval(a) => run_eval(a),
    }
}

fn config(run: Option<&PathBuf>, config: Option<&PathBuf>) -> anyhow::Result<Config> {
    match (run, config) {
        (Some(r), None) => Config::of_run(r),
        (_, c) => Config::load(c.map(|p| p.as_path())),
    }
}

pub fn run_train(a: TrainArgs) -> anyhow::Result<()> {
    let mut cfg = config(a.run.as_ref(), a.config.as_ref())?;
    if let Some(n) = a.envs {
        cfg.twin.dataset.envs = n;
    }
    if let Some(n) = a.episodes {
        cfg.twin.dataset.episodes = n;
    }
    if let Some(n) = a.epochs {
        cfg.twin.net.epochs = n;
    }
    let out = crate::io::run_folder("twin", a.out)?;
    crate::io::write_atomic(&out.join("config.toml"), toml::to_string(&cfg)?.as_bytes())?;
    let outcome = match &a.run {
        Some(run) => {
            let probe = crate::task::CabinetEnv::new(&cfg.model, &cfg.task, a.device.backend, a.device.adapter, 1, a.seed)?;
            let sac = crate::rl::train::load_policy(run, &cfg.sac, &probe)?;
            let mut act = |obs: &[f32]| sac.act(obs, true, 0);
            train_twin(&cfg.model, &cfg.task, &cfg.twin, a.device.backend, a.device.adapter, a.seed, Some(&mut act), &out)?
        }
        None => train_twin(&cfg.model, &cfg.task, &cfg.twin, a.device.backend, a.device.adapter, a.seed, None, &out)?,
    };
    if a.json {
        println!("{}", serde_json::to_string(&outcome)?);
    } else {
        print_confusion(&outcome.heldout);
        eprintln!("held-out accuracy with one input held at its mean (what the net keys on):");
        for a in &outcome.input_ablation {
            let p = |i: usize| 100.0 * a.per_class_accuracy[i];
            eprintln!("  without {:<22} {:>6.1}% {:>6.1}% {:>6.1}%", a.input, p(0), p(1), p(2));
        }
        eprintln!(
            "{} training samples ({} episodes), {} held-out episodes, {:.0} s on {}",
            outcome.train_samples, outcome.train_episodes, outcome.heldout_episodes, outcome.wall_time_s, outcome.device
        );
    }
    println!("{}", out.display());
    Ok(())
}

pub fn print_confusion(c: &crate::twin::net::Confusion) {
    eprintln!("{:<14} {:>13} {:>13} {:>13} {:>9}", "true\\predicted", c.classes[0], c.classes[1], c.classes[2], "accuracy");
    for (i, row) in c.counts.iter().enumerate() {
        eprintln!("{:<14} {:>13} {:>13} {:>13} {:>8.1}%", c.classes[i], row[0], row[1], row[2], 100.0 * c.per_class_accuracy[i]);
    }
    eprintln!("overall accuracy {:.1}% over {} held-out samples", 100.0 * c.accuracy, c.samples);
}

#[derive(serde::Serialize)]
struct EvalOutput {
    twin: String,
    episodes: usize,
    seed: u64,
    per_class_accuracy: Vec<f64>,
    accuracy: f64,
    confusion: crate::twin::net::Confusion,
}

pub fn run_eval(a: EvalArgs) -> anyhow::Result<()> {
    let mut cfg = Config::load(a.config.as_deref())?;
    if let Some(n) = a.envs {
        cfg.twin.dataset.envs = n;
    }
    let file = find_net(&a.twin)?;
    let (net, _) = crate::twin::net::load(&file, &crate::rl::device::cpu_device())?;
    let mut env =
        crate::task::CabinetEnv::new(&cfg.model, &cfg.task, a.device.backend, a.device.adapter, cfg.twin.dataset.envs, a.seed)?;
    let eps = crate::twin::dataset::generate(&mut env, &cfg.twin.dataset, a.episodes, a.seed, None, &|_| {})?;
    let c = crate::twin::net::confusion(&net, &eps)?;
    let out = crate::io::run_folder("twin-eval", a.out)?;
    write_confusion(&out, &c, "Twin-Net on fresh randomised episodes")?;
    let result = EvalOutput {
        twin: file.display().to_string(),
        episodes: eps.len(),
        seed: a.seed,
        per_class_accuracy: c.per_class_accuracy.clone(),
        accuracy: c.accuracy,
        confusion: c,
    };
    crate::io::write_atomic(&out.join("twin_eval.json"), serde_json::to_string_pretty(&result)?.as_bytes())?;
    if a.json {
        println!("{}", serde_json::to_string(&result)?);
    } else {
        print_confusion(&result.confusion);
        println!("{}", out.display());
    }
    Ok(())
}
