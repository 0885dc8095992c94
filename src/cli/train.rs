//! `simtwin train`: SAC from demonstrations on the embedded (or given) configuration, into a run folder
//! with the resolved config, metrics.csv, reward.png and checkpoint.bin; `--resume RUN` continues a run;
//! Ctrl-C saves a checkpoint and exits. `simtwin ablation`: two halves that differ in one thing,
//! everything else equal, over one or more seeds, the curves in one PNG: with and without the
//! demonstration (the paper's Fig. 7), or the device-resident and the host-mediated training loop.

use crate::cli::config::Config;
use crate::rl::train::{reward_plot, train, TrainOutcome, TrainSetup, CHECKPOINT};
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
    /// Override one field of the configuration, KEY=VALUE in TOML (repeatable):
    /// `--set task.episode_steps=100 --set sac.hidden=[64,64]`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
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

/// The setup `args` describe, with the configuration it takes its sections from (a resumed run: the
/// run's own configuration), and whether it resumes.
pub fn setup(args: &Args, kind: &str) -> anyhow::Result<(TrainSetup, Config, bool)> {
    if let Some(run) = &args.resume {
        anyhow::ensure!(
            run.join(CHECKPOINT).is_file(),
            "--resume {}: no {CHECKPOINT} there; give the folder of a training run",
            run.display()
        );
        let cfg = Config::of_run(run)?;
        let resumed: ResumeInfo = serde_json::from_slice(&std::fs::read(run.join("train.json"))?)
            .map_err(|e| anyhow::anyhow!("{}: {e}", run.join("train.json").display()))?;
        let s = TrainSetup {
            cfg: cfg.training(),
            config_file: cfg.to_toml()?,
            regime: resumed.regime,
            seed: resumed.seed,
            no_demo: resumed.no_demo,
            backend: args.device.backend,
            adapter: args.device.adapter,
            out: run.clone(),
            progress_bar: true,
            host_loop: args.host_loop,
        };
        return Ok((s, cfg, true));
    }
    let mut cfg = Config::load_with(args.config.as_deref(), &args.set)?;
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
        cfg: cfg.training(),
        config_file: cfg.to_toml()?,
        regime,
        seed: args.seed,
        no_demo: args.no_demo,
        backend: args.device.backend,
        adapter: args.device.adapter,
        out,
        progress_bar: true,
        host_loop: args.host_loop,
    };
    Ok((s, cfg, false))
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
    // Whatever summary is there describes an earlier run of this folder until this one ends.
    let _ = std::fs::remove_file(s.out.join("train_summary.json"));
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
    let (s, _, resume) = setup(&args, "train")?;
    let o = run_training(&s, resume)?;
    print_outcome(&o, &s.out);
    Ok(())
}

/// What the two halves of an ablation differ in.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ablated {
    /// With and without the demonstration (the paper's Fig. 7).
    Demo,
    /// The device-resident training loop and the host-mediated one (`--backend gpu`, a build with the
    /// `gpu-learner` feature): the same learning, whichever way the data moves.
    Loop,
}

#[derive(clap::Args, Debug)]
pub struct AblationArgs {
    #[command(flatten)]
    pub train: Args,
    /// What the two halves differ in.
    #[arg(long, value_enum, default_value = "demo")]
    pub of: Ablated,
    /// Seeds, each trained in both halves (default: --seed). With more than one, the summary sets the
    /// difference between the halves against the spread between seeds.
    #[arg(long, value_delimiter = ',')]
    pub seeds: Option<Vec<u64>>,
}

/// One trained half of an ablation, for one seed.
struct Half {
    half: &'static str,
    seed: u64,
    rows: Vec<crate::rl::checkpoint::EpisodeRow>,
    /// The last held-out evaluation's success rate and mean return.
    eval: Option<(f64, f64)>,
    /// Mean return of the training episodes in the run's last third.
    late_return: f64,
}

/// Trains both halves (everything else equal) for each seed into `<out>/<half>` (one seed) or
/// `<out>/<half>-seed<S>`, plots the curves in `<out>/ablation.png` and writes `<out>/ablation.json`.
pub fn run_ablation(a: AblationArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        a.train.resume.is_none(),
        "ablation: --resume is not supported; resume each half with `simtwin train --resume`"
    );
    let halves: [(&'static str, fn(&mut Args)); 2] = match a.of {
        Ablated::Demo => [("with-demo", |t| t.no_demo = false), ("no-demo", |t| t.no_demo = true)],
        Ablated::Loop => [("device-loop", |t| t.host_loop = false), ("host-loop", |t| t.host_loop = true)],
    };
    if a.of == Ablated::Loop {
        anyhow::ensure!(
            a.train.device.backend == crate::backend::BackendKind::Gpu && cfg!(feature = "gpu-learner"),
            "ablation --of loop compares the GPU engine's two training loops: give --backend gpu, in a build with \
             --features gpu-learner"
        );
    }
    let seeds = a.seeds.clone().unwrap_or_else(|| vec![a.train.seed]);
    anyhow::ensure!(!seeds.is_empty(), "ablation: --seeds lists no seed");
    let out = crate::io::run_folder("ablation", a.train.out.clone())?;
    let mut done: Vec<Half> = Vec::new();
    for &seed in &seeds {
        for (half, set) in halves {
            let mut args = a.train.clone();
            set(&mut args);
            args.seed = seed;
            let folder = if seeds.len() == 1 { half.to_string() } else { format!("{half}-seed{seed}") };
            args.out = Some(out.join(&folder));
            let (s, cfg, _) = setup(&args, "train")?;
            let progress = match trained_before(&s, &cfg) {
                Some(p) => {
                    println!("ablation: {folder} was trained to its end before with these settings; its run is reused");
                    p
                }
                None => {
                    println!("ablation: training {folder}");
                    let o = run_training(&s, false)?;
                    print_outcome(&o, &s.out);
                    // Ctrl-C ends the ablation, not only this half (the flag stays set for the next).
                    anyhow::ensure!(o.finished, "ablation stopped during {folder}; run it again to continue from there");
                    o.progress
                }
            };
            let rows = progress.rows;
            let late = &rows[rows.len() - rows.len() / 3..];
            let late_return = late.iter().map(|r| r.episode_return).sum::<f64>() / late.len().max(1) as f64;
            let eval = progress.evals.last().map(|e| (e.success_rate, e.mean_return));
            done.push(Half { half, seed, rows, eval, late_return });
        }
    }

    let plot = if seeds.len() == 1 {
        let runs: Vec<(&str, &[crate::rl::checkpoint::EpisodeRow])> = done.iter().map(|h| (h.half, h.rows.as_slice())).collect();
        reward_plot(&format!("SAC: {} and {}", halves[0].0, halves[1].0), &runs)
    } else {
        use crate::io::plot::{palette, LinePlot, Series};
        let mut plot = LinePlot::new(
            &format!("SAC: {} and {}, seeds {seeds:?}", halves[0].0, halves[1].0),
            "environment steps",
            "mean return of the episodes ending there",
        );
        for h in &done {
            let color = palette(if h.half == halves[0].0 { 0 } else { 1 });
            let label = if h.seed == seeds[0] { h.half.to_string() } else { String::new() };
            plot.series.push(Series::new(label, mean_by_env_steps(&h.rows), color));
        }
        plot
    };
    plot.save_png(&out.join("ablation.png"))?;

    // Per half: the mean over seeds and the seeds' standard deviation, of the late training return
    // and of the last held-out evaluation.
    let stats = |half: &str, f: &dyn Fn(&Half) -> Option<f64>| -> (f64, f64, usize) {
        let v: Vec<f64> = done.iter().filter(|h| h.half == half).filter_map(f).collect();
        let n = v.len();
        let mean = v.iter().sum::<f64>() / n.max(1) as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n.max(2) - 1) as f64;
        (mean, var.sqrt(), n)
    };
    let measures: [(&str, &dyn Fn(&Half) -> Option<f64>); 3] = [
        ("late training return", &|h: &Half| Some(h.late_return)),
        ("held-out success", &|h: &Half| h.eval.map(|e| e.0)),
        ("held-out return", &|h: &Half| h.eval.map(|e| e.1)),
    ];
    let mut summary = serde_json::Map::new();
    println!("| measure | {} (mean ± sd over seeds) | {} | difference | 2 standard errors |", halves[0].0, halves[1].0);
    println!("|---|---|---|---|---|");
    for (name, f) in measures {
        let (ma, sa, na) = stats(halves[0].0, f);
        let (mb, sb, nb) = stats(halves[1].0, f);
        if na == 0 || nb == 0 {
            continue;
        }
        // The difference of the means against its standard error from the seeds' spread: within two
        // of them the halves are not told apart by these seeds.
        let two_se = 2.0 * (sa * sa / na as f64 + sb * sb / nb as f64).sqrt();
        println!("| {name} | {ma:.2} ± {sa:.2} | {mb:.2} ± {sb:.2} | {:.2} | {two_se:.2} |", ma - mb);
        summary.insert(
            name.to_string(),
            serde_json::json!({ halves[0].0: { "mean": ma, "sd": sa }, halves[1].0: { "mean": mb, "sd": sb },
                "difference": ma - mb, "two_standard_errors": two_se, "seeds": seeds.len() }),
        );
    }
    let per_run: Vec<serde_json::Value> = done
        .iter()
        .map(|h| serde_json::json!({ "half": h.half, "seed": h.seed, "episodes": h.rows.len(),
            "late_training_return": h.late_return, "last_eval": h.eval.map(|e| serde_json::json!({"success": e.0, "return": e.1})) }))
        .collect();
    summary.insert("runs".into(), serde_json::Value::Array(per_run));
    crate::io::write_atomic(&out.join("ablation.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
    println!("ablation plot: {}", out.join("ablation.png").display());
    Ok(())
}

/// The mean return of the episodes that ended at each count of environment steps: with many
/// environments whole rounds end together, and a smoothing across them would draw vertical bars.
fn mean_by_env_steps(rows: &[crate::rl::checkpoint::EpisodeRow]) -> Vec<(f64, f64)> {
    let mut points: Vec<(u64, f64, usize)> = Vec::new();
    for r in rows {
        match points.last_mut() {
            Some(p) if p.0 == r.env_steps => (p.1, p.2) = (p.1 + r.episode_return, p.2 + 1),
            _ => points.push((r.env_steps, r.episode_return, 1)),
        }
    }
    points.into_iter().map(|(x, sum, n)| (x as f64, sum / n as f64)).collect()
}

/// The run in `s.out`, if it was trained to its end with the same configuration (`cfg`), seed, regime
/// and demonstration setting (an ablation run again into its folder continues where it stopped).
fn trained_before(s: &TrainSetup, cfg: &Config) -> Option<crate::rl::checkpoint::Progress> {
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(s.out.join("train_summary.json")).ok()?).ok()?;
    let info: ResumeInfo = serde_json::from_slice(&std::fs::read(s.out.join("train.json")).ok()?).ok()?;
    let same = summary["finished"] == serde_json::Value::Bool(true)
        && (info.seed, info.no_demo, &info.regime) == (s.seed, s.no_demo, &s.regime)
        && Config::of_run(&s.out).ok()? == *cfg;
    if !same {
        return None;
    }
    crate::rl::checkpoint::load_progress(&s.out.join(CHECKPOINT)).ok()
}
