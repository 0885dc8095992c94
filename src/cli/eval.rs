//! `simtwin eval`: success rate, opening and return of a policy over E episodes under randomisation.
//! `--policy demo` evaluates the scripted demonstration, `--run RUN` a trained policy (deterministic
//! actions: the squashed mean).

use crate::cli::config::Config;
use crate::task::evaluation::{evaluate, means, Means};
use crate::task::{CabinetEnv, EpisodeStats};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// `demo`: the scripted demonstration (ignored with --run).
    #[arg(long, default_value = "demo")]
    pub policy: String,
    /// A training run folder: evaluate its trained policy on its own configuration.
    #[arg(long)]
    pub run: Option<PathBuf>,
    #[arg(long, default_value_t = 100)]
    pub episodes: usize,
    /// Environments stepped together (default: min(episodes, 256)).
    #[arg(long)]
    pub envs: Option<usize>,
    #[command(flatten)]
    pub device: crate::cli::common::DeviceArgs,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print the result as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Run folder (default: runs/eval-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub view: crate::view::ViewArgs,
}

impl Default for Args {
    /// The main job until training lands: the demonstration on 256 randomised episodes.
    fn default() -> Args {
        Args {
            policy: "demo".into(),
            run: None,
            episodes: 256,
            envs: None,
            device: Default::default(),
            seed: 1,
            config: None,
            json: false,
            out: None,
            view: Default::default(),
        }
    }
}

#[derive(Debug, serde::Serialize)]
pub struct Evaluation {
    pub policy: String,
    pub device: String,
    pub wall_time_s: f64,
    /// Flattened: the JSON has the averages beside `policy`, as it always had.
    #[serde(flatten)]
    pub means: Means,
}

/// The scripted demonstration over `episodes` episodes.
pub fn evaluate_demo(env: &mut CabinetEnv, episodes: usize) -> anyhow::Result<Vec<EpisodeStats>> {
    evaluate_viewed(env, episodes, None, None)
}

/// A trained policy, deterministic, over `episodes` episodes.
pub fn evaluate_sac(env: &mut CabinetEnv, sac: &crate::rl::Sac, episodes: usize) -> anyhow::Result<Vec<EpisodeStats>> {
    evaluate_viewed(env, episodes, Some(sac), None)
}

/// The demonstration (no `sac`) or a trained policy, each step drawn in `view` before the policy acts.
fn evaluate_viewed(
    env: &mut CabinetEnv,
    episodes: usize,
    sac: Option<&crate::rl::Sac>,
    mut view: Option<&mut crate::view::View>,
) -> anyhow::Result<Vec<EpisodeStats>> {
    let dt = env.control_dt() as f64;
    let mut step = 0u64;
    evaluate(
        env,
        episodes,
        &mut |env, obs| {
            if let Some(view) = view.as_deref_mut() {
                view.at(step, step as f64 * dt);
                let (states, params) = env.snapshot()?;
                view.batch(&states, params)?;
            }
            step += 1;
            match sac {
                Some(sac) => sac.act(obs, true, 0),
                None => env.demo_actions(),
            }
        },
        true,
    )
}

pub fn summarize(policy: &str, device: String, stats: &[EpisodeStats]) -> Evaluation {
    Evaluation { policy: policy.to_string(), device, wall_time_s: 0.0, means: means(stats) }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.run.is_some() || args.policy == "demo",
        "--policy {}: give `demo` (the scripted demonstration) or --run RUN (a trained policy)",
        args.policy
    );
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    let cfg = match &args.run {
        Some(run) => Config::of_run(run)?,
        None => Config::load(args.config.as_deref())?,
    };
    let envs = args.envs.unwrap_or(args.episodes.min(256));
    anyhow::ensure!(envs > 0, "--envs must be at least 1");
    let t0 = std::time::Instant::now();
    let mut env = CabinetEnv::new(&cfg.model, &cfg.task, args.device.backend, args.device.adapter, envs, args.seed)?;
    let mut view = crate::view::View::open(&args.view, env.scene.clone(), envs)?;
    let (policy, stats) = match &args.run {
        Some(run) => {
            let sac = crate::rl::train::load_policy(run, &cfg.sac, &env)?;
            (format!("sac ({})", run.display()), evaluate_viewed(&mut env, args.episodes, Some(&sac), view.as_mut())?)
        }
        None => ("demo".to_string(), evaluate_viewed(&mut env, args.episodes, None, view.as_mut())?),
    };
    if let Some(view) = &view {
        view.close(&args.view, &format!("the first {} environments", view.shown()))?;
    }
    let mut e = summarize(&policy, env.describe(), &stats);
    e.wall_time_s = t0.elapsed().as_secs_f64();
    let out = crate::io::run_folder("eval", args.out)?;
    write_run(&out, &e, &stats, cfg.task.success_opening)?;
    if args.json {
        println!("{}", serde_json::to_string(&e)?);
    } else {
        println!(
            "| policy | device | envs | episodes | wall time | success (>= {} m) | mean opening | min opening | mean return |",
            cfg.task.success_opening
        );
        println!("|---|---|---|---|---|---|---|---|---|");
        println!(
            "| {} | {} | {envs} | {} | {:.1} s | {:.1}% | {:.3} m | {:.3} m | {:.1} |",
            e.policy,
            e.device,
            e.means.episodes,
            e.wall_time_s,
            100.0 * e.means.success_rate,
            e.means.mean_opening,
            e.means.min_opening,
            e.means.mean_return
        );
        println!("run folder: {}", out.display());
    }
    Ok(())
}

/// eval.json, episodes.csv and openings.png (every episode's final opening, sorted, with the threshold).
fn write_run(out: &std::path::Path, e: &Evaluation, stats: &[EpisodeStats], threshold: f64) -> anyhow::Result<()> {
    use crate::io::plot::{palette, LinePlot, Series};
    crate::io::write_atomic(&out.join("eval.json"), serde_json::to_string_pretty(e)?.as_bytes())?;
    let mut csv = String::from("env,episode,return,opening,success,solver_failure\n");
    for s in stats {
        csv += &format!("{},{},{},{},{},{}\n", s.env, s.episode, s.episode_return, s.opening, s.success, s.solver_failure);
    }
    crate::io::write_atomic(&out.join("episodes.csv"), csv.as_bytes())?;
    let mut openings: Vec<f64> = stats.iter().map(|s| s.opening as f64).collect();
    openings.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let n = openings.len().max(1) as f64;
    let mut plot =
        LinePlot::new(format!("{}: final drawer opening per episode", e.policy), "fraction of episodes", "opening (m)");
    let points = openings.iter().enumerate().map(|(i, o)| ((i as f64 + 0.5) / n, *o)).collect();
    plot.series.push(Series { label: "episodes (sorted)".into(), points, color: palette(0), markers: false });
    plot.series.push(Series {
        label: format!("success threshold {threshold} m"),
        points: vec![(0.0, threshold), (1.0, threshold)],
        color: palette(3),
        markers: false,
    });
    plot.save_png(&out.join("openings.png"))?;
    Ok(())
}
