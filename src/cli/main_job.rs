//! The main job (`simtwin` with no subcommand, i.e. `cargo run --release`): train SAC from
//! demonstrations on the embedded default configuration, evaluate the trained policy on fresh
//! randomised episodes, train the Twin-Net, print one summary table and leave `summary.json` in the
//! run folder.

use crate::cli::bench::LearnerBench;
use crate::cli::common::DeviceArgs;
use crate::cli::config::Config;
use crate::cli::eval::{evaluate_sac, summarize};
use crate::cli::train::{run_training, Args as TrainArgs};
use crate::rl::train::TrainSetup;
use crate::rl::train::{load_policy, training_plot};
use std::path::PathBuf;
use std::time::Instant;

#[derive(clap::Args, Debug, Default)]
pub struct Args {
    /// A smoke-sized run (a few thousand environment steps) to try the pipeline in a minute or two.
    #[arg(long)]
    pub quick: bool,
    #[command(flatten)]
    pub device: DeviceArgs,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Evaluation episodes after training.
    #[arg(long, default_value_t = 256)]
    pub eval_episodes: usize,
    /// Run folder (default: runs/main-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The final evaluation's seed is the run's seed plus this: training draws its episodes from the seed
/// itself and the held-out evaluations that choose the policy from seed + `EVAL_SEED_OFFSET`
/// (2,000,000), so these episodes played no part in training or in choosing the policy.
pub const FRESH_SEED_OFFSET: u64 = 1_000_000;

#[derive(Debug, serde::Serialize)]
pub struct Summary {
    /// The kept policy's success rate on `eval_episodes` fresh episodes (seed `eval_seed`): episodes
    /// that played no part in training it or in choosing it, so that `simtwin eval --run RUN --seed S`
    /// on any other seed agrees with it within `success_interval_95`.
    pub success_rate: f64,
    /// Wilson's 95% interval of `success_rate` over the `eval_episodes` episodes.
    pub success_interval_95: [f64; 2],
    pub mean_opening: f64,
    pub min_opening: f64,
    pub mean_return: f64,
    pub wall_time_s: f64,
    pub train_wall_time_s: f64,
    pub sim_share: f64,
    pub learn_share: f64,
    /// Share of the training's wall time spent in the held-out evaluations that pick the policy.
    pub eval_share: f64,
    /// When the evaluated policy was trained (environment steps; the last step without evaluations).
    pub policy_env_steps: u64,
    /// Its success rate on the held-out episodes that picked it (seed + 2,000,000), the best of
    /// several evaluations and so biased upward: not the figure above, which is on other episodes.
    pub policy_held_out_success: Option<f64>,
    /// How many held-out episodes each of those evaluations ran.
    pub policy_held_out_episodes: Option<usize>,
    pub device: String,
    pub learner: String,
    pub envs: usize,
    pub seed: u64,
    pub eval_seed: u64,
    pub env_steps: u64,
    pub updates: u64,
    pub eval_episodes: usize,
    pub quick: bool,
    /// The Twin-Net's accuracy per class (not grasping, grasping, pulling back) on held-out episodes.
    pub twin_per_class_accuracy: Vec<f64>,
    pub twin_wall_time_s: f64,
    /// What the job estimated before it started (see [`estimate`]), against `wall_time_s`.
    pub estimated_wall_time_s: f64,
    pub estimate_calibration_s: f64,
}

/// The job's wall time on this machine, measured before it starts.
pub struct Estimate {
    /// Training and the final evaluation.
    pub sac_s: f64,
    pub twin_s: f64,
    /// Seconds the measurement itself took (part of the job's wall time).
    pub calibration_s: f64,
}

/// Seconds per control step of `env` with `sac`'s actor choosing the actions, after two untimed steps.
fn seconds_per_step(env: &mut crate::task::CabinetEnv, sac: &crate::rl::Sac, steps: usize) -> anyhow::Result<f64> {
    let mut obs = env.reset_all()?;
    let mut t0 = Instant::now();
    for k in 0..steps + 2 {
        if k == 2 {
            t0 = Instant::now();
        }
        let flat: Vec<f32> = obs.iter().flatten().copied().collect();
        let actions = sac.act(&flat, false, k as u64)?;
        obs = env.step(&actions)?.obs;
    }
    Ok(t0.elapsed().as_secs_f64() / steps as f64)
}

/// Times the parts of the job on this machine and scales them to the job's sizes: control steps of the
/// training environments, of the held-out evaluations' and of the final evaluation's (`final_envs`, one
/// episode each) with the actor acting, SAC updates at the regime's batch size,
/// and the Twin-Net pipeline run end to end at a fraction of its size (fewer environments, one episode
/// each, epochs chosen so that simulation and training shrink alike), a few seconds in all. A machine
/// that is busier during the run than during these seconds takes longer.
pub fn estimate(
    setup: &TrainSetup,
    twin_cfg: &Config,
    device: DeviceArgs,
    seed: u64,
    final_envs: usize,
) -> anyhow::Result<Estimate> {
    let t0 = Instant::now();
    let cfg = &setup.cfg;
    let regime = cfg.sac.regime(&setup.regime)?;
    let episode_steps = cfg.task.episode_steps;
    let mut env = crate::task::CabinetEnv::new(&cfg.model, &cfg.task, device.backend, device.adapter, regime.envs, seed)?;
    let (learner_device, _) = crate::rl::device::learner_device(&env)?;
    let mut learner = LearnerBench::new(&cfg.sac, &learner_device, env.action_dim(), regime.batch_size, seed);
    learner.seconds_per_update(3)?;
    let update_s = learner.seconds_per_update(20)?;
    let step_s = seconds_per_step(&mut env, learner.sac(), 10)?;
    drop(env);
    let total = regime.total_env_steps;
    let demo_rounds = if cfg.sac.demo.episodes > 0 { cfg.sac.demo.episodes.div_ceil(regime.envs) } else { 0 };
    let vector_steps = total.div_ceil(regime.envs) + demo_rounds * episode_steps;
    let updates = total.saturating_sub(regime.random_steps) as f64 * regime.updates_per_env_step;
    let every = cfg.sac.eval.every_env_steps;
    let evals = if every > 0 { total / every + 1 } else { 0 };
    let episode_s = |envs: usize| -> anyhow::Result<f64> {
        let mut e = crate::task::CabinetEnv::new(&cfg.model, &cfg.task, device.backend, device.adapter, envs, seed)?;
        Ok(episode_steps as f64 * seconds_per_step(&mut e, learner.sac(), 5)?)
    };
    let held_out_s = if evals > 0 { evals as f64 * episode_s(cfg.sac.eval.episodes)? } else { 0.0 };
    let sac_s = vector_steps as f64 * step_s + updates * update_s + held_out_s + episode_s(final_envs)?;

    let (mut mini, d, net) = (twin_cfg.clone(), &twin_cfg.twin.dataset, &twin_cfg.twin.net);
    let envs = d.envs.min(16);
    // The pipeline simulates its training and held-out episodes and trains over the training samples:
    // the miniature keeps the ratio of the two, so that its time scales by one factor.
    let scale = (d.envs * (d.episodes + d.episodes.div_ceil(4))) as f64 / (envs * 2) as f64;
    let epochs = ((d.envs * d.episodes * net.epochs) as f64 / (envs as f64 * scale)).round().max(1.0) as usize;
    (mini.twin.dataset.envs, mini.twin.dataset.episodes, mini.twin.net.epochs) = (envs, 1, epochs);
    let dir = setup.out.join("estimate-twin");
    std::fs::create_dir_all(&dir)?;
    let t_twin = Instant::now();
    let mut act = |obs: &[f32]| learner.sac().act(obs, true, 0);
    crate::twin::training::train_twin(
        &mini.model,
        &mini.task,
        &mini.twin,
        device.backend,
        device.adapter,
        seed,
        Some(&mut act),
        &dir,
    )?;
    let twin_s = t_twin.elapsed().as_secs_f64() * scale;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(Estimate { sac_s, twin_s, calibration_s: t0.elapsed().as_secs_f64() })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let mut train = TrainArgs {
        regime: None,
        no_demo: false,
        envs: None,
        env_steps: None,
        seed: args.seed,
        config: None,
        set: Vec::new(),
        device: args.device,
        host_loop: false,
        resume: None,
        out: args.out.clone(),
    };
    if args.quick {
        train.env_steps = Some(4_000);
    }
    let (setup, cfg, _) = crate::cli::train::setup(&train, "main")?;
    let regime = setup.cfg.sac.regime(&setup.regime)?;
    println!(
        "SimTwin main job: SAC from demonstrations, `{}` regime, {} environments, {} environment steps, then {} evaluation episodes.",
        setup.regime, regime.envs, regime.total_env_steps, args.eval_episodes
    );
    if args.quick {
        println!("--quick: a smoke-sized run; the policy will not have learned the task.");
    }
    println!("run folder: {}", setup.out.display());
    let mut twin_cfg = cfg;
    if args.quick {
        (twin_cfg.twin.dataset.envs, twin_cfg.twin.dataset.episodes, twin_cfg.twin.net.epochs) = (32, 2, 5);
    }
    let est = estimate(&setup, &twin_cfg, args.device, args.seed, args.eval_episodes.clamp(1, 256))?;
    let estimated = est.calibration_s + est.sac_s + est.twin_s;
    println!(
        "Estimated on this machine: at most {} in all (SAC {:.0} s for the whole budget, Twin-Net {:.0} s), from {:.1} s of timing its parts here{}.",
        minutes(estimated),
        est.sac_s,
        est.twin_s,
        est.calibration_s,
        match setup.cfg.sac.eval.stop_at_success {
            Some(s) => format!(
                "; training ends sooner once {} held-out evaluations in a row reach {:.0}%",
                setup.cfg.sac.eval.stop_after,
                100.0 * s
            ),
            None => String::new(),
        }
    );
    let trained = run_training(&setup, false)?;
    anyhow::ensure!(trained.finished, "training was stopped; continue with: simtwin train --resume {}", setup.out.display());

    let eval_seed = args.seed + FRESH_SEED_OFFSET;
    let mut env = crate::task::CabinetEnv::new(
        &setup.cfg.model,
        &setup.cfg.task,
        args.device.backend,
        args.device.adapter,
        args.eval_episodes.clamp(1, 256),
        eval_seed,
    )?;
    // The run's policy as `simtwin eval --run` and deployment load it: the best actor of the held-out
    // evaluations during training.
    let policy = load_policy(&setup.out, &setup.cfg.sac, &env)?;
    let stats = evaluate_sac(&mut env, &policy, args.eval_episodes)?;
    let e = summarize("sac", env.describe(), &stats).means;

    // The Twin-Net, on rollouts of the trained policy and of the demonstration, into RUN/twin (where
    // `simtwin deploy --run RUN` finds it).
    let twin_dir = setup.out.join("twin");
    std::fs::create_dir_all(&twin_dir)?;
    println!(
        "Twin-Net: {} environments x {} episodes, {} epochs",
        twin_cfg.twin.dataset.envs, twin_cfg.twin.dataset.episodes, twin_cfg.twin.net.epochs
    );
    let mut act = |obs: &[f32]| policy.act(obs, true, 0);
    let twin = crate::twin::training::train_twin(
        &twin_cfg.model,
        &twin_cfg.task,
        &twin_cfg.twin,
        args.device.backend,
        args.device.adapter,
        args.seed,
        Some(&mut act),
        &twin_dir,
    )?;
    let p = &trained.progress;
    let successes = stats.iter().filter(|s| s.success).count();
    let summary = Summary {
        success_rate: e.success_rate,
        success_interval_95: wilson_95(successes, stats.len()),
        mean_opening: e.mean_opening,
        min_opening: e.min_opening,
        mean_return: e.mean_return,
        wall_time_s: t0.elapsed().as_secs_f64(),
        train_wall_time_s: p.wall_time_s,
        sim_share: p.sim_time_s / p.wall_time_s.max(1e-9),
        learn_share: p.learn_time_s / p.wall_time_s.max(1e-9),
        eval_share: p.eval_time_s / p.wall_time_s.max(1e-9),
        policy_env_steps: p.best_eval().map_or(p.env_steps, |b| b.env_steps),
        policy_held_out_success: p.best_eval().map(|b| b.success_rate),
        policy_held_out_episodes: p.best_eval().map(|b| b.episodes_evaluated),
        device: trained.device.clone(),
        learner: trained.learner.clone(),
        envs: trained.envs,
        seed: args.seed,
        eval_seed,
        env_steps: p.env_steps,
        updates: p.updates,
        eval_episodes: stats.len(),
        quick: args.quick,
        twin_per_class_accuracy: twin.per_class_accuracy.clone(),
        twin_wall_time_s: twin.wall_time_s,
        estimated_wall_time_s: estimated,
        estimate_calibration_s: est.calibration_s,
    };
    crate::io::write_atomic(&setup.out.join("summary.json"), serde_json::to_string_pretty(&summary)?.as_bytes())?;
    crate::io::write_atomic(&setup.out.join("eval.json"), serde_json::to_string_pretty(&e)?.as_bytes())?;
    training_plot("SAC from demonstrations: episodic reward", p).save_png(&setup.out.join("reward.png"))?;

    println!(
        "| device | learner | envs | env steps | wall time | success (>= {} m) on fresh episodes | mean opening | min opening |",
        setup.cfg.task.success_opening
    );
    println!("|---|---|---|---|---|---|---|---|");
    let [lo, hi] = summary.success_interval_95;
    println!(
        "| {} | {} | {} | {} | {:.0} s | {:.1}% of {} (95% interval {:.1}-{:.1}%) | {:.3} m | {:.3} m |",
        summary.device,
        summary.learner,
        summary.envs,
        summary.env_steps,
        summary.wall_time_s,
        100.0 * summary.success_rate,
        summary.eval_episodes,
        100.0 * lo,
        100.0 * hi,
        summary.mean_opening,
        summary.min_opening
    );
    println!(
        "fresh episodes: {} of seed {eval_seed}, none of them used to train the policy or to choose it (check on others: simtwin eval --run {} --seed S --episodes N)",
        summary.eval_episodes,
        setup.out.display()
    );
    if let Some(b) = p.best_eval() {
        println!(
            "policy: the actor of {} environment steps, chosen as the best of {} evaluations on {} held-out episodes (seed {}; it scored {:.0}% there, a figure that chose it and so runs high)",
            b.env_steps,
            p.evals.len(),
            b.episodes_evaluated,
            args.seed + crate::rl::train::EVAL_SEED_OFFSET,
            100.0 * b.success_rate
        );
    }
    let acc: Vec<String> = summary.twin_per_class_accuracy.iter().map(|a| format!("{:.1}%", 100.0 * a)).collect();
    println!(
        "Twin-Net held-out accuracy (not grasping / grasping / pulling back): {} ({:.0} s)",
        acc.join(" / "),
        summary.twin_wall_time_s
    );
    println!("wall time {:.0} s against the {:.0} s estimated at the start", summary.wall_time_s, estimated);
    println!("run folder: {}", setup.out.display());
    Ok(())
}

/// Wilson's score interval at 95% for `successes` of `n` trials: unlike the normal approximation it stays
/// inside [0, 1] and is honest near 100%, where the main job's figures are.
pub fn wilson_95(successes: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let (z, n_f) = (1.959_964, n as f64);
    let p = successes as f64 / n_f;
    let centre = (p + z * z / (2.0 * n_f)) / (1.0 + z * z / n_f);
    let half = z / (1.0 + z * z / n_f) * (p * (1.0 - p) / n_f + z * z / (4.0 * n_f * n_f)).sqrt();
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// `about 14 min`, or seconds under two minutes.
fn minutes(s: f64) -> String {
    if s < 120.0 {
        format!("about {s:.0} s")
    } else {
        format!("about {:.0} min", s / 60.0)
    }
}
