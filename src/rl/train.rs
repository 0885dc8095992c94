//! Training: collect the demonstration into the permanent part of the replay, then step all
//! environments with the policy and learn at the configured update-to-data ratio; metrics per episode,
//! checkpoints every K updates (at the next episode boundary, so a resumed run is the same run), the
//! reward curve as PNG. This file builds the run and picks its step (host-mediated, `rl::host`, or
//! device-resident, `rl::resident`); the loop itself is `rl::run`'s.

use super::checkpoint::{self, Progress};
use super::host::HostStep;
use super::replay::{NStep, Replay, Transition};
use super::run::{drive, Run};
use super::sac::Sac;
use super::SacConfig;
use crate::task::{CabinetEnv, OBS_DIM};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;
use std::sync::atomic::AtomicBool;

pub use super::metrics::{reward_plot, training_plot, write_metrics};
pub use super::run::{held_out_eval, ResidentCounts, TrainOutcome, TrainSetup, CHECKPOINT};

pub const CONFIG: &str = "config.toml";
/// The held-out evaluations' episodes are those of seed + this (training uses the seed itself, the main
/// job's final evaluation seed + 1,000,000): the policy is picked on episodes it never trained on and
/// judged on others again.
pub const EVAL_SEED_OFFSET: u64 = 2_000_000;

/// Builds the run: fresh (the demonstration collected into the replay), or from the checkpoint in
/// `setup.out`; with every environment's observation to act on first and the n-step fold the
/// demonstration went through.
fn begin(setup: &TrainSetup, resume: bool) -> anyhow::Result<(Run, Vec<[f32; OBS_DIM]>, NStep)> {
    let regime = setup.cfg.sac.regime(&setup.regime)?.clone();
    let mut env = CabinetEnv::new(&setup.cfg.model, &setup.cfg.task, setup.backend, setup.adapter, regime.envs, setup.seed)?;
    let (device, learner) = super::device::learner_device(&env)?;
    let (n, k) = (env.envs(), env.action_dim());
    let mut sac = Sac::new(&setup.cfg.sac, OBS_DIM, k, &device, setup.seed);
    if setup.no_demo {
        sac.cfg.demo.bc_weight = 0.0;
    }
    let demo_fraction = if setup.no_demo { None } else { setup.cfg.sac.demo.batch_fraction };
    let mut replay = Replay::new(&device, OBS_DIM, k, regime.replay_capacity, demo_fraction, setup.seed);
    let mut nstep = NStep::new(n, regime.n_step, setup.cfg.sac.gamma);
    let ckpt_path = setup.out.join(CHECKPOINT);
    let eval_env = match setup.cfg.sac.eval.every_env_steps {
        0 => None,
        _ => Some(CabinetEnv::new(
            &setup.cfg.model,
            &setup.cfg.task,
            setup.backend,
            setup.adapter,
            setup.cfg.sac.eval.episodes,
            setup.seed + EVAL_SEED_OFFSET,
        )?),
    };

    let progress;
    let mut obs: Vec<[f32; OBS_DIM]>;
    if resume {
        progress = checkpoint::load(&ckpt_path, &mut sac, &mut replay)?;
        anyhow::ensure!(
            progress.next_episodes.len() == n,
            "{}: the checkpoint has {} environments, the configuration {n}",
            ckpt_path.display(),
            progress.next_episodes.len()
        );
        obs = env.restart(&progress.next_episodes)?;
    } else {
        std::fs::create_dir_all(&setup.out)?;
        crate::io::write_atomic(&setup.out.join(CONFIG), setup.config_file.as_bytes())?;
        progress = Progress {
            env_steps: 0,
            vector_steps: 0,
            updates: 0,
            next_episodes: vec![0; n],
            wall_time_s: 0.0,
            sim_time_s: 0.0,
            learn_time_s: 0.0,
            replay_head: 0,
            rows: Vec::new(),
            eval_time_s: 0.0,
            evals: Vec::new(),
            gpu_traffic: None,
        };
        obs = env.reset_all()?;
        if !setup.no_demo && setup.cfg.sac.demo.episodes > 0 {
            let (demo, next_obs) = collect_demonstrations(
                &mut env,
                &mut nstep,
                obs,
                setup.cfg.sac.demo.episodes,
                setup.cfg.sac.reward_scale as f32,
                setup.progress_bar,
            )?;
            replay.set_demonstrations(&demo);
            obs = next_obs;
        }
    }
    Ok((Run { env, eval_env, sac, replay, progress, learner, regime }, obs, nstep))
}

/// Whether `train` runs the device-resident loop: with the GPU engine and the GPU learner on its
/// device, unless `setup.host_loop` asks for the host-mediated one.
fn runs_on_device(setup: &TrainSetup, run: &Run) -> bool {
    !setup.host_loop && run.env.engine.as_gpu().is_some() && run.learner.starts_with("wgpu")
}

/// Runs (or, with a checkpoint in `setup.out`, continues) a training run until `total_env_steps` or
/// until `stop` is set; the run folder then holds the checkpoint, metrics.csv and reward.png.
pub fn train(setup: &TrainSetup, resume: bool, stop: &AtomicBool) -> anyhow::Result<TrainOutcome> {
    #[allow(unused_mut)]
    let (mut run, obs, nstep) = begin(setup, resume)?;
    if runs_on_device(setup, &run) {
        #[cfg(feature = "gpu-learner")]
        {
            let step = super::resident::DeviceStep::new(setup, &mut run, obs)?;
            return drive(setup, run, step, stop);
        }
    }
    let step = HostStep::new(setup, &run, obs, nstep);
    drive(setup, run, step, stop)
}

/// Steps every environment with the scripted demonstration until `episodes` episodes have ended and
/// returns their transitions, rewards times `reward_scale` (and the observations to continue from).
pub fn collect_demonstrations(
    env: &mut CabinetEnv,
    nstep: &mut NStep,
    mut obs: Vec<[f32; OBS_DIM]>,
    episodes: usize,
    reward_scale: f32,
    progress_bar: bool,
) -> anyhow::Result<(Vec<Transition>, Vec<[f32; OBS_DIM]>)> {
    let (n, k) = (env.envs(), env.action_dim());
    let rounds = episodes.div_ceil(n);
    let steps = rounds * env.task.episode_steps;
    let bar = if progress_bar { ProgressBar::new(steps as u64) } else { ProgressBar::hidden() };
    bar.set_style(ProgressStyle::with_template("demonstration {bar:30} {pos}/{len} steps").unwrap());
    let mut out = Vec::new();
    for _ in 0..steps {
        let actions = env.demo_actions()?;
        let step = env.step(&actions)?;
        for e in 0..n {
            out.extend(nstep.step(
                e,
                &obs[e],
                &actions[e * k..(e + 1) * k],
                reward_scale * step.reward[e],
                &step.obs[e],
                step.done[e],
            ));
        }
        obs = step.obs;
        bar.inc(1);
    }
    bar.finish_and_clear();
    nstep.clear();
    Ok((out, obs))
}

/// The run's trained policy, on the learner device beside `env`; `sac`: the run's own learner settings
/// (its config.toml's `[sac]`).
pub fn load_policy(run: &Path, sac: &SacConfig, env: &CabinetEnv) -> anyhow::Result<Sac> {
    let (device, _) = super::device::learner_device(env)?;
    let mut policy = Sac::new(sac, OBS_DIM, env.action_dim(), &device, 0);
    checkpoint::load_actor(&run.join(CHECKPOINT), &mut policy)?;
    Ok(policy)
}
