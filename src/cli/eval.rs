//! `simtwin eval`: success rate, opening and return of a policy over E episodes under randomisation.
//! `--policy demo` evaluates the scripted demonstration; trained runs come with the SAC issue.

use crate::backend::{AdapterKind, BackendKind};
use crate::config::Config;
use crate::task::{CabinetEnv, EpisodeStats};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// `demo`: the scripted demonstration.
    #[arg(long, default_value = "demo")]
    pub policy: String,
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Environments stepped together (default: min(episodes, 256)).
    #[arg(long)]
    pub envs: Option<usize>,
    #[arg(long, value_enum, default_value = "auto")]
    pub backend: BackendKind,
    #[arg(long, value_enum, default_value = "hardware")]
    pub adapter: AdapterKind,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print the result as one JSON object.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, serde::Serialize)]
pub struct Evaluation {
    pub policy: String,
    pub device: String,
    pub episodes: usize,
    pub success_rate: f64,
    pub mean_opening: f64,
    pub min_opening: f64,
    pub mean_return: f64,
    pub solver_failures: usize,
}

/// Runs `episodes` episodes of the demonstration and returns every episode's statistics.
pub fn evaluate_demo(env: &mut CabinetEnv, episodes: usize) -> anyhow::Result<Vec<EpisodeStats>> {
    let mut done: Vec<EpisodeStats> = Vec::new();
    let rounds = episodes.div_ceil(env.envs());
    let steps = rounds * env.task.episode_steps;
    let bar = ProgressBar::new(steps as u64);
    bar.set_style(ProgressStyle::with_template("{bar:40} {pos}/{len} steps, {msg}").unwrap());
    for _ in 0..steps {
        let actions = env.demo_actions();
        let out = env.step(&actions)?;
        done.extend(out.info.iter().filter_map(|i| i.episode_end));
        let ok = done.iter().filter(|s| s.success).count();
        bar.set_message(format!("{} episodes, {ok} opened", done.len()));
        bar.inc(1);
    }
    bar.finish_and_clear();
    done.sort_by_key(|s| (s.episode, s.env));
    done.truncate(episodes);
    Ok(done)
}

pub fn summarize(policy: &str, device: String, stats: &[EpisodeStats]) -> Evaluation {
    let n = stats.len().max(1) as f64;
    Evaluation {
        policy: policy.to_string(),
        device,
        episodes: stats.len(),
        success_rate: stats.iter().filter(|s| s.success).count() as f64 / n,
        mean_opening: stats.iter().map(|s| s.opening as f64).sum::<f64>() / n,
        min_opening: stats.iter().map(|s| s.opening as f64).fold(f64::INFINITY, f64::min),
        mean_return: stats.iter().map(|s| s.episode_return as f64).sum::<f64>() / n,
        solver_failures: stats.iter().filter(|s| s.solver_failure).count(),
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.policy == "demo",
        "--policy {}: only `demo` exists until training lands (then `--run RUN`)",
        args.policy
    );
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    let cfg = Config::load(args.config.as_deref())?;
    let envs = args.envs.unwrap_or(args.episodes.min(256));
    let mut env = CabinetEnv::new(&cfg, args.backend, args.adapter, envs, args.seed)?;
    let stats = evaluate_demo(&mut env, args.episodes)?;
    let e = summarize(&args.policy, env.describe(), &stats);
    if args.json {
        println!("{}", serde_json::to_string(&e)?);
    } else {
        println!(
            "| policy | device | episodes | success (>= {} m) | mean opening | min opening | mean return |",
            cfg.task.success_opening
        );
        println!("|---|---|---|---|---|---|---|");
        println!(
            "| {} | {} | {} | {:.1}% | {:.3} m | {:.3} m | {:.1} |",
            e.policy,
            e.device,
            e.episodes,
            100.0 * e.success_rate,
            e.mean_opening,
            e.min_opening,
            e.mean_return
        );
    }
    Ok(())
}
