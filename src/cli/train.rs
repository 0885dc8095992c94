//! `simtwin train`: SAC from demonstrations on the embedded (or given) configuration, into a run folder
//! with the resolved config, metrics.csv, reward.png and checkpoint.bin; `--resume RUN` continues a run;
//! Ctrl-C saves a checkpoint and exits. `simtwin ablation`: the paper's Fig. 7, with and without the
//! demonstration, everything else equal, both smoothed curves in one PNG.

use crate::config::Config;
use crate::rl::train::{reward_plot, run_config, train, TrainOutcome, TrainSetup, CHECKPOINT};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// `paper` (few environments, small batches) or `large` (thousands of environments, big batches,
    /// n-step returns); default: `sac.regime` of the configuration.
    #[arg(long)]
    pub regime: Option<String>,
    /// Train without the demonstration transitions (the ablation of the paper's Fig. 7).
    #[arg(long)]
    pub no_demo: bool,
    /// Override the regime's number of environments.
    #[arg(long)]
    pub envs: Option<usize>,
    /// Override the regime's total environment steps.
    #[arg(long)]
    pub env_steps: Option<usize>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub device: crate::cli::common::DeviceArgs,
    /// With the GPU engine and the GPU learner (`--features gpu-learner`): the host-mediated loop,
    /// which reads every step back, instead of the device-resident one.
    #[arg(long)]
    pub host_loop: bool,
    /// Continue the run in this folder from its last checkpoint (its own config; other options ignored).
    #[arg(long)]
    pub resume: Option<PathBuf>,
    /// Run folder (default: runs/train-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Set by Ctrl-C: the loop saves a checkpoint and returns. A second Ctrl-C exits at once.
pub fn stop_flag() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = flag.clone();
        let _ = ctrlc::set_handler(move || {
            if f.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
            eprintln!("\nstopping: saving a checkpoint (Ctrl-C again to quit at once)");
        });
        flag
    })
    .clone()
}

/// The setup `args` describe (a resumed run: the run's own configuration).
pub fn setup(args: &Args, kind: &str) -> anyhow::Result<(TrainSetup, bool)> {
    if let Some(run) = &args.resume {
        anyhow::ensure!(
            run.join(CHECKPOINT).is_file(),
            "--resume {}: no {CHECKPOINT} there; give the folder of a training run",
            run.display()
        );
        let cfg = run_config(run)?;
        let resumed: ResumeInfo = serde_json::from_slice(&std::fs::read(run.join("train.json"))?)
            .map_err(|e| anyhow::anyhow!("{}: {e}", run.join("train.json").display()))?;
        let s = TrainSetup {
            cfg,
            regime: resumed.regime,
            seed: resumed.seed,
            no_demo: resumed.no_demo,
            backend: args.device.backend,
            adapter: args.device.adapter,
            out: run.clone(),
            progress_bar: true,
            host_loop: args.host_loop,
        };
        return Ok((s, true));
    }
    let mut cfg = Config::load(args.config.as_deref())?;
    let regime = args.regime.clone().unwrap_or_else(|| cfg.sac.regime.clone());
    {
        let r = cfg.sac.regime_mut(&regime)?;
        if let Some(e) = args.envs {
            anyhow::ensure!(e > 0, "--envs must be at least 1");
            r.envs = e;
        }
        if let Some(s) = args.env_steps {
            r.total_env_steps = s;
        }
    }
    cfg.sac.regime = regime.clone();
    let out = crate::io::run_folder(kind, args.out.clone())?;
    let s = TrainSetup {
        cfg,
        regime,
        seed: args.seed,
        no_demo: args.no_demo,
        backend: args.device.backend,
        adapter: args.device.adapter,
        out,
        progress_bar: true,
        host_loop: args.host_loop,
    };
    Ok((s, false))
}

/// What `--resume` needs beside the config.
#[derive(serde::Serialize, serde::Deserialize)]
pub struct ResumeInfo {
    pub regime: String,
    pub seed: u64,
    pub no_demo: bool,
}

/// Trains (or resumes) and writes train.json with the figures of the run.
pub fn run_training(s: &TrainSetup, resume: bool) -> anyhow::Result<TrainOutcome> {
    crate::io::write_atomic(
        &s.out.join("train.json"),
        serde_json::to_string_pretty(&ResumeInfo { regime: s.regime.clone(), seed: s.seed, no_demo: s.no_demo })?.as_bytes(),
    )?;
    let outcome = train(s, resume, &stop_flag())?;
    let p = &outcome.progress;
    let summary = serde_json::json!({
        "regime": s.regime, "seed": s.seed, "no_demo": s.no_demo,
        "device": outcome.device, "learner": outcome.learner, "envs": outcome.envs,
        "env_steps": p.env_steps, "updates": p.updates, "episodes": p.rows.len(),
        "wall_time_s": p.wall_time_s, "sim_time_s": p.sim_time_s, "learn_time_s": p.learn_time_s,
        "finished": outcome.finished,
    });
    crate::io::write_atomic(&s.out.join("train_summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
    Ok(outcome)
}

pub fn print_outcome(o: &TrainOutcome, out: &std::path::Path) {
    let p = &o.progress;
    let recent = &p.rows[p.rows.len().saturating_sub(o.envs.max(20))..];
    let n = recent.len().max(1) as f64;
    println!(
        "| device | learner | envs | env steps | updates | episodes | wall time | sim / learn | last return | last success |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    println!(
        "| {} | {} | {} | {} | {} | {} | {:.0} s | {:.0}% / {:.0}% | {:.1} | {:.0}% |",
        o.device,
        o.learner,
        o.envs,
        p.env_steps,
        p.updates,
        p.rows.len(),
        p.wall_time_s,
        100.0 * p.sim_time_s / p.wall_time_s.max(1e-9),
        100.0 * p.learn_time_s / p.wall_time_s.max(1e-9),
        recent.iter().map(|r| r.episode_return).sum::<f64>() / n,
        100.0 * recent.iter().filter(|r| r.success).count() as f64 / n,
    );
    if !o.finished {
        println!("stopped early; continue with: simtwin train --resume {}", out.display());
    }
    println!("run folder: {}", out.display());
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let (s, resume) = setup(&args, "train")?;
    let o = run_training(&s, resume)?;
    print_outcome(&o, &s.out);
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct AblationArgs {
    #[command(flatten)]
    pub train: Args,
}

/// Trains with and without the demonstration (same seed, same everything else) into
/// `<out>/with-demo` and `<out>/no-demo`, and plots both smoothed curves in `<out>/ablation.png`.
pub fn run_ablation(a: AblationArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.train.resume.is_none(),
        "ablation: --resume is not supported; resume each half with `simtwin train --resume`"
    );
    let out = crate::io::run_folder("ablation", a.train.out.clone())?;
    let mut rows = Vec::new();
    for (name, no_demo) in [("with-demo", false), ("no-demo", true)] {
        let mut args = a.train.clone();
        args.no_demo = no_demo;
        args.out = Some(out.join(name));
        let (s, _) = setup(&args, "train")?;
        println!("ablation: training {name}");
        let o = run_training(&s, false)?;
        print_outcome(&o, &s.out);
        rows.push((name, o.progress.rows));
    }
    let runs: Vec<(&str, &[crate::rl::checkpoint::EpisodeRow])> = rows.iter().map(|(n, r)| (*n, r.as_slice())).collect();
    reward_plot("SAC with and without the demonstration", &runs).save_png(&out.join("ablation.png"))?;
    println!("ablation plot: {}", out.join("ablation.png").display());
    Ok(())
}
